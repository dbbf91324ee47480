"""What the studies share: the realistic sensing they run at, and their loop (jobs on a process pool, each
result a row appended to a CSV as it comes)."""

from __future__ import annotations

import csv
import multiprocessing
import time
from collections.abc import Callable, Sequence
from pathlib import Path


def pool_rows(fn: Callable[[object], dict], jobs: Sequence, workers: int, table: Path) -> list[dict]:
    """``fn(job)`` for every job on ``workers`` processes; the rows (in the order they finish), written to
    ``table`` (CSV) as they come, so that an interrupted study keeps what it has."""
    table.parent.mkdir(parents=True, exist_ok=True)
    rows = []
    with multiprocessing.get_context("spawn").Pool(workers) as pool, table.open("w", newline="") as f:
        writer = None
        for row in pool.imap_unordered(fn, jobs):
            if writer is None:
                writer = csv.DictWriter(f, fieldnames=list(row))
                writer.writeheader()
            writer.writerow(row)
            f.flush()
            rows.append(row)
    return rows


def run_study(fn: Callable[[object], dict], jobs: Sequence, workers: int, out: Path,
              table: Callable[[list[dict]], list[str]]) -> None:
    """Run the jobs (:func:`pool_rows`, rows in ``out / results.csv``) and print their table and the time taken."""
    start = time.perf_counter()
    rows = pool_rows(fn, jobs, workers, out / "results.csv")
    print("\n".join(table(rows)))
    print(f"\n{len(rows)} runs in {time.perf_counter() - start:.0f} s on {workers} workers; {out / 'results.csv'}")


def realistic_sensing(seed: int, torque_limit=None):
    """20-bit encoders on both sides of each spring, differenced velocities, noise 1e-5 rad and 1e-3 rad/s
    (``torque_limit``: None, "effort" or a value [N m]), seeded."""
    from daejnea.sim.sensing import Sensing

    return Sensing(link_counts=2**20, motor_counts=2**20, velocity="difference", sigma_q=1e-5, sigma_theta=1e-5,
                   sigma_dq=1e-3, sigma_dtheta=1e-3, torque_limit=torque_limit, seed=seed)
