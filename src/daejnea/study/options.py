"""The scenario options: one declaration of every value the command line and a sweep can set.

Each :class:`Option` names the scenario fields it sets; its kind, range, unit, help and default come
from those fields' declarations (:func:`~daejnea.config.schema.param`), so that the command line's help, the
generated ``docs/command-line.md`` and the sweep axes all say what the fields say.
:meth:`Scenario.with_options <daejnea.study.scenario.Scenario.with_options>` applies them; ``daejnea
plan`` and ``simulate`` take them as flags (``daejnea.cli.options``), a sweep as axes.

An option sets one value on each of its fields (``seed``: the noise's and the model spread's), or,
composed of other options (``parts``), one component of its value on each part (``noise``: the
position and the velocity noise); a flag may take words for its values (``--hold extrapolated``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from daejnea.config.schema import Param, field_default, keys, params, plain
from daejnea.core.errors import ParameterError
from daejnea.sim.plant import Dissipation
from daejnea.sim.sensing import Sensing
from daejnea.study.control import ControlSettings
from daejnea.study.task import SinusoidMotion, Task

__all__ = ["ENGINES", "OPTIONS", "Option", "default_text", "names", "numbers", "poles", "torque_limit"]

#: The plants a scenario can close its loops on.
ENGINES = ("own", "mujoco")


def numbers(n: int) -> Callable[[str], tuple[float, ...]]:
    """The parser of ``n`` comma-separated numbers (``"1e-5,1e-3"``)."""
    def parse(text: str) -> tuple[float, ...]:
        try:
            values = tuple(float(x) for x in text.split(","))
        except ValueError:
            values = ()
        if len(values) != n:
            raise ParameterError(f"expected {n} comma-separated numbers, got {text!r}")
        return values

    return parse


def poles(text: str) -> tuple:
    """Comma-separated poles [1/s], real (``-20``) or complex (``-20+5j``, ``-20-5i``)."""
    try:
        return tuple(complex(p.replace("i", "j")) if ("j" in p or "i" in p) else float(p)
                     for p in text.split(","))
    except ValueError:
        raise ParameterError(f"expected comma-separated poles like -20,-20,-20,-20, got {text!r}") from None


def torque_limit(text: str) -> str | float:
    """``"effort"`` (the robot's effort limits) or a torque [N m]."""
    if text == "effort":
        return text
    try:
        return float(text)
    except ValueError:
        raise ParameterError(f"expected \"effort\" or a torque [N m], got {text!r}") from None


def names(text: str) -> tuple[str, ...]:
    """Comma-separated names (``"fl,ct"``)."""
    return tuple(c.strip() for c in text.split(",") if c.strip())


def default_text(value) -> str:
    """A default as the help shows it: ``2``, ``0.001``, ``-20,-20``, ``fl,ct,robust``, ``none``."""
    value = plain(value)
    if value is None:
        return "none"
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, list):
        return ",".join(default_text(v) for v in value)
    if isinstance(value, float):
        return f"{value:g}"
    return str(value)


@dataclass(frozen=True)
class Option:
    """One scenario option of the command line and of a sweep.

    ``name``: the keyword of :meth:`Scenario.with_options`; the flag ``--name`` with dashes (or
    ``--flag_name``) if ``flag``; a sweep axis if ``axis``, which then says what the axis takes.
    ``sets``: the scenario fields it sets to its value (``"task.duration"``, ``"sensing.sigma_q"``,
    ``"engine"``, ...: every one to the same value); or ``parts``: the options its value's components
    go to, in order. For the command line: ``type`` parses the flag's text (default: from the first
    field's declaration), ``words`` maps the words a flag takes to values, ``metavar``, and ``help``
    (default: the first field's, with its unit); the help ends with the default, from the fields."""

    name: str
    sets: tuple[str, ...] = ()
    flag: bool = True
    axis: str | None = None
    type: Callable[[str], Any] | None = None
    metavar: str | None = None
    help: str | None = None
    parts: tuple[str, ...] = ()
    words: dict[str, Any] | None = None
    flag_name: str | None = None

    @property
    def targets(self) -> tuple[str, ...]:
        """Every field the option sets (a composed option's: its parts')."""
        return self.sets or tuple(t for p in self.parts for t in OPTIONS[p].sets)

    @property
    def param(self) -> Param:
        """The declaration of the first field the option sets."""
        return _param(self.targets[0])

    @property
    def default(self) -> Any:
        """The value the scenario has when the option is not given: its first field's default (a composed
        option's: a tuple of its parts')."""
        if self.parts:
            return tuple(OPTIONS[p].default for p in self.parts)
        return _default(self.sets[0])

    @property
    def help_text(self) -> str:
        """The command line's help: the option's or the field's, with its unit, then the default."""
        p = self.param
        text = self.help if self.help is not None else p.help + p.unit_text
        default = self.default
        if self.words is not None:
            default = next(w for w, v in self.words.items() if v == default)
        if self.from_robot_file:
            return f"{text} (default: the robot file's [elastic] value, else {default_text(default)})"
        return f"{text} (default {default_text(default)})"

    @property
    def from_robot_file(self) -> bool:
        """Whether the option sets a drive loss, whose default is the robot file's (``[elastic]``, see
        :class:`~daejnea.robots.losses.JointLosses`) before the field's."""
        from daejnea.robots.losses import JointLosses

        losses = set(keys(JointLosses))
        return all(t.startswith("dissipation.") and t.split(".", 1)[1] in losses for t in self.targets)

    @property
    def flag_text(self) -> str:
        """The flag: ``--name`` with dashes, or ``--flag_name``."""
        return "--" + (self.flag_name or self.name).replace("_", "-")


#: The options that are not fields of a parameter dataclass (the robot's and the scenario's own): their
#: declaration and default.
_OWN_PARAMS = {
    "robot.stiffness_scale": (Param("number", minimum="> 0",
                                    help="the robot's joint stiffness times S (plant, plan and the controllers' "
                                         "model)"), 1.0),
    "engine": (Param("string", choices=ENGINES,
                     help="the plant the controllers close the loop on: the project's own or its MuJoCo twin "
                          "(needs daejnea[validate])"), "own"),
}
_PARTS = {"task": Task, "motion": SinusoidMotion, "control": ControlSettings, "sensing": Sensing,
          "dissipation": Dissipation}


def _param(target: str) -> Param:
    if target in _OWN_PARAMS:
        return _OWN_PARAMS[target][0]
    part, _, key = target.rpartition(".")
    return params(_PARTS[part])[key]


def _default(target: str) -> Any:
    if target in _OWN_PARAMS:
        return _OWN_PARAMS[target][1]
    part, _, key = target.rpartition(".")
    return field_default(_PARTS[part], key)


#: The scenario options of the command line (``daejnea plan``, ``simulate``) and of the sweeps (the axes),
#: each with the fields it sets: the one table of both (:meth:`Scenario.with_options` applies them).
OPTIONS: dict[str, Option] = {o.name: o for o in (
    Option("duration", ("task.duration",)),
    Option("dt", ("task.dt",)),
    Option("squeeze", ("task.squeeze",)),
    Option("amplitude", ("motion.amplitude",)),
    Option("frequency", ("motion.frequency",), type=float),
    Option("ik", ("task.ik",)),
    Option("redundancy", ("task.redundancy",)),
    Option("timing", ("task.timing",)),
    Option("limit_margin", ("task.limit_margin",), type=float, metavar="F"),
    Option("plant", ("engine",), axis="own or mujoco (the engine the loop closes on)"),
    Option("model_spread", ("control.model_spread",), type=float, metavar="F", axis="a fraction in [0, 0.9)"),
    Option("sigma_q", ("sensing.sigma_q", "sensing.sigma_theta"), flag=False,
           axis="a noise level >= 0 [rad]"),
    Option("sigma_dq", ("sensing.sigma_dq", "sensing.sigma_dtheta"), flag=False,
           axis="a noise level >= 0 [rad/s]"),
    Option("noise", parts=("sigma_q", "sigma_dq"), type=numbers(2), metavar="SIGMA_Q,SIGMA_DQ",
           help="Gaussian noise on positions [rad] and measured velocities [rad/s], link and motor side"),
    Option("encoder_counts", ("sensing.link_counts", "sensing.motor_counts"), metavar="N",
           axis="counts per revolution (0: exact positions)",
           help="encoder counts per revolution, link and motor side (e.g. 1048576 = 2^20)"),
    Option("velocity", ("sensing.velocity",), axis="measured or difference"),
    Option("delay", ("sensing.delay",), metavar="SAMPLES", axis="whole samples >= 0",
           help="measurement delay"),
    Option("observer", ("control.observer",), metavar="RAD_S", axis="an observer bandwidth [rad/s] (0: none)"),
    Option("stiffness_scale", ("robot.stiffness_scale",), metavar="S", axis="a factor > 0"),
    Option("spring_damping", ("dissipation.spring_damping",), type=float, metavar="D",
           axis="[N m s/rad] >= 0",
           help="plant spring damping [N m s/rad]: tau_e = K (theta - q) + D (theta' - q')"),
    Option("fl_poles", ("control.fl_poles",), type=poles, axis="4 poles [1/s]",
           help="4 poles [1/s] of every joint's error dynamics (feedback linearization, eq. 56)"),
    Option("ct_poles", ("control.ct_poles",), type=poles, axis="2 poles [1/s]",
           help="2 poles [1/s] of the computed-torque PD"),
    Option("controllers", ("control.controllers",), type=names, flag_name="controller",
           metavar="fl,ct,robust",
           help="comma-separated: fl (feedback linearization, eqs 56-58), ct (computed torque), robust "
                "(DA-EJNEA feedforward with LQR feedback and integral action, daejnea.control.robust), passivity "
                "(passivity-based impedance of the object, daejnea.control.passivity)"),
    Option("model_error", ("control.model_error",)),
    Option("hold_compensation", ("control.hold_compensation",), flag_name="hold",
           words={"extrapolated": True, "plain": False},
           help="feedback linearization's torque over a period: the law extrapolated to mid-period or held "
                "as computed"),
    Option("model_seed", ("control.model_seed",), flag=False),
    Option("compensate_friction", ("control.compensate_friction",), flag=False),
    Option("friction_velocity", ("control.friction_velocity",), flag=False),
    Option("velocity_filter", ("sensing.velocity_filter",), metavar="HZ"),
    Option("torque_limit", ("sensing.torque_limit",), type=torque_limit, metavar="effort|N_M"),
    Option("seed", ("sensing.seed", "control.model_seed"),
           help="seed of the noise and of --model-spread"),
    Option("viscous", ("dissipation.viscous",), flag=False, axis="[N m s/rad] >= 0"),
    Option("coulomb", ("dissipation.coulomb",), flag=False, axis="[N m] >= 0"),
    Option("friction", parts=("viscous", "coulomb"), type=numbers(2), metavar="VISCOUS,COULOMB",
           help="plant motor friction: viscous [N m s/rad] and Coulomb [N m] (see daejnea.robots.losses)"),
    Option("static_friction", ("dissipation.static_friction",), type=float, metavar="S",
           axis="[N m] >= the Coulomb level", help="plant breakaway (static) friction [N m], >= the Coulomb level"),
    Option("stribeck_velocity", ("dissipation.stribeck_velocity",), metavar="V_S", axis="[rad/s] > 0"),
    Option("load_friction", ("dissipation.load_friction",), type=float, metavar="MU", axis="a coefficient >= 0",
           help="plant load-dependent friction: adds MU |tau_e| to the Coulomb and static levels"),
    Option("friction_model", ("dissipation.friction_model",), axis="stick-slip or tanh"),
    Option("coulomb_velocity", ("dissipation.coulomb_velocity",), flag=False, axis="[rad/s] > 0"),
    Option("engine", ("engine",), flag=False),
    Option("wrist_sensor", ("sensing.wrist_sensor",), type=float, metavar="SIGMA_N"),
)}
