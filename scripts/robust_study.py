"""The robustness table of the controllers (docs/model-error.md): fl, robust and ct on four dual arms, at
realistic sensing, over random model spreads.

    python scripts/robust_study.py [--draws 20] [--out daejnea-out/robust_study] [--workers 2]

For each robot (the paper's, Baxter, the PR2 example, the TALOS light-wrist example), each spread
(+-1%, 5%, 10%: every link mass and inertia, the payload's mass and inertia, each joint's K and B in the
controllers' model off by its own uniform random fraction) and each draw (its seed sets the model
error and the noise, shared by the three controllers), one closed-loop run per controller. Sensing:
20-bit encoders on both sides, velocities differenced, noise 1e-5 rad and 1e-3 rad/s, torques
saturated at the robot's effort limits (the PR2 example at 60 N m: its URDF has no counterbalance,
the plan needs 46 N m at the shoulders). Computed torque runs at 2 rad/s (at 20 rad/s it destabilises
the springs). Writes ``results.csv`` (one row a run) and prints the Markdown table: lost runs
(:func:`daejnea.study.metrics.is_lost`) and the median, 90th percentile and max of the object
position error over the second half of each run, over the runs that are not lost.
"""

from __future__ import annotations

import argparse
import csv
import functools
import multiprocessing
from dataclasses import replace
from pathlib import Path

import numpy as np
from study_pool import realistic_sensing, run_study

ROOT = Path(__file__).resolve().parents[1]
ROBOTS = {  # label: (scenario file or robot, torque limit)
    "paper": (None, "effort"),
    "baxter": (None, "effort"),
    "pr2 example": (ROOT / "examples" / "pr2" / "lift_and_turn.toml", 60.0),
    "talos light wrists": (ROOT / "examples" / "talos" / "lift_and_turn.toml", "effort"),
}
SPREADS = (0.01, 0.05, 0.1)
CONTROLLERS = ("fl", "robust", "ct")
KEYS = ("object_position_error_late_max_m", "object_position_error_max_m", "joint_error_max_rad",
        "motor_torque_peak_Nm", "saturated_fraction", "diverged_at_s")


@functools.cache
def _base(label: str):
    from daejnea.robots import load_robot
    from daejnea.study.scenario import Scenario, load_scenario

    path, _ = ROBOTS[label]
    if path is None:
        return Scenario(load_robot(label))
    return load_scenario(path)


def run(job: tuple) -> dict:
    from daejnea.study.experiment import run_experiment

    label, spread, draw, controller = job
    _, limit = ROBOTS[label]
    scenario = replace(_base(label), sensing=realistic_sensing(draw, limit)).with_options(
        controllers=(controller,), model_spread=spread, model_seed=draw, ct_poles=(-2.0, -2.0))
    m = run_experiment(scenario, progress=False).runs[controller].metrics
    return {"robot": label, "spread": spread, "draw": draw, "controller": controller, **{k: m[k] for k in KEYS}}


def table(rows: list[dict]) -> list[str]:
    from daejnea.study.metrics import is_lost

    out = ["| robot | spread | controller | lost | late error median | 90% | max | robust better than ct |",
           "|---|---|---|---|---|---|---|---|"]
    for label in ROBOTS:
        for spread in SPREADS:
            mine = [r for r in rows if r["robot"] == label and r["spread"] == spread]
            by = {c: {r["draw"]: r for r in mine if r["controller"] == c} for c in CONTROLLERS}
            for c in CONTROLLERS:
                runs = list(by[c].values())
                kept = [float(r["object_position_error_late_max_m"]) for r in runs if not is_lost(r)]
                lost = len(runs) - len(kept)
                stats = (f"{np.median(kept):.2g} m | {np.percentile(kept, 90):.2g} m | {max(kept):.2g} m" if kept
                         else "| |")
                better = ""
                if c == "robust":
                    pairs = [(r, by["ct"][d]) for d, r in by[c].items() if d in by["ct"]]
                    wins = sum(not is_lost(r) and (is_lost(o) or float(r["object_position_error_late_max_m"])
                                                   < float(o["object_position_error_late_max_m"])) for r, o in pairs)
                    better = f"{wins} of {len(pairs)}"
                out.append(f"| {label} | +-{spread:.0%} | {c} | {lost} of {len(runs)} | {stats} | {better} |")
    return out


def read_rows(path) -> list[dict]:
    """The rows of a ``results.csv`` written by this script (numbers as floats, ``diverged_at_s`` None or a
    float), e.g. to print the table of an interrupted study."""
    rows = []
    with open(path, newline="") as f:
        for r in csv.DictReader(f):
            r["spread"], r["draw"] = float(r["spread"]), int(r["draw"])
            r["diverged_at_s"] = None if r["diverged_at_s"] in ("", "None") else float(r["diverged_at_s"])
            rows.append(r)
    return rows


def engines(label: str) -> list[str]:
    """The exact model with perfect sensing on the project's plant and on MuJoCo's: per controller, the
    late max object error [m] on each (the MuJoCo twin's soft weld is compliance no controller models)."""
    from daejnea.study.experiment import run_experiment
    from daejnea.study.metrics import is_lost

    base = _base(label).with_options(ct_poles=(-2.0, -2.0), controllers=CONTROLLERS)
    own, mujoco = (run_experiment(base.with_options(engine=e), progress=False) for e in ("own", "mujoco"))
    cells = []
    for c in CONTROLLERS:
        a, b = (r.runs[c].metrics for r in (own, mujoco))
        show = [("lost" if is_lost(m) else f"{m['object_position_error_late_max_m']:.2g} m") for m in (a, b)]
        cells.append(f"| {label} | {c} | {show[0]} | {show[1]} |")
    return cells


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--draws", type=int, default=20)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", default="daejnea-out/robust_study")
    parser.add_argument("--engines", action="store_true",
                        help="only the table of the exact model on the project's plant and on MuJoCo's")
    parser.add_argument("--table", default=None, metavar="RESULTS.csv", help="print the table of a finished study")
    args = parser.parse_args()
    if args.table:
        print("\n".join(table(read_rows(args.table))))
        return
    if args.engines:
        with multiprocessing.get_context("spawn").Pool(args.workers) as pool:
            tables = pool.map(engines, list(ROBOTS))
        print("| robot | controller | own plant | MuJoCo plant |\n|---|---|---|---|")
        print("\n".join(line for t in tables for line in t))
        return
    jobs = [(label, s, d, c) for label in ROBOTS for s in SPREADS for d in range(args.draws) for c in CONTROLLERS]
    run_study(run, jobs, args.workers, Path(args.out), table)


if __name__ == "__main__":
    main()
