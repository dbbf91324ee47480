"""Benchmark: daejnea's kernels against Pinocchio's RNEA, measured in the same run.

Every figure is the time of one call from Python (call overhead included, as a control loop sees
it), taken as the CPU time of the calling thread (``time.thread_time``: on a shared or virtual
machine the wall clock also counts the time other tenants take), over ``repeats`` batches: min,
median and max per call. The ratio is to one ``pinocchio.rnea`` call on the same model in the same
run, median over median (min over min in brackets: the least disturbed batches).
"""

from __future__ import annotations

import os
import platform
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial

import numpy as np
import pinocchio as pin

__all__ = ["Timing", "BenchReport", "timeit", "run_bench"]


@dataclass(frozen=True)
class Timing:
    """Seconds per call over the repeats."""

    min: float
    median: float
    max: float


def timeit(fn: Callable[[], object], *, repeats: int = 7, min_time: float = 0.05,
           clock: Callable[[], float] = time.thread_time) -> Timing:
    """Time per call of ``fn()`` [s]: ``repeats`` batches, each of enough calls to last about ``min_time``."""
    fn()
    n = 1
    while True:  # batch size so that one batch takes about min_time
        t = clock()
        for _ in range(n):
            fn()
        dt = clock() - t
        if dt >= min_time or n >= 1 << 20:
            break
        n *= 4 if dt < min_time / 8 else 2
    out = []
    for _ in range(repeats):
        t = clock()
        for _ in range(n):
            fn()
        out.append((clock() - t) / n)
    return Timing(float(np.min(out)), float(np.median(out)), float(np.max(out)))


def machine() -> dict[str, str]:
    """CPU model, core count and the versions the numbers depend on."""
    from daejnea import _kernels as kn

    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next((ln.split(":", 1)[1].strip() for ln in f if ln.startswith("model name")), cpu)
    except OSError:
        pass
    return {
        "cpu": f"{cpu} ({os.cpu_count()} logical cores)",
        "python": platform.python_version(),
        "pinocchio": pin.__version__,
        "numpy": np.__version__,
        "kernels": f"{kn.VARIANT} build, compiled by {kn.COMPILER}",
    }


@dataclass
class BenchReport:
    """The rows ``(group, call, Timing, Timing of the reference pin.rnea)`` and the one-off times [s]."""

    machine: dict[str, str]
    rows: list[tuple[str, str, Timing, Timing]] = field(default_factory=list)
    once: dict[str, float] = field(default_factory=dict)

    def ratio(self, group: str, call: str) -> float:
        """Median time of a call over the median pin.rnea of its group."""
        for g, c, t, ref in self.rows:
            if (g, c) == (group, call):
                return t.median / ref.median
        raise KeyError((group, call))

    def lines(self) -> list[str]:
        out = [f"{k:<10} {v}" for k, v in self.machine.items()]
        out.append(f"{'group':<20} {'call':<28} {'min [us]':>9} {'median':>9} {'max':>9} {'x pin.rnea':>11} "
                   f"{'(min)':>7}")
        for group, call, t, ref in self.rows:
            out.append(f"{group:<20} {call:<28} {t.min * 1e6:9.2f} {t.median * 1e6:9.2f} {t.max * 1e6:9.2f} "
                       f"{t.median / ref.median:11.1f} {'(' + format(t.min / ref.min, '.1f') + ')':>7}")
        out += [f"{name}: {seconds:.3f} s" for name, seconds in self.once.items()]
        return out


def _cold_start() -> dict[str, float]:
    """Seconds, in a fresh interpreter, to import daejnea and run its first ejnea, and to the first
    feedback-linearization step (kernels compiled at install time: no compilation at run time)."""
    code = (
        "import time; t0 = time.perf_counter();"
        "import numpy as np; from daejnea.robots import load_robot; from daejnea.dynamics.elastic import ejnea;"
        "r = load_robot('paper', visuals=False); ejnea(r.model, np.zeros((5, r.nv)), r.elastic);"
        "t1 = time.perf_counter();"
        "from daejnea.planning.planner import Planner; from daejnea.planning.trajectory import PaperTrajectory;"
        "from daejnea.control.fl import FLEstimator, FeedbackLinearization; from daejnea.control.gains import FLGains;"
        "s = Planner(r); p = s.plan(PaperTrajectory(s.initial_object_pose()), [0.0, 1e-3], progress=False);"
        "fl = FeedbackLinearization(FLEstimator(s.system), p, FLGains.from_poles([-20] * 4, r.nv));"
        "fl(0.0, p.q[0, 0], p.q[0, 1], p.theta[0, 0], p.theta[0, 1]);"
        "print(t1 - t0, time.perf_counter() - t0)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    first, fl = map(float, out.stdout.split())
    return {"cold start: import + load the paper's robot + first ejnea": first,
            "cold start: ... + first plan and first feedback-linearization step": fl}


def _robot_loads(repeats: int) -> dict[str, float]:
    """Seconds to load the shipped robot files (URDF parse, limits, q0 by IK where the file asks)."""
    from daejnea.core.errors import DaejneaError
    from daejnea.robots import load_robot

    out = {}
    for name in ("paper", "baxter"):
        try:
            t = timeit(partial(load_robot, name, visuals=False), repeats=repeats, min_time=0.2,
                       clock=time.perf_counter)
        except DaejneaError as exc:  # baxter needs the robots extra
            out[f"load_robot({name!r}): unavailable ({type(exc).__name__})"] = float("nan")
            continue
        out[f"load_robot({name!r}), median"] = t.median
    return out


def _system_rows(robot, repeats: int) -> tuple[list, dict]:
    """DA-EJNEA planning per sample, and one feedback-linearization and one robust control step, on the
    dual arm."""
    from daejnea.control.fl import FeedbackLinearization, FLEstimator
    from daejnea.control.gains import FLGains
    from daejnea.control.robust import RobustTracking
    from daejnea.planning.planner import Planner
    from daejnea.planning.trajectory import PaperTrajectory

    model = robot.model
    data = model.createData()
    qs = np.random.default_rng(1).standard_normal((3, model.nv))
    t_pin = timeit(lambda: pin.rnea(model, data, qs[0], qs[1], qs[2]), repeats=repeats)
    system = Planner(robot)
    traj = PaperTrajectory(initial_pose=system.initial_object_pose())
    times = 1e-3 * np.arange(2001)
    plans = []
    t_plan = timeit(lambda: plans.append(system.plan(traj, times, progress=False)), repeats=min(repeats, 5),
                    min_time=0.0)
    plan = plans[-1]
    per_sample = Timing(*(v / times.size for v in (t_plan.min, t_plan.median, t_plan.max)))
    fl = FeedbackLinearization(FLEstimator(system.system), plan, FLGains.from_poles([-20] * 4, model.nv))
    x = (plan.q[10, 0], plan.q[10, 1], plan.theta[10, 0], plan.theta[10, 1])
    t_fl = timeit(lambda: fl(plan.t[10], *x), repeats=repeats, min_time=0.1)
    robust = RobustTracking(system.system, plan, 1e-3)
    t_robust = timeit(lambda: robust(plan.t[10], *x), repeats=repeats, min_time=0.1)
    rows = [("dual arm system", "pin.rnea", t_pin, t_pin),
            ("dual arm system", "DA-EJNEA plan step", per_sample, t_pin),
            ("dual arm system", "FL control step", t_fl, t_pin),
            ("dual arm system", "robust control step", t_robust, t_pin)]
    return rows, {"DA-EJNEA plan of 2 s at 1 kHz (2001 samples), median": t_plan.median}


def run_bench(*, quick: bool = False) -> BenchReport:
    """Time the recursion (ejnea, rnea_derivatives single and batch, frame_motion), a plan step and a
    control step against pin.rnea; with ``quick`` fewer repeats and no cold start."""
    from daejnea.dynamics.elastic import ejnea
    from daejnea.dynamics.recursion import frame_motion, kernel_model, rnea_derivatives, rnea_derivatives_batch
    from daejnea.robots import ElasticJoints, load_robot

    robot = load_robot("paper", visuals=False)
    dual = robot.model
    lock = [dual.getJointId(n) for n in dual.names[1:] if n.startswith("b_")]
    one = pin.buildReducedModel(dual, lock, pin.neutral(dual))
    rng = np.random.default_rng(0)
    repeats = 3 if quick else 7
    report = BenchReport(machine())
    for label, model in (("one arm (7 dof)", one), ("dual arm (14 dof)", dual)):
        data = model.createData()
        qs = rng.standard_normal((5, model.nv))
        K, B = robot.elastic.vectors(dual.nv)
        elastic = ElasticJoints(K[:model.nv], B[:model.nv])
        W = {"a_ee": rng.standard_normal((3, 6))}
        batch = rng.standard_normal((200, 5, model.nv))  # rnea_derivatives_batch over 200 samples
        km = kernel_model(model)  # packed once, as a loop would
        t_pin = timeit(partial(pin.rnea, model, data, qs[0], qs[1], qs[2]), repeats=repeats)
        calls: dict[str, Callable[[], object]] = {
            "rnea_derivatives K=0": partial(rnea_derivatives, km, qs[:3]),
            "rnea_derivatives K=2": partial(rnea_derivatives, km, qs),
            "ejnea": partial(ejnea, km, qs, elastic),
            "ejnea + ee wrench": partial(ejnea, km, qs, elastic, W),
            "frame_motion K=3": partial(frame_motion, km, qs, "a_ee"),
        }
        report.rows.append((label, "pin.rnea", t_pin, t_pin))
        for name, fn in calls.items():
            report.rows.append((label, name, timeit(fn, repeats=repeats), t_pin))
        t = timeit(partial(rnea_derivatives_batch, km, batch), repeats=repeats)
        report.rows.append((label, "batch K=2, per sample",
                            Timing(t.min / 200, t.median / 200, t.max / 200), t_pin))
    rows, once = _system_rows(robot, repeats)
    report.rows += rows
    report.once.update(once)
    if not quick:
        report.once.update(_robot_loads(repeats))
        report.once.update(_cold_start())
    return report
