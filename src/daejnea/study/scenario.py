"""Scenarios: a robot, a task (the object's motion) and the controllers that track it.

A :class:`Scenario` holds a loaded robot (:class:`~daejnea.robots.DualArm`), a :class:`Task` and
:class:`ControlSettings`. It is what ``daejnea plan`` and ``daejnea simulate`` run, built from a
scenario file (TOML, :func:`load_scenario`), from the command line, or in Python::

    robot = "paper"                  # a built-in robot, or a robot file (relative to this file)

    [task]
    duration = 2.0                   # [s]
    dt = 0.001                       # sampling and control period [s]
    squeeze = 0.0                    # planned internal force [N]
    ik = "exact"                     # "exact" (consistent derivatives) or "paper" (eqs 10-13)

    [task.sinusoid]                  # the paper's motion: p' = -amplitude sin(2 pi frequency t) direction
    amplitude = 0.3                  # [m/s]
    frequency = 1.0                  # [Hz]
    direction = [0.0, 0.0, 1.0]      # base axes

    # ... or waypoints instead of [task.sinusoid]: the object starts at rest at t = 0 and stops at
    # the last one (see daejnea.planning.waypoints.WaypointTrajectory)
    [[task.waypoints]]
    t = 1.0                          # [s], increasing, within the duration
    xyz = [0.0, 0.05, 0.0]           # [m] from the initial object pose, base axes
    rpy = [0.0, 0.0, 0.2]            # [rad] from the initial orientation, base axes
    stop = false                     # optional: come to rest here

    [control]
    controllers = ["fl", "ct"]       # feedback linearization, computed torque, robust (see daejnea.control.robust)
    model_error = 0.0                # fraction of error in the controllers' dynamic parameters
    compensate_friction = true       # add the model's drive friction along the plan (daejnea.control.friction)
    friction_velocity = 0.02         # [rad/s] over which the compensation passes through zero (a tanh)
    [control.fl]
    poles = [-20.0, -20.0, -20.0, -20.0]   # [1/s] of every joint's error quartic (eq. 56)
    hold_compensation = true               # the law extrapolated to mid-period
    [control.ct]
    poles = [-20.0, -20.0]                 # [1/s] of the computed-torque PD
    [control.robust]                       # the LQR's weights (daejnea.control.robust.RobustGains)
    bandwidth = 20.0                       # [rad/s] link-side tracking bandwidth
    integral = 10.0                        # [rad/s] integral action on the link errors

    [sensing]                        # what the controllers measure (every key optional, all off)
    link_counts = 1048576            # encoder counts per revolution, link side (2^20)
    motor_counts = 1048576           # ... motor side
    sigma_q = 1e-5                   # [rad] Gaussian noise on q (sigma_theta likewise)
    sigma_dq = 1e-3                  # [rad/s] on measured q' (sigma_dtheta likewise)
    velocity = "measured"            # or "difference": backward differences of the measured positions
    velocity_filter = 200.0          # [Hz] first-order low-pass on the velocities
    delay = 0                        # [samples]
    torque_limit = "effort"          # the robot's effort limits, or a value [N m]
    seed = 0                         # of the noise

    [plant]                          # the plant's losses (default: the robot file's [elastic] ones; a key
                                     #  here replaces the robot file's for every joint)
    engine = "own"                   # or "mujoco": close the loops on the MuJoCo twin (daejnea[validate])
    spring_damping = 0.5             # [N m s/rad]: tau_e = K (theta - q) + D (theta' - q')
    viscous = 0.1                    # [N m s/rad] motor friction
    coulomb = 0.5                    # [N m] motor friction, coulomb tanh(theta' / coulomb_velocity)
    coulomb_velocity = 0.01          # [rad/s]

``[control]`` also takes ``model_spread`` (each dynamic parameter of the controllers' model off by its
own uniform random fraction in [-spread, spread]) and ``model_seed``. Without a motion table the task is
the paper's sinusoid. Every key is optional except where a
table needs it; an unknown key is an error naming the valid ones.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from daejnea.config.schema import Param, describe, keys, param, params, read_table
from daejnea.config.toml import Table, read_toml
from daejnea.control.friction import FRICTION_VELOCITY
from daejnea.control.robust import RobustGains
from daejnea.core.checks import check_positive
from daejnea.core.errors import DaejneaError, ParameterError, ScenarioFileError
from daejnea.planning.ik import IK_METHODS
from daejnea.robots import DualArm, load_robot
from daejnea.sim.plant import Dissipation
from daejnea.sim.sensing import Sensing

__all__ = ["CONTROLLERS", "DEFAULT_CONTROLLERS", "ENGINES", "OPTIONS", "ControlSettings", "Option", "Scenario",
           "SinusoidMotion", "Task", "Waypoint", "WaypointMotion", "load_scenario", "robot_dissipation"]

CONTROLLERS = ("fl", "ct", "robust")
CONTROLLER_NAMES = {"fl": "feedback linearization (DA-EJNEA)", "ct": "computed torque (rigid model)",
                    "robust": "robust (DA-EJNEA feedforward, LQR with integral action)"}
#: The controllers a scenario runs when it names none.
DEFAULT_CONTROLLERS = ("fl", "ct", "robust")
#: The plants a scenario can close its loops on.
ENGINES = ("own", "mujoco")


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


#: The most samples of one task (its plan holds 5 levels of q and 3 of F per sample in memory).
MAX_SAMPLES = 1_000_000


@dataclass(frozen=True)
class Task:
    """What the dual arm does: ``duration`` [s], sampling period ``dt`` [s] (a whole number of periods
    in the duration), planned internal ``squeeze`` force [N], the IK form ``ik`` ("exact" or
    "paper") and the object's ``motion`` (:class:`SinusoidMotion` or :class:`WaypointMotion`)."""

    duration: float = param(2.0, kind="number", unit="s", minimum="> 0", help="the task's duration")
    dt: float = param(1e-3, kind="number", unit="s", minimum="> 0", help="sampling and control period")
    squeeze: float = param(0.0, kind="number", unit="N", help="planned internal squeeze force")
    ik: str = param("exact", kind="string", choices=IK_METHODS,
                    help="redundancy resolution: exact derivatives or the paper's eqs (10)-(13)")
    motion: SinusoidMotion | WaypointMotion = param(default_factory=SinusoidMotion,
                                                    help="the object's motion")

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
        if isinstance(self.motion, WaypointMotion):
            for i, w in enumerate(self.motion.waypoints):
                if not 0.0 < w.t <= self.duration:
                    raise ParameterError(f"waypoint {i + 1}: t = {w.t:g} s lies outside the duration (0, "
                                         f"{self.duration:g}] s")

    @property
    def times(self) -> np.ndarray:
        """The sample times ``k dt``, ``k = 0 .. duration / dt`` [s]."""
        return self.dt * np.arange(round(self.duration / self.dt) + 1)

    def describe(self) -> dict:
        return describe(self)


def _read_controllers(t: Table, key: str) -> tuple[str, ...]:
    controllers = tuple(t.strings(key, required=True))  # read_table reads a key the table holds
    bad = [c for c in controllers if c not in CONTROLLERS]
    if bad:
        raise t.fail(key, f"unknown controller {bad[0]!r}; valid: {', '.join(CONTROLLERS)}")
    return controllers


def _poles(value, n: int, what: str) -> tuple:
    from daejnea.control.gains import hurwitz_coefficients

    if len(value) != n:
        raise ParameterError(f"{what}: needs {n} poles, got {len(value)}")
    hurwitz_coefficients(value)  # in the left half-plane, complex ones in pairs (GainError otherwise)
    return tuple(value)


@dataclass(frozen=True)
class ControlSettings:
    """The controllers to run and their settings: ``controllers`` (of ``CONTROLLERS``: ``fl``, ``ct``,
    ``robust``; default all three), ``robust`` (:class:`~daejnea.control.robust.RobustGains`),
    ``fl_poles`` (4 poles [1/s] of every joint's error quartic, eq. 56), ``ct_poles`` (2 poles of the
    computed-torque PD), ``model_error`` (fraction of error in the controllers' dynamic parameters,
    :func:`~daejnea.control.model_error.perturbed_robot`), ``hold_compensation`` (feedback linearization
    extrapolated to mid-period), ``model_spread`` and ``model_seed`` (each dynamic parameter of the
    controllers' model off by its own random fraction, :func:`~daejnea.control.model_error.randomly_perturbed_robot`,
    applied after ``model_error``), ``observer`` (the bandwidth [rad/s] of a model-based state observer
    between the measurements and the controllers, :class:`~daejnea.sim.sensing.ModelObserver`; None:
    the controllers get the measurements), ``compensate_friction`` and ``friction_velocity`` (the controllers
    add their model's drive friction along the plan, its sign smoothed over that velocity [rad/s],
    :mod:`daejnea.control.friction`)."""

    controllers: tuple[str, ...] = param(DEFAULT_CONTROLLERS, read=_read_controllers,
                                         help="fl, ct or robust: the controllers to run")
    fl_poles: tuple = param((-20.0, -20.0, -20.0, -20.0), unit="1/s",
                            help="4 poles of every joint's error dynamics (feedback linearization)")
    ct_poles: tuple = param((-20.0, -20.0), unit="1/s", help="2 poles of the computed-torque PD")
    model_error: float = param(0.0, kind="number",
                               help="fractional error of the controllers' masses, inertias, stiffness")
    hold_compensation: bool = param(True, help="feedback linearization extrapolated to mid-period")
    model_spread: float = param(0.0, kind="number", minimum=">= 0",
                                help="each dynamic parameter of the controllers' model off by its own random "
                                     "fraction in [-F, F]")
    model_seed: int = param(0, kind="integer", minimum=0, help="seed of the model spread")
    compensate_friction: bool = param(True, kind="boolean",
                                      help="the controllers compensate their model's drive friction along the plan")
    friction_velocity: float = param(FRICTION_VELOCITY, kind="number", unit="rad/s", minimum="> 0",
                                     help="the velocity over which the friction compensation passes through zero")
    observer: float | None = param(None, kind="number", unit="rad/s", minimum="> 0",
                                   help="a model-based state observer of this bandwidth between the sensors "
                                        "and the controllers")
    robust: RobustGains = param(default_factory=RobustGains, help="the robust controller's LQR weights")

    def __post_init__(self):
        controllers = tuple(self.controllers)
        bad = [c for c in controllers if c not in CONTROLLERS]
        if bad or not controllers:
            raise ParameterError(f"unknown controller(s) {bad}; choose from {', '.join(CONTROLLERS)}")
        object.__setattr__(self, "controllers", controllers)
        object.__setattr__(self, "fl_poles", _poles(self.fl_poles, 4, "feedback-linearization poles"))
        object.__setattr__(self, "ct_poles", _poles(self.ct_poles, 2, "computed-torque poles"))
        f = float(self.model_error)
        if not (math.isfinite(f) and -0.9 < f < 0.9):
            raise ParameterError(f"model_error: {self.model_error!r} must be a fraction within (-0.9, 0.9)")
        f = float(self.model_spread)
        if not (math.isfinite(f) and 0.0 <= f < 0.9):
            raise ParameterError(f"model_spread: {self.model_spread!r} must be a fraction in [0, 0.9)")
        if (isinstance(self.model_seed, bool) or not isinstance(self.model_seed, (int, np.integer))
                or self.model_seed < 0):
            raise ParameterError(f"model_seed: a non-negative integer, got {self.model_seed!r}")
        object.__setattr__(self, "model_seed", int(self.model_seed))
        v = float(self.friction_velocity)
        if not (math.isfinite(v) and v > 0):
            raise ParameterError(f"friction_velocity: must be > 0 [rad/s], got {self.friction_velocity!r}")
        object.__setattr__(self, "friction_velocity", v)
        object.__setattr__(self, "compensate_friction", bool(self.compensate_friction))
        if self.observer is not None:
            b = float(self.observer)
            if not (math.isfinite(b) and b > 0):
                raise ParameterError(f"observer: the bandwidth must be > 0 [rad/s], got {self.observer!r}")
            object.__setattr__(self, "observer", b)

    def describe(self) -> dict:
        return describe(self)

    @property
    def compensation(self) -> float | None:
        """The controllers' ``friction_velocity`` argument: None without compensation."""
        return self.friction_velocity if self.compensate_friction else None

    def model(self, robot):
        """The controllers' model of ``robot``: off by ``model_error``, then by ``model_spread``."""
        from daejnea.control.model_error import perturbed_robot, randomly_perturbed_robot

        if self.model_error:
            robot = perturbed_robot(robot, self.model_error)
        if self.model_spread:
            robot = randomly_perturbed_robot(robot, self.model_spread, np.random.default_rng(self.model_seed))
        return robot


@dataclass(frozen=True, eq=False)
class Scenario:
    """A loaded ``robot`` (:class:`~daejnea.robots.DualArm`), its ``task`` and ``control``; ``file`` and
    ``file_text``: the scenario file it came from (None if built in code); ``sensing``
    (:class:`~daejnea.sim.sensing.Sensing`: what the controllers measure, the torque limit) and
    ``dissipation`` (:class:`~daejnea.sim.plant.Dissipation`: the plant's losses; by default the robot
    file's, :func:`robot_dissipation`), sensing off by default;
    ``engine``: the plant the controllers close the loop on, ``"own"`` (:class:`~daejnea.sim.plant.ElasticPlant`)
    or ``"mujoco"`` (its MuJoCo twin, :class:`~daejnea.sim.twins.mujoco_twin.MujocoTwin`: an engine nobody here wrote,
    whose soft weld at the grasp is compliance no controller models)."""

    robot: DualArm
    task: Task = field(default_factory=Task)
    control: ControlSettings = field(default_factory=ControlSettings)
    file: Path | None = None
    file_text: str | None = None
    sensing: Sensing = field(default_factory=Sensing)
    dissipation: Dissipation = None  # type: ignore[assignment]  # None: the robot file's losses (__post_init__)
    engine: str = param("own", kind="string", choices=ENGINES,
                        help="the plant the controllers close the loop on: the project's own or its MuJoCo "
                             "twin (needs daejnea[validate])")

    def __post_init__(self):
        if self.dissipation is None:
            object.__setattr__(self, "dissipation", robot_dissipation(self.robot))
        if self.engine not in ENGINES:
            raise ParameterError(f"engine: {self.engine!r} is not one of {', '.join(ENGINES)}")

    def with_options(self, **options) -> Scenario:
        """A copy with the :data:`OPTIONS` given replaced (the command line's overrides, a sweep run's axis
        values), or whole ``sensing`` and ``dissipation`` objects (the options apply on top of them);
        ``amplitude`` and ``frequency`` change the sinusoid motion (an error for a waypoint motion)."""
        unknown = set(options) - set(OPTIONS) - {"sensing", "dissipation"}
        if unknown:
            raise ParameterError(f"unknown scenario option(s) {sorted(unknown)}")
        parts: dict[str, dict] = {}
        for name, value in options.items():
            for target in OPTIONS.get(name, Option(name, ())).sets:
                part, _, key = target.rpartition(".")
                parts.setdefault(part, {})[key] = value
        robot = self.robot
        if "robot" in parts:  # the robot's own stiffness: plant, plan and controllers' model
            scale = parts["robot"]["stiffness_scale"]
            robot = replace(robot, elastic=robot.elastic.scaled(stiffness_factor=scale))
        motion = self.task.motion
        if "motion" in parts:
            if not isinstance(motion, SinusoidMotion):
                moving = ", ".join(sorted(parts["motion"]))
                raise ParameterError(f"{moving}: the scenario's motion is waypoints; amplitude and frequency "
                                     f"apply to the sinusoid motion only")
            motion = replace(motion, **parts["motion"])
        task = replace(self.task, motion=motion, **parts.get("task", {}))
        control = replace(self.control, **parts.get("control", {}))
        sensing = options.get("sensing", self.sensing)
        sensing = replace(sensing, **parts["sensing"]) if "sensing" in parts else sensing
        dissipation = options.get("dissipation", self.dissipation)
        dissipation = replace(dissipation, **parts["dissipation"]) if "dissipation" in parts else dissipation
        return replace(self, robot=robot, task=task, control=control, sensing=sensing,
                       dissipation=dissipation, **parts.get("", {}))

    def describe(self) -> dict:
        """The resolved scenario and where its robot came from (for provenance, JSON-ready)."""
        from daejnea.config.provenance import robot_record

        return {"robot": robot_record(self.robot),
                "scenario_file": None if self.file is None else str(self.file),
                "scenario_file_text": self.file_text,
                "task": self.task.describe(), "control": self.control.describe(),
                "sensing": self.sensing.describe(), "dissipation": self.dissipation.describe(),
                "engine": self.engine}


@dataclass(frozen=True)
class Option:
    """One scenario option of the command line and of a sweep: ``name`` (the keyword of
    :meth:`Scenario.with_options`; the flag ``--name`` with dashes if ``flag``; a sweep axis if
    ``axis``, which then says what the axis takes), the scenario fields it sets to its value
    (``sets``: ``"task.duration"``, ``"sensing.sigma_q"``, ``"engine"``, ...: every one to the same
    value), and for the command line the parser's ``type`` (default: from the first field's
    declaration), ``metavar`` and ``help`` (default: the first field's, with its unit)."""

    name: str
    sets: tuple[str, ...]
    flag: bool = True
    axis: str | None = None
    type: object = None
    metavar: str | None = None
    help: str | None = None

    @property
    def param(self) -> Param:
        """The declaration of the first field the option sets."""
        part, _, key = self.sets[0].rpartition(".")
        return _ROBOT_PARAMS[key] if part == "robot" else params(_PARTS[part])[key]

    @property
    def help_text(self) -> str:
        """The command line's help: the option's or the field's, with its unit."""
        p = self.param
        return self.help if self.help is not None else p.help + p.unit_text


#: The robot's options (not fields of a dataclass of the scenario).
_ROBOT_PARAMS = {"stiffness_scale": Param("number", minimum="> 0",
                                          help="the robot's joint stiffness times S (plant, plan and the "
                                               "controllers' model)")}
_PARTS = {"task": Task, "motion": SinusoidMotion, "control": ControlSettings, "sensing": Sensing,
          "dissipation": Dissipation, "": Scenario}

#: The scenario options of the command line (``daejnea plan``, ``simulate``) and of the sweeps (the axes),
#: each with the fields it sets: the one table of both (:meth:`Scenario.with_options` applies them).
OPTIONS: dict[str, Option] = {o.name: o for o in (
    Option("duration", ("task.duration",), help="[s] (default 2)"),
    Option("dt", ("task.dt",), help="sampling and control period [s] (default 0.001)"),
    Option("squeeze", ("task.squeeze",), help="planned internal squeeze force [N] (default 0)"),
    Option("amplitude", ("motion.amplitude",),
           help="peak object speed [m/s] of the sinusoid z' = -A sin(2 pi f t) (default 0.3, the paper's)"),
    Option("frequency", ("motion.frequency",), type=float, help="f [Hz] of the sinusoid motion (default 1)"),
    Option("ik", ("task.ik",),
           help="redundancy resolution: exact derivatives (default) or the paper's eqs (10)-(13)"),
    Option("plant", ("engine",), axis="own or mujoco (the engine the loop closes on)",
           help="the plant the controllers close the loop on: the project's own (default) or its MuJoCo twin "
                "(needs daejnea[validate])"),
    Option("model_spread", ("control.model_spread",), type=float, metavar="F", axis="a fraction in [0, 0.9)"),
    Option("sigma_q", ("sensing.sigma_q", "sensing.sigma_theta"), flag=False,
           axis="a noise level >= 0 [rad]"),
    Option("sigma_dq", ("sensing.sigma_dq", "sensing.sigma_dtheta"), flag=False,
           axis="a noise level >= 0 [rad/s]"),
    Option("encoder_counts", ("sensing.link_counts", "sensing.motor_counts"), metavar="N",
           axis="counts per revolution (0: exact positions)",
           help="encoder counts per revolution, link and motor side (e.g. 1048576 = 2^20)"),
    Option("velocity", ("sensing.velocity",), axis="measured or difference"),
    Option("delay", ("sensing.delay",), metavar="SAMPLES", axis="whole samples >= 0",
           help="measurement delay"),
    Option("observer", ("control.observer",), metavar="RAD_S", axis="an observer bandwidth [rad/s] (0: none)",
           help="a model-based state observer of this bandwidth between the sensors and the controllers"),
    Option("stiffness_scale", ("robot.stiffness_scale",), metavar="S", axis="a factor > 0"),
    Option("spring_damping", ("dissipation.spring_damping",), type=float, metavar="D",
           axis="[N m s/rad] >= 0",
           help="plant spring damping [N m s/rad]: tau_e = K (theta - q) + D (theta' - q')"),
    Option("fl_poles", ("control.fl_poles",), axis="4 poles [1/s]",
           help="4 poles [1/s] of every joint's error dynamics (default -20,-20,-20,-20)"),
    Option("ct_poles", ("control.ct_poles",), axis="2 poles [1/s]",
           help="2 poles [1/s] of the computed-torque PD (default -20,-20: the same bandwidth)"),
    Option("controllers", ("control.controllers",), flag=False),
    Option("model_error", ("control.model_error",),
           help="fractional error of the controllers' masses, inertias, stiffness (default 0)"),
    Option("hold_compensation", ("control.hold_compensation",), flag=False),
    Option("model_seed", ("control.model_seed",), flag=False),
    Option("compensate_friction", ("control.compensate_friction",), flag=False),
    Option("friction_velocity", ("control.friction_velocity",), flag=False),
    Option("velocity_filter", ("sensing.velocity_filter",), metavar="HZ"),
    Option("torque_limit", ("sensing.torque_limit",), type=str, metavar="effort|N_M"),
    Option("seed", ("sensing.seed", "control.model_seed"),
           help="seed of the noise and of --model-spread (default 0)"),
    Option("viscous", ("dissipation.viscous",), flag=False),
    Option("coulomb", ("dissipation.coulomb",), flag=False),
    Option("engine", ("engine",), flag=False),
)}


_TOP_KEYS = ("robot", "task", "control", "sensing", "plant")
_PLANT_KEYS = ("engine", *keys(Dissipation))


def _sensing(t: Table | None) -> Sensing:
    if t is None:
        return Sensing()
    kw = read_table(t, Sensing)
    try:
        return Sensing(**kw)
    except ParameterError as exc:
        raise ScenarioFileError(t.path, "[sensing]", str(exc)) from None


def robot_dissipation(robot: DualArm, **overrides) -> Dissipation:
    """The plant's losses of ``robot``: its robot file's drive losses
    (:attr:`~daejnea.robots.ElasticJoints.losses`), every one the plant's :class:`Dissipation` declares,
    with ``overrides`` (a scenario's ``[plant]`` keys) in their place."""
    losses = robot.elastic.losses
    own = {k: getattr(losses, k) for k in keys(Dissipation) if k in keys(type(losses))
           and getattr(losses, k) is not None} if losses.active else {}
    return Dissipation(**{**own, **overrides})


_TASK_KEYS = (*keys(Task, readable=True), "sinusoid", "waypoints")
_CONTROL_KEYS = (*keys(ControlSettings, readable=True), "fl", "ct", "robust")


def _motion(task: Table) -> SinusoidMotion | WaypointMotion:
    if "sinusoid" in task and "waypoints" in task:
        raise task.error(task.path, "[task]", "give either [task.sinusoid] or [[task.waypoints]], not both")
    if "waypoints" in task:
        raw = task.get("waypoints")
        if not isinstance(raw, list) or not raw:
            raise task.fail("waypoints", "expected one or more [[task.waypoints]] tables")
        out: list[Waypoint] = []
        for i, item in enumerate(raw):
            w = Table(task.path, item, f"[[task.waypoints]] #{i + 1}", ("t", "xyz", "rpy", "stop"), ScenarioFileError)
            t = w.number("t", required=True, unit="s", positive=True, what="the time of the waypoint")
            if out and t <= out[-1].t:
                raise w.fail("t", f"waypoint times must increase: waypoint {i} is at {out[-1].t:g} s")
            out.append(Waypoint(t, tuple(w.vector("xyz", 3, default=(0, 0, 0), unit="m").tolist()),
                                tuple(w.vector("rpy", 3, default=(0, 0, 0), unit="rad").tolist()),
                                bool(w.boolean("stop", default=False))))
        return WaypointMotion(tuple(out))
    s = task.table("sinusoid", ("amplitude", "frequency", "direction"))
    if s is None:
        return SinusoidMotion()
    direction = s.vector("direction", 3, default=(0, 0, 1))
    if np.linalg.norm(direction) < 1e-12:
        raise s.fail("direction", "must be a non-zero vector")
    return SinusoidMotion(s.number("amplitude", default=0.3, unit="m/s"),
                          s.number("frequency", default=1.0, unit="Hz", positive=True), tuple(direction.tolist()))


def _pole_list(t: Table, key: str, n: int, default: tuple) -> tuple:
    if key not in t:
        return default
    v = t.get(key)
    out: list[float | complex] = []
    ok = isinstance(v, list)
    if isinstance(v, list):
        for p in v:
            if isinstance(p, (int, float)) and not isinstance(p, bool):
                out.append(float(p))
            elif isinstance(p, str):
                try:
                    out.append(complex(p.replace("i", "j")))
                except ValueError:
                    ok = False
                    break
            else:
                ok = False
                break
    if not ok or len(out) != n:
        raise t.fail(key, f"expected {n} poles [1/s]: numbers, or strings like \"-20+5j\" for complex pairs")
    return tuple(out)


def load_scenario(path, *, robot=None, visuals: bool = False) -> Scenario:
    """The :class:`Scenario` of a scenario file (see the module docstring). ``robot`` (a loaded
    :class:`~daejnea.robots.DualArm`, or a robot spec) replaces the file's robot."""
    path = Path(path).expanduser().resolve()
    data, text = read_toml(path, ScenarioFileError)
    top = Table(path, data, "", _TOP_KEYS, ScenarioFileError)
    task_t = top.table("task", _TASK_KEYS)
    control_t = top.table("control", _CONTROL_KEYS)
    sensing = _sensing(top.table("sensing", keys(Sensing)))
    plant_t = top.table("plant", _PLANT_KEYS)
    plant_kw = {} if plant_t is None else read_table(plant_t, Dissipation)  # checked before the robot loads
    engine = ("own" if plant_t is None or "engine" not in plant_t
              else plant_t.string("engine", required=True, choices=ENGINES))
    try:
        if robot is None:
            spec = top.string("robot", default="paper", what="a built-in robot (paper, baxter) or a robot file")
            if spec.endswith(".toml") and not Path(spec).is_absolute():
                spec = str(path.parent / spec)
            robot = load_robot(spec, visuals=visuals)
        elif not isinstance(robot, DualArm):
            robot = load_robot(robot, visuals=visuals)
        task_kw, control_kw = {}, {}
        if task_t is not None:
            task_kw = read_table(task_t, Task)
            task_kw["motion"] = _motion(task_t)
        if control_t is not None:
            control_kw = read_table(control_t, ControlSettings)
            fl = control_t.table("fl", ("poles", "hold_compensation"))
            if fl is not None:
                control_kw["fl_poles"] = _pole_list(fl, "poles", 4, ControlSettings.fl_poles)
                control_kw["hold_compensation"] = fl.boolean("hold_compensation", default=True)
            ct = control_t.table("ct", ("poles",))
            if ct is not None:
                control_kw["ct_poles"] = _pole_list(ct, "poles", 2, ControlSettings.ct_poles)
            robust = control_t.table("robust", keys(RobustGains))
            if robust is not None:
                control_kw["robust"] = RobustGains(**read_table(robust, RobustGains))
        return Scenario(robot, Task(**task_kw), ControlSettings(**control_kw), path, text, sensing,
                        robot_dissipation(robot, **plant_kw), engine)
    except ScenarioFileError:
        raise
    except DaejneaError as exc:
        raise ScenarioFileError(path, None, str(exc)) from exc
