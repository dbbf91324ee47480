"""Sweeps at scale, on the PR2 example (examples/sweeps/pr2_robust.toml: sensed robust, +-10% model error).

    python scripts/sweep_scale.py split [RUNS]            # where a sweep run's time goes (cProfile), RUNS runs
    python scripts/sweep_scale.py sweep RUNS [WORKERS]    # a RUNS-run sweep on a local cluster: runs per second

``split`` runs a batch of the sweep's runs here as a Dask worker runs it (run_batch, BLAS on one thread as
the workers' nannies set it) after one run that loads what a worker loads once, and prints per run the
time of each part: the scenario's plan, the plan with the controller's perturbed model, the LQR design
and the controller's set-up, the model's perturbation and its closed chain, the closed loop, the metrics.
``sweep`` runs the first RUNS runs of the sweep with ``daejnea sweep``'s engine and prints the wall
time, the runs per second per worker and the time 10,000 runs would take at that rate. Needs
daejnea[robots,sweep] and the source tree (run from its root).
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
    "LQR design, controller set-up": [("control/robust.py", "__init__")],
    "model perturbation": [("study/control.py", "model")],
    "closed chains (model's, plant's)": [("robots/dual_arm.py", "closed_chain"), ("sim/plant.py", "__init__")],
    "closed loop": [("sim/plant.py", "simulate")],
    "metrics": [("study/metrics.py", "tracking_metrics"), ("study/metrics.py", "grasp_metrics"),
                ("robots/limits.py", "check"), ("study/experiment.py", "_log")],
}


def split(runs: int) -> None:
    from daejnea.study.sweep import load_sweep, sweep_runs, versions
    from daejnea.study.sweep.engine import run_batch

    spec = load_sweep(SPEC)
    todo = sweep_runs(dataclasses.replace(spec, draws=runs + 1))
    expected = versions()
    t0 = time.perf_counter()
    run_batch(todo[:1], spec, expected)  # what a worker does once: imports, the robot, the shared plan
    first = time.perf_counter() - t0
    profile = cProfile.Profile()
    t0 = time.perf_counter()
    profile.enable()
    rows = run_batch(todo[1:], spec, expected)
    profile.disable()
    wall = (time.perf_counter() - t0) / runs
    assert all(not r["error"] for r in rows), [r["error"] for r in rows]
    stats = pstats.Stats(profile).stats  # type: ignore[attr-defined]
    total = sum(ct for (f, _, name), (_, _, _, ct, _) in stats.items() if name == "run_row"
                and f.endswith("study/sweep/run.py")) / runs
    print(f"PR2 sweep run (sensed robust, model spread 10%, 3 s at 1 kHz): {runs} runs after a first one of "
          f"{first:.2f} s; per run {wall:.3f} s wall, under the profiler:")
    known = 0.0
    for part, functions in PARTS.items():
        t = sum(ct for (f, _, name), (_, _, _, ct, _) in stats.items()
                if any(f.endswith(suffix) and name == fn for suffix, fn in functions)) / runs
        known += t
        print(f"  {part:<42}{t:8.3f} s  {t / total:6.1%}")
    print(f"  {'the rest':<42}{total - known:8.3f} s  {(total - known) / total:6.1%}")
    print(f"  {'total (run_row)':<42}{total:8.3f} s")


def sweep(runs: int, workers: int) -> None:
    from daejnea.study.sweep import load_sweep, run_sweep
    from daejnea.study.sweep.engine import batch_size

    spec = dataclasses.replace(load_sweep(SPEC), draws=runs)
    with tempfile.TemporaryDirectory() as out:
        t0 = time.perf_counter()
        run_sweep(spec, out, workers=workers, progress=False)
        wall = time.perf_counter() - t0
    rate = runs / wall / workers
    print(f"{runs} runs on {workers} local workers in batches of {batch_size(runs, workers)}: {wall:.1f} s "
          f"(cluster start and plots included), {rate:.2f} runs per second per worker; 10,000 runs at that rate: "
          f"{10_000 / (rate * workers) / 60:.1f} min on {workers} workers")


if __name__ == "__main__":
    mode = sys.argv[1] if len(sys.argv) > 1 else "split"
    if mode == "split":
        split(int(sys.argv[2]) if len(sys.argv) > 2 else 5)
    elif mode == "sweep":
        sweep(int(sys.argv[2]) if len(sys.argv) > 2 else 100, int(sys.argv[3]) if len(sys.argv) > 3 else 2)
    else:
        sys.exit(__doc__)
