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
    redundancy = "limits"            # the arms' self-motion keeps off the joint limits, or "min-norm" (eq. 10)
    timing = "scaled"                # the task's timing, stretched if a drive's limit needs it; "as-given",
                                     # "fastest" (see daejnea.planning.time_scaling)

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

    [task.push]                      # optional: an external wrench on the object (daejnea.sim.loop.Push)
    t = 1.0                          # [s] its start
    duration = 0.2                   # [s]
    force = [10.0, 0.0, 0.0]         # [N] base axes
    torque = [0.0, 0.0, 0.0]         # [N m] about the object's origin (optional)

    [control]
    controllers = ["fl", "ct"]       # feedback linearization, computed torque, robust, passivity (daejnea.control)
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
    force_weight = 30.0                    # [1/N^2] internal-force errors (0: not regulated)
    force_integral = 40.0                  # [rad/s] integral action on them
    disturbance_observer = 200.0           # [rad/s] motor-side observer of the missed friction (0: none;
                                           # default: 200 when the model has drive friction, else none)
    bumpless = false                       # start from the torque the drives hold (a task starting at rest)
    sensed_state = false                   # on wrist sensors: the state's internal wrench the sensors' too
    [control.passivity]                    # the impedance (daejnea.control.passivity.PassivityGains)
    stiffness = [1000.0, 1000.0, 1000.0]   # [N/m] the object's, along its axes
    rotational_stiffness = [100.0, 100.0, 100.0]  # [N m/rad] about its axes
    damping_ratio = 1.0
    force_integral = 20.0                  # [rad/s] the internal-force loop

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
    wrist_sensor = 0.1               # [N] wrist force/torque sensors' noise (robust's force loop reads them)

    [plant]                          # the plant's losses (default: the robot file's [elastic] ones; a key
                                     #  here replaces the robot file's for every joint)
    engine = "own"                   # or "mujoco": close the loops on the MuJoCo twin (daejnea[validate])
    spring_damping = 0.5             # [N m s/rad]: tau_e = K (theta - q) + D (theta' - q')
    viscous = 0.1                    # [N m s/rad] motor friction
    coulomb = 0.5                    # [N m] motor friction: the Coulomb level
    static_friction = 0.65           # [N m] the breakaway level, >= coulomb (default: coulomb)
    stribeck_velocity = 0.05         # [rad/s] static -> Coulomb as exp(-(w / v_s)^2)
    load_friction = 0.0              # [-] adds load_friction |tau_e| to both levels
    friction_model = "stick-slip"    # or "tanh": sign(w) smoothed as tanh(w / coulomb_velocity), no stiction
    coulomb_velocity = 0.01          # [rad/s] (tanh only)

``[control]`` also takes ``model_spread`` (each dynamic parameter of the controllers' model off by its
own uniform random fraction in [-spread, spread]) and ``model_seed``. Without a motion table the task is
the paper's sinusoid. Every key is optional except where a
table needs it; an unknown key is an error naming the valid ones.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from daejnea.config.schema import keys, read_table
from daejnea.config.toml import Table, read_toml
from daejnea.control.passivity import PassivityGains
from daejnea.control.robust import RobustGains
from daejnea.core.errors import DaejneaError, ParameterError, ScenarioFileError
from daejnea.robots import DualArm, load_robot
from daejnea.sim.loop import Push
from daejnea.sim.plant import Dissipation
from daejnea.sim.sensing import Sensing
from daejnea.study.control import ControlSettings
from daejnea.study.options import ENGINES, OPTIONS
from daejnea.study.task import SinusoidMotion, Task, Waypoint, WaypointMotion

__all__ = ["Scenario", "load_scenario", "robot_dissipation"]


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
    engine: str = "own"

    def __post_init__(self):
        if self.dissipation is None:
            object.__setattr__(self, "dissipation", robot_dissipation(self.robot))
        if self.engine not in ENGINES:
            raise ParameterError(f"engine: {self.engine!r} is not one of {', '.join(ENGINES)}")

    def with_options(self, **options) -> Scenario:
        """A copy with the :data:`OPTIONS` given replaced (the command line's overrides, a sweep run's axis
        values), or whole ``sensing`` and ``dissipation`` objects (the options apply on top of them);
        ``amplitude`` and ``frequency`` change the sinusoid motion (an error for a waypoint motion); a
        composed option (``noise``, ``friction``) takes one value per part."""
        unknown = set(options) - set(OPTIONS) - {"sensing", "dissipation"}
        if unknown:
            raise ParameterError(f"unknown scenario option(s) {sorted(unknown)}")
        parts: dict[str, dict] = {}

        def set_option(name: str, value) -> None:
            option = OPTIONS[name]
            if option.parts:
                if len(value) != len(option.parts):
                    raise ParameterError(f"{name}: expected {len(option.parts)} values "
                                         f"({', '.join(option.parts)}), got {value!r}")
                for part_name, v in zip(option.parts, value, strict=True):
                    set_option(part_name, v)
            for target in option.sets:
                part, _, key = target.rpartition(".")
                parts.setdefault(part, {})[key] = value

        for name, value in options.items():
            if name in OPTIONS:
                set_option(name, value)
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
        dissipation = overridden(dissipation, parts["dissipation"]) if "dissipation" in parts else dissipation
        return replace(self, robot=robot, task=task, control=control, sensing=sensing,
                       dissipation=dissipation, **parts.get("", {}))

    @property
    def plant_dissipation(self) -> Dissipation:
        """The losses the run's plant has (:class:`~daejnea.sim.plant.Dissipation`): the robot file's
        (:func:`robot_dissipation`), with the scenario's ``[plant]`` keys in their place and the options
        applied on top (the command line's, a sweep's axes)."""
        return self.dissipation

    def describe(self) -> dict:
        """The resolved scenario and where its robot came from (for provenance, JSON-ready)."""
        from daejnea.config.provenance import robot_record

        return {"robot": robot_record(self.robot),
                "scenario_file": None if self.file is None else str(self.file),
                "scenario_file_text": self.file_text,
                "task": self.task.describe(), "control": self.control.describe(),
                "sensing": self.sensing.describe(), "dissipation": self.dissipation.describe(),
                "engine": self.engine}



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
    """The plant's losses of ``robot``: its robot file's drive losses (the ``losses`` of its
    :class:`~daejnea.robots.ElasticJoints`, :meth:`Dissipation.of <daejnea.sim.plant.Dissipation.of>`; a
    lossless robot's: the defaults), with ``overrides`` (a scenario's ``[plant]`` keys: losses,
    ``friction_model``, ``coulomb_velocity``) in their place."""
    losses = robot.elastic.losses
    own = Dissipation.of(losses) if losses.active else Dissipation()
    if not overrides:
        return own
    return overridden(own, overrides)


def overridden(dissipation: Dissipation, overrides: dict) -> Dissipation:
    """``dissipation`` with ``overrides`` in place of its keys; a Coulomb level given over a static level
    kept from before (the robot file's or the scenario's) that it exceeds is refused in one line that says
    so."""
    try:
        return replace(dissipation, **overrides)
    except ParameterError as exc:
        if "static_friction" in overrides or dissipation.static_friction is None or "static_friction" not in str(exc):
            raise
        raise ParameterError(f"{exc} (the static level kept from the robot file or the scenario, the Coulomb "
                             "level given over it: give the static level too, --static-friction or [plant] "
                             "static_friction)") from None


def _plant_keys(t: Table | None) -> dict:
    if t is None:
        return {}
    kw = read_table(t, Dissipation)
    try:
        Dissipation(**kw)  # a bad [plant] key is the scenario file's error
    except ParameterError as exc:
        raise ScenarioFileError(t.path, "[plant]", str(exc)) from None
    return kw


_TASK_KEYS = (*keys(Task, readable=True), "sinusoid", "waypoints", "push")
_CONTROL_KEYS = (*keys(ControlSettings, readable=True), "fl", "ct", "robust", "passivity")


def _push(task: Table) -> Push | None:
    p = task.table("push", ("t", "duration", "force", "torque"))
    if p is None:
        return None
    return Push(p.number("t", required=True, unit="s", nonnegative=True, what="the push's start"),
                p.number("duration", required=True, unit="s", positive=True, what="the push's duration"),
                tuple(p.vector("force", 3, required=True, unit="N").tolist()),
                tuple(p.vector("torque", 3, default=(0, 0, 0), unit="N m").tolist()))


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
    plant_kw = _plant_keys(plant_t)  # checked before the robot loads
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
            task_kw["push"] = _push(task_t)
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
            passivity = control_t.table("passivity", keys(PassivityGains))
            if passivity is not None:
                control_kw["passivity"] = PassivityGains(**read_table(passivity, PassivityGains))
        return Scenario(robot, Task(**task_kw), ControlSettings(**control_kw), path, text, sensing,
                        robot_dissipation(robot, **plant_kw), engine)
    except ScenarioFileError:
        raise
    except DaejneaError as exc:
        raise ScenarioFileError(path, None, str(exc)) from exc
