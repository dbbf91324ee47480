"""``daejnea bench``: the recursion timed against Pinocchio."""

from __future__ import annotations

import argparse

from daejnea.cli.common import Command


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--quick", action="store_true",
                        help="fewer repetitions, no robot-loading and cold-start measurements")


def run(args: argparse.Namespace) -> int:
    from daejnea.bench import run_bench

    for line in run_bench(quick=args.quick).lines():
        print(line)
    return 0


COMMAND = Command("bench", "time the recursion against pinocchio.rnea (ratios measured in the same run)",
                  configure, run)
