"""The controllers' gains, pure NumPy: Hurwitz polynomials from poles, their check, and the gains of
feedback linearization (eq. 56, :class:`FLGains`) and of computed torque (:class:`PDGains`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from daejnea.core.errors import GainError

__all__ = ["hurwitz_coefficients", "check_hurwitz", "FLGains", "PDGains"]


def hurwitz_coefficients(poles) -> np.ndarray:
    """Coefficients ``[c_0, .., c_{n-1}]`` of ``prod (s - p_i) = s^n + c_{n-1} s^{n-1} + .. + c_0``.

    ``poles``: n values, complex ones in conjugate pairs, all with negative real part
    [1/s]. Raises :class:`GainError` otherwise.
    """
    p = np.atleast_1d(np.asarray(poles, complex))
    if p.ndim != 1 or p.size == 0 or not np.all(np.isfinite(p)):
        raise GainError(f"poles: expected a non-empty list of finite numbers, got {poles!r}")
    if np.any(p.real >= 0):
        bad = p[p.real >= 0]
        raise GainError(f"poles {bad.tolist()} are not in the open left half-plane: the error dynamics "
                        f"would not be stable (every pole needs a negative real part)")
    c = np.poly(p)  # leading 1
    if np.abs(c.imag).max() > 1e-9 * np.abs(c).max():
        raise GainError(f"poles {p.tolist()}: complex poles must come in conjugate pairs")
    return c.real[::-1][:-1].copy()


def check_hurwitz(coefficients, what: str = "gains") -> None:
    """Raise :class:`GainError` unless ``s^n + c_{n-1} s^{n-1} + .. + c_0`` is Hurwitz.

    ``coefficients``: ``(n,)`` or ``(n, nv)`` (one polynomial per joint), ``[c_0 .. c_{n-1}]``.
    """
    c = np.asarray(coefficients, float)
    if c.ndim == 1:
        c = c[:, None]
    if not np.all(np.isfinite(c)):
        raise GainError(f"{what}: non-finite gain")
    for j in range(c.shape[1]):
        roots = np.roots(np.concatenate(([1.0], c[::-1, j])))
        if np.any(roots.real >= 0):
            raise GainError(
                f"{what} of joint {j}: s^{c.shape[0]} + " + " + ".join(
                    f"{c[k, j]:g} s^{k}" for k in range(c.shape[0] - 1, -1, -1))
                + f" is not Hurwitz (roots {np.round(roots, 4).tolist()}); every root needs a negative "
                  f"real part")


@dataclass(frozen=True)
class FLGains:
    """Gains of eq. (56): ``K0 .. K3`` (nv,) [1/s^4 .. 1/s], every quartic Hurwitz.

    ``force`` (k0, k1) [1/s^2, 1/s]: the internal-force tracking law of step 3.
    """

    K0: np.ndarray
    K1: np.ndarray
    K2: np.ndarray
    K3: np.ndarray
    force: tuple[float, float]

    def __post_init__(self):
        check_hurwitz(np.array([self.K0, self.K1, self.K2, self.K3]), "feedback-linearization gains")
        check_hurwitz(np.array(self.force), "internal-force gains")

    @classmethod
    def from_poles(cls, poles, nv: int, force_poles=None) -> FLGains:
        """The same quartic ``prod (s - p_i)`` for every joint (``poles``: 4 values [1/s])."""
        c = hurwitz_coefficients(poles)
        if c.size != 4:
            raise GainError(f"feedback linearization needs 4 poles per joint, got {c.size}")
        fp = [np.real(poles[0])] * 2 if force_poles is None else force_poles
        f = hurwitz_coefficients(fp)
        if f.size != 2:
            raise GainError(f"the internal-force law needs 2 poles, got {f.size}")
        K0, K1, K2, K3 = (np.full(nv, ck) for ck in c)
        return cls(K0, K1, K2, K3, force=(float(f[0]), float(f[1])))


@dataclass(frozen=True)
class PDGains:
    """Computed-torque gains: ``Kp`` [1/s^2], ``Kd`` [1/s] (nv,), every ``s^2 + Kd s + Kp`` Hurwitz."""

    Kp: np.ndarray
    Kd: np.ndarray

    def __post_init__(self):
        check_hurwitz(np.array([self.Kp, self.Kd]), "computed-torque gains")

    @classmethod
    def from_poles(cls, poles, nv: int) -> PDGains:
        c = hurwitz_coefficients(poles)
        if c.size != 2:
            raise GainError(f"computed torque needs 2 poles per joint, got {c.size}")
        return cls(np.full(nv, c[0]), np.full(nv, c[1]))
