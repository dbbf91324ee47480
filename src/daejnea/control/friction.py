"""Friction compensation: the model's drive friction, fed forward on the motor side along the plan.

The drive's friction (:class:`~daejnea.robots.JointLosses`) acts on the motor, ``B theta'' + tau_e + f = tau``
(eq. 26 with the losses), so a controller whose model carries it adds its estimate to the motor torque. It
is evaluated on the plan (the desired motor velocity ``theta_d'`` and elastic torque ``tau_e,d``), not on the
measured state: the plan is smooth and noise-free, and through a velocity reversal it passes zero once, where
a measured velocity dithers (a sign taken from it chatters). The sign of the sliding law is smoothed by a
tanh over ``velocity`` [rad/s]:

    f_hat = b w_d + tanh(w_d / velocity) (c + (s - c) exp(-(w_d / v_s)^2) + mu_L |tau_e,d|)

(the module docstring of :mod:`daejnea.robots.losses` gives the law), with the controller's model's ``b``,
``c``, ``s``, ``v_s`` and ``mu_L``. What it misses (a friction off the model's, sticking) is the
feedback's, and the robust controller's integral's.
"""

from __future__ import annotations

import math

import numpy as np

from daejnea.core.errors import ParameterError

__all__ = ["FRICTION_VELOCITY", "MotorDisturbanceObserver", "period_average", "planned_friction"]

#: The default velocity [rad/s] over which the compensation's sign passes through zero.
FRICTION_VELOCITY = 0.02


def planned_friction(losses, plan, velocity: float = FRICTION_VELOCITY) -> np.ndarray | None:
    """``f_hat`` (T, nv) [N m] along ``plan`` (a :class:`~daejnea.planning.planner.Plan`: its ``theta`` and
    ``tau_e``) of ``losses`` (a :class:`~daejnea.robots.losses.LossVectors`, the controller's model's),
    or None when the model has no friction (see the module doc)."""
    v = float(velocity)
    if not (math.isfinite(v) and v > 0.0):
        raise ParameterError(f"friction compensation: the velocity must be > 0 [rad/s], got {velocity!r}")
    if not losses.has_friction:
        return None
    w = np.asarray(plan.theta, float)[:, 1]  # theta_d' (T, nv)
    tau_e = np.asarray(plan.tau_e, float)[:, 0]
    level = (losses.coulomb + (losses.static_friction - losses.coulomb) * np.exp(-(w / losses.stribeck_velocity) ** 2)
             + losses.load_friction * np.abs(tau_e))
    return losses.viscous * w + np.tanh(w / v) * level


def period_average(f: np.ndarray) -> np.ndarray:
    """The average of ``f`` (T, nv) over each held period ``[t_k, t_k+1]`` (the last sample's own value)."""
    return np.concatenate([0.5 * (f[:-1] + f[1:]), f[-1:]])


class MotorDisturbanceObserver:
    """A momentum observer of the torque the motors' model misses (their friction, mostly), after De Luca's
    residual: from the measured ``theta``, ``theta'``, ``q``, ``q'`` and the torques commanded, no
    acceleration.

    The motor side of the elastic joint (eq. 26 with the losses) is ``B theta'' = tau - tau_e - f``,
    ``tau_e = K (theta - q) + D (theta' - q')``. With the model's ``B``, ``K``, ``D`` and the friction it
    already compensates ``f_ff`` (inside the torque ``tau``), the rest ``d`` (the friction the model misses,
    the stiction a motor sticks in, the springs' and the inertia's error) obeys
    ``B theta'' = tau - f_ff - tau_e - d``. The residual

        r_k = L (sum_{j<k} dt (tau_j - f_ff,j - tau_e,j+1/2 - r_j) - (B theta'_k - B theta'_0))

    (``tau_e,j+1/2`` the average of the samples j and j + 1) follows ``r' = L (d - r)``: ``d`` low-passed
    at the observer's bandwidth ``L`` [rad/s] (``L dt < 1``). Adding ``r`` to the command cancels ``d``
    below ``L``; a motor stuck by stiction sees ``r`` grow at ``L`` times its net torque until it breaks
    away (the sticking the feedback alone would leave to its integral).

    system: the controller's :class:`~daejnea.system.ClosedChainSystem` (its ``B``, ``K``, spring
    damping); bandwidth [rad/s]; dt: the control period [s].
    """

    def __init__(self, system, bandwidth: float, dt: float):
        L = float(bandwidth)
        if not (math.isfinite(L) and 0.0 < L * dt < 1.0):
            raise ParameterError(f"motor disturbance observer: the bandwidth must be in (0, 1/dt) = (0, {1.0 / dt:g}) "
                                 f"[rad/s], got {bandwidth!r}")
        self.bandwidth, self.dt = L, float(dt)
        self._B, self._K = np.asarray(system.B, float), np.asarray(system.K, float)
        self._D = np.asarray(system.losses.spring_damping, float)
        self._p0: np.ndarray | None = None  # B theta'_0
        self._sum = np.zeros(self._B.size)
        self._last: tuple[np.ndarray, np.ndarray] | None = None  # (tau_e, tau - f_ff) of the last sample
        #: The estimate ``r`` [N m] (nv,) of the last sample.
        self.r = np.zeros(self._B.size)

    def update(self, q, dq, theta, dtheta) -> np.ndarray:
        """The estimate ``r`` (nv,) [N m] at this sample (the first call starts the observer at 0); then
        give :meth:`held` the torque held until the next sample."""
        tau_e = self._K * (theta - q) + self._D * (dtheta - dq)
        p = self._B * dtheta
        if self._p0 is None:
            self._p0 = p
        elif self._last is not None:
            tau_e0, u = self._last
            self._sum += self.dt * (u - 0.5 * (tau_e0 + tau_e) - self.r)
            self.r = self.bandwidth * (self._sum - (p - self._p0))
        self._last = (tau_e, np.zeros_like(p))
        return self.r

    def held(self, u) -> None:
        """The torque held from the last sample on, less the friction fed forward (``tau - f_ff``) [N m]."""
        assert self._last is not None, "MotorDisturbanceObserver.held follows an update"
        self._last = (self._last[0], np.asarray(u, float))
