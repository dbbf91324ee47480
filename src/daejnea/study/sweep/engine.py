"""Running a sweep: its runs in batches on a Dask cluster (an embedded local one or an existing scheduler),
the results dataset (Parquet, :mod:`~daejnea.study.sweep.dataset`) as the batches arrive, its CSV export and
the plots.

The runs carry the contents of the files they read (:attr:`SweepSpec.files`); each worker process
writes them once into a private temporary folder and loads from there, after checking that its
daejnea, Pinocchio and numpy are the client's (:func:`versions`).
"""

from __future__ import annotations

import csv
import json
import logging
import math
import os
import socket
import tempfile
import threading
import time
import uuid
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from daejnea.core.checks import optional_import
from daejnea.core.errors import DaejneaError, ParameterError
from daejnea.study.metrics import is_lost
from daejnea.study.sweep.dataset import (
    DATASET,
    read_rows,
    remove_dataset,
    remove_temporary,
    write_batch,
    write_csv,
)
from daejnea.study.sweep.run import SweepError, base_scenario, run_refs, run_row
from daejnea.study.sweep.spec import SweepSpec, base_texts, shipped_path, sweep_runs, swept_axes, with_files

__all__ = ["BATCHES_PER_WORKER", "MAX_BATCH", "SweepEstimate", "TIMED_RUNS", "batch_size", "batches", "connect",
           "estimate_sweep", "plot_sweep", "run_batch", "run_sweep", "run_task", "summarize", "versions"]

log = logging.getLogger(__name__)


def versions() -> dict[str, str]:
    """The versions of daejnea, Pinocchio and numpy here (a sweep's workers must run the client's)."""
    import pinocchio

    import daejnea

    return {"daejnea": daejnea.__version__, "pinocchio": pinocchio.__version__, "numpy": np.__version__}


def _check_versions(found: dict, expected: dict, worker: str) -> None:
    if found != expected:
        def shown(v):
            return ", ".join(f"{k} {v.get(k)}" for k in expected)

        raise SweepError(f"the Dask worker {worker} runs {shown(found)}, this client {shown(expected)}: "
                         f"install the client's versions on every worker")


def _here() -> str:
    return f"{socket.gethostname()} (pid {os.getpid()})"


def _described(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return text if isinstance(exc, DaejneaError) else f"{type(exc).__name__}: {text}"


_UNPACKED: dict[str, tempfile.TemporaryDirectory] = {}  # files_digest -> this process's folder of the files
_UNPACK_LOCK = threading.Lock()


def _worker_files(spec: SweepSpec, expected_versions: dict) -> Path:
    """The folder of this process that holds ``spec``'s files, written once per process and set of files
    (in the Dask worker's local directory, which the worker removes); first, this process's versions
    are checked against the client's."""
    _check_versions(versions(), expected_versions, f"on {_here()}")
    with _UNPACK_LOCK:
        if spec.files_digest not in _UNPACKED:
            try:
                from distributed import get_worker

                parent = get_worker().local_directory
            except (ImportError, ValueError):  # not in a Dask worker
                parent = None
            folder = tempfile.TemporaryDirectory(prefix="daejnea-sweep-", dir=parent)
            for name, data in spec.files.items():
                path = Path(folder.name, name)
                path.parent.mkdir(parents=True, exist_ok=True)
                path.write_bytes(data)
            _UNPACKED[spec.files_digest] = folder
        return Path(_UNPACKED[spec.files_digest].name)


def run_task(run: dict, spec: SweepSpec, expected_versions: dict) -> dict:
    """One run of ``spec`` on a Dask worker, loaded from the shipped files: its row, or a :class:`SweepError`
    when it cannot start there."""
    from daejnea.robots.builtin import BUILTIN_ROBOTS

    try:
        folder = _worker_files(spec, expected_versions)
        scenario, robot, sha256 = spec.bases[run_refs(run, spec.scenario, spec.robot)]
        base = base_scenario(scenario and shipped_path(folder, scenario),
                             robot if robot in BUILTIN_ROBOTS else shipped_path(folder, robot), spec.duration)
        if base.robot.source.sha256 != sha256:
            raise SweepError(f"the URDF {base.robot.source.path} has SHA-256 {base.robot.source.sha256} on "
                             f"{_here()}, {sha256} on the client: install the client's packages on every "
                             f"worker")
    except SweepError:
        raise
    except Exception as exc:  # a file, an import, the worker's installation: no result of the run
        raise SweepError(f"run {run['run']} cannot start on {_here()}: {_described(exc)}") from None
    return run_row(run, base)


def run_batch(runs: list[dict], spec: SweepSpec, expected_versions: dict) -> list[dict]:
    """A batch of runs of ``spec`` on a Dask worker (one task), one after the other: their rows, in order.
    Each row is the one :func:`run_task` gives alone (a row does not depend on its batch: what the runs
    share, the worker keeps per process or thread, :func:`~daejnea.study.sweep.run.shared_plan`)."""
    return [run_task(run, spec, expected_versions) for run in runs]


#: The batch rule (:func:`batch_size`): at least this many batches per worker, ...
BATCHES_PER_WORKER = 20
#: ... and at most this many runs in a batch.
MAX_BATCH = 50


def batch_size(runs: int, workers: int) -> int:
    """The runs per Dask task of a sweep of ``runs`` runs on ``workers`` workers (threads), unless its spec
    sets ``batch_size``: ``ceil(runs / (BATCHES_PER_WORKER * workers))``, within ``[1, MAX_BATCH]``.

    A task costs the scheduler about a millisecond, and the results dataset holds one file per batch:
    large batches for large sweeps. At least :data:`BATCHES_PER_WORKER` batches per worker keep the workers
    busy to the end (the last batches finish unevenly); at most :data:`MAX_BATCH` runs bound what a
    killed worker or an interrupted sweep has to redo, and the time between two writes of the dataset.
    A small sweep runs one run per task, as before."""
    return max(1, min(MAX_BATCH, math.ceil(runs / (BATCHES_PER_WORKER * max(1, workers)))))


def batches(runs: list[dict], size: int) -> list[list[dict]]:
    """``runs`` cut in order into batches of ``size`` (the last one shorter)."""
    return [runs[i:i + size] for i in range(0, len(runs), size)]


def connect(scheduler: str | None, workers: int | None, timeout: float):
    distributed = optional_import("distributed", "sweep", "daejnea sweep (Dask)")
    if scheduler is None:
        import dask

        n = workers or os.cpu_count() or 1
        # the workers' background, which takes its share of the cores from the runs, down from 4% of a core per
        # worker to 0.5% (idle): no statistical profiler (a stack sample every 10 ms, for the dashboard's profile
        # page), the memory checked every second (not 100 ms), the system monitor every 2 s (not 0.5 s) and the
        # event loop's responsiveness every 200 ms (not 20 ms)
        with dask.config.set({"distributed.worker.profile.enabled": False,
                              "distributed.worker.memory.monitor-interval": "1s",
                              "distributed.admin.system-monitor.interval": "2s",
                              "distributed.admin.tick.interval": "200ms"}):
            cluster = distributed.LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                               dashboard_address=":0", silence_logs=logging.ERROR)
        return distributed.Client(cluster), cluster
    try:
        return distributed.Client(scheduler, timeout=f"{timeout}s"), None
    except (OSError, TimeoutError) as exc:
        raise DaejneaError(f"cannot reach the Dask scheduler at {scheduler} within {timeout:g} s ({exc}); "
                           f"start one with `dask scheduler` or leave out --scheduler for a local cluster") from None


def _worker_versions(client, expected: dict) -> dict:
    """The versions of every worker of ``client`` (address -> :func:`versions`), each checked against the
    client's."""
    found = client.run(versions, on_error="return")
    for worker, v in found.items():
        if isinstance(v, BaseException):
            raise SweepError(f"the Dask worker {worker} cannot run daejnea ({_described(v)}): install "
                             f"daejnea {expected['daejnea']} with its dependencies (pip install "
                             f"'daejnea[sweep]') on every worker")
        _check_versions(v, expected, worker)
    return found


@dataclass(frozen=True)
class SweepEstimate:
    """What :func:`estimate_sweep` measures and predicts: ``runs``, ``batch_size`` and ``batches`` of the sweep
    on ``workers`` workers, ``timed`` (the runs timed), ``seconds_per_run`` (their mean wall time) [s],
    ``cpu_seconds_per_run`` (their mean CPU time: less than the wall time on a busy machine) [s] and
    ``seconds`` [s], the sweep's estimated wall time on the workers: the rounds of batches the busiest
    worker runs, each of ``batch_size`` runs at ``seconds_per_run`` (the cluster's start, the plots and
    the scheduler's few milliseconds a task not counted)."""

    runs: int
    batch_size: int
    batches: int
    workers: int
    timed: int
    seconds_per_run: float
    cpu_seconds_per_run: float
    seconds: float


#: How many runs :func:`estimate_sweep` times, spread over the sweep (after one that loads).
TIMED_RUNS = 3


def estimate_sweep(spec: SweepSpec, workers: int) -> SweepEstimate:
    """The sweep's wall time on ``workers`` workers, from runs of it run here as a worker runs them
    (:func:`run_batch`, BLAS on one thread as the workers' nannies set it): its first run once, untimed,
    as a worker's first run loads the robot and imports what a run needs; then up to :data:`TIMED_RUNS`
    runs spread evenly over the sweep (its first among them, so a sweep's grid points share the estimate),
    timed. Raises :class:`SweepError` if the first run fails; a timed run that diverges stops there, and
    the estimate is then too short (a warning says so)."""
    threadpoolctl = optional_import("threadpoolctl", "sweep", "daejnea sweep --dry-run")
    spec = with_files(spec)
    runs, expected = sweep_runs(spec), versions()
    with threadpoolctl.threadpool_limits(1):
        (row,) = run_batch(runs[:1], spec, expected)
        if row["error"]:
            raise SweepError(f"the first run of the sweep fails, so it cannot be timed: {row['error']}")
        picked = [runs[int(i)] for i in dict.fromkeys(np.linspace(0, len(runs) - 1, min(TIMED_RUNS, len(runs)))
                                                       .round().astype(int))]
        start, cpu = time.perf_counter(), time.thread_time()
        rows = run_batch(picked, spec, expected)
        per_run = (time.perf_counter() - start) / len(rows)
        cpu_per_run = (time.thread_time() - cpu) / len(rows)
    for r in rows:
        if math.isfinite(_number(r["diverged_at_s"])) or r["error"]:
            log.warning("run %s of the sweep %s and stops there: the estimate is too short", r["run"],
                        f"fails ({r['error']})" if r["error"] else f"diverges at {r['diverged_at_s']} s")
    size = spec.batch_size or batch_size(spec.n_runs, workers)
    n_batches = math.ceil(spec.n_runs / size)
    return SweepEstimate(spec.n_runs, size, n_batches, workers, len(rows), per_run, cpu_per_run,
                         per_run * size * math.ceil(n_batches / max(1, workers)))


def _threads(client) -> int:
    """The threads of the cluster's workers (the tasks it runs at once)."""
    return sum(w.get("nthreads", 1) for w in client.scheduler_info()["workers"].values()) or 1


def run_sweep(spec: SweepSpec, out_dir, *, scheduler: str | None = None, workers: int | None = None,
              restart: bool = False, progress: bool | None = None, timeout: float = 5.0,
              batch: int | None = None, on_row: Callable[[dict, int], None] | None = None) -> Path:
    """Run the sweep on Dask, in batches of runs (``batch`` runs a task; default the spec's ``batch_size``,
    else :func:`batch_size`'s rule for the runs to go and the cluster's threads); write the rows to the
    Parquet dataset ``results.parquet`` in ``out_dir`` (:mod:`~daejnea.study.sweep.dataset`: one file per
    batch, written whole as each batch arrives), and at the end ``results.csv`` (its export: one row a
    run, sorted by run), ``sweep.json`` (the spec, the text of each base scenario file and robot file:
    :func:`base_texts`, the client's and the workers' versions) and the plots; return the CSV's path.
    Runs already in the dataset are not run again (unless ``restart``): a sweep interrupted at any point
    resumes without losing or repeating a row. ``on_row(row, n)``: called in this thread after each row
    is written, with the number of rows written so far in this call. Raises :class:`SweepError` when a
    worker has other versions than the client or a run cannot start (``results.csv`` then holds the rows
    of the batches done)."""
    from tqdm import tqdm

    if batch is not None and batch < 1:
        raise ParameterError(f"run_sweep: batch = {batch} runs per task; give at least 1")
    out = Path(out_dir)
    table, meta, dataset = out / "results.csv", out / "sweep.json", out / DATASET
    done: dict[int, dict] = {}
    if restart:
        remove_dataset(dataset)
        table.unlink(missing_ok=True)
    elif table.exists() or dataset.exists():
        owner = json.loads(meta.read_text()).get("digest") if meta.exists() else None
        if owner != spec.digest:
            raise DaejneaError(f"{out} holds the results of another sweep (its spec changed); give another "
                               f"--out, or --restart to replace them")
        if not dataset.exists():
            raise DaejneaError(f"{table} has no results dataset ({dataset}) beside it to resume from (an "
                               f"earlier daejnea's sweep?); give another --out, or --restart to run it again")
        remove_temporary(dataset)
        done = read_rows(dataset)
    spec = with_files(spec)
    runs = [r for r in sweep_runs(spec) if r["run"] not in done]
    log.info("sweep: %d runs, %d already in %s", spec.n_runs, len(done), dataset)
    if runs:
        client, cluster = connect(scheduler, workers, timeout)
        try:
            from distributed import as_completed

            expected = versions()
            found = _worker_versions(client, expected)
            size = batch or spec.batch_size or batch_size(len(runs), _threads(client))  # the runs to go
            out.mkdir(parents=True, exist_ok=True)
            meta.write_text(json.dumps({"digest": spec.digest, "spec_file": str(spec.path), "spec": spec.text,
                                        "runs": spec.n_runs, "bases": base_texts(spec),
                                        "versions": {"client": expected, "workers": found}}, indent=2))
            todo = batches(runs, size)
            log.info("sweep: %d runs to go, in %d batches of %d", len(runs), len(todo), size)
            # the spec and its files as a dependency of every batch: sent once per worker, not with each one
            shipped = client.submit(with_files, spec, pure=False,
                                    key=f"daejnea-spec-{spec.digest}-{spec.files_digest}")
            call = uuid.uuid4().hex[:8]  # this call's tasks, not an interrupted call's the scheduler still holds
            futures = client.map(run_batch, todo, spec=shipped, expected_versions=expected, pure=False, retries=2,
                                 key=[f"daejnea-batch-{spec.digest}-{call}-{b[0]['run']}" for b in todo])
            written = 0
            with tqdm(total=spec.n_runs, initial=len(done), desc="sweep",
                      disable=True if progress is False else None) as bar:
                for future in as_completed(futures):
                    try:
                        rows = future.result()
                    except SweepError:
                        raise
                    except Exception as exc:  # e.g. a worker that cannot unpickle the task: not a result
                        raise SweepError(f"a run failed on Dask for a reason that is not a result of the run "
                                         f"({_described(exc)}): the scheduler and every worker need daejnea "
                                         f"{expected['daejnea']} with its dependencies") from None
                    write_batch(dataset, rows)
                    for row in rows:
                        written += 1
                        bar.update(1)
                        if on_row is not None:
                            on_row(row, written)
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
            if out.is_dir():  # the rows written so far, also when the sweep stops
                write_csv(list(read_rows(dataset).values()), table)
    else:
        write_csv(list(done.values()), table)
    with table.open(newline="") as f:  # the rows as text, as a reader of the table sees them
        plot_sweep(list(csv.DictReader(f)), spec, out)
    return table


def _number(x) -> float:
    try:
        return float(x)
    except (TypeError, ValueError):
        return math.nan


def _failed(row: dict) -> bool:
    """A run that diverged (its ``diverged_at_s`` is a time) or raised (its ``error`` is set)."""
    return bool(row["error"]) or math.isfinite(_number(row["diverged_at_s"]))


def summarize(rows: list[dict], by: Sequence[str] = ("controller",),
              metrics: Sequence[str] = ("object_position_error_late_max_m", "motor_torque_peak_Nm")) -> dict:
    """Per group of rows with the same values of ``by`` (a tuple key, in the rows' order): the number of
    runs, of lost ones (:func:`~daejnea.study.metrics.lost_reason`: failed, diverged, a late error above
    5 cm or more than 5% of the torques saturated), of diverged (or failed) ones among them, and per
    metric the median, 90th percentile and max over the runs that are not lost (NaN if all are)."""
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault(tuple(r[a] for a in by), []).append(r)
    out = {}
    for key, mine in groups.items():
        kept = [r for r in mine if not is_lost(r)]
        entry: dict[str, int | dict[str, float]] = {"runs": len(mine), "lost": len(mine) - len(kept),
                                                    "diverged": sum(_failed(r) for r in mine)}
        for m in metrics:
            vals = np.array([_number(r[m]) for r in kept])
            vals = vals[np.isfinite(vals)]
            q = np.percentile(vals, [50, 90, 100]) if vals.size else [math.nan] * 3
            entry[m] = {"median": float(q[0]), "p90": float(q[1]), "max": float(q[2])}
        out[key] = entry
    return out


def plot_sweep(rows: list[dict], spec: SweepSpec, out: Path) -> list[Path]:
    """Per swept axis (more than one value) and metric (the late tracking error, the peak torque): the
    distribution over the runs per controller (box plots, log scale; lost runs left out and counted in
    the title, see :func:`summarize`). Without a swept axis, one panel of every run."""
    from daejnea.viz.plots import DPI

    try:
        from matplotlib.figure import Figure
    except ImportError:  # pragma: no cover - matplotlib is a dependency
        return []
    axes: list[str | None] = [*swept_axes(spec)] or [None]
    controllers = sorted({r["controller"] for r in rows})
    written = []
    for axis in axes:
        values = list(dict.fromkeys(r[axis] for r in rows)) if axis else [None]
        fig = Figure(figsize=(8.0, 6.0))
        panels = fig.subplots(2, 1, sharex=True)
        for ax, (metric, label) in zip(panels, (("object_position_error_late_max_m", "late max object error [m]"),
                                                ("motor_torque_peak_Nm", "peak motor torque [N m]")), strict=True):
            data, positions, ticks = [], [], []
            for i, v in enumerate(values):
                for j, c in enumerate(controllers):
                    sel = [r for r in rows if r["controller"] == c and (axis is None or r[axis] == v)
                           and not is_lost(r)]
                    x = np.array([_number(r[metric]) for r in sel])
                    data.append(x[np.isfinite(x) & (x > 0)] if x.size else np.array([np.nan]))
                    positions.append(i * (len(controllers) + 1) + j)
                ticks.append((i * (len(controllers) + 1) + (len(controllers) - 1) / 2, "all" if v is None else v))
            boxes = ax.boxplot([d if d.size else [np.nan] for d in data], positions=positions, widths=0.7,
                               patch_artist=True)
            colours = ("tab:blue", "tab:red", "tab:green")
            for k, patch in enumerate(boxes["boxes"]):
                patch.set_facecolor(colours[k % len(controllers)])
            ax.set_yscale("log")
            ax.set_ylabel(label)
            ax.grid(True, alpha=0.3)
            ax.set_xticks([t for t, _ in ticks], [str(v) for _, v in ticks])
        for j, c in enumerate(controllers):
            panels[0].plot([], [], color=colours[j], linewidth=6, label=c)
        panels[0].legend(fontsize=8)
        summary = summarize(rows)
        panels[0].set_title(f"{len(rows)} runs; lost (left out): "
                            + ", ".join(f"{c} {s['lost']}/{s['runs']}" for (c,), s in summary.items()))
        panels[1].set_xlabel(axis or "")
        fig.tight_layout()
        path = out / f"sweep_{axis or 'runs'}.png"
        fig.savefig(path, dpi=DPI)
        written.append(path)
    return written
