"""Benchmark: daejnea's kernels against Pinocchio's RNEA, measured in the same run.

Every figure is the time of one call from Python (call overhead included, as a control loop sees
it), taken as the CPU time of the calling thread (``time.thread_time``: on a shared or virtual
machine the wall clock also counts the time other tenants take), over ``repeats`` batches: min,
median and max per call; the calls of a group are timed in interleaved rounds (one batch of each in
turn), so that a drift of the machine's speed moves them alike. The ratio is to one ``pinocchio.rnea``
call on the same model in the same run, median over median (min over min in brackets: the least
disturbed batches). A sensed run's step is its loop's CPU time over its control periods (the run's,
less its plan's; min / median / max over three runs of it, one with ``quick``); a sweep's runs per
second per core, the inverse of one run's CPU time (plan, models and loop, as a worker runs it).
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
from typing import Any
from unittest import mock

import numpy as np
import pinocchio as pin

__all__ = ["MIN_TIME", "Timing", "BenchReport", "timeit", "timeit_rounds", "run_bench"]


@dataclass(frozen=True)
class Timing:
    """Seconds per call over the repeats."""

    min: float
    median: float
    max: float


#: The least duration of one batch of calls [s] (a test shortens it).
MIN_TIME = 0.05


def timeit(fn: Callable[[], object], *, repeats: int = 7, min_time: float | None = None,
           clock: Callable[[], float] = time.thread_time) -> Timing:
    """Time per call of ``fn()`` [s]: ``repeats`` batches, each of enough calls to last about ``min_time``
    (default :data:`MIN_TIME`)."""
    return timeit_rounds({"fn": fn}, repeats=repeats, min_time=min_time, clock=clock)["fn"]


def _batch_size(fn: Callable[[], object], min_time: float, clock: Callable[[], float]) -> int:
    """Calls of ``fn`` in a batch that lasts about ``min_time``."""
    fn()
    n = 1
    while True:
        t = clock()
        for _ in range(n):
            fn()
        dt = clock() - t
        if dt >= min_time or n >= 1 << 20:
            return n
        n *= 4 if dt < min_time / 8 else 2


def timeit_rounds(calls: dict[str, Callable[[], object]], *, repeats: int = 7, min_time: float | None = None,
                  clock: Callable[[], float] = time.thread_time) -> dict[str, Timing]:
    """Time per call of each of ``calls`` [s], their batches interleaved: ``repeats`` rounds of one batch of each
    in turn, so that a drift of the machine's speed (other tenants, the clock) shifts every call alike and the
    ratios between them hold. A batch lasts about ``min_time`` (default :data:`MIN_TIME`)."""
    min_time = MIN_TIME if min_time is None else min_time
    sizes = {name: _batch_size(fn, min_time, clock) for name, fn in calls.items()}
    out: dict[str, list[float]] = {name: [] for name in calls}
    for _ in range(repeats):
        for name, fn in calls.items():
            n = sizes[name]
            t = clock()
            for _ in range(n):
                fn()
            out[name].append((clock() - t) / n)
    return {name: Timing(float(np.min(v)), float(np.median(v)), float(np.max(v))) for name, v in out.items()}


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
    """The rows ``(group, call, Timing, Timing of the reference pin.rnea)``, the one-off times [s] and the
    derived figures (a speed-up as a factor, a rate per second)."""

    machine: dict[str, str]
    rows: list[tuple[str, str, Timing, Timing]] = field(default_factory=list)
    once: dict[str, float] = field(default_factory=dict)
    factors: dict[str, float] = field(default_factory=dict)  # derived figures: speed-ups, rates

    def time(self, group: str, call: str) -> Timing:
        """The Timing of a call."""
        for g, c, t, _ in self.rows:
            if (g, c) == (group, call):
                return t
        raise KeyError((group, call))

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
        out += [f"{name}: {value:.2f}" for name, value in self.factors.items()]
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
        "from daejnea.control.fl import FeedbackLinearization; from daejnea.control.gains import FLGains;"
        "s = Planner(r.closed_chain());"
        "p = s.plan(PaperTrajectory(s.initial_object_pose()), [0.0, 1e-3], progress=False);"
        "fl = FeedbackLinearization(s.system, p, FLGains.from_poles([-20] * 4, r.nv));"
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
    """DA-EJNEA planning per sample, one feedback-linearization and one robust control step, and one plant step
    (a control period of the elastic closed chain), on the dual arm."""
    from daejnea.control.fl import FeedbackLinearization
    from daejnea.control.gains import FLGains
    from daejnea.control.robust import RobustTracking
    from daejnea.planning.planner import Planner
    from daejnea.planning.trajectory import PaperTrajectory
    from daejnea.sim.plant import ElasticPlant

    model = robot.model
    data = model.createData()
    qs = np.random.default_rng(1).standard_normal((3, model.nv))
    system = Planner(robot.closed_chain())
    traj = PaperTrajectory(initial_pose=system.initial_object_pose())
    times = 1e-3 * np.arange(2001)
    plans = []
    t_plan = timeit(lambda: plans.append(system.plan(traj, times, progress=False)), repeats=min(repeats, 5),
                    min_time=0.0)
    plan = plans[-1]
    per_sample = Timing(*(v / times.size for v in (t_plan.min, t_plan.median, t_plan.max)))
    fl = FeedbackLinearization(system.system, plan, FLGains.from_poles([-20] * 4, model.nv))
    x = (plan.q[10, 0], plan.q[10, 1], plan.theta[10, 0], plan.theta[10, 1])
    t10 = float(plan.t[10])  # as the loop gives it: a Python float
    robust = RobustTracking(system.system, plan, 1e-3)
    t = timeit_rounds({"pin.rnea": lambda: pin.rnea(model, data, qs[0], qs[1], qs[2]),
                       "FL control step": lambda: fl(t10, *x),
                       "FL compiled call": _fl_compiled_call(fl, plan, x, model.nv),
                       "robust control step": lambda: robust(t10, *x),
                       "plant step": _plant_step(ElasticPlant(system.system), x, plan.tau[10])}, repeats=repeats)
    t_pin = t["pin.rnea"]
    rows = [("dual arm system", "pin.rnea", t_pin, t_pin),
            ("dual arm system", "DA-EJNEA plan step", per_sample, t_pin),
            ("dual arm system", "FL control step", t["FL control step"], t_pin),
            ("dual arm system", "FL control step, its compiled call alone (output allocated once)",
             t["FL compiled call"], t_pin),
            ("dual arm system", "robust control step", t["robust control step"], t_pin),
            ("dual arm system", "plant step", t["plant step"], t_pin)]
    return rows, {"DA-EJNEA plan of 2 s at 1 kHz (2001 samples), median": t_plan.median}


def _fl_compiled_call(fl, plan, state, nv: int) -> Callable[[], object]:
    """The feedback-linearization step's compiled call at sample 10 of ``plan`` from ``state`` = (q, q', theta,
    theta'), its output array allocated once: the call the controller's step makes (loop.hpp's
    ``FLLaw.command``: the estimator, eqs 57-58, the law, eq. 56, the hold and the friction along the plan), on
    a law of its own (the same plan and gains), less the step's Python around it."""
    law = fl.compiled()
    held = np.empty(nv)

    def step():
        law.command(10, *state, held)

    return step


def _plant_step(plant, state, tau) -> Callable[[], object]:
    """One control period (1 ms, the plant's default substeps) of ``plant`` from ``state`` = (q, q', theta,
    theta') under the motor torque ``tau``, each call from the same state."""
    x0 = np.concatenate(state)
    x = x0.copy()
    tau = np.ascontiguousarray(tau, dtype=float)
    substeps = plant.default_substeps(state[0])

    def step():
        x[:] = x0
        plant.advance(x, tau, 1e-3, substeps)

    return step


#: The PR2 example (example-robot-data's PR2 holding a box, examples/pr2), sensed as the robustness studies
#: sense it: 20-bit encoders on both sides, differenced velocities, noise, the torque saturated at the
#: robot's effort limits.
PR2_EXAMPLE = "examples/pr2/lift_and_turn.toml"
PR2_SENSING = {"encoder_counts": 1 << 20, "velocity": "difference", "sigma_q": 1e-5, "sigma_dq": 1e-3,
               "torque_limit": "effort"}


def _pr2_scenario():
    """The PR2 example's scenario from the working directory or the source tree, or None (not there, or no
    example-robot-data)."""
    from pathlib import Path

    from daejnea.core.errors import DaejneaError
    from daejnea.study.scenario import load_scenario

    for folder in (Path.cwd(), Path(__file__).resolve().parents[2]):
        if (folder / PR2_EXAMPLE).is_file():
            try:
                return load_scenario(folder / PR2_EXAMPLE)
            except DaejneaError:  # the robots extra is missing
                return None
    return None


def _pr2_rows(repeats: int) -> tuple[list, dict, dict]:
    """On the PR2 example: pin.rnea, a plant step, one step of a sensed ``robust`` run (its whole loop: plant,
    sensing, controller, recording), and a sweep's runs per second per core (sensed, every dynamic parameter
    of the controller's model off by up to 10%)."""
    from daejnea.study.experiment import plan_scenario, run_experiment

    scenario = _pr2_scenario()
    if scenario is None:
        return [], {f"PR2 example ({PR2_EXAMPLE}): unavailable (needs the source tree and daejnea[robots])":
                    float("nan")}, {}
    sensed = scenario.with_options(controllers=("robust",), **PR2_SENSING)
    model = sensed.robot.model
    data = model.createData()
    qs = np.random.default_rng(2).standard_normal((3, model.nv))
    # a step: the closed loop's CPU time over its control periods (ControllerRun.loop_cpu: the call that runs
    # the loop, with its sensing's set-up and its records), in the compiled loop (what a run uses), then in the
    # Python loop (its reference) for comparison
    from daejnea.sim.loop import LOOP_ENV

    t0 = time.thread_time()
    result = run_experiment(sensed, progress=False)
    t_run = time.thread_time() - t0
    loops = [result.runs["robust"].loop_cpu]  # the same run again (min / median / max over the runs)
    for _ in range(2 if repeats >= 5 else 0):
        loops.append(run_experiment(sensed, progress=False).runs["robust"].loop_cpu)
    with mock.patch.dict(os.environ, {LOOP_ENV: "python"}):
        python = run_experiment(sensed, progress=False).runs["robust"]
    t0 = time.thread_time()
    plan_scenario(sensed, progress=False)
    t_plan = time.thread_time() - t0
    run = result.runs["robust"]
    steps = run.t.size - 1
    per_step = Timing(*(float(f(loops)) / steps for f in (np.min, np.median, np.max)))
    per_step_python = python.loop_cpu / steps
    plan = result.planned.plan
    x = (plan.q[10, 0], plan.q[10, 1], plan.theta[10, 0], plan.theta[10, 1])
    t = timeit_rounds({"pin.rnea": lambda: pin.rnea(model, data, qs[0], qs[1], qs[2]),
                       "plant step": _plant_step(_pr2_plant(result), x, plan.tau[10])}, repeats=repeats)
    t_pin = t["pin.rnea"]
    rows = [("PR2 example", "pin.rnea", t_pin, t_pin),
            ("PR2 example", "plant step", t["plant step"], t_pin),
            ("PR2 example", "sensed robust run, per step", per_step, t_pin),
            ("PR2 example", "sensed robust run, per step (Python loop)",
             Timing(per_step_python, per_step_python, per_step_python), t_pin)]
    once = {f"PR2 sensed robust run of {scenario.task.duration:g} s ({steps} steps), CPU": t_run,
            "... of which its plan": t_plan, "... of which its closed loop": loops[0],
            "... its closed loop in the Python loop": python.loop_cpu}
    spread = sensed.with_options(model_spread=0.1)
    cpu = []
    for seed in range(1 if repeats < 5 else 3):  # a sweep's run as a worker runs it: plan, models, loop
        t0 = time.thread_time()
        run_experiment(spread.with_options(model_seed=seed), progress=False)
        cpu.append(time.thread_time() - t0)
    per_run = float(np.median(cpu))
    once[f"PR2 sweep run (sensed robust, model spread 10%), median of {len(cpu)}, CPU"] = per_run
    return rows, once, {"PR2 sweep: runs per second per core": 1.0 / per_run}


def _pr2_plant(result):
    from daejnea.sim.plant import ElasticPlant

    return ElasticPlant(result.planned.system.system, dissipation=result.scenario.plant_dissipation)


#: The losses of the plant rows: spring damping 2 N m s/rad, viscous 0.5 N m s/rad, Coulomb 1 N m, breakaway
#: 1.3 N m on every motor (stick-slip; and the same with the tanh model, w_c = 0.01 rad/s, for comparison).
BENCH_LOSSES: dict[str, Any] = {"spring_damping": 2.0, "viscous": 0.5, "coulomb": 1.0, "static_friction": 1.3}


def _plant_rows(repeats: int) -> tuple[list, dict]:
    """The closed-chain plant of the paper's dual arm and of Baxter (light motors; if example-robot-data is
    installed) holding its payload, run 0.2 s at 1 kHz under the holding torque plus 2 sin(2 pi t) N m
    (motors stick, break away and stick again), per control period: without losses, with
    :data:`BENCH_LOSSES` (stick-slip) and the same as the tanh model, each at its plant's default substeps;
    and the ratio of each friction run's time to the lossless one's. Each robot's group has its own
    pin.rnea row (its link model)."""
    from daejnea.core.errors import DaejneaError
    from daejnea.robots import load_robot
    from daejnea.sim.plant import Dissipation, ElasticPlant
    from daejnea.sim.validation import closed_chain_torque

    rows, ratios, periods = [], {}, 200
    for robot in ("paper", "baxter"):
        try:
            arm = load_robot(robot, visuals=False)
        except DaejneaError:  # baxter needs the robots extra
            continue
        q0, medians, group = np.array(arm.q0), [], f"plant ({robot})"
        data, qs = arm.model.createData(), np.random.default_rng(2).standard_normal((3, arm.nv))
        t_pin = timeit(partial(pin.rnea, arm.model, data, qs[0], qs[1], qs[2]), repeats=repeats)
        rows.append((group, "pin.rnea", t_pin, t_pin))
        for name, diss in (("lossless", None), ("stick-slip friction", Dissipation(**BENCH_LOSSES)),
                           ("tanh friction", Dissipation(**BENCH_LOSSES, friction_model="tanh"))):
            plant = ElasticPlant(arm.closed_chain(), dissipation=diss)
            tau, theta0 = closed_chain_torque(plant, q0)
            run = partial(plant.simulate, q0, theta0=theta0, duration=periods * 1e-3, controller=tau,
                          diagnostics=False)
            t = timeit(run, repeats=repeats, min_time=0.0)
            rows.append((group, f"period, {name} ({plant.default_substeps(q0)} substeps)",
                         Timing(*(v / periods for v in (t.min, t.median, t.max))), t_pin))
            medians.append(t.median)
        for name, m in (("stick-slip", medians[1]), ("tanh", medians[2])):
            ratios[f"plant run ({robot}) with {name} friction / lossless, median"] = m / medians[0]
    return rows, ratios


def run_bench(*, quick: bool = False) -> BenchReport:
    """Time, against pin.rnea on the same model in the same run: the recursion as the docs call it (with the
    ``pinocchio.Model``) and packed (``kernel_model``), ``rnea_derivatives`` against Pinocchio's own derivative
    route, a plan step, the control steps and a plant step on the paper's dual arm; on the PR2 example (where
    the source tree and example-robot-data are there) a plant step, a sensed run and a sweep's runs per second.
    With ``quick`` fewer repeats and no cold start."""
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
        km = kernel_model(model)

        def pinocchio_route(model=model, data=data, qs=qs):  # tau' as Pinocchio gives it: eq. (28)'s order 1
            dtau_dq, dtau_dv, dtau_da = pin.computeRNEADerivatives(model, data, qs[0], qs[1], qs[2])
            return dtau_dq @ qs[1] + dtau_dv @ qs[2] + dtau_da @ qs[3]

        # as the docs write them: the pinocchio.Model itself (its packed form kept and checked at each call)
        calls: dict[str, Callable[[], object]] = {
            "pin.rnea": partial(pin.rnea, model, data, qs[0], qs[1], qs[2]),
            "ejnea": partial(ejnea, model, qs, elastic),
            "ejnea, kernel_model": partial(ejnea, km, qs, elastic),
            "ejnea + ee wrench": partial(ejnea, model, qs, elastic, W),
            "rnea_derivatives K=0": partial(rnea_derivatives, model, qs[:3]),
            "rnea_derivatives K=1": partial(rnea_derivatives, model, qs[:4]),
            "Pinocchio's route K=1": pinocchio_route,
            "rnea_derivatives K=2": partial(rnea_derivatives, model, qs),
            "frame_motion K=3": partial(frame_motion, model, qs, "a_ee"),
            "batch K=2, per sample": partial(rnea_derivatives_batch, model, batch),
        }
        timings = timeit_rounds(calls, repeats=repeats)
        t = timings["batch K=2, per sample"]
        timings["batch K=2, per sample"] = Timing(t.min / 200, t.median / 200, t.max / 200)
        t_pin = timings["pin.rnea"]
        report.rows += [(label, name, timings[name] if name != "pin.rnea" else t_pin, t_pin) for name in calls]
        report.factors[f"{label}: rnea_derivatives K=1, x faster than Pinocchio's route"] = (
            report.time(label, "Pinocchio's route K=1").median / report.time(label, "rnea_derivatives K=1").median)
    rows, once = _system_rows(robot, repeats)
    report.rows += rows
    report.once.update(once)
    rows, once, factors = _pr2_rows(repeats)
    report.rows += rows
    report.once.update(once)
    report.factors.update(factors)
    plant_rows, ratios = _plant_rows(repeats)
    report.rows += plant_rows
    report.factors.update(ratios)
    if not quick:
        report.once.update(_robot_loads(repeats))
        report.once.update(_cold_start())
    return report
