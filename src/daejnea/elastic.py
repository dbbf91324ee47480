"""The elastic-joint Newton-Euler algorithm (EJNEA): the paper's eqs (14), (23)-(27), (42)-(47).

Spong's reduced model of an elastic joint: the link side obeys the rigid
dynamics driven by the elastic torque ``tau_e = K (theta - q)`` (eq 14),

    M(q) q'' + n(q, q') + J^T F = tau_e = RNEA(q, q', q'', -F)       (eq 26)

and the motor side ``B theta'' + tau_e = tau`` (eqs 24, 26). Given the link
trajectory to the snap, the second derivative of the RNEA (eqs 42-43, computed
by :func:`daejnea.recursion.rnea_derivatives`) gives ``theta'' = tau_e''/K + q''``
(eq 44) and the motor torque ``tau = B theta'' + tau_e`` (eq 45).

The link-side model must not carry the motor inertia as armature: ``B`` acts
only through the motor side here. (The rigid-joint baseline is the same model
with ``armature = B`` and ``theta = q``.)
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pinocchio as pin

from .errors import ShapeError
from .recursion import rnea_derivatives

__all__ = ["EJNEAResult", "ejnea", "motor_side"]


class EJNEAResult(NamedTuple):
    """Output of :func:`ejnea` at one instant.

    tau:   ``(nv,)`` motor torque [N m], eq (45).
    tau_e: ``(3, nv)`` elastic torque and its first two time derivatives, eqs (23), (42), (43).
    theta: ``(3, nv)`` motor position, velocity, acceleration [rad, rad/s, rad/s^2], eqs (14), (27), (44).
    """

    tau: np.ndarray
    tau_e: np.ndarray
    theta: np.ndarray


def motor_side(qs3: np.ndarray, tau_e: np.ndarray, stiffness: np.ndarray, motor_inertia: np.ndarray):
    """Motor position/velocity/acceleration and motor torque from the link side.

    ``qs3``: ``(3, nv)`` q, q', q''; ``tau_e``: ``(3, nv)``. Returns ``(theta (3, nv), tau (nv,))``.
    """
    theta = qs3 + tau_e / stiffness      # eqs (14), (27), (44)
    tau = motor_inertia * theta[2] + tau_e[0]  # eq (45)
    return theta, tau


def ejnea(model: pin.Model, qs, elastic, wrenches=None) -> EJNEAResult:
    """Motor torque of an elastic-joint robot along a link trajectory (eqs 14-47).

    Parameters
    ----------
    model:
        Link-side Pinocchio model (zero armature; see the module docstring).
    qs:
        ``(5, nv)``: ``q, q', q'', q''', q''''`` of the link side.
    elastic:
        :class:`daejnea.model.ElasticJoints` (stiffness ``K`` [N m/rad] and motor
        inertia ``B`` [kg m^2]; scalars or ``(nv,)``).
    wrenches:
        Optional ``frame -> (3, 6)``: the wrench on the body carrying the frame
        (base axes, at the frame origin) and its first two derivatives; for an
        arm holding an object this is ``-F_k`` (eqs 52-54).
    """
    nv = model.nv
    if np.shape(qs) != (5, nv):
        raise ShapeError(f"qs: expected shape (5, {nv}) = q .. q'''' for the EJNEA, got {np.shape(qs)}")
    K = elastic.stiffness_vector(nv)
    B = elastic.motor_inertia_vector(nv)
    qs = np.asarray(qs, float)
    tau_e = rnea_derivatives(model, qs, wrenches)  # eqs (15)-(23), (28)-(43)
    theta, tau = motor_side(qs[:3], tau_e, K, B)
    return EJNEAResult(tau, tau_e, theta)
