"""The study of docs/limits.md: tasks of growing size on Baxter, the PR2 example, the TALOS example and robots
outside the examples (Unitree G1, PAL TIAGo++ and two Franka Emika Pandas side by side, robot files in
``scripts/limits_robots/``), under the minimum-norm and the joint-limit redundancy laws.

    python scripts/limits_study.py [--sizes 0.5,1,1.5,2] [--robots g1,tiago++]

The task: the box moved by ``size`` x (4 cm, 0, 2 cm) and turned by ``size`` x 0.35 rad about the base z
axis, one way, then the other, then back, over 3 s. Per robot, size and law: the worst use of each limit
by the task as given (position: the largest excursion beyond a bound [rad]; velocity, effort, torque rate:
the largest |value| / limit), the duration the time scaling needs (timing "scaled"; or the one line of its
refusal) and the robust controller's closed loop on that plan, on the exact model and on models whose every
dynamic parameter is 10% too large and 10% too small (``model_error`` +-0.1): its worst object position error
and the limits it crosses (each kind with its worst |value| / limit; a run's torque rate is the step of its
held command, the first one's from the plant's holding torque, :func:`daejnea.study.metrics.command_rate`).
Prints the Markdown table.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
OUTSIDE = Path(__file__).resolve().parent / "limits_robots"
ROBOTS = {"baxter": "baxter", "pr2 example": ROOT / "examples" / "pr2" / "pr2.toml",
          "talos light wrists": ROOT / "examples" / "talos" / "talos.toml",
          "g1": OUTSIDE / "g1.toml", "tiago++": OUTSIDE / "tiago_dual.toml", "two pandas": OUTSIDE / "two_pandas.toml"}
#: The controllers' model errors of the robust runs (the exact model, every parameter 10% too large, too small).
MODEL_ERRORS = (0.0, 0.1, -0.1)


def task(size: float, redundancy: str, timing: str):
    from daejnea.study.task import Task, Waypoint, WaypointMotion

    xyz, rpy = (0.04 * size, 0.0, 0.02 * size), (0.0, 0.0, 0.35 * size)
    neg = tuple(-x for x in xyz), tuple(-r for r in rpy)
    w = WaypointMotion((Waypoint(1.0, xyz, rpy), Waypoint(2.0, *neg), Waypoint(3.0)))
    return Task(duration=3.0, dt=1e-3, squeeze=2.0, motion=w, redundancy=redundancy, timing=timing)


def worst_use(robot, plan) -> dict:
    """The worst use of each limit: position excursion beyond a bound [rad] (0: inside), else |x| / limit."""
    from daejnea.planning.time_scaling import limit_ratios

    q = plan.q[:, 0]
    beyond = np.maximum(q - robot.limits.upper, robot.limits.lower - q).max()
    return {"position": float(max(beyond, 0.0)), **limit_ratios(robot.limits, plan)}


def row(label: str, size: float, redundancy: str) -> list[str]:
    from daejnea.core.errors import DaejneaError
    from daejnea.robots import load_robot
    from daejnea.study.control import ControlSettings
    from daejnea.study.experiment import plan_scenario, run_experiment
    from daejnea.study.scenario import Scenario

    robot = load_robot(ROBOTS[label])
    scenario = Scenario(robot, task(size, redundancy, "as-given"), ControlSettings(controllers=("robust",)))
    try:
        given = plan_scenario(scenario, allow_violations=True)
    except DaejneaError:
        return [label, f"{size:g}", redundancy, "out of reach", "", "", "", "", ""]
    use = worst_use(robot, given.plan)
    cells = [label, f"{size:g}", redundancy, f"{use['position']:.3g}", f"{use['velocity']:.2f}",
             f"{use['effort']:.2f}", f"{use['torque_rate']:.2g}" if use["torque_rate"] else "-"]
    timed = replace(scenario, task=replace(scenario.task, timing="scaled"))
    runs = []
    for error in MODEL_ERRORS:
        try:
            run = run_experiment(replace(timed, control=replace(timed.control, model_error=error)), progress=False)
        except DaejneaError as exc:
            v = getattr(exc, "violation", None)
            what = f"refused: {v.joint} {v.kind.replace('_', ' ')}" if v is not None else str(exc)[:60]
            return cells + [what, ""]
        if error == MODEL_ERRORS[0]:  # the retimed task, planned once: the other runs take its duration as given
            duration = run.scenario.task.duration
            timed = replace(timed, task=replace(run.scenario.task, timing="as-given"))
        runs.append(run_cell(robot, run.runs["robust"]))
    return cells + [f"{duration:.3g} s", " / ".join(runs)]


def run_cell(robot, run) -> str:
    """A robust run: its worst object position error and each limit kind it crosses with its worst |value| / limit."""
    lim = robot.limits
    bound = {"position": None, "velocity": lim.velocity, "effort": lim.effort, "torque_rate": lim.torque_rate}
    worst: dict[str, float] = {}
    for v in run.violations:
        b = bound[v.kind]
        use = abs(v.value) / abs(v.limit) if b is not None else abs(v.value - v.limit)
        worst[v.kind] = max(worst.get(v.kind, 0.0), use)
    crossed = ", ".join(f"{k.replace('_', ' ')} {u:.3g}" + (" rad" if k == "position" else "x")
                        for k, u in sorted(worst.items())) or "none"
    return f"{run.metrics['object_position_error_max_m']:.2g} m, {crossed}"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="0.5,1,1.5,2", help="the task sizes (comma-separated)")
    parser.add_argument("--robots", default=",".join(ROBOTS), help=f"comma-separated, of {', '.join(ROBOTS)}")
    args = parser.parse_args(argv)
    sizes = [float(s) for s in args.sizes.split(",")]
    labels = args.robots.split(",")
    unknown = [r for r in labels if r not in ROBOTS]
    if unknown:
        parser.error(f"--robots: {', '.join(unknown)} not among {', '.join(ROBOTS)}")
    t0 = time.perf_counter()
    head = ["robot", "size", "redundancy", "position beyond [rad]", "velocity use", "effort use",
            "torque-rate use", "duration (scaled)",
            "robust, model exact / +10% / -10%: max object error, limits crossed (worst use)"]
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    for label in labels:
        for size in sizes:
            for redundancy in ("min-norm", "limits"):
                print("| " + " | ".join(row(label, size, redundancy)) + " |", flush=True)
    print(f"\n({time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
