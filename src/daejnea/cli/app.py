"""The ``daejnea`` command line.

Each subcommand is a module of this package holding one :class:`~daejnea.cli.common.Command`: a
function that adds its arguments to its parser and a function that runs it and returns the exit
code. Add a subcommand by writing such a module and appending its ``COMMAND`` to :data:`COMMANDS`.

Every :class:`~daejnea.core.errors.DaejneaError` becomes one line ``daejnea: error: <message>`` on
stderr and exit code 2, without a traceback; so does a usage error (unknown option or value).
``plan`` and ``simulate`` refuse a motion that crosses a joint limit (one line: which joint, which limit,
where, by how much; ``--allow-limit-violations`` plans it anyway) and print every joint limit the motion
crosses; with ``--strict`` a crossed
limit makes the exit code 1. The library's log messages (``logging``) are shown: INFO on stdout
with the command's output, warnings on stderr.
"""

from __future__ import annotations

import argparse
import logging
import os
import re
import sys

from daejnea.cli import bench, excite, identify, info, plan, play, simulate, sweep, template, validate
from daejnea.cli.common import Command
from daejnea.core.errors import DaejneaError

__all__ = ["COMMANDS", "Command", "build_parser", "main"]

#: The subcommands, in the order of ``daejnea --help``.
COMMANDS: list[Command] = [bench.COMMAND, excite.COMMAND, identify.COMMAND, info.COMMAND, plan.COMMAND,
                           play.COMMAND, template.COMMAND, simulate.COMMAND, validate.COMMAND, sweep.COMMAND]


_NEGATIVE_VALUE = re.compile(r"^-\.?\d")  # -2,-2  -1e-3  -.5


class _Parser(argparse.ArgumentParser):
    """argparse with usage errors as one line, like every other error of the command line.

    A value that starts with a minus sign (``--ct-poles -2,-2``, ``--squeeze -1e-3``) is taken as
    the option's value, not as another option.
    """

    def parse_known_args(self, args=None, namespace=None):
        args = list(sys.argv[1:] if args is None else args)
        takes_value = {s for a in self._actions if a.nargs is None and a.option_strings for s in a.option_strings}
        joined, i = [], 0
        while i < len(args):
            if args[i] in takes_value and i + 1 < len(args) and _NEGATIVE_VALUE.match(args[i + 1]):
                joined.append(f"{args[i]}={args[i + 1]}")
                i += 2
            else:
                joined.append(args[i])
                i += 1
        return super().parse_known_args(joined, namespace)

    def error(self, message):
        self.exit(2, f"daejnea: error: {message} (see `{self.prog} --help`)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="daejnea",
        description="Dynamics and control of dual-arm robots with elastic joints (the DA-EJNEA).",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for cmd in COMMANDS:
        p = sub.add_parser(cmd.name, help=cmd.help, description=cmd.help)
        cmd.configure(p)
        p.set_defaults(run=cmd.run)
    return parser


class _OneLine(logging.Formatter):
    """INFO as the message (stdout, with the command's output); warnings as ``daejnea: warning: ...``."""

    def format(self, record):
        text = " ".join(super().format(record).split())
        return text if record.levelno < logging.WARNING else f"daejnea: {record.levelname.lower()}: {text}"


def _log_handlers() -> list[logging.Handler]:
    """The library's log to the terminal: INFO on stdout, warnings and errors on stderr."""
    info = logging.StreamHandler(sys.stdout)
    info.addFilter(lambda record: record.levelno < logging.WARNING)
    warn = logging.StreamHandler(sys.stderr)
    warn.setLevel(logging.WARNING)
    logger = logging.getLogger("daejnea")
    for h in (info, warn):
        h.setFormatter(_OneLine("%(message)s"))
        logger.addHandler(h)
    logger.setLevel(logging.INFO)
    return [info, warn]


def main(argv: list[str] | None = None) -> int:
    """Run the command line with ``argv`` (default ``sys.argv[1:]``); return the exit code."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse: --help (0) or a usage error (2), already printed
        return exc.code if isinstance(exc.code, int) else 2
    handlers = _log_handlers()
    try:
        return int(args.run(args))
    except DaejneaError as exc:
        message = " ".join(str(exc).split())  # one line, whatever the message holds
        print(f"daejnea: error: {message}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # the output's reader stopped (`daejnea info | head`): not an error
        sys.stdout = open(os.devnull, "w")  # noqa: SIM115 - Python flushes stdout again at exit
        return 0
    except OSError as exc:  # a path that cannot be written or read
        where = f"{exc.filename!r}: " if exc.filename else ""
        print(f"daejnea: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 2
    finally:
        for h in handlers:
            logging.getLogger("daejnea").removeHandler(h)

