"""The grasp held by friction on the MuJoCo contact plant (docs/friction-grasp.md): the paper's motion with
contact pads on the hands, the least squeeze that holds, fl and robust, exact model.

    python scripts/friction_grasp.py [--duration 2.0] [--friction 0.5 0.8] [--models point patch]

For each friction and contact model (both hands alike; the patch a 4 x 4 cm pad, the soft finger a
torsional friction of 1 cm), the plan's least squeeze and least cone margin, then each controller on the
MuJoCo twin whose object is a free body held by the pads: the largest slip of a hand on the object
(``grasp_slip_max_m``), whether it was dropped, the late object error and the internal force's peak.
Prints a Markdown table.
"""

from __future__ import annotations

import argparse
import dataclasses
import math

from daejnea.robots import GraspContact, HandContact, load_robot
from daejnea.study.experiment import run_experiment
from daejnea.study.metrics import plan_summary
from daejnea.study.scenario import Scenario

MODELS = {"point": HandContact(), "soft-finger": HandContact("soft-finger", torsion=0.01),
          "patch": HandContact("patch", pad=(0.04, 0.04))}


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=2.0)
    parser.add_argument("--friction", type=float, nargs="+", default=[0.5, 0.8])
    parser.add_argument("--models", nargs="+", default=["point", "patch"], choices=list(MODELS))
    parser.add_argument("--controllers", nargs="+", default=["fl", "robust"])
    args = parser.parse_args(argv)
    paper = load_robot("paper")
    print("| friction | contact | controller | planned squeeze peak [N] | least cone margin [N] | slip max [m] "
          "| dropped | late error max [m] | internal force peak [N] |")
    print("|---|---|---|---|---|---|---|---|---|")
    for mu in args.friction:
        for name in args.models:
            hand = MODELS[name]
            arm = dataclasses.replace(paper, contact=GraspContact("friction", mu, 0.5, math.inf, (hand, hand)))
            scenario = Scenario(arm).with_options(controllers=tuple(args.controllers), duration=args.duration,
                                                  engine="mujoco")
            result = run_experiment(scenario, progress=False)
            summary = plan_summary(result.plan, result.planned.system.system.grasp)
            for ctrl, run in result.runs.items():
                m = run.metrics
                print(f"| {mu:g} | {name} | {ctrl} | {summary['peak_internal_force']:.2f} | "
                      f"{summary['cone_margin_min_N']:.2f} | {m['grasp_slip_max_m']:.2e} | "
                      f"{'yes' if m['grasp_dropped'] else 'no'} | {m['object_position_error_late_max_m']:.2e} | "
                      f"{m['internal_force_peak_N']:.2f} |", flush=True)


if __name__ == "__main__":
    main()
