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
from dataclasses import dataclass, field

import numpy as np

from daejnea import _kernels as kn
from daejnea.core.checks import check_array
from daejnea.core.errors import NumericalError, ParameterError, ShapeError

__all__ = [
    "object_wrench",
    "grasp_matrix_derivatives",
    "LoadDistribution",
]

#: The load distribution's failure: the Cholesky factorization of G W^-1 G^T (eq. 49) did not succeed.
_UNSOLVABLE = ("the load distribution met a matrix G W^-1 G^T that is not positive definite (the weight W is "
               "too ill-conditioned for its inverse to be computed)")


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
    w = np.empty((order + 1, 6))
    kn.wrench(float(payload.mass), Ic, com, g, np.ascontiguousarray(oMc[:3, :3]), np.ascontiguousarray(Vs[:order + 2]),
              w)  # payload.hpp: wrench
    return w


def grasp_matrix_derivatives(r_series) -> np.ndarray:
    """``G^(j)``, (K+1, 6, 12), from the lever-arm series ``r_series`` (2, K+1, 3)."""
    return _grasp_matrix_derivatives(check_array("r_series", r_series, (2, None, 3)))


def _grasp_matrix_derivatives(r_series) -> np.ndarray:
    G = np.empty((r_series.shape[1], 6, 12))
    kn.grasp_series(np.ascontiguousarray(r_series, dtype=float), G)  # payload.hpp: grasp_series
    return G


def _squeeze_direction(r_series) -> np.ndarray:
    d = r_series[0] - r_series[1]
    dist = float(np.linalg.norm(d[0]))
    if dist < 1e-9:
        raise ParameterError(f"the two hand origins coincide (distance {dist:.3g} m): the squeeze direction "
                             f"is undefined")
    return d / dist  # rigid in the object: |r_a - r_b| is constant


@dataclass(frozen=True, eq=False)
class LoadDistribution:
    """The load distribution law of eq. (49): ``F = G_W^+ w + s [u; 0; -u; 0]``.

    ``squeeze`` s [N] (default 0); ``weight`` W: None (identity, Moore-Penrose),
    a positive (12,) diagonal, or a symmetric positive-definite (12, 12) matrix;
    ``G_W^+`` minimises ``F^T W F`` subject to ``G F = w``.
    """

    squeeze: float = 0.0
    weight: np.ndarray | None = None
    _Winv: np.ndarray | None = field(init=False, repr=False, compare=False)  # set in __post_init__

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
        F = np.empty((K + 1, 12))
        if not kn.forces(np.ascontiguousarray(r_series), np.ascontiguousarray(w_series), self._Winv,
                         self.squeeze, F):  # payload.hpp: forces
            raise NumericalError(_UNSOLVABLE)
        return F

    @property
    def weight_inverse(self) -> np.ndarray | None:
        """``W^-1`` (12, 12) of the weighted pseudo-inverse, None for the identity weight."""
        return self._Winv

    def forces_from_motion(self, mass: float, Ic, com, oMc, Vs, r_obj, gravity, order: int = 2) -> np.ndarray:
        """``F .. F^(order)`` (order+1, 12) straight from the object motion (the planner's hot path,
        compiled; the arrays are taken as they are: float64, C-contiguous).

        Same as ``forces(lever arms, object_wrench(...))`` with ``r_k^(j) = R_c^(j) r_obj[k]``:
        ``mass`` [kg], ``Ic`` (3, 3) [kg m^2] about the com, ``com`` (3,) [m] object frame, ``oMc`` (4, 4),
        ``Vs`` V_c .. V_c^(order+1) (order+2, 6), ``r_obj`` (2, 3): hand origin -> object origin in object
        axes, ``gravity`` (3,) [m/s^2].
        """
        d = r_obj[0] - r_obj[1]
        if math.sqrt(d @ d) < 1e-9:
            _squeeze_direction(r_obj[:, None, :])  # raises the explanatory error
        F = np.empty((order + 1, 12))
        if not kn.motion_forces(mass, Ic, com, gravity, oMc, Vs, r_obj, self._Winv, self.squeeze,
                                F):  # payload.hpp: motion_forces
            raise NumericalError(_UNSOLVABLE)
        return F
