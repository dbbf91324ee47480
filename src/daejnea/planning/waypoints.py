"""Rest-to-rest object motions through waypoints, with exact derivatives (:class:`WaypointTrajectory`).

The pose of the object frame in the base frame and its velocity stack follow the conventions of
:mod:`daejnea.planning.trajectory` (``Vs[k] = d^k/dt^k [p_c'; omega_c]``, base axes).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from daejnea.core.checks import check_array
from daejnea.core.errors import ParameterError
from daejnea.core.geometry import rotation_quaternions, rpy_matrix
from daejnea.planning.trajectory import ObjectTrajectory

__all__ = ["WaypointTrajectory", "binomial_table"]


@functools.cache
def binomial_table(n: int) -> np.ndarray:
    """C[i, j] = binomial(i, j) for 0 <= j <= i <= n (zero above the diagonal); read-only, cached."""
    C = np.zeros((n + 1, n + 1))
    for i in range(n + 1):
        for j in range(i + 1):
            C[i, j] = math.comb(i, j)
    C.setflags(write=False)
    return C


_REST = [(nu, np.zeros(7)) for nu in (1, 2, 3, 4)]  # velocity .. snap zero at a piece's ends


def _quat_product(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton products ``a b`` of quaternions (w, x, y, z) along the last axis (broadcast).

    The factors are Taylor coefficients of a quaternion, not unit quaternions, which scipy's
    ``Rotation`` (it normalises) and ``pinocchio.Quaternion`` (one at a time) do not multiply."""
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack((aw * bw - ax * bx - ay * by - az * bz,
                     aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw), axis=-1)


def _unit_quaternion_series(P: np.ndarray) -> np.ndarray:
    """Taylor coefficients (T, n, 4) of ``p / |p|`` from those of ``p`` (T, n, 4) (``P[:, k] = p^(k) / k!``).

    ``g = s^(-1/2)``, ``s = p . p``: ``g_k = (1 / (k s_0)) sum_{j=1..k} (j/2 - k) s_j g_{k-j}``
    (the power rule for Taylor coefficients), then ``q = p g`` (Cauchy products).
    """
    n = P.shape[1]
    S = np.stack([sum(np.einsum("ti,ti->t", P[:, j], P[:, k - j]) for j in range(k + 1)) for k in range(n)], axis=1)
    G = np.empty(S.shape)
    G[:, 0] = S[:, 0] ** -0.5
    for k in range(1, n):
        G[:, k] = sum((0.5 * j - k) * S[:, j] * G[:, k - j] for j in range(1, k + 1)) / (k * S[:, 0])
    return np.stack([sum(P[:, j] * G[:, k - j, None] for j in range(k + 1)) for k in range(n)], axis=1)


@dataclass(frozen=True, eq=False)
class WaypointTrajectory(ObjectTrajectory):
    """A rest-to-rest motion of the object through waypoints, snap-continuous, with exact derivatives.

    The object starts at ``initial_pose`` at rest at ``t = 0``. Waypoint ``i`` is reached at
    ``times[i]`` [s] (strictly increasing, > 0) with the displacement ``xyz[i]`` [m] and the rotation
    ``rpy[i]`` [rad] relative to the initial pose, in base axes:
    ``p(t_i) = p(0) + xyz_i``, ``R(t_i) = R_rpy(rpy_i) R(0)`` (``R_rpy = Rz Ry Rx``, URDF's order).
    After the last waypoint the object stays there at rest. A waypoint with ``stops[i]`` is
    reached at rest too; the others are passed through.

    Between rests, position and orientation follow one interpolating B-spline of degree 9 in the
    displacement and in the quaternion (unnormalised, sign-aligned from waypoint to waypoint), with
    velocity, acceleration, jerk and snap zero at both ends: the spline of least integrated squared
    fifth derivative through the waypoints. The orientation is its normalised quaternion, so it is
    as smooth as the spline (C8 between rests, C4 at a rest). ``omega`` and its derivatives are
    exact: ``omega = 2 vec(q' q*)`` on the Taylor coefficients of ``q = p / |p|``.
    """

    times: np.ndarray = field(default_factory=lambda: np.array([1.0]))
    """(n,) [s] times of the waypoints."""
    xyz: np.ndarray = field(default_factory=lambda: np.zeros((1, 3)))
    """(n, 3) [m] displacements from the initial position, base axes."""
    rpy: np.ndarray = field(default_factory=lambda: np.zeros((1, 3)))
    """(n, 3) [rad] rotations from the initial orientation, base axes."""
    stops: np.ndarray | None = None
    """(n,) bool: the object comes to rest at this waypoint (the last always does)."""
    # the spline, set in __post_init__: its breaks, the intervals' centres, the coefficients and the
    # [displacement, quaternion] at each break
    _breaks: np.ndarray = field(init=False, repr=False, compare=False)
    _centres: np.ndarray = field(init=False, repr=False, compare=False)
    _coefs: np.ndarray = field(init=False, repr=False, compare=False)
    _values: np.ndarray = field(init=False, repr=False, compare=False)

    max_order: ClassVar[int] = 6

    def __post_init__(self):
        from scipy.interpolate import make_interp_spline

        super().__post_init__()
        times = check_array("times", self.times, (None,))
        n = times.size
        if n == 0:
            raise ParameterError("times: need at least one waypoint")
        if times[0] <= 0.0:
            raise ParameterError(f"waypoint 1: time {times[0]:g} s must be > 0 (the object starts at rest at t = 0)")
        bad = np.flatnonzero(np.diff(times) <= 0.0)
        if bad.size:
            i = int(bad[0])
            raise ParameterError(f"waypoint {i + 2}: time {times[i + 1]:g} s is not after waypoint {i + 1}'s "
                                 f"{times[i]:g} s; waypoint times must increase")
        xyz = check_array("xyz", self.xyz, (n, 3))
        rpy = check_array("rpy", self.rpy, (n, 3))
        stops = np.zeros(n, bool) if self.stops is None else np.asarray(self.stops, bool).reshape(n).copy()
        stops[-1] = True
        for name, value in (("times", times), ("xyz", xyz), ("rpy", rpy), ("stops", stops)):
            value.setflags(write=False)
            object.__setattr__(self, name, value)
        # quaternions of the relative rotations, each on the side of the previous one
        quats = rotation_quaternions(np.array([np.eye(3)] + [rpy_matrix(r) for r in rpy]), continuous=True)
        values = np.hstack((np.vstack((np.zeros(3), xyz)), quats))  # (n + 1, 7)
        knots = np.concatenate(([0.0], times))
        breaks, centres, coefs, start = [0.0], [], [], 0
        for i in np.flatnonzero(stops) + 1:  # pieces between rests: knots[start .. i]
            spline = make_interp_spline(knots[start:i + 1], values[start:i + 1], k=9, bc_type=(_REST, _REST))
            ends = np.unique(spline.t[(spline.t >= knots[start]) & (spline.t <= knots[i])])
            mids = 0.5 * (ends[:-1] + ends[1:])
            fact = np.array([math.factorial(k) for k in range(10)], float)
            # Taylor coefficients of each polynomial piece about its midpoint: (intervals, 10, 7)
            coefs.append(np.stack([spline(mids, nu) for nu in range(10)], axis=1) / fact[None, :, None])
            breaks += list(ends[1:])
            centres += list(mids)
            norms = np.linalg.norm(spline(np.linspace(knots[start], knots[i], 64 * (i - start) + 1))[:, 3:], axis=1)
            if norms.min() < 0.5:
                raise ParameterError(
                    f"waypoints {start} to {i}: the orientation turns too far between waypoints for the quaternion "
                    f"spline (its norm falls to {norms.min():.2f}); add waypoints in between")
            start = i
        object.__setattr__(self, "_breaks", np.array(breaks))
        object.__setattr__(self, "_centres", np.array(centres))
        object.__setattr__(self, "_coefs", np.concatenate(coefs))
        object.__setattr__(self, "_values", values)

    @property
    def duration(self) -> float:
        """Time of the last waypoint [s]: the object is at rest from then on."""
        return float(self.times[-1])

    def heading_to(self, t: float) -> int:
        """Index (0-based) of the waypoint the object moves toward at time ``t`` (the last after it)."""
        return min(int(np.searchsorted(self.times, t, side="left")), self.times.size - 1)

    def _taylor(self, times: np.ndarray, n: int) -> np.ndarray:
        """Taylor coefficients ``P[:, m] = d^m y / dt^m / m!`` (T, n, 7) of the spline [displacement, quaternion]."""
        b = self._breaks
        i = np.clip(np.searchsorted(b, times, side="right") - 1, 0, len(b) - 2)
        a = self._coefs[i]  # (T, 10, 7): y = sum_k a_k x^k, x = t - (the interval's centre)
        x = times - self._centres[i]
        deg = a.shape[1] - 1
        C = binomial_table(deg)
        powers = x[:, None] ** np.arange(deg + 1)[None, :]
        out = np.zeros((times.size, n, 7))
        for m in range(min(n, deg + 1)):  # P_m = sum_{k >= m} C(k, m) a_k x^(k - m)
            out[:, m] = np.einsum("tk,tkc->tc", C[m:, m] * powers[:, :deg + 1 - m], a[:, m:])
        before, after = times <= b[0], times >= b[-1]  # at rest at the start, after the last waypoint
        out[before | after] = 0.0
        out[before, 0] = self._values[0]
        out[after, 0] = self._values[-1]
        return out

    def _sample(self, t, order):
        M, Vs = self._sample_many(np.array([t]), order)
        return M[0], Vs[0]

    def _sample_many(self, times, order):
        from scipy.spatial.transform import Rotation

        n_d = order + 2  # y .. y^(order+1)
        P = self._taylor(times, n_d)
        fact = np.array([math.factorial(k) for k in range(n_d)], float)
        Q = _unit_quaternion_series(P[:, :, 3:])  # Taylor coefficients of q
        M = np.repeat(self.initial_pose[None], times.size, axis=0)
        M[:, :3, 3] += P[:, 0, :3]
        R = Rotation.from_quat(np.roll(Q[:, 0], -1, axis=-1)).as_matrix()  # Q is (w, x, y, z)
        M[:, :3, :3] = R @ self.initial_pose[:3, :3]
        Vs = np.empty((times.size, order + 1, 6))
        Vs[:, :, :3] = P[:, 1:, :3] * fact[None, 1:, None]
        # omega = 2 vec(q' q*): omega^(k) = k! 2 vec(sum_j (j+1) Q_{j+1} Q*_{k-j}) (Cauchy product)
        dQ = Q[:, 1:] * np.arange(1, n_d)[None, :, None]
        conj = Q[:, :-1] * np.array([1.0, -1.0, -1.0, -1.0])
        for k in range(order + 1):
            Vs[:, k, 3:] = 2.0 * fact[k] * sum(_quat_product(dQ[:, j], conj[:, k - j])[:, 1:] for j in range(k + 1))
        return M, Vs
