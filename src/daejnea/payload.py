"""Object dynamics and the load distribution between the two hands, with exact derivatives.

Object dynamics (eq. 48), about the object frame's origin ``p_o``, base axes, with the
centre of mass at ``p_c = p_o + rho``, ``rho = R_o c`` (``c`` the payload's ``com`` in the object
frame; the paper has ``c = 0``):

    f = m (p_c'' - g),   w = [f;  I_B omega' + omega x I_B omega + rho x f] = G F,
    I_B = R_o I_c R_o^T,   G = J_o^T = [J_o,a^T  J_o,b^T]  (6 x 12),

with ``F = [F_a; F_b]`` the wrenches the hands apply ON the object (each in
base axes at its hand origin, ``[force; moment]``). The angular part is the
derivative of the angular momentum ``h = I_B omega`` about the centre of mass plus the moment of
``f`` about ``p_o``, so exactly (:func:`object_wrench`)

    f^(n) = m (p_o^(n+2) + rho^(n+2)) - m g delta_n0,   rho^(k) = R_o^(k) c,
    w^(n) = [f^(n);  h^(n+1) + sum_j C(n, j) rho^(j) x f^(n-j)].

Load distribution (eq. 49): ``F = G_W^+ w + F_I`` with the weighted
pseudo-inverse ``G_W^+ = W^-1 G^T (G W^-1 G^T)^-1`` (Moore-Penrose for
``W = I``, the default) and the internal squeeze force

    F_I = s [u; 0; -u; 0],   u = (p_b - p_a) / |p_b - p_a|,

``s`` [N] > 0 pressing the hands toward each other. ``u`` is fixed in the
object (``p_b - p_a = r_a - r_b``), and ``G F_I = s (r_b - r_a) x u = 0``: the
squeeze lies in ``null(G)`` and does not move the object.

The derivatives ``F', F''`` are the exact time derivatives of this law (not
the paper's eqs 50-51, see docs/paper-notes.md): with ``A = G W^-1 G^T`` and ``A y = w``,

    A y^(n) = w^(n) - sum_{j=1..n} C(n, j) A^(j) y^(n-j),
    F^(n)  = W^-1 sum_j C(n, j) G^(j)T y^(n-j) + F_I^(n),

``A^(j) = sum_i C(j, i) G^(i) W^-1 G^(j-i)T``, and ``G^(j)`` from ``r_k^(j)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from daejnea.errors import ParameterError, ShapeError, check_array
from daejnea.geometry import skew
from daejnea.trajectory import _rotation_series, binomial_table

__all__ = [
    "object_wrench",
    "grasp_matrix",
    "grasp_matrix_derivatives",
    "squeeze_direction",
    "squeeze_force",
    "LoadDistribution",
]



def object_wrench(payload, oMc, Vs, gravity, order: int = 2) -> np.ndarray:
    """The wrench the hands must apply to the object and its derivatives, eq. (48): (order+1, 6).

    ``payload`` has ``mass`` [kg], ``inertia`` (3, 3) [kg m^2] about the centre of mass in object
    axes and ``com`` (3,) [m] in the object frame; ``oMc`` (4, 4) the object pose; ``Vs``
    (>= order+2, 6) ``V_o .. V_o^(order+1)`` (the object frame's origin, base axes); ``gravity``
    (3,) [m/s^2]. Row n is ``w^(n)`` (base axes, moment about the object frame's origin; see the
    module docstring).
    """
    if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or order < 0:
        raise ParameterError(f"order: expected an integer >= 0, got {order!r}")
    Vs = check_array("Vs", Vs, (None, 6))
    if Vs.shape[0] < order + 2:
        raise ShapeError(f"Vs: the wrench to order {order} needs V_c .. V_c^({order + 1}), "
                         f"{order + 2} rows; got {Vs.shape[0]}")
    oMc = check_array("oMc", oMc, (4, 4))
    g = check_array("gravity", gravity, (3,))
    Ic = check_array("payload.inertia", payload.inertia, (3, 3))
    com = check_array("payload.com", payload.com, (3,))
    return _wrench_kernel(float(payload.mass), Ic, com, np.ascontiguousarray(oMc[:3, :3]),
                          np.ascontiguousarray(Vs[:order + 2]), g, order, binomial_table(order + 1))


@njit(cache=True)
def _wrench_kernel(m, Ic, com, R, Vs, g, order, C):
    """Kernel of :func:`object_wrench`: f^(n) = m (p_o^(n+2) + rho^(n+2)) - m g delta_n0,
    w^(n) = [f^(n); h^(n+1) + sum_j C(n, j) rho^(j) x f^(n-j)], h = I_B omega, rho = R com."""
    N = order + 1  # need h .. h^(N), rho .. rho^(N+1)
    omegas = np.empty((N + 1, 3))
    for n in range(N + 1):
        for i in range(3):
            omegas[n, i] = Vs[n, 3 + i]
    Rs = _rotation_series(R, omegas, C)  # R .. R^(N+1)
    rho = np.empty((N + 2, 3))  # rho^(k) = R^(k) com
    for k in range(N + 2):
        for a in range(3):
            rho[k, a] = Rs[k, a, 0] * com[0] + Rs[k, a, 1] * com[1] + Rs[k, a, 2] * com[2]
    X = np.zeros((N + 1, 3, 3))  # X_j = R^(j) I_c
    for j in range(N + 1):
        for a in range(3):
            for b in range(3):
                acc = 0.0
                for c in range(3):
                    acc += Rs[j, a, c] * Ic[c, b]
                X[j, a, b] = acc
    IB = np.zeros((N + 1, 3, 3))  # I_B^(n) = sum_j C(n, j) R^(j) I_c R^(n-j)^T
    for n in range(N + 1):
        for j in range(n + 1):
            cnj = C[n, j]
            for a in range(3):
                for b in range(3):
                    acc = 0.0
                    for c in range(3):
                        acc += X[j, a, c] * Rs[n - j, b, c]
                    IB[n, a, b] += cnj * acc
    w = np.empty((order + 1, 6))
    for n in range(order + 1):
        for i in range(3):
            w[n, i] = m * Vs[n + 1, i] + m * rho[n + 2, i]  # m p_c^(n+2)
            h = 0.0  # h^(n+1) = sum_j C(n+1, j) I_B^(j) omega^(n+1-j)
            for j in range(n + 2):
                cj = C[n + 1, j]
                for c in range(3):
                    h += cj * IB[j, i, c] * omegas[n + 1 - j, c]
            w[n, 3 + i] = h  # eq. (48): I_B omega' + omega x I_B omega and its derivatives
    for i in range(3):
        w[0, i] -= m * g[i]  # eq. (48): - m g
    for n in range(order + 1):  # + sum_j C(n, j) rho^(j) x f^(n-j): the moment of f about p_o
        for j in range(n + 1):
            c = C[n, j]
            r0, r1, r2 = rho[j, 0], rho[j, 1], rho[j, 2]
            f0, f1, f2 = w[n - j, 0], w[n - j, 1], w[n - j, 2]
            w[n, 3] += c * (r1 * f2 - r2 * f1)
            w[n, 4] += c * (r2 * f0 - r0 * f2)
            w[n, 5] += c * (r0 * f1 - r1 * f0)
    return w


def grasp_matrix(r_a, r_b) -> np.ndarray:
    """``G = J_o^T = [J_o,a^T  J_o,b^T]`` (6, 12): ``G F`` is the wrench on the object at its origin.

    ``J_o,k^T = [[I, 0], [S(r_k)^T, I]]``: force ``f_k`` at the hand origin adds the
    moment ``-r_k x f_k`` about the object origin.
    """
    G = np.zeros((6, 12))
    for k, r in enumerate((r_a, r_b)):
        r = check_array("r", r, (3,))
        G[:, 6 * k:6 * k + 6] = np.eye(6)
        G[3:, 6 * k:6 * k + 3] = skew(r).T  # eq. (8) transposed
    return G


def grasp_matrix_derivatives(r_series) -> np.ndarray:
    """``G^(j)``, (K+1, 6, 12), from the lever-arm series ``r_series`` (2, K+1, 3)."""
    return _grasp_matrix_derivatives(check_array("r_series", r_series, (2, None, 3)))


def _grasp_matrix_derivatives(r_series) -> np.ndarray:
    return _grasp_series(np.ascontiguousarray(r_series, dtype=float))


def squeeze_direction(r_series) -> np.ndarray:
    """``u`` and derivatives (K+1, 3): the unit vector from hand a to hand b.

    ``u = (r_a - r_b) / |r_a - r_b|`` from the lever-arm series ``r_series`` (2, K+1, 3).
    """
    return _squeeze_direction(check_array("r_series", r_series, (2, None, 3)))


def _squeeze_direction(r_series) -> np.ndarray:
    d = r_series[0] - r_series[1]
    dist = float(np.linalg.norm(d[0]))
    if dist < 1e-9:
        raise ParameterError(f"the two hand origins coincide (distance {dist:.3g} m): the squeeze direction "
                             f"is undefined")
    return d / dist  # rigid in the object: |r_a - r_b| is constant


def squeeze_force(F, r_a, r_b) -> float:
    """The squeeze carried by ``F`` (12,): ``(f_a - f_b) . u / 2`` [N] (> 0 presses the hands together).

    For ``F = G^+ w + F_I`` with the Moore-Penrose inverse this is exactly ``s``.
    """
    F = check_array("F", F, (12,))
    u = squeeze_direction(np.array([[r_a], [r_b]], float))[0]
    return float(0.5 * (F[:3] - F[6:9]) @ u)


@dataclass(frozen=True, eq=False)
class LoadDistribution:
    """The load distribution law of eq. (49): ``F = G_W^+ w + s [u; 0; -u; 0]``.

    ``squeeze`` s [N] (default 0); ``weight`` W: None (identity, Moore-Penrose),
    a positive (12,) diagonal, or a symmetric positive-definite (12, 12) matrix;
    ``G_W^+`` minimises ``F^T W F`` subject to ``G F = w``.
    """

    squeeze: float = 0.0
    weight: np.ndarray | None = None

    def __post_init__(self):
        try:
            s = float(self.squeeze)
        except (TypeError, ValueError):
            raise ParameterError(f"squeeze: expected a number [N], got {self.squeeze!r}") from None
        if not math.isfinite(s):
            raise ParameterError(f"squeeze: must be finite [N], got {s}")
        object.__setattr__(self, "squeeze", s)
        if self.weight is None:
            object.__setattr__(self, "_Winv", None)
            return
        W = np.asarray(self.weight, float)
        if W.shape == (12,):
            W = check_array("weight", W, (12,))
            if np.any(W <= 0):
                raise ParameterError(f"weight: diagonal entries must be > 0, got {W.tolist()}")
            W = np.diag(W)
        else:
            W = check_array("weight", W, (12, 12))
            if np.abs(W - W.T).max() > 1e-12 * max(1.0, np.abs(W).max()):
                raise ParameterError("weight: a (12, 12) weight must be symmetric")
            if np.linalg.eigvalsh(W)[0] <= 0:
                raise ParameterError("weight: a (12, 12) weight must be positive definite")
        object.__setattr__(self, "weight", W)
        object.__setattr__(self, "_Winv", np.linalg.inv(W))

    def internal_force(self, r_series) -> np.ndarray:
        """``F_I^(n) = s [u^(n); 0; -u^(n); 0]`` (K+1, 12), eq. (49)."""
        return self._internal_force(check_array("r_series", r_series, (2, None, 3)))

    def _internal_force(self, r_series) -> np.ndarray:
        u = _squeeze_direction(r_series)
        FI = np.zeros((u.shape[0], 12))
        FI[:, :3] = self.squeeze * u
        FI[:, 6:9] = -self.squeeze * u
        return FI

    def forces(self, r_series, w_series) -> np.ndarray:
        """``F, F', ..`` (K+1, 12) = ``[F_a; F_b]`` from ``r_k^(j)`` (2, >= K+1, 3) and ``w^(n)`` (K+1, 6)."""
        w_series = check_array("w_series", w_series, (None, 6))
        K = w_series.shape[0] - 1
        r_series = check_array("r_series", r_series, (2, None, 3))
        if r_series.shape[1] < K + 1:
            raise ShapeError(f"r_series: need r .. r^({K}) ({K + 1} rows), got {r_series.shape[1]}")
        return self._forces(r_series[:, :K + 1], w_series)

    def _forces(self, r_series, w_series) -> np.ndarray:
        """:meth:`forces` without input validation (hot path, compiled)."""
        K = w_series.shape[0] - 1
        d = r_series[0, 0] - r_series[1, 0]
        dist = math.sqrt(d @ d)
        if dist < 1e-9:
            _squeeze_direction(r_series)  # raises the explanatory error
        Winv = _EYE12 if self._Winv is None else self._Winv
        return _forces_kernel(np.ascontiguousarray(r_series), np.ascontiguousarray(w_series), Winv,
                              self._Winv is None, self.squeeze, binomial_table(K))

    def _forces_from_motion(self, mass, Ic, com, oMc, Vs, r_obj, gravity, order=2) -> np.ndarray:
        """``F .. F^(order)`` straight from the object motion (hot path of the planner, compiled).

        Same as ``forces(lever arms, object_wrench(...))`` with ``r_k^(j) = R_c^(j) r_obj[k]``
        (``r_obj`` (2, 3): hand origin -> object origin in object axes).
        """
        d = r_obj[0] - r_obj[1]
        if math.sqrt(d @ d) < 1e-9:
            _squeeze_direction(r_obj[:, None, :])  # raises the explanatory error
        Winv = _EYE12 if self._Winv is None else self._Winv
        return _motion_forces_kernel(mass, Ic, com, oMc, Vs, gravity, r_obj, Winv, self._Winv is None,
                                     self.squeeze, order, binomial_table(order + 1))


_EYE12 = np.eye(12)


@njit(cache=True)
def _lever_arm_series(R, r_obj, omegas, C):
    """r_k^(j) = R_c^(j) r_k^c, (2, m+1, 3), base axes, from omega_c .. omega_c^(m-1) (m, 3)."""
    Rs = _rotation_series(R, omegas, C)  # R_c .. R_c^(m)
    r = np.empty((2, Rs.shape[0], 3))
    for k in range(2):
        for j in range(Rs.shape[0]):
            for a in range(3):
                r[k, j, a] = Rs[j, a, 0] * r_obj[k, 0] + Rs[j, a, 1] * r_obj[k, 1] + Rs[j, a, 2] * r_obj[k, 2]
    return r


@njit(cache=True)
def _grasp_series(r_series):
    """G^(j), (K+1, 6, 12), from the lever arms (2, K+1, 3) (eq. 8 transposed, differentiated).

    ``G^(j) = [[I, 0, I, 0], [S(r_a^(j))^T, I, S(r_b^(j))^T, I]]`` (identity blocks only for j = 0).
    """
    K1 = r_series.shape[1]
    G = np.zeros((K1, 6, 12))
    for j in range(K1):
        for k in range(2):
            r = r_series[k, j]
            c = 6 * k
            G[j, 3, c + 1] = r[2]  # S(r)^T = S(-r)
            G[j, 3, c + 2] = -r[1]
            G[j, 4, c + 0] = -r[2]
            G[j, 4, c + 2] = r[0]
            G[j, 5, c + 0] = r[1]
            G[j, 5, c + 1] = -r[0]
            if j == 0:
                for i in range(6):
                    G[0, i, c + i] = 1.0
    return G


@njit(cache=True)
def _packed_wrenches(heads, Fs):
    """(2, n+1, 6): the packed wrenches -F_k .. -F_k^(n-1) on the hands (the arms feel -F, eqs 52-54)."""
    n = Fs.shape[0]
    wf = np.empty((2, n + 1, 6))
    for e in range(2):
        wf[e, 0] = heads[e]
        for j in range(n):
            wf[e, 1 + j] = -Fs[j, 6 * e:6 * e + 6]
    return wf


@njit(cache=True)
def _forces_kernel(r_series, w_series, Winv, identity, squeeze, C):
    """F^(n), n = 0..K: y-series of (G W^-1 G^T) y = w and F = W^-1 G^T y + F_I (Leibniz rule)."""
    K = w_series.shape[0] - 1
    G = _grasp_series(r_series)  # G^(j)
    WG = np.zeros((K + 1, 12, 6))  # W^-1 G^(j)T
    for j in range(K + 1):
        for a in range(12):
            for b in range(6):
                if identity:
                    WG[j, a, b] = G[j, b, a]
                else:
                    acc = 0.0
                    for c in range(12):
                        acc += Winv[a, c] * G[j, b, c]
                    WG[j, a, b] = acc
    A = np.zeros((K + 1, 6, 6))  # A^(j) = sum_i C(j, i) G^(i) W^-1 G^(j-i)T
    for j in range(K + 1):
        for i in range(j + 1):
            cji = C[j, i]
            for a in range(6):
                for b in range(6):
                    acc = 0.0
                    for c in range(12):
                        acc += G[i, a, c] * WG[j - i, c, b]
                    A[j, a, b] += cji * acc
    L = np.zeros((6, 6))  # Cholesky of A^(0) (symmetric positive definite: G has full row rank)
    for a in range(6):
        for b in range(a + 1):
            acc = A[0, a, b]
            for c in range(b):
                acc -= L[a, c] * L[b, c]
            L[a, b] = np.sqrt(acc) if a == b else acc / L[b, b]
    ys = np.zeros((K + 1, 6))
    F = np.zeros((K + 1, 12))
    d0 = r_series[0, 0] - r_series[1, 0]
    dist = np.sqrt(d0[0] * d0[0] + d0[1] * d0[1] + d0[2] * d0[2])
    z = np.empty(6)
    for n in range(K + 1):
        rhs = w_series[n].copy()
        for j in range(1, n + 1):
            for a in range(6):
                acc = 0.0
                for b in range(6):
                    acc += A[j, a, b] * ys[n - j, b]
                rhs[a] -= C[n, j] * acc
        for a in range(6):  # A y^(n) = w^(n) - sum_j C(n, j) A^(j) y^(n-j): L z = rhs, L^T y = z
            acc = rhs[a]
            for c in range(a):
                acc -= L[a, c] * z[c]
            z[a] = acc / L[a, a]
        for a in range(5, -1, -1):
            acc = z[a]
            for c in range(a + 1, 6):
                acc -= L[c, a] * ys[n, c]
            ys[n, a] = acc / L[a, a]
        for j in range(n + 1):  # eq. (49) and its exact derivatives
            cnj = C[n, j]
            for a in range(12):
                acc = 0.0
                for b in range(6):
                    acc += WG[j, a, b] * ys[n - j, b]
                F[n, a] += cnj * acc
        for i in range(3):  # F_I^(n) = s [u^(n); 0; -u^(n); 0], u = (r_a - r_b) / |r_a - r_b|
            u = (r_series[0, n, i] - r_series[1, n, i]) / dist
            F[n, i] += squeeze * u
            F[n, 6 + i] -= squeeze * u
    return F


@njit(cache=True)
def _motion_forces_kernel(m, Ic, com, oMc, Vs, g, r_obj, Winv, identity, squeeze, order, C):
    """Object motion -> F .. F^(order): lever arms, eq. (48) and eq. (49) in one compiled call."""
    R = np.empty((3, 3))
    for a in range(3):
        for b in range(3):
            R[a, b] = oMc[a, b]
    omegas = np.empty((order, 3))
    for n in range(order):
        for i in range(3):
            omegas[n, i] = Vs[n, 3 + i]
    r = _lever_arm_series(R, r_obj, omegas, C)  # r_k .. r_k^(order)
    w = _wrench_kernel(m, Ic, com, R, Vs, g, order, C)
    return _forces_kernel(r, w, Winv, identity, squeeze, C)
