"""``daejnea sweep``: a grid and Monte Carlo sweep of closed-loop runs on Dask."""

from __future__ import annotations

import argparse
import os
import sys

from daejnea.cli.common import Command
from daejnea.core.errors import DaejneaError


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("spec", help="a sweep file (TOML: the base scenario, draws, seed and the [grid] of axes)")
    parser.add_argument("--out", default="daejnea-out/sweep",
                        help="folder of the results (results.parquet, a Parquet dataset, and its export results.csv), "
                             "sweep.json and the plots (default %(default)s)")
    parser.add_argument("--scheduler", default=None, metavar="tcp://HOST:8786",
                        help="an existing Dask scheduler (default: a local cluster, one worker per core)")
    parser.add_argument("--workers", type=int, default=None, help="workers of the local cluster (default: cores)")
    parser.add_argument("--dry-run", action="store_true",
                        help="print the runs, the batches and an estimated wall time on the workers (a few runs, "
                             "timed here as a worker runs them); run nothing else")
    parser.add_argument("--restart", action="store_true",
                        help="replace the results in --out instead of resuming them")


def run(args: argparse.Namespace) -> int:
    """Exit 1 (one line) on a :class:`~daejnea.study.sweep.SweepError`: a run that cannot start on a worker
    or be timed, a worker with other versions than this client."""
    import csv
    import time

    from daejnea.study.metrics import LOST_ERROR_M, LOST_SATURATED
    from daejnea.study.sweep import SweepError, estimate_sweep, load_sweep, run_sweep, summarize, swept_axes
    from daejnea.study.sweep.dataset import DATASET

    spec = load_sweep(args.spec)
    if args.workers is not None and args.workers < 1:
        raise DaejneaError(f"--workers {args.workers}: at least 1")
    axes = ", ".join(f"{k} ({len(v)})" for k, v in spec.grid.items()) or "none"
    print(f"sweep {spec.path}: {spec.n_runs} runs = {spec.draws} draws x grid axes {axes}")
    start = time.perf_counter()
    try:
        if args.dry_run:
            workers = args.workers or (os.cpu_count() or 1)
            e = estimate_sweep(spec, workers)
            where = (f"{workers} workers of the scheduler at {args.scheduler}" if args.scheduler
                     else f"{workers} local workers")
            print(f"{e.runs} runs in {e.batches} batches of {e.batch_size} (runs per Dask task)")
            print(f"estimated {e.seconds_per_run:.3g} s per run, {e.seconds / 60:.3g} min on {where} ({e.timed} "
                  f"runs timed here on one core, as a worker runs them)")
            if e.cpu_seconds_per_run < 0.8 * e.seconds_per_run:
                print(f"this machine is busy: a run took {e.cpu_seconds_per_run:.3g} s of CPU time, "
                      f"{e.seconds / 60 * e.cpu_seconds_per_run / e.seconds_per_run:.3g} min on free cores")
            return 0
        table = run_sweep(spec, args.out, scheduler=args.scheduler, workers=args.workers,
                          restart=args.restart)
    except SweepError as exc:
        print(f"daejnea: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 1
    with table.open(newline="") as f:
        rows = list(csv.DictReader(f))
    print(f"{len(rows)} runs in {table.parent / DATASET} and its export {table} "
          f"({time.perf_counter() - start:.1f} s)")
    by = ["controller", *swept_axes(spec)]
    err, tau = "object_position_error_late_max_m", "motor_torque_peak_Nm"
    width = max(12, *(len(a) + 2 for a in by))
    print("".join(f"{a:<{width}}" for a in by) + f"{'runs':>6}{'lost':>6}{'diverged':>10}"
          f"{'error median':>14}{'90%':>10}{'max':>10}{'torque median':>15}{'max':>8}")
    for key, s in summarize(rows, by).items():
        print("".join(f"{v:<{width}}" for v in key) + f"{s['runs']:>6}{s['lost']:>6}{s['diverged']:>10}"
              f"{s[err]['median']:14.2e}{s[err]['p90']:10.2e}{s[err]['max']:10.2e}"
              f"{s[tau]['median']:15.0f}{s[tau]['max']:8.0f}")
    print("error: max object position error over the last half of the run [m]; torque: peak motor torque [N m];"
          f" both over the runs not lost. lost: failed or diverged (counted under diverged), a late error above "
          f"{LOST_ERROR_M:g} m, or more than {LOST_SATURATED:.0%} of the torques at the limit")
    return 0


COMMAND = Command("sweep", "a robustness study: a grid and Monte Carlo sweep of closed-loop runs on Dask",
                  configure, run)
