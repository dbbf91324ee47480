"""Flags from declarations: the scenario options (:data:`~daejnea.study.options.OPTIONS`) of ``daejnea
plan`` and ``daejnea simulate``, and the declared fields of a parameter dataclass (``daejnea excite``).

Every flag's parser, choices, help and the default its help shows come from the declaration; no flag
is parsed or mapped by hand. A scenario option's flag defaults to None (not given: the scenario file's
value, or the field's default, holds); :func:`scenario_from_args` applies the flags given.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Iterable
from typing import Any

from daejnea.cli.common import add_robot, positive_float
from daejnea.config.schema import Param, field_default, params
from daejnea.core.errors import DaejneaError

__all__ = ["CONTROL_OPTIONS", "LOOP_OPTIONS", "TASK_OPTIONS", "add_fields", "add_loop_arguments", "add_option",
           "add_task_arguments", "scenario_from_args"]

#: The scenario options that plan and simulate take as flags, in the order of their help; then simulate's
#: controller options and its loop options.
TASK_OPTIONS = ("duration", "dt", "squeeze", "amplitude", "frequency", "ik", "redundancy", "timing",
                "limit_margin")
CONTROL_OPTIONS = ("controllers", "fl_poles", "ct_poles", "model_error")
LOOP_OPTIONS = ("encoder_counts", "noise", "velocity", "velocity_filter", "delay", "torque_limit",
                "hold_compensation", "observer", "model_spread", "seed", "stiffness_scale", "spring_damping", "plant",
                "friction", "static_friction", "stribeck_velocity", "load_friction", "friction_model",
                "wrist_sensor")


def _argument_type(parse: Callable[[str], Any]) -> Callable[[str], Any]:
    """``parse`` with its errors as argparse's one-line usage errors."""
    def convert(text: str) -> Any:
        try:
            return parse(text)
        except (DaejneaError, ValueError) as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None

    convert.__name__ = getattr(parse, "__name__", "value")
    return convert


def _words(words: dict[str, Any]) -> Callable[[str], Any]:
    def parse(text: str) -> Any:
        if text not in words:
            raise argparse.ArgumentTypeError(f"invalid choice {text!r} (choose from {', '.join(words)})")
        return words[text]

    return parse


def _flag_kwargs(p: Param, *, type: Callable[[str], Any] | None = None) -> dict[str, Any]:
    """argparse's ``type`` or ``choices`` of a field declared by ``p``."""
    if type is not None:
        return {"type": _argument_type(type)}
    if p.choices is not None:
        return {"choices": p.choices}
    if p.kind == "number":
        return {"type": positive_float if p.minimum == "> 0" else float}
    if p.kind == "integer":
        return {"type": int if p.minimum is None else _at_least(int(p.minimum))}
    return {}


def _at_least(minimum: int) -> Callable[[str], int]:
    """An integer's parser that rejects one below ``minimum`` (its declared range)."""
    def integer(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be >= {minimum}, got {value}")
        return value

    return integer


def add_option(parser, name: str) -> None:
    """The flag of the scenario option ``name``: its parser, choices, help and shown default from its
    declaration (:class:`~daejnea.study.options.Option`); its value None unless given."""
    from daejnea.study.options import OPTIONS

    option = OPTIONS[name]
    kw: dict[str, Any] = {"default": None, "dest": name, "help": option.help_text}
    if option.words is not None:
        kw.update(type=_words(option.words), metavar="|".join(option.words))
    else:
        kw.update(_flag_kwargs(option.param, type=option.type))
    if option.metavar is not None:
        kw["metavar"] = option.metavar
    parser.add_argument(option.flag_text, **kw)


def add_fields(parser, cls, names: Iterable[str] | None = None) -> None:
    """A flag ``--name`` per declared field of the parameter dataclass ``cls`` (``names``: these; default
    every readable one), defaulting to the field's default, its help the field's with its unit and
    default."""
    from daejnea.study.options import default_text

    spec = params(cls)
    for name in names if names is not None else [k for k, p in spec.items() if p.kind is not None]:
        p, default = spec[name], field_default(cls, name)
        parser.add_argument("--" + name.replace("_", "-"), default=default, **_flag_kwargs(p),
                            help=f"{p.help}{p.unit_text} (default {default_text(default)})")


def add_task_arguments(parser: argparse.ArgumentParser) -> None:
    """The scenario of `plan` and `simulate`: a file, and options that override it."""
    parser.add_argument("--scenario", default=None, metavar="FILE.toml",
                        help="a scenario file (robot, task, controllers); the options below override it")
    add_robot(parser, default=None)
    for name in TASK_OPTIONS:
        add_option(parser, name)
    parser.add_argument("--strict", action="store_true", help="exit with code 1 if a joint limit is crossed")
    parser.add_argument("--allow-limit-violations", action="store_true",
                        help="plan a motion that crosses a joint limit anyway, with warnings (by default it is "
                             "refused)")


def add_loop_arguments(parser: argparse.ArgumentParser) -> None:
    """The loop as a real robot sees it (simulate; each overrides the scenario file's)."""
    g = parser.add_argument_group("the loop as a real robot sees it: sensing, actuation, plant losses")
    for name in LOOP_OPTIONS:
        add_option(g, name)


def scenario_from_args(args: argparse.Namespace):
    """The scenario of ``--scenario`` (or the default one: the paper's experiment on ``--robot``) with
    every scenario option given on the command line applied
    (:meth:`~daejnea.study.scenario.Scenario.with_options`)."""
    from daejnea.robots import load_robot
    from daejnea.study.options import OPTIONS
    from daejnea.study.scenario import Scenario, load_scenario

    robot = None if args.robot is None else load_robot(args.robot, visuals=False)
    if args.scenario is not None:
        scenario = load_scenario(args.scenario, robot=robot)
    else:
        scenario = Scenario(robot if robot is not None else load_robot("paper", visuals=False))
    given = {name: getattr(args, name) for name in OPTIONS if getattr(args, name, None) is not None}
    return scenario.with_options(**given)
