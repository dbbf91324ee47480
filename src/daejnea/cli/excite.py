"""``daejnea excite``: a scenario whose motion excites every joint and the payload, within the limits."""

from __future__ import annotations

import argparse
from pathlib import Path

from daejnea.cli.common import Command, add_robot
from daejnea.cli.options import add_fields


def configure(parser: argparse.ArgumentParser) -> None:
    add_robot(parser)
    from daejnea.identification.excite import Excitation

    add_fields(parser, Excitation)
    parser.add_argument("--focus", default=None, metavar="IDENTIFIED.toml",
                        help="a second pass: the robot file `identify` wrote; the motion aims at the joints it "
                             "left undetermined (instead of --robot)")
    parser.add_argument("--out", required=True, metavar="EXCITE.toml", help="the scenario file to write")


def run(args: argparse.Namespace) -> int:
    from daejnea.identification.excite import excitation_scenario, scenario_text, undetermined_joints
    from daejnea.robots import load_robot

    robot = load_robot(args.robot if args.focus is None else args.focus)
    focus = None if args.focus is None else undetermined_joints(robot)
    if focus == []:
        print(f"excite: {args.focus} leaves no joint undetermined: no second pass needed")
        return 0
    if focus:
        print(f"excite: aimed at {', '.join(focus)}")
    points, _, scale = excitation_scenario(robot, duration=args.duration, dt=args.dt, squeeze=args.squeeze,
                                           seed=args.seed, focus=focus)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(scenario_text(robot, points, duration=args.duration, dt=args.dt, squeeze=args.squeeze, out=out,
                                 seed=args.seed, scale=scale))
    stretch = max(float(p.get("stretch", 1.0)) for p in points)
    print(f"wrote {out}: {len(points)} waypoints over {args.duration:g} s within the limits of {robot.name} "
          f"(phase timings stretched x{stretch:.3g} at most, amplitudes x{scale:.3g} or more); run it "
          f"(`daejnea simulate --scenario {out}`), then "
          f"`daejnea identify` its log")
    return 0


COMMAND = Command("excite", "write a scenario whose motion excites every joint's motor side, its friction and the "
                  "payload, within the limits",
                  configure, run)
