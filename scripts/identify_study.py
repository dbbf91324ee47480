"""The identification table (docs/identification.md): excite, simulate at realistic sensing, identify, on
four dual arms.

    python scripts/identify_study.py [--draws 20] [--workers 2] [--duration 20] [--out daejnea-out/identify_study]

For each robot (the paper's, Baxter, the PR2 example, the TALOS light-wrist example) and each draw, the true
robot is its robot file with every joint's K and B and the payload's mass off by their own uniform random
fraction within +-10%. The excitation motion of ``daejnea excite`` (one pass of ``--duration`` s, its
default 20 s, computed on the robot file) runs on that true plant under the robust controller with the robot
file as its model, at realistic sensing (20-bit encoders on both sides, differenced velocities, noise 1e-5
rad and 1e-3 rad/s); ``daejnea identify`` then reads the log. Reported: the error of K and B (median over
the joints and draws, and the worst joint) where identify determined them, how many K and B values it left
at the prior's (not determined), and the error of the payload's mass; then the robot's own task tracked by
fl and by robust with the identified model and with the true one, at the same sensing: the median and max
over the draws of the late max object error.
"""

from __future__ import annotations

import argparse
import csv
import functools
import os
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
from study_pool import pool_rows, realistic_sensing

ROOT = Path(__file__).resolve().parents[1]
ROBOTS = {  # label: (robot, the task's scenario file or None for the paper's motion)
    "paper": ("paper", None),
    "baxter": ("baxter", None),
    "pr2 example": (ROOT / "examples" / "pr2" / "pr2.toml", ROOT / "examples" / "pr2" / "lift_and_turn.toml"),
    "talos light wrists": (ROOT / "examples" / "talos" / "talos.toml",
                           ROOT / "examples" / "talos" / "lift_and_turn.toml"),
}


#: The excitation pass [s] (``--duration``; the workers read it from the environment).
DURATION_ENV = "DAEJNEA_IDENTIFY_STUDY_DURATION"


@functools.cache
def _setup(label):
    from daejnea.identification.excite import excitation_scenario
    from daejnea.robots import load_robot
    from daejnea.study.scenario import Scenario, load_scenario

    spec, task = ROBOTS[label]
    prior = load_robot(spec)
    _, excite, _ = excitation_scenario(prior, duration=float(os.environ.get(DURATION_ENV, "20")))
    return prior, excite, Scenario(prior) if task is None else load_scenario(task)


def run(job) -> dict:
    import logging

    from daejnea.identification import identify
    from daejnea.identification.log import RobotLog
    from daejnea.study.experiment import run_experiment

    logging.disable(logging.WARNING)
    label, draw = job
    prior, excite, task = _setup(label)
    rng = np.random.default_rng(1000 + draw)
    nv = prior.nv
    elastic = prior.elastic.scaled(stiffness_factor=1 + rng.uniform(-0.1, 0.1, nv),
                                   motor_inertia_factor=1 + rng.uniform(-0.1, 0.1, nv))
    p = prior.payload
    payload = type(p)(p.mass * (1 + rng.uniform(-0.1, 0.1)), p.inertia, p.size, p.com)
    truth = replace(prior, elastic=elastic, payload=payload)
    logged = run_experiment(replace(excite, robot=truth, sensing=realistic_sensing(draw)), progress=False,
                            model=prior).runs["robust"].log
    names = prior.joint_names
    lg = RobotLog(logged["t"], tuple(names), *(np.stack([logged[f"{k}_{j}"] for j in names], axis=1)
                                               for k in ("q", "theta", "tau")))
    ident = identify(lg, prior)
    # the errors of the values identify determined; the others keep the prior's and are counted
    known_k = np.array([f.excited["stiffness"] for f in ident.joints])
    known_b = np.array([f.excited["motor_inertia"] for f in ident.joints])
    k_err = np.abs(ident.robot.elastic.stiffness / truth.elastic.stiffness - 1)[known_k]
    b_err = np.abs(ident.robot.elastic.motor_inertia / truth.elastic.motor_inertia - 1)[known_b]
    def stats(e):
        return (float(np.median(e)), float(e.max())) if e.size else (float("nan"), float("nan"))

    (k_med, k_max), (b_med, b_max) = stats(k_err), stats(b_err)
    row = {"robot": label, "draw": draw, "k_median": k_med, "k_max": k_max, "b_median": b_med, "b_max": b_max,
           "mass": float(abs(ident.robot.payload.mass / truth.payload.mass - 1)),
           "unexcited": int((~known_k).sum() + (~known_b).sum()),
           "mass_unknown": int(ident.payload is None or not ident.payload.excited["mass"])}
    scenario = replace(task, robot=truth, sensing=realistic_sensing(draw)).with_options(controllers=("fl", "robust"))
    for which, model in (("identified", ident.robot), ("true", truth)):
        runs = run_experiment(scenario, progress=False, model=model).runs
        for c in ("fl", "robust"):
            m = runs[c].metrics
            row[f"{c}_{which}"] = (float("inf") if m["diverged_at_s"] is not None
                                   else m["object_position_error_late_max_m"])
    return row


def table(rows: list[dict]) -> list[str]:
    out = ["| robot | K error, median | worst joint | B error, median | worst joint | payload mass error, median "
           "| max | K, B not determined | fl, identified model | fl, true model | robust, identified model | "
           "robust, true model |", "|---" * 12 + "|"]

    def dist(v):
        v = np.array(v, float)
        lost = int(np.sum(~np.isfinite(v)))
        fin = v[np.isfinite(v)]
        text = f"{np.median(fin):.2g} / {fin.max():.2g} m" if fin.size else "-"
        return text + (f" ({lost} diverged)" if lost else "")

    for label in ROBOTS:
        mine = [r for r in rows if r["robot"] == label]
        if not mine:
            continue
        k_med = np.nanmedian([r["k_median"] for r in mine])
        b_med = np.nanmedian([r["b_median"] for r in mine])
        out.append(f"| {label} | {_pct(k_med)} | {_pct(np.nanmax([r['k_max'] for r in mine]))} | {_pct(b_med)} | "
                   f"{_pct(np.nanmax([r['b_max'] for r in mine]))} | {_pct(np.median([r['mass'] for r in mine]))} | "
                   f"{_pct(max(r['mass'] for r in mine))} | {int(sum(r['unexcited'] for r in mine))} | "
                   + " | ".join(dist([r[k] for r in mine]) for k in ("fl_identified", "fl_true", "robust_identified",
                                                                     "robust_true")) + " |")
    return out


def _pct(x: float) -> str:
    return f"{100 * x:.2g}%"


def read_rows(path) -> list[dict]:
    """The rows of a ``results.csv`` written by this script, its numbers as floats."""
    with open(path, newline="") as f:
        return [{k: (v if k == "robot" else float(v)) for k, v in r.items()} for r in csv.DictReader(f)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--draws", type=int, default=20)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--duration", type=float, default=20.0, help="the excite pass [s]")
    parser.add_argument("--out", default="daejnea-out/identify_study")
    parser.add_argument("--table", default=None, metavar="RESULTS.csv", help="print the table of a finished study")
    args = parser.parse_args()
    if args.table:
        print("\n".join(table(read_rows(args.table))))
        return
    os.environ[DURATION_ENV] = repr(args.duration)
    jobs = [(label, d) for label in ROBOTS for d in range(args.draws)]
    out = Path(args.out)
    start = time.perf_counter()
    rows = pool_rows(run, jobs, args.workers, out / "results.csv")
    print("\n".join(table(rows)))
    print(f"\n{len(rows)} draws in {time.perf_counter() - start:.0f} s on {args.workers} workers; "
          f"{out / 'results.csv'}")


if __name__ == "__main__":
    main()
