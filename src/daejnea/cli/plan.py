"""``daejnea plan``: the DA-EJNEA plan of a scenario, its limits checked, written as an npz."""

from __future__ import annotations

import argparse

from daejnea.cli.common import Command, report_limits
from daejnea.cli.options import add_task_arguments, scenario_from_args


def configure(parser: argparse.ArgumentParser) -> None:
    add_task_arguments(parser)
    parser.add_argument("--out", required=True, help="output .npz file")


def run(args: argparse.Namespace) -> int:
    from daejnea.study.experiment import plan_scenario
    from daejnea.study.metrics import plan_summary

    scenario = scenario_from_args(args)
    planned = plan_scenario(scenario, allow_violations=args.allow_limit_violations)
    scenario = planned.scenario  # retimed if its timing asked for it
    plan = planned.plan
    path = plan.save(args.out)
    summary = plan_summary(plan, planned.system.system.grasp)
    task = scenario.task
    peak = summary["peak_motor_torque"]
    worst = max(peak, key=peak.get)
    print(f"plan: robot {scenario.robot.name}, {summary['samples']} samples over {summary['duration']:.3f} s "
          f"(dt {task.dt:g} s), squeeze {task.squeeze:g} N -> {path}")
    print(f"  peak motor torque {peak[worst]:.3f} N m (joint {worst}); per joint: "
          + ", ".join(f"{v:.2f}" for v in peak.values()))
    print(f"  peak internal force (squeeze) {summary['peak_internal_force']:.3f} N, worst closure residual "
          f"{summary['worst_closure_residual']:.2e} m/rad, wall time {planned.wall_time:.2f} s")
    if abs(summary["duration"] - planned.given_duration) > 1e-9 * planned.given_duration:
        print(f"  timing {task.timing}: the task's {planned.given_duration:g} s retimed to {summary['duration']:g} s "
              f"within the drives' limits ({planned.plans} plans)")
    if "cone_margin_min_N" in summary:  # a grasp held by friction
        print(f"  grasp held by friction ({scenario.robot.contact.text()}): least cone margin "
              f"{summary['cone_margin_min_N']:.3f} N (hand {summary['cone_margin_min_hand']}, t = "
              f"{summary['cone_margin_min_time_s']:.3f} s); the margin over time is the plan's cone_margin")
    crossed = report_limits(planned.violations, "plan")
    return 1 if crossed and args.strict else 0


COMMAND = Command("plan", "plan the object's motion with the DA-EJNEA, check the joint limits, write an npz",
                  configure, run)
