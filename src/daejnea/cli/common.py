"""What the commands share: the :class:`Command` record, the ``--robot`` argument, a positive number's
parser and the limit report (the scenario options' parsers are declared with them,
:mod:`daejnea.study.options`)."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from typing import NamedTuple

import numpy as np


class Command(NamedTuple):
    """One subcommand: ``configure(parser)`` adds its arguments; ``run(args) -> exit code``."""

    name: str
    help: str
    configure: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int]


ROBOT_HELP = "the paper's dual arm, Rethink Baxter, or a robot file (TOML)"


def add_robot(parser: argparse.ArgumentParser, default: str | None = "paper") -> None:
    """``--robot``; without a ``default``, the scenario file's robot (or the paper's) is meant."""
    shown = " (default %(default)s)" if default else " (default: the scenario file's, or paper)"
    parser.add_argument("--robot", default=default, metavar="paper|baxter|FILE.toml", help=ROBOT_HELP + shown)


def fmt_vec(v, digits: int = 4) -> str:
    return "[" + ", ".join(f"{x: .{digits}f}" for x in np.asarray(v, dtype=float).ravel()) + "]"


def positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not np.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text}")
    return value


def report_limits(violations, what: str) -> int:
    """Print the limit report of ``what``; return how many limits were crossed."""
    from daejnea.robots.limits import format_violations

    print("\n".join(format_violations(violations, what)))
    return len(violations)
