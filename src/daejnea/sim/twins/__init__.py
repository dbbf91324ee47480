"""Independent engines for the plant (:class:`daejnea.sim.plant.ElasticPlant`): its validation twins, one
module per engine.

* :mod:`~daejnea.sim.twins.mujoco_twin`: :class:`~daejnea.sim.twins.mujoco_twin.MujocoTwin`, the same system
  rebuilt in MuJoCo from the Pinocchio model;
* :mod:`~daejnea.sim.twins.pinocchio_reference`:
  :class:`~daejnea.sim.twins.pinocchio_reference.PinocchioConstraintReference`, the object as a free-floating
  body held by two rigid constraints, solved by Pinocchio's constrained dynamics.

Both run through the plant's control loop, :func:`daejnea.sim.loop.zero_order_hold`, and return an
:class:`EngineRun`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["EngineRun"]


@dataclass(frozen=True)
class EngineRun:
    """Samples of an independent engine on the control grid ``t[k] = k dt``.

    ``q, dq, theta, dtheta`` (T, nv) in the plant's joint order [rad, rad/s];
    ``object_pose`` (T, 4, 4) and ``closure`` (T,) (max-norm of the loop-closure
    position error of the plant's definition, evaluated with Pinocchio on the
    engine's joint positions [m or rad]) in closed chain (``closure`` None with a grasp held by
    friction: the hands hold the object by contact, their slip is
    :func:`~daejnea.study.metrics.grasp_slip`), else None; ``F`` (T, 12)
    the hands' wrenches on the object if the engine gives them; ``wall_time`` [s].
    """

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    theta: np.ndarray
    dtheta: np.ndarray
    object_pose: np.ndarray | None
    closure: np.ndarray | None
    F: np.ndarray | None
    wall_time: float
    tau: np.ndarray | None = None            # (T, nv) the held motor torque [N m]
    object_V: np.ndarray | None = None       # (T, 6) the object's velocity [p_o'; omega], base axes
    diverged_at: float | None = None         # [s], with stop_on_divergence
    contacts: np.ndarray | None = None       # (T, 2) contact points of each hand (a grasp held by friction)
