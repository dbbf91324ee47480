"""Holding the object (docs/passivity.md): robust's internal-force loop and the passivity controller on four dual
arms, at realistic sensing, over random model spreads, and their response to a push.

    python scripts/passivity_study.py [--draws 10] [--out daejnea-out/passivity_study] [--workers 2]
    python scripts/passivity_study.py --push

For each robot (the paper's, Baxter, the PR2 example, the TALOS light-wrist example), each spread (+-10%,
+-30%: every link mass and inertia, the payload's, each joint's K and B in the controllers' model off by
its own uniform random fraction) and each draw (its seed sets the model error and the noise, shared by the
controllers), one closed-loop run per controller with a planned squeeze of 4 N. Sensing: 20-bit encoders on
both sides, velocities differenced, noise 1e-5 rad and 1e-3 rad/s, torques saturated at the robot's effort
limits (the PR2 example at 60 N m). Prints the lost runs, the late error (median, 90th percentile, max over
the runs not lost) and the internal force's error against the plan (max over the run and over its second
half, worst of the runs not lost). ``--push``: each robot held at rest (exact model, perfect sensing), 10 N
along each base axis for 4 s: the deflection at the push's end against the commanded ``f / k``.
"""

from __future__ import annotations

import argparse
import functools
from dataclasses import replace
from pathlib import Path

import numpy as np
from robust_study import ROBOTS
from study_pool import realistic_sensing, run_study

#: Robots outside the examples (``--robots``): the G1 humanoid's arms and its task of docs/limits.md, its
#: plant without the drive losses of its robot file (like the four's: the controllers compensate no friction).
OUTSIDE = {"g1": (Path(__file__).resolve().parent / "limits_robots" / "g1_task.toml", "effort")}
ALL_ROBOTS = {**ROBOTS, **OUTSIDE}
SPREADS = (0.1, 0.3)
CONTROLLERS = ("fl", "robust", "passivity")
SQUEEZE = 4.0
KEYS = ("object_position_error_late_max_m", "object_position_error_max_m", "internal_force_error_max_N",
        "internal_force_error_late_max_N", "saturated_fraction", "diverged_at_s")


@functools.cache
def _base(label: str):
    from daejnea.robots import load_robot
    from daejnea.study.scenario import Scenario, load_scenario

    path, _ = ALL_ROBOTS[label]
    scenario = Scenario(load_robot(label)) if path is None else load_scenario(path)
    if label in OUTSIDE:
        from daejnea.sim.plant import Dissipation

        scenario = replace(scenario, dissipation=Dissipation())
    return replace(scenario, task=replace(scenario.task, squeeze=SQUEEZE))


def run(job: tuple) -> dict:
    from daejnea.study.experiment import run_experiment

    label, spread, draw, controller = job
    _, limit = ALL_ROBOTS[label]
    scenario = replace(_base(label), sensing=realistic_sensing(draw, limit)).with_options(
        controllers=(controller,), model_spread=spread, model_seed=draw)
    m = run_experiment(scenario, progress=False).runs[controller].metrics
    return {"robot": label, "spread": spread, "draw": draw, "controller": controller, **{k: m[k] for k in KEYS}}


def table(rows: list[dict]) -> list[str]:
    from daejnea.study.metrics import is_lost

    out = ["| robot | spread | controller | lost | late error median | 90% | max | internal force error max "
           "| ... second half |", "|---|---|---|---|---|---|---|---|---|"]
    for label in ALL_ROBOTS:
        for spread in SPREADS:
            for c in CONTROLLERS:
                runs = [r for r in rows if r["robot"] == label and r["spread"] == spread and r["controller"] == c]
                if not runs:
                    continue
                kept = [r for r in runs if not is_lost(r)]
                late = [float(r["object_position_error_late_max_m"]) for r in kept]
                stats = (f"{np.median(late):.2g} m | {np.percentile(late, 90):.2g} m | {max(late):.2g} m | "
                         f"{max(float(r['internal_force_error_max_N']) for r in kept):.2g} N | "
                         f"{max(float(r['internal_force_error_late_max_N']) for r in kept):.2g} N"
                         if kept else "| | | |")
                out.append(f"| {label} | +-{spread:.0%} | {c} | {len(runs) - len(kept)} of {len(runs)} | {stats} |")
    return out


def push(label: str) -> list[str]:
    """10 N along each base axis on the object held at rest (exact model): the deflection at the push's end
    against the commanded ``f / k``, and the recovery time."""
    from daejnea.control.passivity import PassivityControl
    from daejnea.sim.loop import Push
    from daejnea.study.experiment import plan_scenario, run_experiment
    from daejnea.study.scenario import SinusoidMotion

    base = _base(label)
    cells = []
    for axis in range(3):
        force = [0.0, 0.0, 0.0]
        force[axis] = 10.0
        task = replace(base.task, duration=8.0, squeeze=SQUEEZE, motion=SinusoidMotion(amplitude=0.0),
                       push=Push(0.2, 4.0, tuple(force)))
        scenario = replace(base, task=task).with_options(controllers=("passivity", "robust"))
        planned = plan_scenario(scenario, progress=False)
        runs = run_experiment(scenario, progress=False, planned=planned).runs
        # the commanded impedance (the default one is the springs' share, computed by the controller)
        k = PassivityControl(planned.system.system, planned.plan, planned.scenario.task.dt,
                             planned.scenario.control.passivity).gains.stiffness
        p, r = runs["passivity"].metrics, runs["robust"].metrics
        # the commanded stiffness is along the object's axes: f / k along the base axis at the plan's start
        R = runs["passivity"].object_pose[0, :3, :3]
        commanded = float(np.linalg.norm(R @ ((R.T @ np.array(force)) / np.array(k))))
        recovery = "-" if p["push_recovery_s"] is None else f"{p['push_recovery_s']:.2f} s"
        cells.append(f"| {label} | {'xyz'[axis]} | {commanded:.3g} m | {p['push_deflection_end_m']:.3g} m "
                     f"({p['push_deflection_end_m'] / commanded - 1:+.1%}) | {recovery} | "
                     f"{r['push_deflection_end_m']:.3g} m |")
    return cells


def main() -> None:
    import multiprocessing

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--draws", type=int, default=10)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", default="daejnea-out/passivity_study")
    parser.add_argument("--robots", default=",".join(ROBOTS), help="comma-separated labels of ROBOTS, or "
                        + ", ".join(OUTSIDE))
    parser.add_argument("--controllers", default=",".join(CONTROLLERS), help="comma-separated, of " +
                        ", ".join(CONTROLLERS))
    parser.add_argument("--push", action="store_true", help="only the push table")
    args = parser.parse_args()
    robots = [r.strip() for r in args.robots.split(",")]
    controllers = [c.strip() for c in args.controllers.split(",")]
    if not set(controllers) <= set(CONTROLLERS):
        parser.error(f"--controllers: of {', '.join(CONTROLLERS)}, got {args.controllers!r}")
    if args.push:
        with multiprocessing.get_context("spawn").Pool(args.workers) as pool:
            tables = pool.map(push, robots)
        print("| robot | push along | commanded f/k | passivity deflection | its recovery | robust deflection |\n"
              "|---|---|---|---|---|---|")
        print("\n".join(line for t in tables for line in t))
        return
    jobs = [(label, s, d, c) for label in robots for s in SPREADS for d in range(args.draws) for c in controllers]
    run_study(run, jobs, args.workers, Path(args.out), table)


if __name__ == "__main__":
    main()
