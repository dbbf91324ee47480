"""Desired object trajectories with exact high-order derivatives (Section V.B).

An object trajectory gives, at any time ``t`` [s], the pose of the object frame
in the base frame (``oMc``, a 4x4 homogeneous matrix) and the stack of its
spatial velocity and derivatives

    Vs[k] = d^k/dt^k V_c,   V_c = [p_c'; omega_c]   (linear then angular),

both in base-frame axes, ``p_c`` the object frame origin [m], ``omega_c`` its
angular velocity [rad/s]. These are the inputs of the high-order inverse
kinematics (eqs 10-13: ``V_c .. V_c'''``) and of the object dynamics (eq 48).

Every trajectory here is a closed form, so the derivatives are exact at any
order the class supports: translation by scalar profiles along fixed base
axes, rotation by a scalar angle about a fixed base-frame axis ``a``:

    R_c(t) = Exp(a theta(t)) R_c(0),   omega_c = a theta',   omega_c^(k) = a theta^(k+1).

The module also holds :func:`rotation_derivatives`, the derivatives of a
rotation matrix carried by an angular velocity (used for body-fixed vectors
such as the grasp lever arms ``r_k`` and for ``I_B = R_c I_c R_c^T``).
"""

from __future__ import annotations

import abc
import functools
import math
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from daejnea import _kernels as kn
from daejnea.checks import check_array, check_positive
from daejnea.errors import ParameterError, ShapeError
from daejnea.geometry import as_homogeneous, skew

__all__ = [
    "ObjectTrajectory",
    "PaperTrajectory",
    "SinusoidalTrajectory",
    "PolynomialTrajectory",
    "WaypointTrajectory",
    "rotation_derivatives",
    "rotation_quaternions",
    "binomial_table",
]


# --------------------------------------------------------------------------- helpers

def _rodrigues(axis: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """Exp(S(axis) angle) (T, 3, 3) for a unit ``axis`` and angles (T,).

    Rodrigues' formula about one axis, vectorised: ``pinocchio.exp3`` goes one sample at a time,
    and scipy's ``Rotation.from_rotvec`` is slower for one sample and would import
    ``scipy.spatial`` (0.3 to 0.7 s) into the first plan of every fixed-axis trajectory."""
    K = skew(axis)
    s, c = np.sin(angles)[:, None, None], np.cos(angles)[:, None, None]
    return np.eye(3) + s * K + (1.0 - c) * (K @ K)


def rotation_quaternions(R, *, scalar_first: bool = True, continuous: bool = False) -> np.ndarray:
    """Unit quaternions of rotation matrices: ``R`` (3, 3) -> (4,), or (n, 3, 3) -> (n, 4).

    Order ``(w, x, y, z)`` with ``scalar_first`` (MuJoCo's), else ``(x, y, z, w)`` (Eigen's
    ``coeffs()``, three.js's). The conversion is Pinocchio's (Eigen's ``Quaternion(R)``, Shepperd's
    method), with its sign: ``w > 0`` when ``trace(R) > 0``, else the largest of ``x, y, z`` is
    positive. ``continuous``: along the n matrices, ``q_k`` is replaced by ``-q_k`` wherever it
    would point away from the (replaced) ``q_(k-1)``, so the quaternions of a smooth motion vary
    smoothly. (scipy's ``Rotation.from_matrix`` is vectorised but costs ``scipy.spatial``'s import,
    0.3 to 0.7 s, where the caller has not paid it; Pinocchio's takes 5 us a matrix.)
    """
    import pinocchio as pin

    R = check_array("R", R, (3, 3) if np.ndim(R) == 2 else (None, 3, 3))
    if R.ndim == 2:
        q = pin.Quaternion(R).coeffs().copy()  # (x, y, z, w)
    else:
        q = np.array([pin.Quaternion(Rk).coeffs() for Rk in R]).reshape(-1, 4)
        if continuous and q.shape[0] > 1:
            turned = np.einsum("ti,ti->t", q[1:], q[:-1]) < 0.0
            q[1:] *= np.where(np.cumsum(turned) % 2 == 1, -1.0, 1.0)[:, None]
    return np.roll(q, 1, axis=-1) if scalar_first else q


@functools.cache
def binomial_table(n: int) -> np.ndarray:
    """C[i, j] = binomial(i, j) for 0 <= j <= i <= n (zero above the diagonal); read-only, cached."""
    C = np.zeros((n + 1, n + 1))
    for i in range(n + 1):
        for j in range(i + 1):
            C[i, j] = math.comb(i, j)
    C.setflags(write=False)
    return C


def rotation_derivatives(R, omegas) -> np.ndarray:
    """Derivatives of a rotation matrix moved by the angular velocity ``omega`` (base axes).

    ``R`` (3, 3) is R(t), ``omegas`` (K, 3) the stack omega..omega^(K-1). With
    ``R' = S(omega) R`` the Leibniz rule gives

        R^(n+1) = sum_j C(n, j) S(omega^(j)) R^(n-j),

    returned as ``Rs`` (K+1, 3, 3), ``Rs[n] = R^(n)``. A vector fixed in the
    body, ``v(t) = R(t) v_b``, has ``v^(n) = Rs[n] @ v_b``.
    """
    return _rotation_derivatives(check_array("R", R, (3, 3)), check_array("omegas", omegas, (None, 3)))


def _rotation_derivatives(R: np.ndarray, omegas: np.ndarray) -> np.ndarray:
    """:func:`rotation_derivatives` without input validation (hot path, compiled: payload.hpp)."""
    Rs = np.empty((omegas.shape[0] + 1, 3, 3))
    kn.rotation_series(np.ascontiguousarray(R, dtype=float), np.ascontiguousarray(omegas, dtype=float), Rs)
    return Rs


def _check_time(t) -> float:
    try:
        tf = float(t)
    except (TypeError, ValueError):
        raise ShapeError(f"t: expected a real scalar time [s], got {t!r}") from None
    if not math.isfinite(tf):
        raise ShapeError(f"t: time must be finite, got {tf}")
    return tf


def _scalar(name: str, value, unit: str) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{name}: expected a real number [{unit}], got {value!r}") from None
    if not math.isfinite(x):
        raise ParameterError(f"{name}: must be finite [{unit}], got {x}")
    return x


def _unit(name: str, v) -> np.ndarray:
    v = check_array(name, v, (3,))
    n = float(np.linalg.norm(v))
    if n < 1e-12:
        raise ParameterError(f"{name}: must be a non-zero 3-vector, got {v.tolist()}")
    return v / n


def _sin_derivatives(amplitude, omega, phase, times, n_max) -> np.ndarray:
    """d^k/dt^k [A sin(omega t + phase)] at times (T,), k = 0..n_max: (T, n_max + 1, *shape(A)).

    ``amplitude`` and ``omega`` broadcast together (scalars or per-axis arrays)."""
    A = np.asarray(amplitude, float)
    tail = (1,) * max(A.ndim, np.ndim(omega))
    k = np.arange(n_max + 1).reshape((1, -1) + tail)
    t = np.asarray(times, float).reshape((-1, 1) + tail)
    return A * np.asarray(omega, float) ** k * np.sin(omega * t + phase + k * (np.pi / 2.0))


# --------------------------------------------------------------------------- protocol

@dataclass(frozen=True, eq=False)
class ObjectTrajectory(abc.ABC):
    """A desired motion of the object frame with exact time derivatives.

    Subclasses are frozen dataclasses that implement :meth:`_sample`.
    :meth:`sample` returns ``(oMc, Vs)``: the 4x4 pose of the object frame in
    the base frame and ``Vs`` (order+1, 6), ``Vs[k] = V_c^(k)``,
    ``V_c = [p_c'; omega_c]`` in base axes [m/s, rad/s].
    """

    initial_pose: np.ndarray
    """Object frame in the base frame at t = 0 (4x4), ``oMc(0)``."""

    max_order: ClassVar[int] = 6
    """Highest derivative order of ``V_c`` that :meth:`sample` can return."""

    def __post_init__(self):
        object.__setattr__(self, "initial_pose", as_homogeneous("initial_pose", self.initial_pose))

    @abc.abstractmethod
    def _sample(self, t: float, order: int) -> tuple[np.ndarray, np.ndarray]:
        """``(oMc (4, 4), Vs (order+1, 6))`` at a checked time ``t`` and order."""

    def sample(self, t, order: int = 3) -> tuple[np.ndarray, np.ndarray]:
        """Pose and velocity derivatives at time ``t`` [s].

        Returns ``oMc`` (4, 4) and ``Vs`` (order+1, 6) with ``Vs[k] = d^k V_c / dt^k``,
        ``V_c = [p_c'; omega_c]``, base axes. ``order`` defaults to 3
        (``V_c .. V_c'''``, what eqs 10-13 need).
        """
        return self._sample(_check_time(t), self._check_order(order))

    def sample_many(self, times, order: int = 3) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`sample` over a time grid: poses (T, 4, 4), Vs (T, order+1, 6)."""
        return self._sample_many(check_array("times", times, (None,)), self._check_order(order))

    def _sample_many(self, times: np.ndarray, order: int) -> tuple[np.ndarray, np.ndarray]:
        poses = np.empty((times.size, 4, 4))
        Vs = np.empty((times.size, order + 1, 6))
        for i, t in enumerate(times):
            poses[i], Vs[i] = self._sample(float(t), order)
        return poses, Vs

    def pose(self, t) -> np.ndarray:
        """The object pose ``oMc(t)`` (4, 4)."""
        return self.sample(t, 0)[0]

    def _check_order(self, order) -> int:
        if isinstance(order, bool) or not isinstance(order, (int, np.integer)):
            raise ParameterError(f"order: expected an integer, got {order!r}")
        if not 0 <= order <= self.max_order:
            raise ParameterError(
                f"order: {type(self).__name__} gives V_c derivatives of order 0..{self.max_order}, "
                f"got {order}")
        return int(order)


@dataclass(frozen=True, eq=False)
class _FixedAxisTrajectory(ObjectTrajectory):
    """Translation by profiles along the base axes, rotation by an angle about a fixed base axis."""

    @abc.abstractmethod
    def _translation(self, times: np.ndarray, n_max: int) -> np.ndarray:
        """(T, n_max+1, 3): p_c(t) - p_c(0) and its derivatives up to n_max at times (T,)."""

    @abc.abstractmethod
    def _rotation(self, times: np.ndarray, n_max: int) -> tuple[np.ndarray, np.ndarray]:
        """(axis (3,) unit, thetas (T, n_max+1)): rotation angle about the base axis and derivatives."""

    def _sample(self, t, order):
        poses, Vs = self._sample_many(np.array([t], float), order)
        return poses[0], Vs[0]

    def _sample_many(self, times, order):  # every sample at once (no per-sample Python)
        dp = self._translation(times, order + 1)
        axis, th = self._rotation(times, order + 1)
        M0 = self.initial_pose
        poses = np.broadcast_to(M0, (times.size, 4, 4)).copy()
        poses[:, :3, 3] += dp[:, 0]
        poses[:, :3, :3] = _rodrigues(axis, th[:, 0]) @ M0[:3, :3]
        Vs = np.empty((times.size, order + 1, 6))
        Vs[:, :, :3] = dp[:, 1:]
        Vs[:, :, 3:] = th[:, 1:, None] * axis  # omega^(k) = a theta^(k+1)
        return poses, Vs


# --------------------------------------------------------------------------- concrete trajectories

@dataclass(frozen=True, eq=False)
class PaperTrajectory(_FixedAxisTrajectory):
    """The paper's object motion (Section V.B): ``z_c' = -v sin(2 pi f t)``, orientation fixed.

    The velocity along the unit base-frame ``direction`` (default base z) is
    ``-amplitude sin(2 pi frequency t)`` [m/s]; integrating from the initial
    pose, ``p_c(t) = p_c(0) + direction amplitude / (2 pi f) (cos(2 pi f t) - 1)``.
    The paper uses ``amplitude = 0.3`` m/s and ``frequency = 1`` Hz.
    """

    amplitude: float = 0.3
    """Peak object speed [m/s]."""
    frequency: float = 1.0
    """[Hz]."""
    direction: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))
    """Unit direction of motion in base axes (normalised on construction)."""

    max_order: ClassVar[int] = 12

    def __post_init__(self):
        super().__post_init__()
        object.__setattr__(self, "amplitude", _scalar("amplitude", self.amplitude, "m/s"))
        object.__setattr__(self, "frequency", check_positive("frequency", self.frequency, "Hz"))
        object.__setattr__(self, "direction", _unit("direction", self.direction))

    def _translation(self, times, n_max):
        w = 2.0 * np.pi * self.frequency
        # s(t) = A/w (cos(w t) - 1) = A/w sin(w t + pi/2) - A/w
        s = _sin_derivatives(self.amplitude / w, w, np.pi / 2.0, times, n_max)
        s[:, 0] -= self.amplitude / w
        return s[:, :, None] * self.direction

    def _rotation(self, times, n_max):
        return np.array([0.0, 0.0, 1.0]), np.zeros((np.size(times), n_max + 1))


@dataclass(frozen=True, eq=False)
class SinusoidalTrajectory(_FixedAxisTrajectory):
    """Per-axis sinusoids in position and a sinusoidal rotation about a fixed base axis.

    ``p_c,i(t) = p_c,i(0) + amplitude[i] sin(2 pi frequency[i] t)`` [m] and
    ``R_c(t) = Exp(axis theta(t)) R_c(0)``, ``theta(t) = rotation_amplitude
    sin(2 pi rotation_frequency t)`` [rad], so ``omega_c = axis theta'`` exactly.
    The object starts at the initial pose with a non-zero velocity.
    """

    amplitude: np.ndarray = field(default_factory=lambda: np.array([0.02, 0.03, 0.05]))
    """[m] per base axis."""
    frequency: np.ndarray = field(default_factory=lambda: np.array([0.5, 0.7, 1.0]))
    """[Hz] per base axis (> 0)."""
    rotation_axis: np.ndarray = field(default_factory=lambda: np.array([0.3, -0.5, 1.0]))
    """Base-frame rotation axis (normalised on construction)."""
    rotation_amplitude: float = 0.3
    """[rad]."""
    rotation_frequency: float = 0.8
    """[Hz] (> 0)."""

    max_order: ClassVar[int] = 12

    def __post_init__(self):
        super().__post_init__()
        object.__setattr__(self, "amplitude", check_array("amplitude", self.amplitude, (3,)))
        f = check_array("frequency", self.frequency, (3,))
        if np.any(f <= 0.0):
            raise ParameterError(f"frequency: every entry must be > 0 [Hz], got {f.tolist()}")
        object.__setattr__(self, "frequency", f)
        object.__setattr__(self, "rotation_axis", _unit("rotation_axis", self.rotation_axis))
        object.__setattr__(self, "rotation_amplitude",
                           _scalar("rotation_amplitude", self.rotation_amplitude, "rad"))
        object.__setattr__(self, "rotation_frequency",
                           check_positive("rotation_frequency", self.rotation_frequency, "Hz"))

    def _translation(self, times, n_max):
        w = 2.0 * np.pi * self.frequency
        return _sin_derivatives(self.amplitude, w, 0.0, times, n_max)

    def _rotation(self, times, n_max):
        w = 2.0 * np.pi * self.rotation_frequency
        return self.rotation_axis, _sin_derivatives(self.rotation_amplitude, w, 0.0, times, n_max)


# s(tau) = 35 tau^4 - 84 tau^5 + 70 tau^6 - 20 tau^7: s(0) = 0, s(1) = 1, s', s'', s''' = 0 at both ends.
_SEPTIC = np.array([-20.0, 70.0, -84.0, 35.0, 0.0, 0.0, 0.0, 0.0])  # np.polyval order (highest first)


@dataclass(frozen=True, eq=False)
class PolynomialTrajectory(_FixedAxisTrajectory):
    """Rest-to-rest septic motion: a straight-line displacement and a fixed-axis rotation.

    With ``s(tau) = 35 tau^4 - 84 tau^5 + 70 tau^6 - 20 tau^7``, ``tau = (t -
    start_time) / duration`` clipped to [0, 1]:
    ``p_c(t) = p_c(0) + displacement s``, ``R_c(t) = Exp(axis angle s) R_c(0)``.
    Velocity, acceleration and jerk vanish at both ends, so ``V_c .. V_c''``
    are continuous everywhere and the object is at rest outside the motion.
    """

    displacement: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.05, -0.05]))
    """[m], base axes."""
    rotation_axis: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0]))
    """Base-frame rotation axis (normalised on construction)."""
    rotation_angle: float = 0.3
    """Total rotation [rad]."""
    duration: float = 1.0
    """[s] (> 0)."""
    start_time: float = 0.0
    """[s]."""

    max_order: ClassVar[int] = 6

    def __post_init__(self):
        super().__post_init__()
        object.__setattr__(self, "displacement", check_array("displacement", self.displacement, (3,)))
        object.__setattr__(self, "rotation_axis", _unit("rotation_axis", self.rotation_axis))
        object.__setattr__(self, "rotation_angle", _scalar("rotation_angle", self.rotation_angle, "rad"))
        object.__setattr__(self, "duration", check_positive("duration", self.duration, "s"))
        object.__setattr__(self, "start_time", _scalar("start_time", self.start_time, "s"))

    def _profile(self, times, n_max) -> np.ndarray:
        """(T, n_max+1): s and its time derivatives (0 before the motion, s = 1 after it)."""
        T = self.duration
        tau = (np.asarray(times, float) - self.start_time) / T
        inside = (tau > 0.0) & (tau < 1.0)
        out = np.zeros((tau.size, n_max + 1))
        out[tau >= 1.0, 0] = 1.0
        c = _SEPTIC
        for k in range(n_max + 1):
            out[inside, k] = np.polyval(c, tau[inside]) / T ** k
            c = np.polyder(c) if c.size > 1 else np.zeros(1)
        return out

    def _translation(self, times, n_max):
        return self._profile(times, n_max)[:, :, None] * self.displacement

    def _rotation(self, times, n_max):
        return self.rotation_axis, self.rotation_angle * self._profile(times, n_max)


# --------------------------------------------------------------------------- waypoints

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

        from daejnea.geometry import rpy_matrix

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
