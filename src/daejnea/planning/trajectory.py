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

The rotation helpers (:func:`daejnea.core.geometry.rotation_derivatives`,
:func:`daejnea.core.geometry.rotation_quaternions`) are in :mod:`daejnea.core.geometry`; the motion
through waypoints is :mod:`daejnea.planning.waypoints`.
"""

from __future__ import annotations

import abc
import math
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from daejnea.core.checks import check_array, check_positive
from daejnea.core.errors import ParameterError, ShapeError
from daejnea.core.geometry import as_homogeneous, skew

__all__ = [
    "ObjectTrajectory",
    "PaperTrajectory",
    "SinusoidalTrajectory",
    "PolynomialTrajectory",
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
