"""The exception hierarchy of daejnea.

Every error the library raises on bad input derives from :class:`DaejneaError`,
so a caller (and the command line) can catch one type. Each subclass carries
the offending value and, where there is one, the list of valid alternatives.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any


class DaejneaError(Exception):
    """Base class of every error raised by daejnea on bad input or state."""


class ModelError(DaejneaError):
    """A robot model (URDF, Pinocchio model, parameters) is missing or invalid."""


class URDFError(ModelError):
    """A URDF file is missing, unreadable or malformed."""

    def __init__(self, path, reason: str):
        self.path = str(path)
        self.reason = reason
        super().__init__(f"URDF {self.path!r}: {reason}")


class FrameNotFound(ModelError):
    """A frame name is not in the model."""

    def __init__(self, name: str, available: Iterable[str], joint_frames: Iterable[str] = ()):
        import difflib

        self.name = name
        joints = set(joint_frames)
        # body and operational frames (the ones a hand can be) first, then the joints'
        self.available = sorted(available, key=lambda f: (f in joints, f))
        close = difflib.get_close_matches(str(name), self.available, n=3, cutoff=0.5)
        hint = f"; did you mean {' or '.join(repr(c) for c in close)}?" if close else ""
        shown = ", ".join(self.available[:40])
        more = "" if len(self.available) <= 40 else f", ... ({len(self.available)} in all, joints' frames last)"
        super().__init__(f"frame {name!r} not found; available frames: {shown}{more}{hint}")


class JointNotFound(ModelError):
    """A joint name is not in the model."""

    def __init__(self, name: str, available: Iterable[str]):
        self.name = name
        self.available = sorted(available)
        super().__init__(f"joint {name!r} not found; available joints: {', '.join(self.available)}")


class UnsupportedJoint(ModelError):
    """A joint type the recursion does not handle."""

    def __init__(self, joint_name: str, joint_type: str, supported: Iterable[str]):
        self.joint_name = joint_name
        self.joint_type = joint_type
        super().__init__(
            f"joint {joint_name!r} has unsupported type {joint_type}; supported: "
            f"{', '.join(supported)} (lock it with pinocchio.buildReducedModel or change the model)"
        )


class ConfigFileError(DaejneaError):
    """A robot or scenario file (TOML) cannot be read, has an unknown key, or holds an invalid value.

    ``path`` is the file, ``where`` the table and key (``"[elastic.joints.w2] stiffness"``) or None.
    """

    kind = "config"

    def __init__(self, path, where: str | None, message: str):
        self.path = str(path)
        self.where = where
        self.reason = message
        prefix = f"{self.kind} file {self.path!r}"
        super().__init__(f"{prefix}: {where}: {message}" if where else f"{prefix}: {message}")


class RobotFileError(ConfigFileError, ModelError):
    """A robot file is invalid (see :mod:`daejnea.robots.robot_file`)."""

    kind = "robot"


class ScenarioFileError(ConfigFileError):
    """A scenario file is invalid (see :mod:`daejnea.study.scenario`)."""

    kind = "scenario"


class SweepFileError(ConfigFileError):
    """A sweep file is invalid (see :mod:`daejnea.study.sweep`)."""

    kind = "sweep"


class ParameterError(DaejneaError, ValueError):
    """A numeric parameter is out of its valid range (non-positive stiffness, bad inertia, ...).

    Where one entry of a parameter is at fault: ``field`` (the parameter's name), ``index`` (the entry,
    None for a scalar) and ``value`` (what it was); None otherwise.
    """

    field: str | None = None
    index: int | None = None
    value: float | None = None


class InertiaError(ParameterError):
    """A rigid-body inertia is not physically valid."""


class ShapeError(DaejneaError, ValueError):
    """An array argument has the wrong shape, or contains NaN or infinity."""


class SingularConfiguration(DaejneaError):
    """A Jacobian is (nearly) rank deficient where the algorithm must invert it.

    From the closed-chain IK: ``time`` [s], ``arm`` (its hand frame) and ``sigma_min`` (the hand
    Jacobian's smallest singular value); ``waypoint`` (the index of the scenario's waypoint the motion
    was heading to); None otherwise.
    """

    time: float | None = None
    arm: str | None = None
    sigma_min: float | None = None
    waypoint: int | None = None


class UnreachableTrajectory(DaejneaError):
    """The requested motion cannot be realised by the robot (closure fails, IK does not converge).

    Where known: ``time`` [s], ``arm`` (the hand frame that misses), ``sigma_min``, ``residual`` (the
    worst hand pose error [m or rad]), ``miss`` (2,) (each hand's position [m] and orientation [rad]
    error) and ``gap`` (3,) [m] (from the hand to where it must be, base axes); ``waypoint`` (the index
    of the scenario's waypoint the motion was heading to) when one is at fault; None otherwise.
    """

    time: float | None = None
    arm: str | None = None
    sigma_min: float | None = None
    residual: float | None = None
    miss: tuple[float, float] | None = None
    gap: Any = None
    waypoint: int | None = None


class LimitsExceeded(DaejneaError):
    """A plan crosses a joint limit that no timing of its path avoids (or the timing asked for crosses it).

    ``violation`` (the worst :class:`~daejnea.robots.LimitViolation`) and ``violations`` (all of them).
    """

    violation: Any = None
    violations: Any = None


class GraspNotHeld(DaejneaError):
    """A grasp held by friction cannot hold the object: no hand wrenches inside the friction cones carry
    the load (:mod:`daejnea.dynamics.friction_grasp`). Where known: ``time`` [s], ``hand`` ("hand a",
    "hand b" or "hands a and b"), ``friction_needed`` (the least coefficient that holds) and
    ``squeeze_needed`` [N] (the squeeze it holds with)."""

    time: float | None = None
    hand: str | None = None
    friction_needed: float | None = None
    squeeze_needed: float | None = None


class NumericalError(DaejneaError):
    """A computation on valid input produced NaN or infinity (a state far outside the model's range)."""


class GainError(ParameterError):
    """Controller gains are invalid (a characteristic polynomial is not Hurwitz, ...)."""


class MissingDependency(DaejneaError, ImportError):
    """An optional package a command needs is not installed; the message names the pip extra."""
