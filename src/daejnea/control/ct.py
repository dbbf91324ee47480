"""Computed torque (the baseline): the same robot modelled with rigid joints
(``theta = q``, the motor inertia B as armature):
``tau = RNEA_B(q, q', q_d'' + Kd e' + Kp e, -F_d)``.
"""

from __future__ import annotations

import numpy as np

from daejnea.control.checks import closed_chain
from daejnea.control.friction import FRICTION_VELOCITY, period_average, planned_friction
from daejnea.control.gains import PDGains
from daejnea.core.checks import check_measurements
from daejnea.dynamics.recursion import rnea_derivatives
from daejnea.planning.planner import PlanSamples
from daejnea.system import ClosedChainSystem

__all__ = ["ComputedTorque"]


class ComputedTorque:
    """Computed torque on the rigid model (theta = q, motor inertia as armature), the baseline.

    ``tau = RNEA_B(q, q', q_d'' + Kd (q_d' - q') + Kp (q_d - q), fext = -F_d)``, plus the model's drive
    friction along the plan (``friction_velocity`` [rad/s], :mod:`daejnea.control.friction`; None: none).
    """

    def __init__(self, system: ClosedChainSystem, plan, gains: PDGains, *,
                 friction_velocity: float | None = FRICTION_VELOCITY):
        #: The controller's :class:`~daejnea.system.ClosedChainSystem` (its rigid model is the law's).
        self.system = system = closed_chain(system, "computed torque")
        self.plan, self.gains = plan, gains
        f_hat = None if friction_velocity is None else planned_friction(system.losses, plan, friction_velocity)
        self._friction = None if f_hat is None else period_average(f_hat)
        self._samples = PlanSamples(plan, "controller")
        self._rigid = system.rigid_kernel  # packed here, not in the first control step

    def compiled(self):
        """The law as the compiled closed loop runs it (``daejnea._kernels.CTLaw``, loop.hpp, on this
        controller's packed rigid model; the plan's arrays copied)."""
        from daejnea import _kernels as kn

        s, g = self.system, self.gains
        heads = np.array([kn.frame(self._rigid, name).head for name in s.frames[:2]], float)
        c = np.ascontiguousarray
        friction = None if self._friction is None else c(self._friction, float)
        qd, Fd = c(np.asarray(self.plan.q, float)[:, :3]), c(np.asarray(self.plan.F, float)[:, 0])
        return kn.CTLaw(self._rigid.core, qd, Fd, c(np.broadcast_to(g.Kp, (s.nv,)), float),
                        c(np.broadcast_to(g.Kd, (s.nv,)), float), heads, friction)

    def __call__(self, t, q, dq, theta, dtheta) -> np.ndarray:
        s, g = self.system, self.gains
        q, dq, theta, dtheta = check_measurements(s.nv, q, dq, theta, dtheta)
        k = self._samples.index(t)
        qd = self.plan.q[k]
        a = qd[2] + g.Kd * (qd[1] - dq) + g.Kp * (qd[0] - q)
        Fd = self.plan.F[k, 0]
        wr = {s.frames[0]: -Fd[None, :6], s.frames[1]: -Fd[None, 6:]}
        tau = rnea_derivatives(self._rigid, np.array([q, dq, a]), wr)[0]
        return tau if self._friction is None else tau + self._friction[k]
