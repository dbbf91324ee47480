"""Closed-chain kinematics of two arms holding one object and the high-order inverse kinematics.

The object is rigidly grasped by both end-effectors (Fig. 2), so each hand
frame ``k`` (``a``, ``b``) keeps a fixed placement in the object frame:
``oMk = oMc * cMk`` with ``cMk = kMc^-1`` (:class:`Grasp`). With ``r_k`` the
vector from the hand origin to the object origin in base axes (it rotates
with the object), the hand velocity is (eq. 8)

    V_k = [p_k'; omega_k] = J_o,k V_c,   J_o,k = [[I, S(r_k)], [0, I]],

and its derivatives follow from the Leibniz rule,
``V_k^(n) = sum_j C(n, j) J_o,k^(j) V_c^(n-j)`` (eqs 9-13), with
``J_o,k^(j) = [[0, S(r_k^(j))], [0, 0]]`` for ``j >= 1``.

High-order inverse kinematics (:class:`ClosedChainIK`). Each arm has more
joints than the 6-D task, so the redundancy resolution must be fixed before
derivatives mean anything (docs/paper-notes.md, "consistent derivatives"). The joint
motion is the solution ``q_d(t)`` of the minimum-norm velocity law (eq. 10)

    q' = J^T y,   (J J^T) y = b,   J = [J_a; J_b] (12 x nv, LOCAL_WORLD_ALIGNED),  b = [V_a; V_b],

and ``q'' .. q''''`` are its exact time derivatives: at level ``n`` (0..3)

    drift_n  = d^n (J q')/dt^n - J q^(n+1)        (frame_motion with q^(n+1) = 0)
    tdrift_n = d^n (J^T y)/dt^n - J^T y^(n)        (derivatives of J^T y with y^(n) = 0)
    (J J^T) y^(n) = b^(n) - drift_n - J tdrift_n,   q^(n+1) = J^T y^(n) + tdrift_n,

(the time derivatives of the hand Jacobians are built level by level in one compiled
kernel, see "compiled IK step" below; ``tdrift_n`` equals ``jacobian_transpose_derivatives``
summed over the hands), so that ``J q^(n+1) + drift_n = b^(n)`` (each constraint level, eqs 10-13)
and ``q^(n+1) = d/dt q^(n)`` along ``q_d(t)``. Between samples ``q`` advances
by the 4th-order Taylor step built from these derivatives, then a few Newton
steps (minimum-norm correction on ``log6`` of the hand pose errors) put both
hands back on ``oMc(t) cMk`` to ``closure_tol`` at every sample.

``method="paper"`` reports instead the paper's level-by-level form
``q^(n+1) = J^+ (b^(n) - drift_n)``, ``J^+ = J^T (J J^T)^-1`` (eqs 10-13). Its
first level is the same law, so ``q(t)`` is the same; its higher levels drop the
null-space term of the derivative of ``J^+`` and are NOT the derivatives of ``q'``
(kept for comparison only). In the paper's own scene (Section V.B: symmetric arms,
object moving along base z, orientation fixed) only the parallel joints 2, 4, 6 move,
that term vanishes and both forms agree; any other motion (a rotation, a sideways
translation, Baxter) separates them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numba import njit

from daejnea.errors import (
    FrameNotFound,
    ModelError,
    ParameterError,
    ShapeError,
    SingularConfiguration,
    UnreachableTrajectory,
    check_array,
)
from daejnea.payload import _lever_arm_series
from daejnea.recursion import _arrays, _frame, _joint_transform
from daejnea.geometry import as_homogeneous, inverse_pose, skew
from daejnea.trajectory import ObjectTrajectory, _rotation_derivatives, binomial_table

__all__ = [
    "Grasp",
    "object_jacobian",
    "object_jacobian_derivatives",
    "hand_velocity_derivatives",
    "ClosedChainIK",
    "ClosedChainSolution",
    "IK_METHODS",
]

IK_METHODS = ("exact", "paper")
IK_ORDER = 4
"""The IK returns q .. q^(4) (what the DA-EJNEA, eq. 55, needs)."""


def _frame_id(model: pin.Model, name: str) -> int:
    if not isinstance(name, str) or not model.existFrame(name):
        raise FrameNotFound(str(name), [f.name for f in model.frames])
    return model.getFrameId(name)


def _placement(model: pin.Model, data: pin.Data, q: np.ndarray, fid: int) -> np.ndarray:
    pin.framesForwardKinematics(model, data, q)
    return data.oMf[fid].homogeneous


# --------------------------------------------------------------------------- grasp and J_o


@dataclass(frozen=True, eq=False)
class Grasp:
    """Fixed placements of the object frame in the two hand frames (rigid grasp, Fig. 2).

    ``a_M_obj`` (4, 4) is the object frame in hand a's frame (``aMc``),
    ``b_M_obj`` likewise for hand b. The hands' poses follow from the object's:
    ``oMk = oMc kMc^-1``.
    """

    a_M_obj: np.ndarray
    b_M_obj: np.ndarray

    def __post_init__(self):
        object.__setattr__(self, "a_M_obj", as_homogeneous("a_M_obj", self.a_M_obj))
        object.__setattr__(self, "b_M_obj", as_homogeneous("b_M_obj", self.b_M_obj))
        # r_k in object axes: hand k origin -> object origin = -(translation of cMk)
        object.__setattr__(self, "_r_obj", np.array([-inverse_pose(M)[:3, 3] for M in self.placements]))

    @classmethod
    def of(cls, dual_arm) -> Grasp:
        """The dual arm's own grasp (``dual_arm.a_M_obj``, ``dual_arm.b_M_obj``: its robot file's)."""
        return cls(dual_arm.a_M_obj, dual_arm.b_M_obj)

    @classmethod
    def from_configuration(cls, dual_arm, q=None) -> Grasp:
        """The grasp with the object frame at the midpoint of the two hand origins, base orientation.

        ``dual_arm`` provides ``model`` and ``ee_frames = (a_ee, b_ee)``; ``q``
        (nq,) defaults to ``dual_arm.q0``.
        """
        model = dual_arm.model
        q = dual_arm.q0 if q is None else q
        q = check_array("q", q, (model.nq,))
        data = model.createData()
        fa, fb = (_frame_id(model, f) for f in dual_arm.ee_frames)
        pin.framesForwardKinematics(model, data, q)
        oMa, oMb = data.oMf[fa].homogeneous, data.oMf[fb].homogeneous
        oMc = np.eye(4)
        oMc[:3, 3] = 0.5 * (oMa[:3, 3] + oMb[:3, 3])
        return cls(inverse_pose(oMa) @ oMc, inverse_pose(oMb) @ oMc)

    @property
    def placements(self) -> tuple[np.ndarray, np.ndarray]:
        """``(aMc, bMc)``."""
        return self.a_M_obj, self.b_M_obj

    def object_pose(self, dual_arm, q=None) -> np.ndarray:
        """``oMc`` (4, 4) seen from hand a at configuration ``q`` (default ``dual_arm.q0``)."""
        model = dual_arm.model
        q = dual_arm.q0 if q is None else q
        q = check_array("q", q, (model.nq,))
        fa = _frame_id(model, dual_arm.ee_frames[0])
        return _placement(model, model.createData(), q, fa) @ self.a_M_obj

    def hand_poses(self, oMc) -> tuple[np.ndarray, np.ndarray]:
        """Desired hand poses ``(oMa, oMb)`` (4, 4) for the object pose ``oMc``."""
        oMc = np.asarray(oMc, float)
        return oMc @ inverse_pose(self.a_M_obj), oMc @ inverse_pose(self.b_M_obj)

    def lever_arms(self, oMc, omegas) -> np.ndarray:
        """``r_k`` and derivatives: (2, K+1, 3), ``out[k, j] = r_k^(j)`` [m, m/s, ...], base axes.

        ``r_k = p_c - p_k`` goes from hand k's origin to the object origin; it is
        fixed in the object, ``r_k = R_c r_k^c``, so ``r_k^(j) = R_c^(j) r_k^c``.
        ``omegas`` (K, 3) is ``omega_c .. omega_c^(K-1)``.
        """
        oMc = check_array("oMc", oMc, (4, 4))
        return self._lever_arms(oMc, check_array("omegas", omegas, (None, 3)))

    def _lever_arms(self, oMc, omegas) -> np.ndarray:
        Rs = _rotation_derivatives(oMc[:3, :3], omegas)  # R_c .. R_c^(K)
        return np.einsum("nij,kj->kni", Rs, self._r_obj)  # r_k^(n) = R_c^(n) r_k^c


def object_jacobian(r) -> np.ndarray:
    """``J_o,k = [[I, S(r_k)], [0, I]]`` (6, 6), eq. (8): maps ``V_c`` to ``V_k``."""
    r = check_array("r", r, (3,))
    Jo = np.eye(6)
    Jo[:3, 3:] = skew(r)  # eq. (8)
    return Jo


def object_jacobian_derivatives(r_series) -> np.ndarray:
    """``J_o,k^(j)``, j = 0..K, (K+1, 6, 6) from ``r_k^(j)`` (K+1, 3)."""
    r_series = check_array("r_series", r_series, (None, 3))
    out = np.zeros((r_series.shape[0], 6, 6))
    out[0] = object_jacobian(r_series[0])
    for j in range(1, r_series.shape[0]):
        out[j, :3, 3:] = skew(r_series[j])
    return out


def hand_velocity_derivatives(r_series, Vs) -> np.ndarray:
    """``V_k^(n) = sum_j C(n, j) J_o,k^(j) V_c^(n-j)`` (eqs 9-13), (K+1, 6), base axes.

    ``r_series`` (>= K+1, 3) holds ``r_k .. r_k^(K)``, ``Vs`` (K+1, 6) ``V_c .. V_c^(K)``.
    """
    Vs = check_array("Vs", Vs, (None, 6))
    K = Vs.shape[0] - 1
    r_series = check_array("r_series", r_series, (None, 3))
    if r_series.shape[0] < K + 1:
        raise ShapeError(f"r_series: need {K + 1} rows (r .. r^({K})), got {r_series.shape[0]}")
    return _hand_velocity_derivatives(r_series, Vs)


def _hand_velocity_derivatives(r_series: np.ndarray, Vs: np.ndarray) -> np.ndarray:
    K = Vs.shape[0] - 1
    C = binomial_table(K)
    cross = np.cross(r_series[:K + 1, None, :], Vs[None, :, 3:])  # [j, i] = r^(j) x omega^(i)
    out = Vs.copy()  # the identity blocks of J_o,k
    for n in range(K + 1):
        for j in range(n + 1):
            out[n, :3] += C[n, j] * cross[j, n - j]  # S(r^(j)) omega^(n-j)
    return out


# --------------------------------------------------------------------------- compiled IK step
# One kernel call per sample: Taylor step, Newton projection onto the closure, hand Jacobians,
# sigma_min and all IK levels for both arms. It reuses the recursion's packed model arrays
# (``daejnea.recursion._arrays``: an int row [parent, velocity index, revolute] and a float row per
# joint). Instead of one forward recursion per level, the time derivatives of the hand Jacobians are
# built incrementally, level by level, from the spatial joint axes in world coordinates:
#
#     S_i = [o_i x z_i; z_i] (revolute) or [z_i; 0] (prismatic),   fixed in the parent body p, so
#     S_i^(m+1) = sum_k C(m, k) v_p^(k) x S_i^(m-k),   v_i = v_p + S_i q_i'  (spatial velocities),
#     p_e' = v_j,lin + omega_j x p_e  (hand origin, fixed in body j),
#     J_e column i = [S_i,lin + S_i,ang x p_e; S_i,ang]  (LOCAL_WORLD_ALIGNED, eq. 10),
#
# and J^(n) needs q .. q^(n) only, so level n (which gives q^(n+1)) has what it needs. Then
# drift_n = sum_{j=1..n} C(n, j) J^(j) q^(n+1-j) and tdrift_n = sum_{j=1..n} C(n, j) J^(j)T y^(n-j)
# are plain matrix products (the same terms frame_motion and the massless RNEA give).

_ST_OK, _ST_UNCONVERGED, _ST_SINGULAR, _ST_FALLBACK = 0, 1, 2, 3
_REASSOC = {"reassoc", "contract"}  # lets the small matrix products vectorize (no NaN/inf assumptions)
_C5 = binomial_table(4)  # C(n, k), n <= 4
_NO_PREV = np.zeros((5, 1))
_NO_VS = np.zeros((4, 6))
# per-hand float row: placement in its joint (rotation row-major, translation), cMk (4 x 4 row-major), r_k^c
_H_FF, _H_CMK, _H_R, _H_N = 0, 12, 28, 31


@njit(cache=True)
def _fk(ip, fp, q, X, oR, op):
    """World placements oMi of every joint: rotations oR (nj, 9) row-major, origins op (nj, 3)."""
    for c in range(9):
        oR[0, c] = 1.0 if c % 4 == 0 else 0.0
    for c in range(3):
        op[0, c] = 0.0
    for i in range(1, ip.shape[0]):
        _joint_transform(ip, fp, i, q[ip[i, 1]], X)
        lam = ip[i, 0]
        for r in range(3):
            for c in range(3):
                oR[i, 3 * r + c] = (oR[lam, 3 * r] * X[i, c] + oR[lam, 3 * r + 1] * X[i, 3 + c]
                                    + oR[lam, 3 * r + 2] * X[i, 6 + c])
            op[i, r] = op[lam, r] + (oR[lam, 3 * r] * X[i, 9] + oR[lam, 3 * r + 1] * X[i, 10]
                                     + oR[lam, 3 * r + 2] * X[i, 11])


@njit(cache=True)
def _hand_frames(ii, hands, oR, op, Rf, pf):
    """Hand placements oMf = oMj jMf: rotations Rf (2, 3, 3), origins pf (2, 3)."""
    for e in range(2):
        j = ii[e, 0]
        for r in range(3):
            for c in range(3):
                Rf[e, r, c] = (oR[j, 3 * r] * hands[e, c] + oR[j, 3 * r + 1] * hands[e, 3 + c]
                               + oR[j, 3 * r + 2] * hands[e, 6 + c])
            pf[e, r] = op[j, r] + (oR[j, 3 * r] * hands[e, 9] + oR[j, 3 * r + 1] * hands[e, 10]
                                   + oR[j, 3 * r + 2] * hands[e, 11])


@njit(cache=True)
def _axes(ip, fp, oR, op, S):
    """S[i, 0] = joint i's spatial axis in world coordinates (moment about the base origin first)."""
    for i in range(1, ip.shape[0]):
        z0 = oR[i, 0] * fp[i, 0] + oR[i, 1] * fp[i, 1] + oR[i, 2] * fp[i, 2]
        z1 = oR[i, 3] * fp[i, 0] + oR[i, 4] * fp[i, 1] + oR[i, 5] * fp[i, 2]
        z2 = oR[i, 6] * fp[i, 0] + oR[i, 7] * fp[i, 1] + oR[i, 8] * fp[i, 2]
        if ip[i, 2] != 0:
            S[i, 0, 0] = op[i, 1] * z2 - op[i, 2] * z1
            S[i, 0, 1] = op[i, 2] * z0 - op[i, 0] * z2
            S[i, 0, 2] = op[i, 0] * z1 - op[i, 1] * z0
            S[i, 0, 3], S[i, 0, 4], S[i, 0, 5] = z0, z1, z2
        else:
            S[i, 0, 0], S[i, 0, 1], S[i, 0, 2] = z0, z1, z2
            S[i, 0, 3], S[i, 0, 4], S[i, 0, 5] = 0.0, 0.0, 0.0


@njit(cache=True, fastmath=_REASSOC)
def _jacobian_level(ip, ii, S, pe, n, Js):
    """Js[n] (12, nv) = n-th derivative of [J_a; J_b] from S[:, 0..n] and pe[:, 0..n]."""
    C = _C5
    for e in range(2):
        for i in range(1, ip.shape[0]):
            k = ip[i, 1]
            if ii[e, 1 + i] == 0:
                for r in range(6):
                    Js[n, 6 * e + r, k] = 0.0
                continue
            l0, l1, l2 = S[i, n, 0], S[i, n, 1], S[i, n, 2]
            for m in range(n + 1):  # + sum_m C(n, m) S_ang^(m) x p_e^(n-m)
                c = C[n, m]
                a0, a1, a2 = S[i, m, 3], S[i, m, 4], S[i, m, 5]
                p0, p1, p2 = pe[e, n - m, 0], pe[e, n - m, 1], pe[e, n - m, 2]
                l0 += c * (a1 * p2 - a2 * p1)
                l1 += c * (a2 * p0 - a0 * p2)
                l2 += c * (a0 * p1 - a1 * p0)
            Js[n, 6 * e, k], Js[n, 6 * e + 1, k], Js[n, 6 * e + 2, k] = l0, l1, l2
            for r in range(3):
                Js[n, 6 * e + 3 + r, k] = S[i, n, 3 + r]


@njit(cache=True, fastmath=_REASSOC)
def _advance(ip, ii, qs, n, S, V, pe):
    """With q .. q^(n) known: spatial velocities V[:, n-1], axes S[:, n], hand origins pe[:, n]."""
    C = _C5
    m = n - 1
    for i in range(1, ip.shape[0]):
        lam = ip[i, 0]
        k = ip[i, 1]
        for c in range(6):  # v_i^(m) = v_p^(m) + sum_j C(m, j) S_i^(j) q_i^(m+1-j)
            acc = V[lam, m, c] if lam > 0 else 0.0
            for j in range(m + 1):
                acc += C[m, j] * S[i, j, c] * qs[m + 1 - j, k]
            V[i, m, c] = acc
        for c in range(6):  # S_i^(n) = sum_j C(m, j) v_p^(j) x S_i^(m-j)
            S[i, n, c] = 0.0
        if lam > 0:
            for j in range(m + 1):
                cj = C[m, j]
                w0, w1, w2 = V[lam, j, 0], V[lam, j, 1], V[lam, j, 2]
                w3, w4, w5 = V[lam, j, 3], V[lam, j, 4], V[lam, j, 5]
                u0, u1, u2 = S[i, m - j, 0], S[i, m - j, 1], S[i, m - j, 2]
                u3, u4, u5 = S[i, m - j, 3], S[i, m - j, 4], S[i, m - j, 5]
                S[i, n, 0] += cj * (w4 * u2 - w5 * u1 + w1 * u5 - w2 * u4)
                S[i, n, 1] += cj * (w5 * u0 - w3 * u2 + w2 * u3 - w0 * u5)
                S[i, n, 2] += cj * (w3 * u1 - w4 * u0 + w0 * u4 - w1 * u3)
                S[i, n, 3] += cj * (w4 * u5 - w5 * u4)
                S[i, n, 4] += cj * (w5 * u3 - w3 * u5)
                S[i, n, 5] += cj * (w3 * u4 - w4 * u3)
    for e in range(2):  # p_e^(n) = v_j,lin^(m) + sum_j C(m, j) omega_j^(j) x p_e^(m-j)
        bj = ii[e, 0]
        for r in range(3):
            pe[e, n, r] = V[bj, m, r]
        for j in range(m + 1):
            cj = C[m, j]
            w0, w1, w2 = V[bj, j, 3], V[bj, j, 4], V[bj, j, 5]
            p0, p1, p2 = pe[e, m - j, 0], pe[e, m - j, 1], pe[e, m - j, 2]
            pe[e, n, 0] += cj * (w1 * p2 - w2 * p1)
            pe[e, n, 1] += cj * (w2 * p0 - w0 * p2)
            pe[e, n, 2] += cj * (w0 * p1 - w1 * p0)


@njit(cache=True)
def _cholesky_solve(L, rhs, out):
    """out = (L L^T)^-1 rhs."""
    n = L.shape[0]
    for r in range(n):
        acc = rhs[r]
        for c in range(r):
            acc -= L[r, c] * out[c]
        out[r] = acc / L[r, r]
    for r in range(n - 1, -1, -1):
        acc = out[r]
        for c in range(r + 1, n):
            acc -= L[c, r] * out[c]
        out[r] = acc / L[r, r]


@njit(cache=True)
def _cholesky(A, L):
    """L L^T = A (lower); False if A is not positive definite."""
    n = A.shape[0]
    for r in range(n):
        for c in range(r + 1):
            acc = A[r, c]
            for k in range(c):
                acc -= L[r, k] * L[c, k]
            if r == c:
                if not acc > 0.0:
                    return False
                L[r, r] = math.sqrt(acc)
            else:
                L[r, c] = acc / L[c, c]
        for c in range(r + 1, n):
            L[r, c] = 0.0
    return True


@njit(cache=True, fastmath=_REASSOC)
def _series(ip, ii, b, Js, L, S, V, pe, exact, qs, ys, scratch):
    """Levels 0..3: q^(n+1) from (J J^T) y^(n) = b^(n) - drift_n - J tdrift_n, q^(n+1) = J^T y^(n) + tdrift_n.

    ``exact = False``: the paper's form q^(n+1) = J^+ (b^(n) - drift_n) (no tdrift). On entry
    Js[0], S[:, 0] and pe[:, 0] hold the configuration's values and qs[0] = q.
    """
    C = _C5
    nv = qs.shape[1]
    rhs = scratch[0, :12]
    drift = scratch[1, :12]
    tdrift = scratch[2, :nv]
    for n in range(4):
        if n > 0:
            _advance(ip, ii, qs, n, S, V, pe)
            _jacobian_level(ip, ii, S, pe, n, Js)
        for r in range(12):
            drift[r] = 0.0
        for k in range(nv):
            tdrift[k] = 0.0
        for j in range(1, n + 1):
            c = C[n, j]
            for r in range(12):  # drift_n = d^n(J q')/dt^n - J q^(n+1)
                acc = 0.0
                for k in range(nv):
                    acc += Js[j, r, k] * qs[n + 1 - j, k]
                drift[r] += c * acc
            if exact:
                for k in range(nv):  # tdrift_n = d^n(J^T y)/dt^n - J^T y^(n)
                    acc = 0.0
                    for r in range(12):
                        acc += Js[j, r, k] * ys[n - j, r]
                    tdrift[k] += c * acc
        for r in range(12):
            acc = 0.0
            for k in range(nv):
                acc += Js[0, r, k] * tdrift[k]
            rhs[r] = b[n, r] - drift[r] - acc
        _cholesky_solve(L, rhs, ys[n])
        for k in range(nv):
            acc = 0.0
            for r in range(12):
                acc += Js[0, r, k] * ys[n, r]
            qs[n + 1, k] = acc + tdrift[k]


@njit(cache=True)
def _log6(R, p, out):
    """log6 of the SE3 (R, p) into out (6,) [linear, angular]; False if the angle is near pi."""
    s0 = 0.5 * (R[2, 1] - R[1, 2])
    s1 = 0.5 * (R[0, 2] - R[2, 0])
    s2 = 0.5 * (R[1, 0] - R[0, 1])
    sn = math.sqrt(s0 * s0 + s1 * s1 + s2 * s2)
    th = math.atan2(sn, 0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1.0))
    if th > 3.0:
        return False
    t2 = th * th
    if th < 1e-2:  # series (the closed forms cancel)
        f = 1.0 + t2 / 6.0 + 7.0 * t2 * t2 / 360.0 + 31.0 * t2 * t2 * t2 / 15120.0  # theta / sin(theta)
        alpha = 1.0 / 12.0 + t2 / 720.0 + t2 * t2 / 30240.0 + t2 * t2 * t2 / 1209600.0
    else:  # alpha = (1 - theta sin(theta) / (2 (1 - cos(theta)))) / theta^2 = (1 - x cot(x)) / theta^2, x = theta/2
        f = th / sn
        x = 0.5 * th
        alpha = (1.0 - x * math.cos(x) / math.sin(x)) / t2
    w0, w1, w2 = f * s0, f * s1, f * s2
    # v = V^-1 p, V^-1 = I - S(w)/2 + alpha S(w)^2
    c0, c1, c2 = w1 * p[2] - w2 * p[1], w2 * p[0] - w0 * p[2], w0 * p[1] - w1 * p[0]
    d0, d1, d2 = w1 * c2 - w2 * c1, w2 * c0 - w0 * c2, w0 * c1 - w1 * c0
    out[0] = p[0] - 0.5 * c0 + alpha * d0
    out[1] = p[1] - 0.5 * c1 + alpha * d1
    out[2] = p[2] - 0.5 * c2 + alpha * d2
    out[3], out[4], out[5] = w0, w1, w2
    return True


@njit(cache=True)
def _closure(ii, hands, oR, op, Md, Rf, pf, err, Rt, pt):
    """Hand pose errors log6(oMk^-1 oMk_des) (2, 6) and the worst norm; -1 if an angle is near pi."""
    _hand_frames(ii, hands, oR, op, Rf, pf)
    worst = 0.0
    for e in range(2):
        for r in range(3):
            for c in range(3):
                Rt[r, c] = Rf[e, 0, r] * Md[e, 0, c] + Rf[e, 1, r] * Md[e, 1, c] + Rf[e, 2, r] * Md[e, 2, c]
            pt[r] = (Rf[e, 0, r] * (Md[e, 0, 3] - pf[e, 0]) + Rf[e, 1, r] * (Md[e, 1, 3] - pf[e, 1])
                     + Rf[e, 2, r] * (Md[e, 2, 3] - pf[e, 2]))
        if not _log6(Rt, pt, err[e]):
            return -1.0
        lin = math.sqrt(err[e, 0] ** 2 + err[e, 1] ** 2 + err[e, 2] ** 2)
        ang = math.sqrt(err[e, 3] ** 2 + err[e, 4] ** 2 + err[e, 5] ** 2)
        worst = max(worst, lin, ang)
    return worst


@njit(cache=True)
def _hand_velocities_into(oMc, hands, Vs, b):
    """b[n] = [V_a^(n); V_b^(n)] (eqs 9-13): V_k^(n) = V_c^(n) + [sum_j C(n, j) r_k^(j) x omega^(n-j); 0]."""
    C = _C5
    K = Vs.shape[0] - 1
    R = np.ascontiguousarray(oMc[:3, :3])
    r = _lever_arm_series(R, np.ascontiguousarray(hands[:, _H_R:_H_R + 3]), np.ascontiguousarray(Vs[:K, 3:]), C)
    for e in range(2):
        for n in range(K + 1):
            l0, l1, l2 = Vs[n, 0], Vs[n, 1], Vs[n, 2]
            for j in range(n + 1):  # + sum_j C(n, j) S(r^(j)) omega^(n-j)
                c = C[n, j]
                a0, a1, a2 = r[e, j, 0], r[e, j, 1], r[e, j, 2]
                w0, w1, w2 = Vs[n - j, 3], Vs[n - j, 4], Vs[n - j, 5]
                l0 += c * (a1 * w2 - a2 * w1)
                l1 += c * (a2 * w0 - a0 * w2)
                l2 += c * (a0 * w1 - a1 * w0)
            b[n, 6 * e], b[n, 6 * e + 1], b[n, 6 * e + 2] = l0, l1, l2
            b[n, 6 * e + 3], b[n, 6 * e + 4], b[n, 6 * e + 5] = Vs[n, 3], Vs[n, 4], Vs[n, 5]


@njit(cache=True, fastmath=_REASSOC)
def _gram(J, A):
    """A = J J^T for J (12, nv)."""
    nv = J.shape[1]
    for r in range(12):
        for c in range(r + 1):
            acc = 0.0
            for k in range(nv):
                acc += J[r, k] * J[c, k]
            A[r, c] = acc
            A[c, r] = acc


@njit(cache=True)
def _hand_sigmas(A, sig):
    """sig[k] = sigma_min of hand k's Jacobian: sqrt(lambda_min(J_k J_k^T)), from A = J J^T (12, 12)."""
    for e in range(2):
        lam = np.linalg.eigvalsh(np.ascontiguousarray(A[6 * e:6 * e + 6, 6 * e:6 * e + 6]))[0]
        sig[e] = math.sqrt(max(lam, 0.0))


@njit(cache=True)
def _ik_step_kernel(ip, fp, hands, ii, oMc, Vs, q, qs_prev, prm, qs, qp, out):
    """One sample of the closed-chain IK (see :meth:`ClosedChainIK.iterate`).

    ``hands`` (2, _H_N): per hand its placement in its joint, cMk and r_k^c; ``ii`` (2, 1 + nj):
    per hand its joint, then 1 for the joints supporting it. ``prm``: [h, project, levels, target,
    tol, max_newton, sigma threshold, paper, want sigma]. ``q`` (nv,) is the start; if h > 0 it
    is replaced by the 4th-order Taylor step from qs_prev (5, nv) over h; with ``project`` it is
    Newton-projected onto the closure (in place). Writes qs (5, nv) (exact levels), qp (paper
    levels, if ``paper``) and out = [sigma_min (2), closure error (2 x 6), residual, status, steps].
    """
    nj = ip.shape[0]
    nv = qs.shape[1]
    h = prm[0]
    project = prm[1] != 0.0
    levels = prm[2] != 0.0
    target, tol = prm[3], prm[4]
    max_newton = int(prm[5])
    thr = prm[6]
    paper = prm[7] != 0.0
    want_sig = prm[8] != 0.0
    sig = out[0:2]
    err = out[2:14].reshape((2, 6))
    info = out[14:17]
    X, oR, op = np.empty((nj, 12)), np.empty((nj, 9)), np.empty((nj, 3))  # joint transforms, placements
    S, V = np.empty((nj, 4, 6)), np.empty((nj, 3, 6))  # joint axes and spatial velocities, with derivatives
    Rf, pf, Rt, pt = np.empty((2, 3, 3)), np.empty((2, 3)), np.empty((3, 3)), np.empty(3)  # hand poses, errors
    pe, Js = np.empty((2, 4, 3)), np.empty((4, 12, nv))  # hand origins and Jacobians, with derivatives
    A, L, A6, L6 = np.empty((12, 12)), np.empty((12, 12)), np.empty((6, 6)), np.empty((6, 6))  # J J^T, factors
    ys, b = np.empty((4, 12)), np.empty((4, 12))
    scratch = np.empty((3, max(12, nv)))
    Md = np.empty((2, 4, 4))
    if h > 0.0:  # 4th-order Taylor step from the previous sample
        for k in range(nv):
            acc = 0.0
            hk = 1.0
            for d in range(5):
                acc += hk * qs_prev[d, k]
                hk *= h / (d + 1)
            q[k] = acc
    for e in range(2):  # desired hand poses oMk = oMc kMc^-1
        for r in range(3):
            for c in range(4):
                Md[e, r, c] = (oMc[r, 0] * hands[e, _H_CMK + c] + oMc[r, 1] * hands[e, _H_CMK + 4 + c]
                               + oMc[r, 2] * hands[e, _H_CMK + 8 + c] + oMc[r, 3] * hands[e, _H_CMK + 12 + c])
        Md[e, 3, 0], Md[e, 3, 1], Md[e, 3, 2], Md[e, 3, 3] = 0.0, 0.0, 0.0, 1.0
    info[0] = 0.0
    info[2] = 0.0
    _fk(ip, fp, q, X, oR, op)
    _axes(ip, fp, oR, op, S)
    for e in range(2):
        for r in range(3):
            pe[e, 0, r] = 0.0
    if project:
        it = 0
        while True:
            worst = _closure(ii, hands, oR, op, Md, Rf, pf, err, Rt, pt)
            info[0] = worst
            if worst < 0.0:
                info[1] = _ST_FALLBACK
                return
            if worst <= target or it == max_newton:
                break
            # Newton step with the LOCAL Jacobians (the errors are in the hand frames)
            for e in range(2):
                for r in range(3):
                    pe[e, 0, r] = pf[e, r]
            _jacobian_level(ip, ii, S, pe, 0, Js)
            for e in range(2):  # J_local = diag(R^T, R^T) J_lwa, into Js[1]
                for k in range(nv):
                    for h3 in range(2):
                        o = 6 * e + 3 * h3
                        g0, g1, g2 = Js[0, o, k], Js[0, o + 1, k], Js[0, o + 2, k]
                        for r in range(3):
                            Js[1, o + r, k] = Rf[e, 0, r] * g0 + Rf[e, 1, r] * g1 + Rf[e, 2, r] * g2
            _gram(Js[1], A)
            if not _cholesky(A, L):
                info[1] = _ST_FALLBACK
                return
            for e in range(2):
                for r in range(6):
                    scratch[0, 6 * e + r] = err[e, r]
            _cholesky_solve(L, scratch[0, :12], ys[0])
            for k in range(nv):  # q <- integrate(q, J^T (J J^T)^-1 err)
                acc = 0.0
                for r in range(12):
                    acc += Js[1, r, k] * ys[0, r]
                q[k] += acc
            it += 1
            info[2] = it
            _fk(ip, fp, q, X, oR, op)
            _axes(ip, fp, oR, op, S)
        if info[0] > tol:
            info[1] = _ST_UNCONVERGED
            return
    else:
        _hand_frames(ii, hands, oR, op, Rf, pf)
    if not levels:
        info[1] = _ST_OK
        return
    for e in range(2):
        for r in range(3):
            pe[e, 0, r] = pf[e, r]
    _jacobian_level(ip, ii, S, pe, 0, Js)
    _gram(Js[0], A)
    singular = False
    if want_sig:
        _hand_sigmas(A, sig)
        singular = sig[0] < thr or sig[1] < thr
    else:  # only the threshold test: J_k J_k^T - thr^2 I positive definite
        sig[0] = sig[1] = np.nan
        for e in range(2):
            for r in range(6):
                for c in range(6):
                    A6[r, c] = A[6 * e + r, 6 * e + c] - (thr * thr if r == c else 0.0)
            if not _cholesky(A6, L6):
                singular = True
    if singular or not _cholesky(A, L):
        if not want_sig:  # the error names them
            _hand_sigmas(A, sig)
        info[1] = _ST_SINGULAR
        return
    _hand_velocities_into(oMc, hands, Vs, b)  # (4, 12): V_k .. V_k''' (eqs 9-13)
    for k in range(nv):
        qs[0, k] = q[k]
    _series(ip, ii, b, Js, L, S, V, pe, True, qs, ys, scratch)
    if paper:
        for k in range(nv):
            qp[0, k] = q[k]
        _series(ip, ii, b, Js, L, S, V, pe, False, qp, ys, scratch)
    info[1] = _ST_OK


# --------------------------------------------------------------------------- the high-order IK


@dataclass(frozen=True, eq=False)
class ClosedChainSolution:
    """Joint trajectory of the closed chain on a time grid (all arrays, SI units).

    ``q`` (T, 5, nv): ``q_d .. q_d''''`` per sample; ``object_pose`` (T, 4, 4) ``oMc``;
    ``object_V`` (T, 4, 6) ``V_c .. V_c'''`` (base axes); ``closure_residual`` (T,)
    the worst hand pose error after projection, ``max(|log6| linear [m], angular
    [rad])`` over both hands; ``sigma_min`` (T, 2) the smallest singular value of
    each hand's Jacobian; ``method`` the IK form of levels 2..4.
    """

    t: np.ndarray
    q: np.ndarray
    object_pose: np.ndarray
    object_V: np.ndarray
    closure_residual: np.ndarray
    sigma_min: np.ndarray
    method: str


class ClosedChainIK:
    """High-order inverse kinematics of the dual-arm closed chain (eqs 8-13).

    Parameters
    ----------
    dual_arm:
        Provides ``model`` (pinocchio, 1-DoF joints, nq == nv), ``ee_frames = (a_ee, b_ee)``
        and ``q0``.
    grasp:
        :class:`Grasp`; default the dual arm's own (:meth:`Grasp.of`).
    method:
        ``"exact"`` (default): levels 2..4 are the exact derivatives of the
        minimum-norm velocity law. ``"paper"``: the level-by-level form (10)-(13).
    sigma_min_threshold:
        A hand Jacobian whose smallest singular value falls below this raises
        :class:`SingularConfiguration` [m/rad mixed units, as J].
    closure_tol:
        Required hand pose accuracy at every sample [m, rad].
    max_newton:
        Newton iterations allowed per sample before :class:`UnreachableTrajectory`.
    max_step:
        Longest Taylor step [s]; longer sample intervals are split in equal sub-steps.
    """

    def __init__(self, dual_arm, grasp: Grasp | None = None, *, method: str = "exact",
                 sigma_min_threshold: float = 1e-3, closure_tol: float = 1e-10, max_newton: int = 12,
                 max_step: float = 2.5e-3):
        self.dual_arm = dual_arm
        model = dual_arm.model
        if model.nq != model.nv:
            raise ModelError(f"closed-chain IK needs nq == nv (1-DoF joints only); model has nq = "
                             f"{model.nq}, nv = {model.nv}")
        if method not in IK_METHODS:
            raise ParameterError(f"method: {method!r} is not one of {', '.join(IK_METHODS)}")
        for name, val in (("sigma_min_threshold", sigma_min_threshold), ("closure_tol", closure_tol),
                          ("max_step", max_step)):
            if not (isinstance(val, (int, float)) and math.isfinite(val) and val > 0):
                raise ParameterError(f"{name}: must be a finite number > 0, got {val!r}")
        if not (isinstance(max_newton, int) and max_newton >= 1):
            raise ParameterError(f"max_newton: must be an integer >= 1, got {max_newton!r}")
        self.model = model
        self.data = model.createData()
        self.frames = tuple(dual_arm.ee_frames)
        self.frame_ids = tuple(_frame_id(model, f) for f in self.frames)
        self.grasp = Grasp.of(dual_arm) if grasp is None else grasp
        if not isinstance(self.grasp, Grasp):
            raise ParameterError(f"grasp: expected a Grasp, got {type(self.grasp).__name__}")
        self.method = method
        self.sigma_min_threshold = float(sigma_min_threshold)
        self.closure_tol = float(closure_tol)
        self.max_newton = max_newton
        self.max_step = float(max_step)
        self.nv = model.nv

    # ---------------------------------------------------------------- pieces

    def hand_velocities(self, oMc, Vs) -> np.ndarray:
        """``b^(n) = [V_a^(n); V_b^(n)]``, (K+1, 12), from the object pose and ``Vs`` (K+1, 6), K <= 4."""
        Vs = check_array("Vs", Vs, (None, 6))
        if not 1 <= Vs.shape[0] <= _C5.shape[0]:
            raise ShapeError(f"Vs: 1 to {_C5.shape[0]} rows (V_c .. V_c^(4)), got {Vs.shape[0]}")
        b = np.empty((Vs.shape[0], 12))
        _ip, _fp, hands, _ii = self._kernel_model()
        _hand_velocities_into(check_array("oMc", oMc, (4, 4)), hands, Vs, b)
        return b

    def closure_error(self, q, oMc) -> tuple[np.ndarray, float]:
        """Hand pose errors ``log6(oMk(q)^-1 oMk_des)`` (2, 6), local axes, and their worst norm."""
        pin.framesForwardKinematics(self.model, self.data, q)
        err = np.empty((2, 6))
        for k, (fid, oMk_des) in enumerate(zip(self.frame_ids, self.grasp.hand_poses(oMc))):
            err[k] = pin.log6(self.data.oMf[fid].actInv(pin.SE3(oMk_des))).vector
        worst = max(max(np.linalg.norm(e[:3]), np.linalg.norm(e[3:])) for e in err)
        return err, float(worst)

    def project(self, q, oMc, t: float = float("nan")) -> tuple[np.ndarray, float]:
        """Newton projection of ``q`` onto the closure ``oMk(q) = oMc kMc^-1`` (minimum-norm steps).

        Returns ``(q, residual)``; raises :class:`UnreachableTrajectory` if the residual
        stays above ``closure_tol`` after ``max_newton`` iterations.
        """
        q = check_array("q", q, (self.nv,))
        oMc = check_array("oMc", oMc, (4, 4))
        q, _qs, _qp, _sig, res = self._step(q, oMc, None, t, levels=False)
        return q, res

    def _kernel_model(self):
        """The recursion's packed model arrays and the hands' rows for :func:`_ik_step_kernel` (cached)."""
        km = self.__dict__.get("_km")
        if km is None:
            arr = _arrays(self.model)
            hands = np.zeros((2, _H_N))
            ii = np.zeros((2, 1 + self.model.njoints), np.int64)
            for e, (name, kMc) in enumerate(zip(self.frames, self.grasp.placements)):
                fr = _frame(arr, name)
                hands[e, _H_FF:_H_FF + 12] = fr.ff
                hands[e, _H_CMK:_H_CMK + 16] = inverse_pose(kMc).reshape(-1)
                hands[e, _H_R:_H_R + 3] = self.grasp._r_obj[e]
                ii[e, 0] = fr.joint
                ii[e, 1 + fr.chain[1:]] = 1
            km = self._km = (arr.ip, arr.fp, hands, ii)
        return km

    def _step(self, q, oMc, Vs, t, taylor=None, *, project: bool = True, levels: bool = True,
              paper: bool = False, sigma: bool = True):
        """One compiled IK sample: ``(q, qs (5, nv) exact, qs paper or None, sigma_min (2,), residual)``.

        ``taylor = (qs_prev, h)`` first replaces ``q`` by the 4th-order Taylor step over ``h`` [s];
        ``project`` runs the Newton projection onto the closure; ``levels`` computes the
        derivative levels (else ``qs`` is None); ``sigma = False`` only tests the threshold
        (sigma_min is then NaN unless it raises).
        """
        ip, fp, hands, ii = self._kernel_model()
        nv = self.nv
        q = np.array(q, float)
        if taylor is None:
            qs_prev, h = _NO_PREV, 0.0
        else:
            qs_prev, h = taylor
        qs = np.empty((IK_ORDER + 1, nv))
        qp = np.empty((IK_ORDER + 1, nv)) if paper else qs
        out = np.empty(17)
        prm = np.array((h, project, levels, 0.1 * self.closure_tol, self.closure_tol, self.max_newton,
                        self.sigma_min_threshold, paper, sigma), float)
        Vs = _NO_VS if Vs is None else np.ascontiguousarray(Vs, dtype=float)
        oMc = np.ascontiguousarray(oMc, dtype=float)
        _ik_step_kernel(ip, fp, hands, ii, oMc, Vs, q, qs_prev, prm, qs, qp, out)
        sig, err, res, status = out[:2], out[2:14].reshape(2, 6), float(out[14]), int(out[15])
        if status == _ST_FALLBACK:  # a hand error angle near pi, or a singular Newton step: Pinocchio
            if project:
                q, res = self._project_pin(q, oMc, t)
            if not levels:
                return q, None, None, sig, res
            return (q, *self._step(q, oMc, Vs, t, project=False, paper=paper, sigma=sigma)[1:4], res)
        if status == _ST_UNCONVERGED:
            self._raise_unreachable(q, err, res, t)
        if status == _ST_SINGULAR:
            k = int(np.argmin(sig))
            if sig[k] < self.sigma_min_threshold:
                msg = (f"t = {t:.6g} s: hand {self.frames[k]!r} Jacobian is near singular: smallest singular "
                       f"value {sig[k]:.3g} < threshold {self.sigma_min_threshold:g}; the object trajectory "
                       f"drives arm {'ab'[k]} to a singular configuration")
            else:
                msg = (f"t = {t:.6g} s: the stacked hand Jacobians are rank deficient although each hand's is "
                       f"not (smallest singular values {sig[0]:.3g} (a), {sig[1]:.3g} (b)): the joints the arms "
                       f"share cannot serve both hands")
            exc = SingularConfiguration(msg)
            exc.time, exc.arm, exc.sigma_min = t, self.frames[k], float(sig[k])
            raise exc
        if not levels:
            return q, None, None, sig, res
        return q, qs, (qp if paper else None), sig, res

    def _raise_unreachable(self, q, err, worst, t):
        k = int(np.argmax([max(np.linalg.norm(e[:3]), np.linalg.norm(e[3:])) for e in err]))
        sig = self._sigmas(q)
        exc = UnreachableTrajectory(
            f"t = {t:.6g} s: closure Newton did not converge for hand {self.frames[k]!r}: residual "
            f"{worst:.3g} after {self.max_newton} iterations (tolerance {self.closure_tol:g} m/rad); "
            f"smallest Jacobian singular values {sig[0]:.3g} (a), {sig[1]:.3g} (b); the object pose "
            f"may be out of reach")
        exc.time, exc.arm, exc.sigma_min, exc.residual = t, self.frames[k], float(sig[k]), worst
        raise exc

    def _project_pin(self, q, oMc, t) -> tuple[np.ndarray, float]:
        """:meth:`project` with Pinocchio's log6 and Jacobians (fallback for large pose errors)."""
        q = np.array(q, float)
        model, data = self.model, self.data
        target = 0.1 * self.closure_tol
        for it in range(self.max_newton + 1):
            err, worst = self.closure_error(q, oMc)
            if worst <= target:
                return q, worst
            if it == self.max_newton:
                break
            pin.computeJointJacobians(model, data, q)
            J = np.vstack([pin.getFrameJacobian(model, data, fid, pin.LOCAL) for fid in self.frame_ids])
            dq = J.T @ np.linalg.lstsq(J @ J.T, err.reshape(-1), rcond=None)[0]
            q = pin.integrate(model, q, dq)
        if worst <= self.closure_tol:
            return q, worst
        self._raise_unreachable(q, err, worst, t)

    def _jacobians(self, q) -> np.ndarray:
        pin.computeJointJacobians(self.model, self.data, q)
        return np.vstack([pin.getFrameJacobian(self.model, self.data, fid, pin.LOCAL_WORLD_ALIGNED)
                          for fid in self.frame_ids])

    def _sigmas(self, q, J=None, A=None) -> np.ndarray:
        """Smallest singular value of each hand's Jacobian: sqrt(lambda_min(J_k J_k^T))."""
        if A is None:
            J = self._jacobians(q) if J is None else J
            A = J @ J.T
        lam = np.linalg.eigvalsh(np.stack((A[:6, :6], A[6:, 6:])))[:, 0]
        return np.sqrt(np.maximum(lam, 0.0))

    def derivatives(self, q, oMc, Vs, t: float = float("nan"), method: str | None = None):
        """``q .. q^(4)`` (5, nv) at one sample on the closure, and the hands' sigma_min (2,).

        ``q`` must already satisfy the closure for ``oMc``; ``Vs`` (4, 6) is
        ``V_c .. V_c'''``. ``method`` overrides the solver's (``"exact"``/``"paper"``).
        Raises :class:`SingularConfiguration` if a hand Jacobian's smallest singular
        value is below ``sigma_min_threshold``.
        """
        method = self.method if method is None else method
        if method not in IK_METHODS:
            raise ParameterError(f"method: {method!r} is not one of {', '.join(IK_METHODS)}")
        q = check_array("q", q, (self.nv,))
        oMc = check_array("oMc", oMc, (4, 4))
        Vs = check_array("Vs", Vs, (IK_ORDER, 6))
        qs, qs_paper, sig = self._levels(q, oMc, Vs, t, paper=(method == "paper"))
        return (qs if qs_paper is None else qs_paper), sig

    def _levels(self, q, oMc, Vs, t, paper: bool):
        """Exact levels (5, nv), the paper's levels (5, nv) or None, sigma_min (2,) (compiled)."""
        _q, qs, qp, sig, _res = self._step(q, oMc, Vs, t, project=False, paper=paper)
        return qs, qp, sig

    # ---------------------------------------------------------------- the whole grid

    def iterate(self, trajectory: ObjectTrajectory, times, q_init=None):
        """Yield ``(i, t, oMc, Vs, qs, residual, sigma_min)`` for every sample of ``times``.

        ``q_init`` (default ``dual_arm.q0``) is projected onto the closure at the
        first sample. ``qs`` (5, nv) holds the levels of ``self.method``; ``q``
        always advances with the exact derivatives (4th-order Taylor step, then
        Newton projection), which is the integral of eq. (10) for both methods.
        """
        return self._iterate(trajectory, times, q_init, sigma=True)

    def _iterate(self, trajectory, times, q_init=None, *, sigma: bool = True):
        """:meth:`iterate`; ``sigma = False`` yields NaN sigma_min (only the threshold is tested)."""
        if not isinstance(trajectory, ObjectTrajectory):
            raise ParameterError(f"trajectory: expected an ObjectTrajectory, got {type(trajectory).__name__}")
        times = check_array("times", times, (None,))
        if times.size == 0:
            raise ShapeError("times: need at least one sample")
        if times.size > 1 and np.any(np.diff(times) <= 0.0):
            i = int(np.argmax(np.diff(times) <= 0.0))
            raise ParameterError(f"times: must be strictly increasing; times[{i}] = {times[i]} >= "
                                 f"times[{i + 1}] = {times[i + 1]}")
        q = self.dual_arm.q0 if q_init is None else q_init
        q = check_array("q_init", q, (self.nv,)).copy()
        paper = self.method == "paper"
        # every time the IK visits (the samples, and the sub-steps of intervals longer than max_step),
        # sampled from the trajectory in one call
        subs = np.ones(times.size, int)
        if times.size > 1:
            subs[1:] = np.maximum(1, np.ceil(np.diff(times) / self.max_step - 1e-9).astype(int))
        grid = [float(times[0])]
        for i in range(1, times.size):
            h = (float(times[i]) - float(times[i - 1])) / subs[i]
            grid += [float(times[i - 1]) + s * h for s in range(1, subs[i])] + [float(times[i])]
        grid = np.array(grid)
        poses, Vss = trajectory.sample_many(grid, IK_ORDER - 1)
        g = 0
        qs_prev = None
        for i, t in enumerate(times):
            t = float(t)
            taylor = None
            if i > 0:  # Taylor steps from the previous sample (sub-steps if long)
                h = (t - float(times[i - 1])) / subs[i]
                taylor = (qs_prev, h)
                for _ in range(1, subs[i]):
                    g += 1
                    q, qs_step, _, _, _ = self._step(q, poses[g], Vss[g], float(grid[g]), taylor,
                                                     sigma=False)  # Taylor, Newton, levels
                    taylor = (qs_step, h)
                g += 1
            oMc, Vs = poses[g], Vss[g]
            q, qs_prev, qs_paper, sig, res = self._step(q, oMc, Vs, t, taylor, paper=paper, sigma=sigma)
            qs = qs_prev if qs_paper is None else qs_paper
            yield i, t, oMc, Vs, qs, res, sig

    def solve(self, trajectory: ObjectTrajectory, times, q_init=None, progress: bool | None = None
              ) -> ClosedChainSolution:
        """Run :meth:`iterate` over ``times`` and collect a :class:`ClosedChainSolution`."""
        from daejnea.progress import Progress

        times = check_array("times", times, (None,))
        T = times.size
        qs = np.empty((T, IK_ORDER + 1, self.nv))
        poses = np.empty((T, 4, 4))
        Vs = np.empty((T, IK_ORDER, 6))
        res = np.empty(T)
        sig = np.empty((T, 2))
        with Progress(T, "closed-chain IK", enabled=progress) as bar:
            for i, _t, oMc, V, q, r, s in self.iterate(trajectory, times, q_init):
                qs[i], poses[i], Vs[i], res[i], sig[i] = q, oMc, V, r, s
                bar.update(1)
        return ClosedChainSolution(times.copy(), qs, poses, Vs, res, sig, self.method)
