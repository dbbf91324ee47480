"""Identification: a robot's elastic joints and payload from what it logs (``daejnea identify``), and a
motion that excites them (``daejnea excite``).

* :mod:`daejnea.identification.log`: the log format (:class:`RobotLog`, :func:`read_log`);
* :mod:`daejnea.identification.motor`: each joint's motor side, K, B, D and friction, by regression;
* :mod:`daejnea.identification.payload_fit`: the payload from the link side, with K known;
* :mod:`daejnea.identification.fit`: :func:`identify` -> :class:`Identification` (its table,
  ``.robot`` and ``.write(path)``: the identified robot file);
* :mod:`daejnea.identification.excite`: :func:`~daejnea.identification.excite.excitation_scenario`.

(The package is ``identification`` so that ``daejnea.identify`` stays the function.)
"""

from daejnea.identification.fit import Identification, identify
from daejnea.identification.log import LogError, RobotLog, read_log

__all__ = ["Identification", "LogError", "RobotLog", "identify", "read_log"]
