"""Sweeps at scale, on the PR2 example (examples/sweeps/pr2_robust.toml: sensed robust, +-10% model error).

    python scripts/sweep_scale.py split [RUNS]            # where a sweep run's time goes (cProfile), RUNS runs
    python scripts/sweep_scale.py sweep RUNS [WORKERS]    # a RUNS-run sweep on a local cluster: runs per second
    python scripts/sweep_scale.py batching [RUNS] [WORKERS]  # short runs, one a task against batches
    python scripts/sweep_scale.py before [RUNS]           # CPU per run now and as before the shared IK levels

``split`` runs a batch of the sweep's runs here as a Dask worker runs it (run_batch, BLAS on one thread as
the workers' nannies set it) after one run that loads what a worker loads once, and prints per run the
CPU time of each part: the scenario's plan, the plan with the controller's perturbed model (of which the
trajectory's sampling, and the DA-EJNEA on the scenario's IK levels when the model's kinematics are the
scenario's: ``Planner.replan``), the LQR design and the controller's set-up (of which the Riccati
equation, scipy's ``solve_discrete_are``), the model's perturbation and its closed chains, the closed loop,
the metrics (of which ``grasp_slip``); first with each run planning its scenario (as before the plan was
shared), then as a worker runs them now (the runs of one robot and task share its plan).
``sweep`` runs the first RUNS runs of the sweep with ``daejnea sweep``'s engine on its local cluster and
prints the wall time and the runs per second per worker, the workers' CPU time (on a busy machine the
wall time also counts the other processes) and the time 10,000 runs take at that rate on free cores.
``batching`` times a sweep of RUNS runs of 5 simulated ms (the paper's robot, 5 steps) with one run per
task and in the batches of the rule (:func:`daejnea.study.sweep.batch_size`), twice each: what a task
costs besides its runs.
``before`` times the same batch as it runs now and as it ran before the perturbed model's plan reused the
scenario's IK levels, in turn (:func:`before`).
Needs daejnea[robots,sweep] and the source tree (run from its root).
"""

import os

for _name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):  # as a Dask worker's nanny sets them
    os.environ.setdefault(_name, "1")

import cProfile  # noqa: E402
import dataclasses  # noqa: E402
import pstats  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

SPEC = Path(__file__).resolve().parents[1] / "examples" / "sweeps" / "pr2_robust.toml"

#: The parts of a run, each the cumulative time of these functions (file suffix, function name).
PARTS = {
    "scenario (options applied)": [("study/sweep/run.py", "_perturbed")],
    "plan (the scenario's model)": [("study/experiment.py", "plan_scenario")],
    "plan (the controller's perturbed model)": [("study/experiment.py", "own_plan")],
    "  of which sampling the trajectory": [("planning/ik.py", "sample_grid")],
    "  of which its DA-EJNEA (shared IK levels)": [("planning/planner.py", "replan")],
    "LQR design, controller set-up": [("control/robust.py", "__init__")],
    "  of which the Riccati equation": [("scipy/linalg/_solvers.py", "solve_discrete_are")],
    "model perturbation": [("study/control.py", "model")],
    "closed chains (model's, plant's)": [("robots/dual_arm.py", "closed_chain"), ("sim/plant.py", "__init__")],
    "closed loop": [("sim/plant.py", "simulate")],
    "metrics": [("study/metrics.py", "tracking_metrics"), ("study/metrics.py", "grasp_metrics"),
                ("robots/limits.py", "check"), ("study/experiment.py", "_log")],
    "  of which grasp_slip": [("study/metrics.py", "grasp_slip")],
}
#: The parts that are within another (not counted again in "the rest").
WITHIN = ("  of which",)


def _profiled(todo, spec, expected):
    """Profile ``run_batch`` on ``todo``: (CPU time per run without the profiler [s], per run the CPU time of
    each part under the profiler, and their total)."""
    from daejnea.study.sweep.engine import run_batch

    t0 = time.thread_time()
    run_batch(todo, spec, expected)
    plain = (time.thread_time() - t0) / len(todo)
    profile = cProfile.Profile(time.thread_time)  # CPU time: what the other processes of a busy machine take is not
    t0 = time.thread_time()                       # counted
    profile.enable()
    rows = run_batch(todo, spec, expected)
    profile.disable()
    assert all(not r["error"] for r in rows), [r["error"] for r in rows]
    stats = pstats.Stats(profile).stats  # type: ignore[attr-defined]

    def cumulative(functions):
        return sum(ct for (f, _, name), (_, _, _, ct, _) in stats.items()
                   if any(f.endswith(suffix) and name == fn for suffix, fn in functions)) / len(todo)

    parts = {part: cumulative(functions) for part, functions in PARTS.items()}
    return plain, parts, cumulative([("study/sweep/run.py", "run_row")])


def split(runs: int) -> None:
    """The time split of ``runs`` runs, each planning its scenario as before (``unshared``), then sharing the
    plan as a sweep's worker does now."""
    import daejnea.study.sweep.run as sweep_run
    from daejnea.study.experiment import plan_scenario
    from daejnea.study.sweep import load_sweep, sweep_runs, versions
    from daejnea.study.sweep.engine import run_batch

    spec = load_sweep(SPEC)
    todo = sweep_runs(dataclasses.replace(spec, draws=runs + 1))
    expected = versions()
    t0 = time.perf_counter()
    run_batch(todo[:1], spec, expected)  # what a worker does once: imports, the robot, the shared plan
    first = time.perf_counter() - t0
    shared = sweep_run.shared_plan
    sweep_run.shared_plan = lambda scenario: plan_scenario(scenario, progress=False)  # type: ignore[assignment]
    try:
        before = _profiled(todo[1:], spec, expected)
    finally:
        sweep_run.shared_plan = shared
    after = _profiled(todo[1:], spec, expected)
    print(f"PR2 sweep run (sensed robust, model spread 10%, 3 s at 1 kHz): {runs} runs after a first one of "
          f"{first:.2f} s; per run, CPU time under the profiler [s]:")
    print(f"  {'':<44}{'each run plans':>16}{'shared plan':>16}")
    both = (before, after)
    for part in PARTS:
        print(f"  {part:<44}" + "".join(f"{t[1][part]:9.3f} {t[1][part] / t[2]:5.1%}" for t in both))
    for t in both:
        t[1]["the rest"] = t[2] - sum(v for k, v in t[1].items() if not k.startswith(WITHIN))
    print(f"  {'the rest':<44}" + "".join(f"{t[1]['the rest']:9.3f} {t[1]['the rest'] / t[2]:5.1%}" for t in both))
    print(f"  {'total (run_row)':<44}" + "".join(f"{t[2]:9.3f}       " for t in both))
    print(f"  {'CPU per run without the profiler':<44}" + "".join(f"{t[0]:9.3f}       " for t in both))


def before(runs: int) -> None:
    """CPU time per run of the sweep's runs as a worker runs them (after a first one), as they are and as they
    were before the perturbed model's plan reused the scenario's IK levels (the full plan), one batch of each
    in turn, three times: the ratio on the same machine at the same load."""
    from daejnea.planning.planner import Planner
    from daejnea.study.sweep import load_sweep, sweep_runs, versions
    from daejnea.study.sweep.engine import run_batch

    spec = load_sweep(SPEC)
    todo = sweep_runs(dataclasses.replace(spec, draws=runs + 1))
    expected = versions()
    run_batch(todo[:1], spec, expected)
    same_kinematics = Planner.same_kinematics
    times: dict[str, list[float]] = {"now": [], "before": []}
    rows: dict[str, list[dict]] = {"now": [], "before": []}
    for _ in range(3):
        for mode in ("before", "now"):
            if mode == "before":
                Planner.same_kinematics = lambda self, other: other is self  # type: ignore[method-assign]
            t0 = time.thread_time()
            try:
                rows[mode] = run_batch(todo[1:], spec, expected)
            finally:
                Planner.same_kinematics = same_kinematics  # type: ignore[method-assign]
            times[mode].append((time.thread_time() - t0) / runs)
    from daejnea.study.sweep import METRICS

    worst: dict[str, float] = {}  # per metric, the largest relative difference between the two ways
    for a, b in zip(rows["now"], rows["before"], strict=True):
        for m in METRICS:
            x, y = a[m], b[m]
            if m != "wall_time_s" and x is not None and y is not None and x != y:
                worst[m] = max(worst.get(m, 0.0), abs(x - y) / max(abs(y), 1e-300))
    print(f"PR2 sweep run, CPU per run over {runs} runs (3 batches each, in turn): before "
          + ", ".join(f"{t:.3f}" for t in times["before"]) + " s; now " + ", ".join(f"{t:.3f}" for t in times["now"])
          + f" s; ratio of the medians {sorted(times['before'])[1] / sorted(times['now'])[1]:.2f}")
    print("the rows' metrics that differ, by at most (relative): "
          + (", ".join(f"{m} {v:.1e}" for m, v in worst.items()) or "none"))


def _cpu_seconds() -> float:
    return time.process_time()


def _time_the_runs() -> None:
    """In a worker: sum each run's CPU time (its thread's, from its scenario to its row) into
    ``engine.runs_cpu`` (the rows unchanged)."""
    import daejnea.study.sweep.engine as engine

    inner = engine.run_row
    engine.runs_cpu = [0.0]  # type: ignore[attr-defined]

    def timed(run, base):
        t0 = time.thread_time()
        try:
            return inner(run, base)
        finally:
            engine.runs_cpu[0] += time.thread_time() - t0  # type: ignore[attr-defined]

    engine.run_row = timed


def _runs_cpu() -> float:
    import daejnea.study.sweep.engine as engine

    return engine.runs_cpu[0]  # type: ignore[attr-defined]


def sweep(runs: int, workers: int) -> None:
    """The first ``runs`` runs of the sweep on a local cluster of ``workers`` workers: the wall time, the
    workers' CPU time (what the other processes of a busy machine take is not in it), of which the runs' own
    (each run's thread, from its scenario to its row) and the workers' background (Dask's event loop,
    heartbeats, its tasks, the client's calls: the rest, which grows with the wall time); the 10,000 runs on free
    cores at the runs' own rate, with the background's share of a core measured idle before the sweep."""
    from daejnea.study.sweep import load_sweep, run_batch, run_sweep, sweep_runs, versions
    from daejnea.study.sweep.engine import batch_size, connect
    from daejnea.study.sweep.spec import with_files

    spec = dataclasses.replace(load_sweep(SPEC), draws=runs)
    client, cluster = connect(None, workers, 5.0)  # the local cluster of `daejnea sweep`
    with cluster, client, tempfile.TemporaryDirectory() as out:
        # each worker's first run (imports, the robot, the scenario's plan), once per worker, not timed
        t0 = time.perf_counter()
        client.run(run_batch, sweep_runs(spec)[:1], with_files(spec), versions())
        first = time.perf_counter() - t0
        client.run(_time_the_runs)
        cpu0, t0 = client.run(_cpu_seconds), time.perf_counter()
        time.sleep(10.0)  # the workers idle: their background's share of a core
        idle = sum(client.run(_cpu_seconds)[w] - c for w, c in cpu0.items()) / (time.perf_counter() - t0) / workers
        cpu0 = client.run(_cpu_seconds)
        t0 = time.perf_counter()
        run_sweep(spec, out, scheduler=cluster.scheduler_address, progress=False)
        wall = time.perf_counter() - t0
        cpu = sum(client.run(_cpu_seconds)[w] - c for w, c in cpu0.items())
        own = sum(client.run(_runs_cpu).values())
    per_core = runs / cpu
    free = 10_000 * own / runs / workers / (1.0 - idle) / 60  # each core gives its runs all but the background
    print(f"each worker's first run (what it loads once): {first:.1f} s")
    print(f"{runs} runs on {workers} local workers in batches of {batch_size(runs, workers)}: {wall:.1f} s wall "
          f"({runs / wall / workers:.2f} runs per second per worker); the workers' CPU time {cpu:.1f} s: "
          f"{per_core:.2f} runs per CPU second, 10,000 runs in {10_000 / per_core / workers / 60:.1f} min on "
          f"{workers} free cores at that rate")
    print(f"of it the runs' own {own:.1f} s ({own / runs:.3f} s a run, {runs / own:.2f} runs per CPU second), the "
          f"workers' background {cpu - own:.1f} s (idle, before the sweep: {idle:.1%} of a core per worker): "
          f"10,000 runs in {free:.1f} min on {workers} free cores at the runs' own rate")


TINY = """draws = {runs}
seed = 0
duration = 0.005
[grid]
controller = ["fl"]
model_spread = [0.05]
"""


def batching(runs: int, workers: int) -> None:
    """``runs`` runs of 5 simulated ms (the paper's robot, 5 steps of fl) on ``workers`` workers, one run per
    task, then in the rule's batches, twice each in turn: what a task costs besides its runs."""
    import distributed

    from daejnea.study.sweep import load_sweep, run_sweep
    from daejnea.study.sweep.engine import batch_size

    rule = batch_size(runs, workers)
    with (tempfile.TemporaryDirectory() as folder,
          distributed.LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=":0",
                                   silence_logs=50) as cluster):
        path = Path(folder, "tiny.toml")
        path.write_text(TINY.format(runs=runs))
        spec = load_sweep(path)
        times: dict[int, list[float]] = {1: [], rule: []}
        for size in (1, rule, 1, rule):
            with tempfile.TemporaryDirectory() as out:
                t0 = time.perf_counter()
                run_sweep(spec, out, scheduler=cluster.scheduler_address, progress=False, batch=size)
                times[size].append(time.perf_counter() - t0)
    for size, t in times.items():
        print(f"{runs} runs of 5 simulated ms on {workers} workers, {size} run(s) per task: "
              + ", ".join(f"{x:.1f} s" for x in t))


if __name__ == "__main__":
    mode = sys.argv[1] if len(sys.argv) > 1 else "split"
    if mode == "split":
        split(int(sys.argv[2]) if len(sys.argv) > 2 else 5)
    elif mode == "sweep":
        sweep(int(sys.argv[2]) if len(sys.argv) > 2 else 100, int(sys.argv[3]) if len(sys.argv) > 3 else 2)
    elif mode == "before":
        before(int(sys.argv[2]) if len(sys.argv) > 2 else 8)
    elif mode == "batching":
        batching(int(sys.argv[2]) if len(sys.argv) > 2 else 400, int(sys.argv[3]) if len(sys.argv) > 3 else 2)
    else:
        sys.exit(__doc__)
