"""The arbitrary-order recursive Newton-Euler algorithm (the paper's eqs (15)-(22), (28)-(41)).

One forward/backward recursion, written once, computes the time derivatives of
everything the classic RNEA computes, to any order ``K``, along a trajectory
given by its derivative stack ``qs[k] = q^(k)``:

* :func:`rnea_derivatives` -- ``tau, tau', ..., tau^(K)`` of
  ``pinocchio.rnea(model, data, q(t), q'(t), q''(t), fext(t))``: order 0 is the
  rigid RNEA, order 2 feeds the elastic-joint layer (:mod:`daejnea.elastic`).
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

The compiled kernels (numba, cached on disk) take the model as two flat
arrays (an int row and a float row per joint), extracted once per Pinocchio
model and cached by identity: if you modify a model in place after a call
(e.g. change an inertia), call :func:`clear_cache`. The kernels work on scalar
locals and whole arrays indexed in place (no array views in the loops), and
check the inputs for NaN/inf themselves; the detailed Python-side validation
runs only when that check or the fast shape test fails.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from math import comb

import numpy as np
import pinocchio as pin
from numba import njit

from .errors import FrameNotFound, ShapeError, UnsupportedJoint, check_array

__all__ = [
    "rnea_derivatives",
    "rnea_derivatives_batch",
    "frame_motion",
    "jacobian_transpose_derivatives",
    "clear_cache",
    "SUPPORTED_JOINTS",
]

_REVOLUTE = {"JointModelRX": (1, 0, 0), "JointModelRY": (0, 1, 0), "JointModelRZ": (0, 0, 1)}
_PRISMATIC = {"JointModelPX": (1, 0, 0), "JointModelPY": (0, 1, 0), "JointModelPZ": (0, 0, 1)}
SUPPORTED_JOINTS = (
    "JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned",
    "JointModelPX", "JointModelPY", "JointModelPZ", "JointModelPrismaticUnaligned",
)

# --------------------------------------------------------------------------- model as arrays
# Int row per joint i (index 0 is the universe): [parent, velocity index, revolute (0/1)].
_PARENT, _VIDX, _REV = 0, 1, 2
# Float row per joint i. Row 0 (universe) holds a0 = -gravity in its first 6 entries.
_AX = 0          # (3)  unit joint axis in the joint frame
_R0 = 3          # (9)  joint placement rotation, row-major (parent -> joint frame at q = 0)
_P0 = 12         # (3)  joint placement translation
_S = 15          # (6)  motion subspace in the body
_SP = 21         # (6)  motion subspace in the parent (constant)
_M = 27          # (1)  mass [kg]
_MC = 28         # (3)  mass times centre of mass (body axes) [kg m]
_IO = 31         # (6)  rotational inertia about the joint origin xx, xy, xz, yy, yz, zz [kg m^2]
_ARM = 37        # (1)  armature of the joint's velocity index [kg m^2]
_NF = 38


@dataclass(frozen=True, eq=False)
class _Arrays:
    """A Pinocchio model flattened for the kernels (index 0 is the universe)."""

    model: pin.Model          # kept alive so the cache key (its id) is never reused
    ip: np.ndarray            # (nj, 3) int64, layout _PARENT, _VIDX, _REV
    fp: np.ndarray            # (nj, _NF) float64, layout _AX .. _ARM
    nv: int
    frames: dict = field(default_factory=dict)  # frame name -> _Frame


@dataclass(frozen=True, eq=False)
class _Frame:
    joint: int                # parent joint of the frame
    chain: np.ndarray         # (1 + depth,) int64: [joint, supporting joints base to tip]
    ff: np.ndarray            # (12,) placement in the joint: rotation row-major, translation
    head: np.ndarray          # (6,) [translation, joint, 0, 0]: row 0 of a packed wrench


_CACHE: dict[int, _Arrays] = {}


def clear_cache() -> None:
    """Forget the flattened models (call after modifying a Pinocchio model in place)."""
    _CACHE.clear()


def _arrays(model: pin.Model) -> _Arrays:
    arr = _CACHE.get(id(model))
    if arr is not None and arr.model is model:
        return arr
    if not isinstance(model, pin.Model):
        raise TypeError(f"expected a pinocchio.Model, got {type(model).__name__}")
    nj = model.njoints
    ip = np.zeros((nj, 3), np.int64)
    fp = np.zeros((nj, _NF))
    fp[0, 0:6] = -np.asarray(model.gravity.vector, float)  # a0 = -g
    armature = np.array(model.armature, float)
    for i in range(1, nj):
        jm = model.joints[i]
        kind = jm.shortname()
        if kind in _REVOLUTE or kind == "JointModelRevoluteUnaligned":
            revolute = True
            a = np.array(_REVOLUTE[kind], float) if kind in _REVOLUTE else np.array(jm.extract().axis)
        elif kind in _PRISMATIC or kind == "JointModelPrismaticUnaligned":
            revolute = False
            a = np.array(_PRISMATIC[kind], float) if kind in _PRISMATIC else np.array(jm.extract().axis)
        else:
            raise UnsupportedJoint(model.names[i], kind, SUPPORTED_JOINTS)
        a = a / np.linalg.norm(a)
        ip[i] = (model.parents[i], jm.idx_v, int(revolute))
        M = model.jointPlacements[i]
        fp[i, _AX:_AX + 3] = a
        fp[i, _R0:_R0 + 9] = np.asarray(M.rotation).reshape(-1)
        fp[i, _P0:_P0 + 3] = M.translation
        if revolute:
            fp[i, _S + 3:_S + 6] = a
            fp[i, _SP + 3:_SP + 6] = M.rotation @ a
            fp[i, _SP:_SP + 3] = np.cross(M.translation, M.rotation @ a)
        else:
            fp[i, _S:_S + 3] = a
            fp[i, _SP:_SP + 3] = M.rotation @ a
        I6 = model.inertias[i].matrix()  # [[m 1, -m [c]x], [m [c]x, I_o]]
        fp[i, _M] = I6[0, 0]
        fp[i, _MC:_MC + 3] = (I6[5, 1], I6[3, 2], I6[4, 0])
        fp[i, _IO:_IO + 6] = (I6[3, 3], I6[3, 4], I6[3, 5], I6[4, 4], I6[4, 5], I6[5, 5])
        fp[i, _ARM] = armature[jm.idx_v]
    arr = _Arrays(model, ip, fp, model.nv)
    _CACHE[id(model)] = arr
    return arr


def _frame(arr: _Arrays, name: str) -> _Frame:
    """Parent joint, supporting chain and placement of a frame in its joint."""
    hit = arr.frames.get(name) if isinstance(name, str) else None
    if hit is not None:
        return hit
    model = arr.model
    if not isinstance(name, str) or not model.existFrame(name):
        raise FrameNotFound(str(name), [f.name for f in model.frames])
    fr = model.frames[model.getFrameId(name)]
    j = int(fr.parentJoint)
    chain = np.array([j] + list(model.supports[j])[1:], np.int64)
    ff = np.concatenate((np.asarray(fr.placement.rotation).reshape(-1), fr.placement.translation))
    hit = _Frame(j, chain, ff, np.array([*ff[9:], j, 0.0, 0.0]))
    arr.frames[name] = hit
    return hit


_BINOM = np.array([[comb(n, k) for k in range(16)] for n in range(16)], float)
_NO_JOINTS = np.zeros(0, np.int64)
_MAX_ORDER = _BINOM.shape[0] - 3


# --------------------------------------------------------------------------- compiled kernels
# 6-vectors are linear then angular. Helpers take whole arrays plus row indices
# (a slice would be a refcounted view) or scalars, and return scalar tuples.


@njit(cache=True, inline="always")
def _cross3(a0, a1, a2, b0, b1, b2):
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


@njit(cache=True, inline="always")
def _mcross(m0, m1, m2, m3, m4, m5, u0, u1, u2, u3, u4, u5):
    """m x u for motion vectors (linear, angular)."""
    c0, c1, c2 = _cross3(m3, m4, m5, u0, u1, u2)
    d0, d1, d2 = _cross3(m0, m1, m2, u3, u4, u5)
    e0, e1, e2 = _cross3(m3, m4, m5, u3, u4, u5)
    return c0 + d0, c1 + d1, c2 + d2, e0, e1, e2


@njit(cache=True, inline="always")
def _fcross(m0, m1, m2, m3, m4, m5, f0, f1, f2, f3, f4, f5):
    """m x* f for a motion m and a force f."""
    c0, c1, c2 = _cross3(m3, m4, m5, f0, f1, f2)
    d0, d1, d2 = _cross3(m3, m4, m5, f3, f4, f5)
    e0, e1, e2 = _cross3(m0, m1, m2, f0, f1, f2)
    return c0, c1, c2, d0 + e0, d1 + e1, d2 + e2


@njit(cache=True, inline="always")
def _inertia_times(ms, mc0, mc1, mc2, ixx, ixy, ixz, iyy, iyz, izz, u0, u1, u2, u3, u4, u5):
    """I u for the spatial inertia [[m 1, -[mc]x], [[mc]x, I_o]] at the joint origin."""
    c0, c1, c2 = _cross3(mc0, mc1, mc2, u3, u4, u5)
    d0, d1, d2 = _cross3(mc0, mc1, mc2, u0, u1, u2)
    return (ms * u0 - c0, ms * u1 - c1, ms * u2 - c2,
            d0 + ixx * u3 + ixy * u4 + ixz * u5,
            d1 + ixy * u3 + iyy * u4 + iyz * u5,
            d2 + ixz * u3 + iyz * u4 + izz * u5)


@njit(cache=True, inline="always")
def _joint_transform(ip, fp, i, q, X):
    """X[i] = liMi = jointPlacement * Xj(q): rotation (9, row-major) and translation (3)."""
    x, y, z = fp[i, _AX], fp[i, _AX + 1], fp[i, _AX + 2]
    if ip[i, _REV] != 0:
        s = np.sin(q)
        c = 1.0 - np.cos(q)
        j00 = 1.0 - c * (y * y + z * z)
        j01 = -s * z + c * x * y
        j02 = s * y + c * x * z
        j10 = s * z + c * x * y
        j11 = 1.0 - c * (x * x + z * z)
        j12 = -s * x + c * y * z
        j20 = -s * y + c * x * z
        j21 = s * x + c * y * z
        j22 = 1.0 - c * (x * x + y * y)
        for r in range(3):
            a0, a1, a2 = fp[i, _R0 + 3 * r], fp[i, _R0 + 3 * r + 1], fp[i, _R0 + 3 * r + 2]
            X[i, 3 * r] = a0 * j00 + a1 * j10 + a2 * j20
            X[i, 3 * r + 1] = a0 * j01 + a1 * j11 + a2 * j21
            X[i, 3 * r + 2] = a0 * j02 + a1 * j12 + a2 * j22
            X[i, 9 + r] = fp[i, _P0 + r]
    else:
        for r in range(3):
            a0, a1, a2 = fp[i, _R0 + 3 * r], fp[i, _R0 + 3 * r + 1], fp[i, _R0 + 3 * r + 2]
            X[i, 3 * r] = a0
            X[i, 3 * r + 1] = a1
            X[i, 3 * r + 2] = a2
            X[i, 9 + r] = fp[i, _P0 + r] + q * (a0 * x + a1 * y + a2 * z)


@njit(cache=True, inline="always")
def _to_child(X, i, T, m, out, n):
    """out[i, n] = X_i T[m]: motion in parent coordinates to body coordinates (X_i = liMi^-1)."""
    w0, w1, w2 = T[m, 3], T[m, 4], T[m, 5]
    c0, c1, c2 = _cross3(X[i, 9], X[i, 10], X[i, 11], w0, w1, w2)
    l0, l1, l2 = T[m, 0] - c0, T[m, 1] - c1, T[m, 2] - c2
    for r in range(3):
        out[i, n, r] = X[i, r] * l0 + X[i, 3 + r] * l1 + X[i, 6 + r] * l2
        out[i, n, 3 + r] = X[i, r] * w0 + X[i, 3 + r] * w1 + X[i, 6 + r] * w2


@njit(cache=True, inline="always")
def _to_parent_force(X, i, f, m, lam, n):
    """f[lam, n] += X_i^T f[i, m]: force in body coordinates to parent coordinates."""
    g0, g1, g2 = f[i, m, 0], f[i, m, 1], f[i, m, 2]
    h0, h1, h2 = f[i, m, 3], f[i, m, 4], f[i, m, 5]
    l0 = X[i, 0] * g0 + X[i, 1] * g1 + X[i, 2] * g2
    l1 = X[i, 3] * g0 + X[i, 4] * g1 + X[i, 5] * g2
    l2 = X[i, 6] * g0 + X[i, 7] * g1 + X[i, 8] * g2
    c0, c1, c2 = _cross3(X[i, 9], X[i, 10], X[i, 11], l0, l1, l2)
    f[lam, n, 0] += l0
    f[lam, n, 1] += l1
    f[lam, n, 2] += l2
    f[lam, n, 3] += X[i, 0] * h0 + X[i, 1] * h1 + X[i, 2] * h2 + c0
    f[lam, n, 4] += X[i, 3] * h0 + X[i, 4] * h1 + X[i, 5] * h2 + c1
    f[lam, n, 5] += X[i, 6] * h0 + X[i, 7] * h1 + X[i, 8] * h2 + c2


@njit(cache=True)
def _transport_in(fp, X, i, qs, k, K, T, W, out):
    """out[i, n] = X_i (D^n T)(t0), D u = u' - q' Sp x u  (parent -> child, eqs 15-18 and 28-33).

    ``T`` (>= K+1, 6) holds u, u', ..., u^(K) and is overwritten; q' .. q^(K+1) are
    ``qs[1:K+2, k]``; ``W`` is scratch of at least (K+1, 6).
    """
    binom = _BINOM
    _to_child(X, i, T, 0, out, 0)
    s0, s1, s2 = fp[i, _SP], fp[i, _SP + 1], fp[i, _SP + 2]
    s3, s4, s5 = fp[i, _SP + 3], fp[i, _SP + 4], fp[i, _SP + 5]
    for n in range(1, K + 1):
        m_max = K - n
        for j in range(m_max + 1):  # W[j] = Sp x T[j]
            (W[j, 0], W[j, 1], W[j, 2], W[j, 3], W[j, 4], W[j, 5]) = _mcross(
                s0, s1, s2, s3, s4, s5, T[j, 0], T[j, 1], T[j, 2], T[j, 3], T[j, 4], T[j, 5])
        for m in range(m_max + 1):  # ascending m: T[m] is read only by rows >= m, via W
            for c in range(6):
                acc = T[m + 1, c]
                for j in range(m + 1):
                    acc -= binom[m, j] * qs[1 + j, k] * W[m - j, c]
                T[m, c] = acc
        _to_child(X, i, T, 0, out, n)


@njit(cache=True)
def _transport_out(fp, X, i, lam, qs, k, K, f, W):
    """f[lam, n] += X_i^T (D^n f_i)(t0), D f = f' + q' S x* f  (child -> parent, eqs 21-22, 38-41).

    The series ``f[i]`` is overwritten; ``W`` is scratch of at least (K+1, 6).
    """
    binom = _BINOM
    _to_parent_force(X, i, f, 0, lam, 0)
    s0, s1, s2 = fp[i, _S], fp[i, _S + 1], fp[i, _S + 2]
    s3, s4, s5 = fp[i, _S + 3], fp[i, _S + 4], fp[i, _S + 5]
    for n in range(1, K + 1):
        m_max = K - n
        for j in range(m_max + 1):  # W[j] = S x* f_i[j]
            (W[j, 0], W[j, 1], W[j, 2], W[j, 3], W[j, 4], W[j, 5]) = _fcross(
                s0, s1, s2, s3, s4, s5, f[i, j, 0], f[i, j, 1], f[i, j, 2], f[i, j, 3], f[i, j, 4], f[i, j, 5])
        for m in range(m_max + 1):
            for c in range(6):
                acc = f[i, m + 1, c]
                for j in range(m + 1):
                    acc += binom[m, j] * qs[1 + j, k] * W[m - j, c]
                f[i, m, c] = acc
        _to_parent_force(X, i, f, 0, lam, n)


@njit(cache=True)
def _forward(ip, fp, joints, start, qs, K, with_acc, with_rw, v, a, X, Rw, T, W):
    """Forward pass: transforms X, v^(0..K), a^(0..K) if with_acc, base rotations Rw if with_rw.

    Visits ``joints[start:]`` (topological order), or every joint if ``joints`` is empty.
    """
    binom = _BINOM
    for c in range(9):
        Rw[0, c] = 1.0 if c % 4 == 0 else 0.0
    for m in range(K + 1):
        for c in range(6):
            v[0, m, c] = 0.0
            a[0, m, c] = 0.0
    if with_acc:
        for c in range(6):
            a[0, 0, c] = fp[0, c]  # a_0 = -g
    n_all = joints.shape[0] == 0
    stop = ip.shape[0] if n_all else joints.shape[0]
    for idx in range(1 if n_all else start, stop):
        i = idx if n_all else joints[idx]
        lam = ip[i, _PARENT]
        k = ip[i, _VIDX]
        _joint_transform(ip, fp, i, qs[0, k], X)
        if with_rw:
            for r in range(3):  # oRi = oRlam lamRi
                for c in range(3):
                    Rw[i, 3 * r + c] = (Rw[lam, 3 * r] * X[i, c] + Rw[lam, 3 * r + 1] * X[i, 3 + c]
                                        + Rw[lam, 3 * r + 2] * X[i, 6 + c])
        if K < 0:
            continue
        s0, s1, s2 = fp[i, _SP], fp[i, _SP + 1], fp[i, _SP + 2]
        s3, s4, s5 = fp[i, _SP + 3], fp[i, _SP + 4], fp[i, _SP + 5]
        for m in range(K + 1):  # u = v_p + Sp q'  (eq. 15)
            dq = qs[1 + m, k]
            T[m, 0] = v[lam, m, 0] + s0 * dq
            T[m, 1] = v[lam, m, 1] + s1 * dq
            T[m, 2] = v[lam, m, 2] + s2 * dq
            T[m, 3] = v[lam, m, 3] + s3 * dq
            T[m, 4] = v[lam, m, 4] + s4 * dq
            T[m, 5] = v[lam, m, 5] + s5 * dq
        if K == 0:
            _to_child(X, i, T, 0, v, 0)
        else:
            _transport_in(fp, X, i, qs, k, K, T, W, v)
        if with_acc:  # w = a_p + Sp q'' - q' Sp x v_p  (eqs 16-17)
            for m in range(K + 1):  # W[m] = Sp x v_p^(m)
                (W[m, 0], W[m, 1], W[m, 2], W[m, 3], W[m, 4], W[m, 5]) = _mcross(
                    s0, s1, s2, s3, s4, s5, v[lam, m, 0], v[lam, m, 1], v[lam, m, 2],
                    v[lam, m, 3], v[lam, m, 4], v[lam, m, 5])
            for m in range(K + 1):
                ddq = qs[m + 2, k]
                u0 = a[lam, m, 0] + s0 * ddq
                u1 = a[lam, m, 1] + s1 * ddq
                u2 = a[lam, m, 2] + s2 * ddq
                u3 = a[lam, m, 3] + s3 * ddq
                u4 = a[lam, m, 4] + s4 * ddq
                u5 = a[lam, m, 5] + s5 * ddq
                for j in range(m + 1):  # Leibniz: (q' Sp x v_p)^(m)
                    w = binom[m, j] * qs[1 + j, k]
                    u0 -= w * W[m - j, 0]
                    u1 -= w * W[m - j, 1]
                    u2 -= w * W[m - j, 2]
                    u3 -= w * W[m - j, 3]
                    u4 -= w * W[m - j, 4]
                    u5 -= w * W[m - j, 5]
                T[m, 0], T[m, 1], T[m, 2], T[m, 3], T[m, 4], T[m, 5] = u0, u1, u2, u3, u4, u5
            if K == 0:
                _to_child(X, i, T, 0, a, 0)
            else:
                _transport_in(fp, X, i, qs, k, K, T, W, a)


@njit(cache=True)
def _all_finite(x):
    for e in x.flat:
        if not np.isfinite(e):
            return False
    return True


@njit(cache=True)
def _rnea_kernel(ip, fp, qs, wf, tau):
    """Write tau^(0..K) into ``tau`` (K+1, nv); return False (tau untouched) if qs or wf holds NaN/inf.

    Rigid body mode: qs (K+3, nv). Massless mode, selected by qs (K+1, nv) (J^T W:
    no inertia, gravity or armature, result negated).
    wf (n, K+2, 6): row 0 = [frame origin in its body (3), body index, 0, 0],
    rows 1.. = the base-axes wrench and its derivatives.
    """
    binom = _BINOM
    nj = ip.shape[0]
    nr = tau.shape[0]
    K = nr - 1
    massless = qs.shape[0] == nr
    if not (_all_finite(qs) and _all_finite(wf)):
        return False
    Kv = K - 1 if massless else K  # the massless recursion needs omega up to order K-1 only
    # one workspace: v, a, f (nj, K+1, 6), X (nj, 12), Rw (nj, 9), T, W (K+1, 6), Z (K+1, K+1, 3)
    n3 = nj * nr * 6
    buf = np.empty(3 * n3 + nj * 21 + nr * 12 + nr * nr * 3)
    v = buf[0:n3].reshape((nj, nr, 6))
    a = buf[n3:2 * n3].reshape((nj, nr, 6))
    f = buf[2 * n3:3 * n3].reshape((nj, nr, 6))
    o = 3 * n3
    X = buf[o:o + nj * 12].reshape((nj, 12))
    o += nj * 12
    Rw = buf[o:o + nj * 9].reshape((nj, 9))
    o += nj * 9
    T = buf[o:o + nr * 6].reshape((nr, 6))
    o += nr * 6
    W = buf[o:o + nr * 6].reshape((nr, 6))
    o += nr * 6
    Z = buf[o:o + nr * nr * 3].reshape((nr, nr, 3))
    _forward(ip, fp, _NO_JOINTS, 0, qs, Kv, not massless, wf.shape[0] > 0, v, a, X, Rw, T, W)
    if massless:
        for i in range(1, nj):
            for m in range(nr):
                for c in range(6):
                    f[i, m, c] = 0.0
    else:
        for i in range(1, nj):  # body forces, eqs (19)-(20) and (34)-(37)
            ms = fp[i, _M]
            mc0, mc1, mc2 = fp[i, _MC], fp[i, _MC + 1], fp[i, _MC + 2]
            ixx, ixy, ixz = fp[i, _IO], fp[i, _IO + 1], fp[i, _IO + 2]
            iyy, iyz, izz = fp[i, _IO + 3], fp[i, _IO + 4], fp[i, _IO + 5]
            for m in range(nr):  # f = I a, T = h = I v
                (f[i, m, 0], f[i, m, 1], f[i, m, 2], f[i, m, 3], f[i, m, 4], f[i, m, 5]) = _inertia_times(
                    ms, mc0, mc1, mc2, ixx, ixy, ixz, iyy, iyz, izz,
                    a[i, m, 0], a[i, m, 1], a[i, m, 2], a[i, m, 3], a[i, m, 4], a[i, m, 5])
                (T[m, 0], T[m, 1], T[m, 2], T[m, 3], T[m, 4], T[m, 5]) = _inertia_times(
                    ms, mc0, mc1, mc2, ixx, ixy, ixz, iyy, iyz, izz,
                    v[i, m, 0], v[i, m, 1], v[i, m, 2], v[i, m, 3], v[i, m, 4], v[i, m, 5])
            for n in range(nr):  # + sum_j C(n, j) v^(j) x* h^(n-j)
                for j in range(n + 1):
                    w = binom[n, j]
                    c0, c1, c2, c3, c4, c5 = _fcross(v[i, j, 0], v[i, j, 1], v[i, j, 2], v[i, j, 3], v[i, j, 4],
                                                     v[i, j, 5], T[n - j, 0], T[n - j, 1], T[n - j, 2],
                                                     T[n - j, 3], T[n - j, 4], T[n - j, 5])
                    f[i, n, 0] += w * c0
                    f[i, n, 1] += w * c1
                    f[i, n, 2] += w * c2
                    f[i, n, 3] += w * c3
                    f[i, n, 4] += w * c4
                    f[i, n, 5] += w * c5
    if wf.shape[0] > 0:
        # external wrenches: base-axes wrench at a frame origin -> body coordinates.
        # (R^T y)' = R^T y' - omega x (R^T y) with omega in body axes: with Z[m, n] = d^n (R^T y^(m)),
        # Z[m, n+1] = Z[m+1, n] - sum_j C(n, j) omega^(j) x Z[m, n-j].
        for e in range(wf.shape[0]):
            i = int(wf[e, 0, 3])
            px, py, pz = wf[e, 0, 0], wf[e, 0, 1], wf[e, 0, 2]
            for half in range(2):  # force, then moment
                o = 3 * half
                for m in range(nr):
                    y0, y1, y2 = wf[e, 1 + m, o], wf[e, 1 + m, o + 1], wf[e, 1 + m, o + 2]
                    for r in range(3):
                        Z[m, 0, r] = Rw[i, r] * y0 + Rw[i, 3 + r] * y1 + Rw[i, 6 + r] * y2
                for n in range(K):
                    for m in range(K - n):
                        z0, z1, z2 = Z[m + 1, n, 0], Z[m + 1, n, 1], Z[m + 1, n, 2]
                        for j in range(n + 1):
                            w = binom[n, j]
                            c0, c1, c2 = _cross3(v[i, j, 3], v[i, j, 4], v[i, j, 5],
                                                 Z[m, n - j, 0], Z[m, n - j, 1], Z[m, n - j, 2])
                            z0 -= w * c0
                            z1 -= w * c1
                            z2 -= w * c2
                        Z[m, n + 1, 0], Z[m, n + 1, 1], Z[m, n + 1, 2] = z0, z1, z2
                for n in range(nr):  # f_i -= [lin; ang + p x lin]
                    z0, z1, z2 = Z[0, n, 0], Z[0, n, 1], Z[0, n, 2]
                    if half == 0:
                        c0, c1, c2 = _cross3(px, py, pz, z0, z1, z2)
                        f[i, n, 0] -= z0
                        f[i, n, 1] -= z1
                        f[i, n, 2] -= z2
                        f[i, n, 3] -= c0
                        f[i, n, 4] -= c1
                        f[i, n, 5] -= c2
                    else:
                        f[i, n, 3] -= z0
                        f[i, n, 4] -= z1
                        f[i, n, 5] -= z2
    sign = -1.0 if massless else 1.0
    for i in range(nj - 1, 0, -1):  # backward, eqs (21)-(23)
        k = ip[i, _VIDX]
        arm = 0.0 if massless else fp[i, _ARM]
        s0, s1, s2 = fp[i, _S], fp[i, _S + 1], fp[i, _S + 2]
        s3, s4, s5 = fp[i, _S + 3], fp[i, _S + 4], fp[i, _S + 5]
        for n in range(nr):
            s = (s0 * f[i, n, 0] + s1 * f[i, n, 1] + s2 * f[i, n, 2]
                 + s3 * f[i, n, 3] + s4 * f[i, n, 4] + s5 * f[i, n, 5])
            if not massless:
                s += arm * qs[n + 2, k]
            tau[n, k] = sign * s
        lam = ip[i, _PARENT]
        if lam > 0:
            if K == 0:
                _to_parent_force(X, i, f, 0, lam, 0)
            else:
                _transport_out(fp, X, i, lam, qs, k, K, f, W)
    return True


@njit(cache=True)
def _frame_motion_kernel(ip, fp, chain, ff, qs, out):
    """Write the (K+1, 6) frame velocity and derivatives (base axes) into out; False if qs holds NaN/inf."""
    binom = _BINOM
    if not _all_finite(qs):
        return False
    nj = ip.shape[0]
    K = qs.shape[0] - 2
    nr = K + 1
    n3 = nj * nr * 6
    buf = np.empty(n3 + nr * 6 + nj * 21 + nr * 12 + 2 * nr * nr * 3 + 9)
    v = buf[0:n3].reshape((nj, nr, 6))
    o = n3
    a = buf[o:o + nr * 6].reshape((1, nr, 6))
    o += nr * 6
    X = buf[o:o + nj * 12].reshape((nj, 12))
    o += nj * 12
    Rw = buf[o:o + nj * 9].reshape((nj, 9))
    o += nj * 9
    T = buf[o:o + nr * 6].reshape((nr, 6))
    o += nr * 6
    W = buf[o:o + nr * 6].reshape((nr, 6))
    o += nr * 6
    Z = buf[o:o + 2 * nr * nr * 3].reshape((2, nr, nr, 3))
    o += 2 * nr * nr * 3
    Rf = buf[o:o + 9]
    _forward(ip, fp, chain, 1, qs, K, False, True, v, a, X, Rw, T, W)
    fj = chain[0]
    # body velocity -> frame velocity in frame axes (constant transform): Z[h, 0, m] = (lin, ang)^(m)
    for m in range(nr):
        c0, c1, c2 = _cross3(ff[9], ff[10], ff[11], v[fj, m, 3], v[fj, m, 4], v[fj, m, 5])
        l0, l1, l2 = v[fj, m, 0] - c0, v[fj, m, 1] - c1, v[fj, m, 2] - c2
        for r in range(3):
            Z[0, 0, m, r] = ff[r] * l0 + ff[3 + r] * l1 + ff[6 + r] * l2
            Z[1, 0, m, r] = ff[r] * v[fj, m, 3] + ff[3 + r] * v[fj, m, 4] + ff[6 + r] * v[fj, m, 5]
    # to base axes: d^n (oRf y) = oRf D^n y with D y = y' + omega x y, omega = Z[1, 0] in frame axes;
    # Z[h, n, m] = (D^n y)^(m): Z[h, n+1, m] = Z[h, n, m+1] + sum_j C(m, j) omega^(j) x Z[h, n, m-j]
    for h in range(2):
        for n in range(K):
            for m in range(K - n):
                z0, z1, z2 = Z[h, n, m + 1, 0], Z[h, n, m + 1, 1], Z[h, n, m + 1, 2]
                for j in range(m + 1):
                    w = binom[m, j]
                    c0, c1, c2 = _cross3(Z[1, 0, j, 0], Z[1, 0, j, 1], Z[1, 0, j, 2],
                                         Z[h, n, m - j, 0], Z[h, n, m - j, 1], Z[h, n, m - j, 2])
                    z0 += w * c0
                    z1 += w * c1
                    z2 += w * c2
                Z[h, n + 1, m, 0], Z[h, n + 1, m, 1], Z[h, n + 1, m, 2] = z0, z1, z2
    for r in range(3):  # oRf = oRi iRf
        for c in range(3):
            Rf[3 * r + c] = Rw[fj, 3 * r] * ff[c] + Rw[fj, 3 * r + 1] * ff[3 + c] + Rw[fj, 3 * r + 2] * ff[6 + c]
    for h in range(2):
        for n in range(nr):
            z0, z1, z2 = Z[h, n, 0, 0], Z[h, n, 0, 1], Z[h, n, 0, 2]
            for r in range(3):
                out[n, 3 * h + r] = Rf[3 * r] * z0 + Rf[3 * r + 1] * z1 + Rf[3 * r + 2] * z2
    return True


# --------------------------------------------------------------------------- public API

_F8 = np.dtype(np.float64)


def _fast(qs, nv: int, lo: int, hi: int) -> bool:
    """True if qs is already a writable C-contiguous float64 (rows, nv) array, lo <= rows <= hi."""
    if type(qs) is not np.ndarray or qs.dtype is not _F8 or qs.ndim != 2:
        return False
    r, c = qs.shape
    if c != nv or r < lo or r > hi:
        return False
    fl = qs.flags
    return fl.c_contiguous and fl.writeable


def _check_qs(qs, nv: int, extra: int, what: str) -> np.ndarray:
    qs = check_array("qs", qs, (None, nv))
    if qs.shape[0] < extra + 1:
        raise ShapeError(f"qs: {what} needs at least {extra + 1} rows (q .. q^({extra})), got {qs.shape[0]}")
    if qs.shape[0] - extra > _BINOM.shape[0] - 2:
        raise ShapeError(f"qs: derivative order {qs.shape[0] - extra - 1} exceeds the supported maximum "
                         f"{_MAX_ORDER}")
    if not qs.flags.writeable:  # one compiled specialization (writable arrays) only
        qs = qs.copy()
    return qs


def _pack_wrenches(arr: _Arrays, wrenches, K: int, full_check: bool):
    """(n, K+2, 6): per wrench [frame origin in its body, body index, 0, 0] then W .. W^(K)."""
    wf = np.empty((len(wrenches), K + 2, 6))
    for e, (name, w) in enumerate(wrenches.items()):
        wf[e, 0] = _frame(arr, name).head
        if full_check or type(w) is not np.ndarray or w.shape != (K + 1, 6):
            w = check_array(f"wrenches[{name!r}]", w, (K + 1, 6))
        wf[e, 1:] = w
    return wf


_NO_WF = {}


def _no_wf(K: int) -> np.ndarray:
    out = _NO_WF.get(K)
    if out is None:
        out = _NO_WF[K] = np.zeros((0, K + 2, 6))
    return out


def _run_rnea(arr: _Arrays, qs, K, wrenches, extra, what):
    wf = _pack_wrenches(arr, wrenches, K, False) if wrenches else _no_wf(K)
    tau = np.empty((K + 1, arr.nv))
    if not _rnea_kernel(arr.ip, arr.fp, qs, wf, tau):  # NaN or inf somewhere: let the detailed checks name it
        _check_qs(qs, arr.nv, extra, what)
        if wrenches:
            _pack_wrenches(arr, wrenches, K, True)
        raise ShapeError(f"{what}: non-finite input")  # not reached: the checks above raise
    return tau


def rnea_derivatives(model: pin.Model, qs, wrenches=None) -> np.ndarray:
    """Joint torque and its first ``K`` time derivatives by the arbitrary-order recursion.

    Parameters
    ----------
    model:
        A fixed-base ``pinocchio.Model`` whose joints are all 1-DoF revolute or
        prismatic about any axis (:data:`SUPPORTED_JOINTS`).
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
    arr = _CACHE.get(id(model))
    if arr is None or arr.model is not model:
        arr = _arrays(model)
    if not _fast(qs, arr.nv, 3, _MAX_ORDER + 3):
        qs = _check_qs(qs, arr.nv, 2, "rnea_derivatives")
    return _run_rnea(arr, qs, qs.shape[0] - 3, wrenches, 2, "rnea_derivatives")


@njit(cache=True)
def _rnea_batch_kernel(ip, fp, qs, wf, tau):
    """_rnea_kernel at every sample: qs (T, K+3, nv), wf (T, n, K+2, 6), tau (T, K+1, nv); False on NaN/inf."""
    for t in range(qs.shape[0]):
        if not _rnea_kernel(ip, fp, qs[t], wf[t], tau[t]):
            return False
    return True


def rnea_derivatives_batch(model: pin.Model, qs, wrenches=None) -> np.ndarray:
    """:func:`rnea_derivatives` at ``T`` samples in one call (one compiled loop, no per-sample Python).

    ``qs``: ``(T, K + 3, nv)``; ``wrenches``: optional mapping frame name -> ``(T, K + 1, 6)``
    (as in :func:`rnea_derivatives`, per sample). Returns ``(T, K + 1, nv)``.
    """
    arr = _CACHE.get(id(model))
    if arr is None or arr.model is not model:
        arr = _arrays(model)
    qs = check_array("qs", qs, (None, None, arr.nv))
    if not qs.flags.writeable:  # one compiled specialization (writable arrays) only
        qs = qs.copy()
    T, rows = qs.shape[:2]
    _check_qs(qs[0] if T else np.zeros((rows, arr.nv)), arr.nv, 2, "rnea_derivatives_batch")
    K = rows - 3
    wf = np.empty((T, len(wrenches or ()), K + 2, 6))
    for e, (name, w) in enumerate((wrenches or {}).items()):
        wf[:, e, 0] = _frame(arr, name).head
        wf[:, e, 1:] = check_array(f"wrenches[{name!r}]", w, (T, K + 1, 6))
    tau = np.empty((T, K + 1, arr.nv))
    if not _rnea_batch_kernel(arr.ip, arr.fp, qs, wf, tau):
        raise ShapeError("rnea_derivatives_batch: non-finite input")  # check_array rejects NaN/inf first
    return tau


def frame_motion(model: pin.Model, qs, frame: str) -> np.ndarray:
    """Velocity of a frame and its first ``K`` time derivatives.

    ``qs``: ``(K + 2, nv)`` = ``q .. q^(K+1)``. Returns ``(K + 1, 6)``: rows are
    ``V, V', ..., V^(K)`` with ``V = [p'; omega]``, the linear velocity of the
    frame origin and the angular velocity, both in base-frame axes (Pinocchio's
    ``LOCAL_WORLD_ALIGNED``; ``V' `` is the classical acceleration). With the
    last row of ``qs`` set to zero, row ``K`` is the drift
    ``d^K/dt^K (J q') - J q^(K+1)`` of the high-order inverse kinematics (eqs 11-13).
    """
    arr = _CACHE.get(id(model))
    if arr is None or arr.model is not model:
        arr = _arrays(model)
    if not _fast(qs, arr.nv, 2, _MAX_ORDER + 2):
        qs = _check_qs(qs, arr.nv, 1, "frame_motion")
    fr = _frame(arr, frame)
    out = np.empty((qs.shape[0] - 1, 6))
    if not _frame_motion_kernel(arr.ip, arr.fp, fr.chain, fr.ff, qs, out):
        _check_qs(qs, arr.nv, 1, "frame_motion")
        raise ShapeError("frame_motion: non-finite input")  # not reached
    return out


def jacobian_transpose_derivatives(model: pin.Model, qs, frame: str, wrench) -> np.ndarray:
    """Time derivatives of ``J(q)^T W`` with ``J`` the frame's ``LOCAL_WORLD_ALIGNED`` Jacobian.

    ``qs``: ``(K + 1, nv)`` = ``q .. q^(K)``; ``wrench``: ``(K + 1, 6)``, ``W`` and its
    derivatives (base axes, at the frame origin). Returns ``(K + 1, nv)``. This is
    the backward half of the recursion on a massless copy of the model (the
    torque a wrench on the frame produces), used by the exact high-order IK.
    """
    arr = _CACHE.get(id(model))
    if arr is None or arr.model is not model:
        arr = _arrays(model)
    if not _fast(qs, arr.nv, 1, _MAX_ORDER + 1):
        qs = _check_qs(qs, arr.nv, 0, "jacobian_transpose_derivatives")
    return _run_rnea(arr, qs, qs.shape[0] - 1, {frame: wrench}, 0, "jacobian_transpose_derivatives")
