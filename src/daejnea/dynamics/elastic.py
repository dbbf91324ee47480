"""The elastic-joint Newton-Euler algorithm (EJNEA): the paper's eqs (14), (23)-(27), (42)-(47).

Spong's reduced model of an elastic joint: the link side obeys the rigid
dynamics driven by the elastic torque ``tau_e = K (theta - q)`` (eq 14),

    M(q) q'' + n(q, q') + J^T F = tau_e = RNEA(q, q', q'', -F)       (eq 26)

and the motor side ``B theta'' + tau_e = tau`` (eqs 24, 26). Given the link
trajectory to the snap, the second derivative of the RNEA (eqs 42-43, computed
by :func:`daejnea.dynamics.recursion.rnea_derivatives`) gives ``theta'' = tau_e''/K + q''``
(eq 44) and the motor torque ``tau = B theta'' + tau_e`` (eq 45). Both run compiled, in one call
(``_kernels/elastic.hpp`` after the recursion).

The link-side model must not carry the motor inertia as armature: ``B`` acts
only through the motor side here. (The rigid-joint baseline is the same model
with ``armature = B`` and ``theta = q``.)
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pinocchio as pin

from daejnea import _kernels as kn
from daejnea.core.checks import check_array
from daejnea.core.errors import NumericalError, ShapeError
from daejnea.dynamics.recursion import PackedModel

__all__ = ["EJNEAResult", "ejnea"]

_NO_WRENCH = np.zeros((0, 4, 6))  # the wrench rows without a wrench
_NO_WRENCH.setflags(write=False)
_current, _ejnea_result = kn.current, kn.ejnea_result  # bound once: the call's path is ~2 us


class EJNEAResult(NamedTuple):
    """Output of :func:`ejnea` at one instant.

    tau:   ``(nv,)`` motor torque [N m], eq (45).
    tau_e: ``(3, nv)`` elastic torque and its first two time derivatives, eqs (23), (42), (43).
    theta: ``(3, nv)`` motor position, velocity, acceleration [rad, rad/s, rad/s^2], eqs (14), (27), (44).
    """

    tau: np.ndarray
    tau_e: np.ndarray
    theta: np.ndarray


def ejnea(model: pin.Model | PackedModel, qs, elastic, wrenches=None) -> EJNEAResult:
    """Motor torque of an elastic-joint robot along a link trajectory (eqs 14-47).

    Parameters
    ----------
    model:
        Link-side Pinocchio model (zero armature; see the module docstring), or its packed form
        (:func:`daejnea.dynamics.recursion.kernel_model`).
    qs:
        ``(5, nv)``: ``q, q', q'', q''', q''''`` of the link side.
    elastic:
        :class:`daejnea.robots.ElasticJoints`, or the pair ``(K, B)`` of (nv,) arrays (a
        :class:`~daejnea.system.ClosedChainSystem`'s): stiffness ``K`` [N m/rad] and motor inertia ``B``
        [kg m^2].
    wrenches:
        Optional ``frame -> (3, 6)``: the wrench on the body carrying the frame
        (base axes, at the frame origin) and its first two derivatives; for an
        arm holding an object this is ``-F_k`` (eqs 52-54).
    """
    if wrenches:
        arr = model if isinstance(model, PackedModel) else _current(model, True)
        wf = kn.wrench_rows(arr, wrenches, 2)
    else:
        arr = model if isinstance(model, PackedModel) else _current(model, False)
        wf = _NO_WRENCH
    nv = arr.nv
    K, B = elastic if isinstance(elastic, tuple) else elastic.vectors(nv)
    try:  # the kernel checks the shapes and finiteness (core.cpp, elastic.hpp); a failure is named below
        out = _ejnea_result(arr.core, qs, wf, K, B, EJNEAResult)  # one call, the outputs allocated in it
        if out is not None:
            return out
    except (TypeError, ValueError):
        pass
    if np.shape(qs) != (5, nv):
        raise ShapeError(f"qs: expected shape (5, {nv}) = q .. q'''' for the EJNEA, got {np.shape(qs)}")
    qs = check_array("qs", qs, (5, nv))
    wf = kn.wrench_rows(arr, wrenches, 2, full_check=True)
    tau_e, theta, tau = np.empty((3, nv)), np.empty((3, nv)), np.empty(nv)
    if not kn.ejnea(arr.core, qs, wf, K, B, tau_e, theta, tau):
        raise NumericalError("ejnea: a non-finite motor torque (check the stiffness and motor inertia)")
    return EJNEAResult(tau, tau_e, theta)
