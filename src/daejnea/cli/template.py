"""``daejnea robot-template``: a commented robot file to fill in for a URDF."""

from __future__ import annotations

import argparse
from pathlib import Path

from daejnea.cli.common import Command
from daejnea.core.errors import DaejneaError


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("urdf", help="the URDF of the dual arm")
    parser.add_argument("--out", default=None, help="write the robot file here (default: print it)")
    parser.add_argument("--force", action="store_true", help="overwrite an existing --out file")


def run(args: argparse.Namespace) -> int:
    from daejnea.robots.template import robot_template

    text = robot_template(args.urdf, out=args.out)
    if args.out is None:
        print(text)
        return 0
    out = Path(args.out)
    if out.exists() and not args.force:
        raise DaejneaError(f"{out} exists; pass --force to overwrite it")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text)
    print(f"wrote {out}: fill in the values marked FILL IN and check those marked GUESS, then try "
          f"`daejnea info --robot {out}`")
    return 0


COMMAND = Command("robot-template", "write a commented robot file (TOML) to fill in for a URDF",
                  configure, run)
