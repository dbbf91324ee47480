"""The discrete-time algebraic Riccati equation of an LQR design, solved by structure-preserving doubling.

For ``x_{k+1} = A x_k + B u_k`` and the cost ``sum x^T Q x + u^T R u``, the stabilizing solution ``P`` of

    P = A^T P A - A^T P B (R + B^T P B)^-1 B^T P A + Q

is the limit of the structure-preserving doubling iteration (SDA; T.-M. Huang, R.-C. Li and W.-W. Lin,
*Structure-Preserving Doubling Algorithms for Nonlinear Matrix Equations*, SIAM, 2018):

    A_0 = A,  G_0 = B R^-1 B^T,  H_0 = Q,  W_k = I + G_k H_k,
    A_{k+1} = A_k W_k^-1 A_k,
    G_{k+1} = G_k + A_k W_k^-1 G_k A_k^T,
    H_{k+1} = H_k + A_k^T H_k W_k^-1 A_k   ->  P,

which converges quadratically (the error after k steps is of the order of rho^(2^k), rho the spectral radius of
the closed loop ``A - B K``). Each step is one LU factorization of ``W_k`` (n, n) and a few products, where the
generalized Schur (QZ) decomposition of scipy's :func:`scipy.linalg.solve_discrete_are` factors a
(2n + m)-square pencil: on the robust controller's design (n = 52, m = 14 on the PR2) it is several times
cheaper, with the same solution to round-off. :func:`solve_dare` checks the equation's residual and otherwise
falls back to scipy's solver, which also names what fails.
"""

from __future__ import annotations

import logging
import math

import numpy as np

__all__ = ["solve_dare"]

log = logging.getLogger(__name__)

#: The doubling steps allowed: rho^(2^60) is below any double for rho < 1 - 1e-16.
MAX_STEPS = 60
#: The relative change of ``H_k`` (Frobenius norm) below which the iteration has converged.
STEP_TOL = 1e-15
#: The relative residual of the equation (Frobenius norms, against ``|Q| + |A^T P A| + |P|``) the solution must
#: reach, else scipy's solver is used.
RESIDUAL_TOL = 1e-12


def riccati_residual(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray, P: np.ndarray) -> float:
    """The relative residual of ``P`` in the discrete Riccati equation (module doc), Frobenius norms against
    ``|Q| + |A^T P A| + |P|``."""
    PA, PB = P @ A, P @ B
    AtPA = A.T @ PA
    res = AtPA - A.T @ PB @ np.linalg.solve(R + B.T @ PB, PB.T @ A) + Q - P
    return float(np.linalg.norm(res) / (np.linalg.norm(Q) + np.linalg.norm(AtPA) + np.linalg.norm(P)))


def _doubling(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray) -> np.ndarray | None:
    """``P`` by the doubling iteration (module doc), or None if it does not converge or meets a non-finite value."""
    n = A.shape[0]
    Ak = A.copy()
    Gk = B @ np.linalg.solve(R, B.T)
    Gk = 0.5 * (Gk + Gk.T)
    Hk = 0.5 * (Q + Q.T)
    eye = np.eye(n)
    for _ in range(MAX_STEPS):
        Z = np.linalg.solve(eye + Gk @ Hk, np.hstack([Ak, Gk]))  # W^-1 [A_k, G_k]
        Z_A, Z_G = Z[:, :n], Z[:, n:]
        H_next = Hk + Ak.T @ (Hk @ Z_A)
        G_next = Gk + Ak @ Z_G @ Ak.T
        Ak = Ak @ Z_A
        H_next = 0.5 * (H_next + H_next.T)
        Gk = 0.5 * (G_next + G_next.T)
        change = np.linalg.norm(H_next - Hk)
        Hk = H_next
        if not math.isfinite(change):
            return None
        if change <= STEP_TOL * np.linalg.norm(Hk):
            return Hk
    return None


def solve_dare(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray) -> np.ndarray:
    """The stabilizing solution ``P`` (n, n) of the discrete algebraic Riccati equation (module doc) for ``A``
    (n, n), ``B`` (n, m), ``Q`` (n, n) symmetric positive semi-definite and ``R`` (m, m) symmetric positive
    definite: by doubling, checked by its residual (:data:`RESIDUAL_TOL`); where doubling does not reach it,
    :func:`scipy.linalg.solve_discrete_are` (which raises ``LinAlgError`` or ``ValueError`` when there is no
    stabilizing solution)."""
    A, B, Q, R = (np.asarray(M, float) for M in (A, B, Q, R))
    with np.errstate(all="ignore"):  # a diverging iteration (no stabilizing solution) overflows: checked below
        try:
            P = _doubling(A, B, Q, R)
            residual = math.nan if P is None else riccati_residual(A, B, Q, R, P)
        except np.linalg.LinAlgError:  # a singular W_k or R + B^T P B: no doubling from here
            P, residual = None, math.nan
    if P is not None:
        if residual <= RESIDUAL_TOL:  # (False for NaN)
            return P
        log.debug("solve_dare: doubling left a relative residual of %.3g; solving by QZ", residual)
    from scipy.linalg import solve_discrete_are

    return solve_discrete_are(A, B, Q, R)
