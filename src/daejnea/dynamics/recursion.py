"""The arbitrary-order recursive Newton-Euler algorithm (the paper's eqs (15)-(22), (28)-(41)).

One forward/backward recursion, written once, computes the time derivatives of
everything the classic RNEA computes, to any order ``K``, along a trajectory
given by its derivative stack ``qs[k] = q^(k)``:

* :func:`rnea_derivatives` -- ``tau, tau', ..., tau^(K)`` of
  ``pinocchio.rnea(model, data, q(t), q'(t), q''(t), fext(t))``: order 0 is the
  rigid RNEA, order 2 feeds the elastic-joint layer (:mod:`daejnea.dynamics.elastic`).
* :func:`frame_motion` -- the forward half only: a frame's velocity
  ``[p'; omega]`` (base axes) and its derivatives; with the top level of ``qs``
  zeroed it gives the drift terms of the high-order inverse kinematics.
* :func:`jacobian_transpose_derivatives` -- the backward half on a massless
  model: the derivatives of ``J(q)^T W``.

Formulation (body coordinates, Featherstone's spatial algebra, 6-vectors
linear then angular as in Pinocchio). With ``X_i`` the motion transform from
parent to body ``i`` and ``S_i`` the joint axis (constant in the body, and
``Sp_i = X_i^{-1} S_i`` constant in the parent):

* velocity and acceleration (eqs 15-18):
  ``v_i = X_i (v_p + Sp_i q_i')``,
  ``a_i = X_i (a_p + Sp_i q_i'' - q_i' Sp_i x v_p)``, ``a_0 = -g`` (gravity as a
  fictitious base acceleration, as Pinocchio does);
* body force (eqs 19-20): ``f_i = I_i a_i + v_i x* I_i v_i - f_i^ext``;
* backward (eqs 21-23): ``f_p += X_i^T f_i``, ``tau_i = S_i^T f_i``.

The derivatives follow from two identities (Leibniz rule, no symbolic
expansion): ``X_i' = -(S_i q_i') x X_i`` gives

* ``(X u)' = X (u' - q' Sp x u)``    (parent-to-child of a motion series),
* ``(X^T f)' = X^T (f' + q' S x* f)`` (child-to-parent of a force series),

so the k-th derivative of a transformed series is the transform at the
current instant of ``D^k u`` with ``D`` the operator above, and ``D^k u`` is
tabulated from the derivatives of ``u`` and ``q'`` with binomial weights.
Products (``v x* I v``, ``q' Sp x v``) expand with the Leibniz rule. The cost
is ``O(N K^3)`` for ``N`` bodies: linear in the number of bodies.

The recursion is compiled C++ (:mod:`daejnea._kernels`, ``recursion.hpp``). It takes the model packed
for the kernels (:func:`kernel_model`). Every function here accepts a ``pinocchio.Model`` or its packed
form, at the same speed: a Pinocchio model's packed form is kept from one call to the next, and each call
first checks, exactly and in well under a microsecond, that the model is still what was packed
(:func:`daejnea._kernels.current`), so a model edited in place is read as it is now. The kernel checks
its inputs for NaN/inf itself; the detailed Python-side validation runs only when that check or the
fast shape test fails.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from daejnea import _kernels as kn
from daejnea._kernels import SUPPORTED_JOINTS, PackedModel
from daejnea.core.checks import check_array
from daejnea.core.errors import ShapeError

__all__ = [
    "rnea_derivatives",
    "rnea_derivatives_batch",
    "frame_motion",
    "jacobian_transpose_derivatives",
    "kernel_model",
    "PackedModel",
    "SUPPORTED_JOINTS",
]

#: Highest derivative order of the recursion (binomial coefficients up to C(15, k) in the kernel).
_MAX_ORDER = 13

def kernel_model(model: pin.Model | PackedModel) -> PackedModel:
    """``model`` packed for the compiled kernels (a :class:`~daejnea._kernels.PackedModel` is returned as
    it is). Raises :class:`~daejnea.core.errors.UnsupportedJoint` for a joint other than 1-DoF revolute or
    prismatic (:data:`SUPPORTED_JOINTS`). The packed model is a snapshot of the model as it is now (the one
    of an earlier call while the model is exactly unchanged, :func:`daejnea._kernels.current`): after
    editing the Pinocchio model, call again or pass the model itself."""
    if isinstance(model, PackedModel):
        return model
    return kn.current(model)


def _check_qs(qs, nv: int, extra: int, what: str) -> np.ndarray:
    """``qs`` as a checked float array of ``(rows, nv)`` with ``extra + 1 <= rows <= extra + 1 + max order``."""
    qs = check_array("qs", qs, (None, nv))
    if qs.shape[0] < extra + 1:
        raise ShapeError(f"qs: {what} needs at least {extra + 1} rows (q .. q^({extra})), got {qs.shape[0]}")
    if qs.shape[0] - extra > _MAX_ORDER + 1:
        raise ShapeError(f"qs: derivative order {qs.shape[0] - extra - 1} exceeds the supported maximum "
                         f"{_MAX_ORDER}")
    return qs


def _run_rnea(arr: kn.PackedModel, qs, K, wrenches, extra, what):
    wf = kn.wrench_rows(arr, wrenches, K)
    tau = np.empty((K + 1, arr.nv))
    if not kn.rnea(arr.core, qs, wf, tau):  # NaN or inf somewhere: let the detailed checks name it
        _check_qs(qs, arr.nv, extra, what)
        if wrenches:
            kn.wrench_rows(arr, wrenches, K, full_check=True)
        raise ShapeError(f"{what}: non-finite input")  # not reached: the checks above raise
    return tau


def rnea_derivatives(model: pin.Model | PackedModel, qs, wrenches=None) -> np.ndarray:
    """Joint torque and its first ``K`` time derivatives by the arbitrary-order recursion.

    Parameters
    ----------
    model:
        A fixed-base ``pinocchio.Model`` whose joints are all 1-DoF revolute or
        prismatic about any axis (:data:`SUPPORTED_JOINTS`), or its :func:`kernel_model`.
    qs:
        ``(K + 3, nv)``: ``q, q', ..., q^(K+2)`` [rad, rad/s, ...] at one instant.
    wrenches:
        Optional mapping ``frame name -> (K + 1, 6)``: the wrench ``[force; moment]``
        [N, N m] the environment applies ON the body carrying the frame, at the
        frame's origin, with base-frame axes, and its first ``K`` time
        derivatives (derivatives of the base-frame components).

    Returns
    -------
    ``(K + 1, nv)``: ``tau, tau', ..., tau^(K)``, the time derivatives of
    ``pinocchio.rnea(model, data, q, q', q'', fext)`` along the trajectory,
    with the model's gravity and armature (eqs 15-23 and their derivatives 28-43).
    """
    # the hot path: the kernel takes qs as it is when it already is a float64 array of a valid shape (it
    # checks the shapes and finiteness itself); any failure is named by the detailed checks below
    arr = model if isinstance(model, PackedModel) else kn.current(model, bool(wrenches))
    try:
        tau = np.empty((qs.shape[0] - 2, arr.nv))
        if kn.rnea(arr.core, qs, kn.wrench_rows(arr, wrenches, tau.shape[0] - 1), tau):
            return tau
    except (AttributeError, TypeError, ValueError):
        pass
    qs = _check_qs(qs, arr.nv, 2, "rnea_derivatives")
    return _run_rnea(arr, qs, qs.shape[0] - 3, wrenches, 2, "rnea_derivatives")


def rnea_derivatives_batch(model: pin.Model | PackedModel, qs, wrenches=None) -> np.ndarray:
    """:func:`rnea_derivatives` at ``T`` samples in one call (one compiled loop, no per-sample Python).

    ``qs``: ``(T, K + 3, nv)``; ``wrenches``: optional mapping frame name -> ``(T, K + 1, 6)``
    (as in :func:`rnea_derivatives`, per sample). Returns ``(T, K + 1, nv)``.
    """
    arr = kernel_model(model)
    qs = check_array("qs", qs, (None, None, arr.nv))
    T, rows = qs.shape[:2]
    _check_qs(qs[0] if T else np.zeros((rows, arr.nv)), arr.nv, 2, "rnea_derivatives_batch")
    K = rows - 3
    wf = np.empty((T, len(wrenches or ()), K + 2, 6))
    for e, (name, w) in enumerate((wrenches or {}).items()):
        wf[:, e, 0] = kn.frame(arr, name).head
        wf[:, e, 1:] = check_array(f"wrenches[{name!r}]", w, (T, K + 1, 6))
    tau = np.empty((T, K + 1, arr.nv))
    if not kn.rnea_batch(arr.core, qs, wf, tau):
        raise ShapeError("rnea_derivatives_batch: non-finite input")  # check_array rejects NaN/inf first
    return tau


def frame_motion(model: pin.Model | PackedModel, qs, frame: str) -> np.ndarray:
    """Velocity of a frame and its first ``K`` time derivatives.

    ``qs``: ``(K + 2, nv)`` = ``q .. q^(K+1)``. Returns ``(K + 1, 6)``: rows are
    ``V, V', ..., V^(K)`` with ``V = [p'; omega]``, the linear velocity of the
    frame origin and the angular velocity, both in base-frame axes (Pinocchio's
    ``LOCAL_WORLD_ALIGNED``; ``V' `` is the classical acceleration). With the
    last row of ``qs`` set to zero, row ``K`` is the drift
    ``d^K/dt^K (J q') - J q^(K+1)`` of the high-order inverse kinematics (eqs 11-13).
    """
    arr = kernel_model(model)
    fr = kn.frame(arr, frame)
    try:  # as in rnea_derivatives: the kernel checks the shapes and finiteness
        out = np.empty((qs.shape[0] - 1, 6))
        if kn.frame_motion(arr.core, fr.chain, fr.ff, qs, out):
            return out
    except (AttributeError, TypeError, ValueError):
        pass
    qs = _check_qs(qs, arr.nv, 1, "frame_motion")
    out = np.empty((qs.shape[0] - 1, 6))
    if not kn.frame_motion(arr.core, fr.chain, fr.ff, qs, out):
        raise ShapeError("frame_motion: non-finite input")  # not reached: _check_qs rejects NaN/inf
    return out


def jacobian_transpose_derivatives(model: pin.Model | PackedModel, qs, frame: str, wrench) -> np.ndarray:
    """Time derivatives of ``J(q)^T W`` with ``J`` the frame's ``LOCAL_WORLD_ALIGNED`` Jacobian.

    ``qs``: ``(K + 1, nv)`` = ``q .. q^(K)``; ``wrench``: ``(K + 1, 6)``, ``W`` and its
    derivatives (base axes, at the frame origin). Returns ``(K + 1, nv)``. This is
    the backward half of the recursion on a massless copy of the model (the
    torque a wrench on the frame produces), used by the exact high-order IK.
    """
    arr = kernel_model(model)
    if not kn.contiguous_rows(qs, arr.nv, 1, _MAX_ORDER + 1):
        qs = _check_qs(qs, arr.nv, 0, "jacobian_transpose_derivatives")
    return _run_rnea(arr, qs, qs.shape[0] - 1, {frame: wrench}, 0, "jacobian_transpose_derivatives")
