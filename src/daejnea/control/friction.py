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

__all__ = ["FRICTION_VELOCITY", "period_average", "planned_friction"]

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
