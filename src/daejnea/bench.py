"""Benchmark: daejnea's recursion against Pinocchio's RNEA, measured in the same run.

Timings are medians over repeated calls from Python (call overhead included,
as a control loop would see it), reported as ratios to one ``pinocchio.rnea``
call on the same model.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np
import pinocchio as pin

__all__ = ["median_time", "run_bench"]


def median_time(fn: Callable[[], object], *, repeats: int = 7, min_time: float = 0.05) -> float:
    """Median over ``repeats`` batches of the time per call [s]."""
    fn()
    n = 1
    while True:  # batch size so that one batch takes about min_time
        t = time.perf_counter()
        for _ in range(n):
            fn()
        dt = time.perf_counter() - t
        if dt >= min_time or n >= 1 << 20:
            break
        n *= 4
    out = []
    for _ in range(repeats):
        t = time.perf_counter()
        for _ in range(n):
            fn()
        out.append((time.perf_counter() - t) / n)
    return float(np.median(out))


def _cold_start() -> float:
    """Seconds to import daejnea's kernels and run them once in a fresh interpreter."""
    import subprocess
    import sys

    code = (
        "import time; t = time.perf_counter();"
        "import numpy as np; from daejnea.robots import load_robot;"
        "from daejnea.elastic import ejnea; r = load_robot('paper');"
        "ejnea(r.model, np.zeros((5, r.model.nv)), r.elastic); print(time.perf_counter() - t)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return float(out.stdout.strip().splitlines()[-1])


def _system_rows(robot, results, repeats) -> list:
    """DA-EJNEA planning per sample, and one feedback-linearization control step, on the dual arm."""
    from .control import ClosedChainModel, FeedbackLinearization, FLGains
    from .planner import DualArmSystem
    from .trajectory import PaperTrajectory

    model = robot.model
    data = model.createData()
    qs = np.random.default_rng(1).standard_normal((3, model.nv))
    t_pin = median_time(lambda: pin.rnea(model, data, qs[0], qs[1], qs[2]), repeats=repeats)
    system = DualArmSystem(robot)
    traj = PaperTrajectory(initial_pose=system.initial_object_pose())
    times = 1e-3 * np.arange(2001)
    system.plan(traj, times[:3], progress=False)  # load the compiled kernels once
    t0 = time.perf_counter()
    plan = system.plan(traj, times, progress=False)
    plan_wall = time.perf_counter() - t0
    per_sample = plan_wall / times.size
    fl = FeedbackLinearization(ClosedChainModel(robot, system.grasp), plan, FLGains.from_poles([-20] * 4, model.nv))
    x = (plan.q[10, 0], plan.q[10, 1], plan.theta[10, 0], plan.theta[10, 1])
    t_fl = median_time(lambda: fl(plan.t[10], *x), repeats=repeats, min_time=0.1)
    results["dual arm system"] = {"pin.rnea": t_pin, "DA-EJNEA plan step": per_sample,
                                  "plan 2 s at 1 kHz [s]": plan_wall, "FL control step": t_fl}
    return [("dual arm system", "DA-EJNEA plan step", per_sample * 1e6, per_sample / t_pin),
            ("dual arm system", "FL control step", t_fl * 1e6, t_fl / t_pin)]


def run_bench(*, quick: bool = False, out=print) -> dict:
    """Time ejnea / rnea_derivatives (single and batch) / frame_motion against pin.rnea; print and return the table."""
    from .elastic import ejnea
    from .robots import ElasticJoints, load_robot
    from .recursion import frame_motion, rnea_derivatives, rnea_derivatives_batch

    robot = load_robot("paper")
    dual = robot.model
    lock = [dual.getJointId(n) for n in dual.names[1:] if n.startswith("b_")]
    one = pin.buildReducedModel(dual, lock, pin.neutral(dual))
    rng = np.random.default_rng(0)
    repeats = 3 if quick else 7
    rows = []
    results = {}
    for label, model in (("one arm (7 dof)", one), ("dual arm (14 dof)", dual)):
        data = model.createData()
        qs = rng.standard_normal((5, model.nv))
        elastic = ElasticJoints(robot.elastic.stiffness[:model.nv], robot.elastic.motor_inertia[:model.nv])
        W = {"a_ee": rng.standard_normal((3, 6))}
        batch = rng.standard_normal((200, 5, model.nv))  # rnea_derivatives_batch over 200 samples
        t_pin = median_time(lambda: pin.rnea(model, data, qs[0], qs[1], qs[2]), repeats=repeats)
        timings = {
            "pin.rnea": t_pin,
            "rnea_derivatives K=0": median_time(lambda: rnea_derivatives(model, qs[:3]), repeats=repeats),
            "rnea_derivatives K=2": median_time(lambda: rnea_derivatives(model, qs), repeats=repeats),
            "ejnea": median_time(lambda: ejnea(model, qs, elastic), repeats=repeats),
            "ejnea + ee wrench": median_time(lambda: ejnea(model, qs, elastic, W), repeats=repeats),
            "frame_motion K=3": median_time(lambda: frame_motion(model, qs, "a_ee"), repeats=repeats),
            "batch K=2, per sample": median_time(lambda: rnea_derivatives_batch(model, batch),
                                                 repeats=repeats) / batch.shape[0],
        }
        results[label] = timings
        for name, t in timings.items():
            rows.append((label, name, t * 1e6, t / t_pin))
    rows += _system_rows(robot, results, repeats)
    out(f"{'model':<20} {'call':<28} {'[us]':>8} {'x pin.rnea':>11}")
    for label, name, us, ratio in rows:
        out(f"{label:<20} {name:<28} {us:8.2f} {ratio:11.1f}")
    out(f"DA-EJNEA plan of 2 s at 1 kHz (2001 samples): {results['dual arm system']['plan 2 s at 1 kHz [s]']:.2f} s")
    if not quick:
        cold = _cold_start()
        results["cold_start_s"] = cold
        out(f"cold start (import + load + first ejnea, compiled kernels cached on disk): {cold:.2f} s")
    return results
