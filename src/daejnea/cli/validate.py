"""``daejnea validate``: the simulator against MuJoCo and the closed chain."""

from __future__ import annotations

import argparse

from daejnea.cli.common import Command


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", default="daejnea-out/validate",
                        help="folder for plots and validate.npz (default %(default)s)")
    parser.add_argument("--json", default=None, help="write the max errors as JSON to this file")


def run(args: argparse.Namespace) -> int:
    from daejnea.sim.validation import format_validation, run_validation

    summary = run_validation(args.out, args.json, progress=True)
    for line in format_validation(summary):
        print(line)
    return 0 if summary["passed"] else 1


COMMAND = Command("validate", "validate the simulator against MuJoCo (Section V.A) and the closed chain; exit 1 if a "
                  "comparison exceeds its tolerance",
                  configure, run)
