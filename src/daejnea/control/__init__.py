"""The controllers and what they are made of, by concept:

* :mod:`~daejnea.control.gains`: Hurwitz gains from poles (pure NumPy), :class:`~daejnea.control.gains.FLGains`,
  :class:`~daejnea.control.gains.PDGains`;
* :mod:`~daejnea.control.fl`: feedback linearization on the DA-EJNEA (eqs 56-58) and its closed-chain
  estimator, :class:`~daejnea.control.fl.FLEstimator`;
* :mod:`~daejnea.control.ct`: computed torque on the rigid model, the baseline;
* :mod:`~daejnea.control.robust`: the tracking controller for a model that is not exact (``--controller robust``);
* :mod:`~daejnea.control.passivity`: the passivity-based impedance controller (``--controller passivity``);
* :mod:`~daejnea.control.internal_force`: the internal wrench measured from the joint deflections;
* :mod:`~daejnea.control.model_error`: the controllers' model off the plant's.
"""
