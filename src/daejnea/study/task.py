"""The ``[task]`` of a scenario: what the dual arm does, and the object's motion.

A :class:`Task` holds the duration, the sampling period, the planned squeeze, the IK form and the
motion: the paper's :class:`SinusoidMotion` or a rest-to-rest :class:`WaypointMotion` through
:class:`Waypoint` s (see :mod:`daejnea.study.scenario` for the file's keys).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from daejnea.config.schema import describe, param
from daejnea.core.checks import check_positive
from daejnea.core.errors import ParameterError
from daejnea.planning.ik import IK_METHODS
from daejnea.sim.loop import Push

__all__ = ["IK_METHODS", "LIMIT_GAIN_PER_TASK", "MAX_SAMPLES", "REDUNDANCY", "TIMINGS", "SinusoidMotion", "Task",
           "Waypoint", "WaypointMotion"]

@dataclass(frozen=True)
class SinusoidMotion:
    """The paper's object motion (Section V.B): ``p' = -amplitude sin(2 pi frequency t) direction``,
    orientation fixed. ``amplitude`` [m/s], ``frequency`` [Hz], ``direction`` base axes (unit)."""

    amplitude: float = param(0.3, kind="number", unit="m/s",
                             help="peak object speed of the sinusoid z' = -A sin(2 pi f t)")
    frequency: float = param(1.0, kind="number", unit="Hz", minimum="> 0", help="f of the sinusoid motion")
    direction: tuple[float, float, float] = param((0.0, 0.0, 1.0), help="the motion's direction, base axes")

    def __post_init__(self):
        if not math.isfinite(float(self.amplitude)):
            raise ParameterError(f"amplitude: must be a finite number [m/s], got {self.amplitude!r}")
        object.__setattr__(self, "frequency", check_positive("frequency", self.frequency, "Hz"))
        object.__setattr__(self, "direction", tuple(float(x) for x in self.direction))

    def trajectory(self, initial_pose):
        from daejnea.planning.trajectory import PaperTrajectory

        return PaperTrajectory(initial_pose, amplitude=self.amplitude, frequency=self.frequency,
                               direction=np.array(self.direction))

    def describe(self) -> dict:
        return describe(self, type="sinusoid")


@dataclass(frozen=True)
class Waypoint:
    """Reach ``xyz`` [m] and ``rpy`` [rad] (from the initial object pose, base axes) at ``t`` [s]."""

    t: float = param(unit="s", help="the time of the waypoint")
    xyz: tuple[float, float, float] = param((0.0, 0.0, 0.0), unit="m",
                                            help="from the initial object pose, base axes")
    rpy: tuple[float, float, float] = param((0.0, 0.0, 0.0), unit="rad",
                                            help="from the initial orientation, base axes")
    stop: bool = param(False, kind="boolean", help="come to rest here")

    def __post_init__(self):
        object.__setattr__(self, "t", float(self.t))
        for name in ("xyz", "rpy"):
            v = tuple(float(x) for x in getattr(self, name))
            if len(v) != 3 or not all(math.isfinite(x) for x in v):
                raise ParameterError(f"waypoint {name}: expected 3 finite numbers, got {getattr(self, name)!r}")
            if name == "rpy" and max(map(abs, v)) > 2 * math.pi:
                raise ParameterError(f"waypoint rpy {list(v)}: angles are in radians, and {max(v, key=abs):g} is "
                                     "beyond 2 pi (degrees? math.radians converts them)")
            object.__setattr__(self, name, v)

    def describe(self) -> dict:
        return describe(self)


@dataclass(frozen=True)
class WaypointMotion:
    """A rest-to-rest motion through waypoints (:class:`~daejnea.planning.waypoints.WaypointTrajectory`)."""

    waypoints: tuple[Waypoint, ...]

    def trajectory(self, initial_pose):
        from daejnea.planning.waypoints import WaypointTrajectory

        w = self.waypoints
        return WaypointTrajectory(initial_pose, times=np.array([p.t for p in w]), xyz=np.array([p.xyz for p in w]),
                                  rpy=np.array([p.rpy for p in w]), stops=np.array([p.stop for p in w]))

    def describe(self) -> dict:
        return describe(self, type="waypoints")


REDUNDANCY = ("min-norm", "limits")
TIMINGS = ("as-given", "scaled", "fastest")
#: The joint-limit law's gain per task: k = LIMIT_GAIN_PER_TASK / duration [1/s] (so a retimed task keeps its
#: joint path, daejnea.planning.time_scaling).
LIMIT_GAIN_PER_TASK = 48.0

#: The time scaling's default headroom for the closed loop: a retimed plan keeps each drive limit within
#: (1 - LIMIT_MARGIN) of it (docs/limits.md, "Headroom for the closed loop").
LIMIT_MARGIN = 0.1

#: The most samples of one task (its plan holds 5 levels of q and 3 of F per sample in memory).
MAX_SAMPLES = 1_000_000


@dataclass(frozen=True)
class Task:
    """What the dual arm does: ``duration`` [s], sampling period ``dt`` [s] (a whole number of periods
    in the duration), planned internal ``squeeze`` force [N], the IK form ``ik`` ("exact" or
    "paper"), the object's ``motion`` (:class:`SinusoidMotion` or :class:`WaypointMotion`), the arms'
    ``redundancy`` resolution ("limits": the null-space term that keeps the joints off their limits,
    :mod:`daejnea.planning.ik`; "min-norm": the paper's eq. (10); None, the default: "limits", or
    "min-norm" under ``ik = "paper"``, whose levels are the minimum-norm law's) and the ``timing``
    (:mod:`daejnea.planning.time_scaling`: "as-given", "scaled", "fastest") with its
    ``limit_margin``, the fraction of each drive limit a scaled or fastest timing keeps free for the closed
    loop."""

    duration: float = param(2.0, kind="number", unit="s", minimum="> 0", help="the task's duration")
    dt: float = param(1e-3, kind="number", unit="s", minimum="> 0", help="sampling and control period")
    squeeze: float = param(0.0, kind="number", unit="N", help="planned internal squeeze force")
    ik: str = param("exact", kind="string", choices=IK_METHODS,
                    help="redundancy resolution: exact derivatives or the paper's eqs (10)-(13)")
    motion: SinusoidMotion | WaypointMotion = param(default_factory=SinusoidMotion,
                                                    help="the object's motion")
    push: Push | None = param(None, help="an external wrench on the object over an interval ([task.push])",
                              plain=lambda p: None if p is None else p.describe())
    redundancy: str | None = param(None, kind="string", choices=REDUNDANCY,
                                   help="the arms' self-motion: limits (keeps off the joint limits; the default) "
                                        "or min-norm (the paper's eq. 10)")
    timing: str = param("scaled", kind="string", choices=TIMINGS,
                        help="as-given, scaled (stretched only if a limit needs it; the default) or fastest "
                             "(the shortest duration within the limits)")
    limit_margin: float = param(LIMIT_MARGIN, kind="number", minimum=">= 0",
                                help="the closed loop's headroom, a fraction in [0, 1): scaled and fastest timings "
                                     "keep each velocity and torque-rate limit within (1 - limit_margin) of it, and "
                                     "that fraction of the effort the torque at rest leaves")

    def __post_init__(self):
        object.__setattr__(self, "duration", check_positive("duration", self.duration, "s"))
        object.__setattr__(self, "dt", check_positive("dt", self.dt, "s"))
        if self.dt > self.duration:
            raise ParameterError(f"dt = {self.dt} s exceeds the duration {self.duration} s")
        periods = self.duration / self.dt
        if not periods <= MAX_SAMPLES:
            raise ParameterError(f"duration {self.duration:g} s at dt = {self.dt:g} s is {periods:.3g} samples; "
                                 f"at most {MAX_SAMPLES:,} are planned and simulated in memory (e.g. 1000 s at 1 kHz): "
                                 "a larger dt or a shorter duration")
        n = round(periods)
        if abs(n * self.dt - self.duration) > 1e-9 * self.duration:
            raise ParameterError(f"duration {self.duration} s is not a whole number of periods dt = {self.dt} s")
        if not math.isfinite(float(self.squeeze)):
            raise ParameterError(f"squeeze: must be a finite number [N], got {self.squeeze!r}")
        if self.ik not in IK_METHODS:
            raise ParameterError(f"ik: {self.ik!r} is not one of {', '.join(IK_METHODS)}")
        if self.push is not None and not self.push.t < self.duration:
            raise ParameterError(f"push: t = {self.push.t:g} s lies outside the duration [0, {self.duration:g}) s")
        if self.redundancy is not None and self.redundancy not in REDUNDANCY:
            raise ParameterError(f"redundancy: {self.redundancy!r} is not one of {', '.join(REDUNDANCY)}")
        if self.redundancy == "limits" and self.ik == "paper":
            raise ParameterError("redundancy = \"limits\" needs ik = \"exact\": the paper's levels (eqs 10-13) are "
                                 "those of the minimum-norm law")
        if self.timing not in TIMINGS:
            raise ParameterError(f"timing: {self.timing!r} is not one of {', '.join(TIMINGS)}")
        margin = float(self.limit_margin)
        if not 0.0 <= margin < 1.0:
            raise ParameterError(f"limit_margin: {self.limit_margin!r} is not a fraction in [0, 1)")
        object.__setattr__(self, "limit_margin", margin)
        if isinstance(self.motion, WaypointMotion):
            for i, w in enumerate(self.motion.waypoints):
                if not 0.0 < w.t <= self.duration:
                    raise ParameterError(f"waypoint {i + 1}: t = {w.t:g} s lies outside the duration (0, "
                                         f"{self.duration:g}] s")

    @property
    def times(self) -> np.ndarray:
        """The sample times ``k dt``, ``k = 0 .. duration / dt`` [s]."""
        return self.dt * np.arange(round(self.duration / self.dt) + 1)

    @property
    def periods(self) -> int:
        """The number of sampling periods in the duration."""
        return round(self.duration / self.dt)

    @property
    def redundancy_law(self) -> str:
        """The redundancy resolution in force: ``redundancy``, or its default (module docstring)."""
        if self.redundancy is not None:
            return self.redundancy
        return "min-norm" if self.ik == "paper" else "limits"

    @property
    def ik_options(self) -> dict:
        """The planner's IK options of this task: the redundancy law and its gain [1/s] (per task duration)."""
        return {"redundancy": self.redundancy_law, "limit_gain": LIMIT_GAIN_PER_TASK / self.duration}

    def retimed(self, periods: int) -> Task:
        """The same path over ``periods`` sampling periods: every time of the motion scaled by
        ``c = duration / (periods dt)`` (a sinusoid's frequency and speed times c, the waypoints' times over c)."""
        duration = periods * self.dt
        c = self.duration / duration
        motion = self.motion
        if isinstance(motion, SinusoidMotion):
            motion = replace(motion, amplitude=motion.amplitude * c, frequency=motion.frequency * c)
        else:
            motion = WaypointMotion(tuple(replace(w, t=min(w.t / c, duration)) for w in motion.waypoints))
        return replace(self, duration=duration, motion=motion)

    def describe(self) -> dict:
        out = describe(self)
        out["redundancy"] = self.redundancy_law
        return out

