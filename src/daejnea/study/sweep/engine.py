"""Running a sweep: its runs on a Dask cluster (an embedded local one or an existing scheduler), the
results table (CSV) as the rows arrive, and the plots.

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
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from daejnea.core.checks import optional_import
from daejnea.core.errors import DaejneaError
from daejnea.study.metrics import is_lost
from daejnea.study.sweep.run import METRICS, SweepError, base_scenario, run_refs, run_row
from daejnea.study.sweep.spec import AXES, SweepSpec, base_texts, shipped_path, sweep_runs, swept_axes, with_files

__all__ = ["connect", "estimate_seconds", "plot_sweep", "run_sweep", "run_task", "summarize", "versions"]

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


def _columns(spec: SweepSpec) -> list[str]:
    return ["run", "draw", "seed", *AXES, *METRICS, "error", "worker_pid"]


def _read_table(path: Path) -> dict[int, dict]:
    with path.open(newline="") as f:
        return {int(r["run"]): r for r in csv.DictReader(f)}


def connect(scheduler: str | None, workers: int | None, timeout: float):
    distributed = optional_import("distributed", "sweep", "daejnea sweep (Dask)")
    if scheduler is None:
        n = workers or os.cpu_count() or 1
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


def estimate_seconds(spec: SweepSpec, workers: int) -> tuple[float, float]:
    """``(seconds per run, seconds for the sweep on workers)``: the sweep's first run, run here in full as
    a worker runs it, twice, the second time timed (the first imports what a run needs, as a worker does
    once). Raises :class:`SweepError` if that run fails; a run that diverges stops there, and the
    estimate is then too short."""
    spec = with_files(spec)
    first, expected = sweep_runs(spec)[0], versions()
    row = run_task(first, spec, expected)
    if row["error"]:
        raise SweepError(f"the first run of the sweep fails, so it cannot be timed: {row['error']}")
    if math.isfinite(_number(row["diverged_at_s"])):
        log.warning("the first run of the sweep diverges at %s s and stops there: the estimate is too short",
                    row["diverged_at_s"])
    per_run = run_task(first, spec, expected)["wall_time_s"]
    return per_run, per_run * spec.n_runs / max(1, workers)


def run_sweep(spec: SweepSpec, out_dir, *, scheduler: str | None = None, workers: int | None = None,
              restart: bool = False, progress: bool | None = None, timeout: float = 5.0,
              on_row: Callable[[dict, int], None] | None = None) -> Path:
    """Run the sweep on Dask; write ``results.csv`` (one row a run, sorted by run), ``sweep.json`` (the spec,
    the text of each base scenario file and robot file: :func:`base_texts`, the client's and the workers'
    versions) and the plots in ``out_dir``; return the table's path. Runs already in the table are not
    run again (unless ``restart``). ``on_row(row, n)``: called in this thread after each row is written,
    with the number of rows written so far in this call. Raises :class:`SweepError` (after the rows of
    the runs done) when a worker has other versions than the client or a run cannot start."""
    from tqdm import tqdm

    out = Path(out_dir)
    table, meta = out / "results.csv", out / "sweep.json"
    done: dict[int, dict] = {}
    if table.exists() and not restart:
        owner = json.loads(meta.read_text()).get("digest") if meta.exists() else None
        if owner != spec.digest:
            raise DaejneaError(f"{table} holds the results of another sweep (its spec changed); give another "
                               f"--out, or --restart to replace it")
        done = _read_table(table)
    spec = with_files(spec)
    runs = [r for r in sweep_runs(spec) if r["run"] not in done]
    columns = _columns(spec)
    log.info("sweep: %d runs, %d already in %s", spec.n_runs, len(done), table)
    if runs:
        client, cluster = connect(scheduler, workers, timeout)
        try:
            from distributed import as_completed

            expected = versions()
            found = _worker_versions(client, expected)
            out.mkdir(parents=True, exist_ok=True)
            meta.write_text(json.dumps({"digest": spec.digest, "spec_file": str(spec.path), "spec": spec.text,
                                        "runs": spec.n_runs, "bases": base_texts(spec),
                                        "versions": {"client": expected, "workers": found}}, indent=2))
            if restart or not table.exists():
                with table.open("w", newline="") as f:
                    csv.DictWriter(f, columns).writeheader()
            # the spec and its files as a dependency of every run: sent once per worker, not with each run
            shipped = client.submit(with_files, spec, pure=False,
                                    key=f"daejnea-spec-{spec.digest}-{spec.files_digest}")
            futures = client.map(run_task, runs, spec=shipped, expected_versions=expected, pure=False,
                                 retries=2, key=[f"daejnea-run-{spec.digest}-{r['run']}" for r in runs])
            with table.open("a", newline="") as f, tqdm(total=spec.n_runs, initial=len(done), desc="sweep",
                                                        disable=True if progress is False else None) as bar:
                writer = csv.DictWriter(f, columns)
                for written, future in enumerate(as_completed(futures), start=1):
                    try:
                        row = future.result()
                    except SweepError:
                        raise
                    except Exception as exc:  # e.g. a worker that cannot unpickle the task: not a result
                        raise SweepError(f"a run failed on Dask for a reason that is not a result of the run "
                                         f"({_described(exc)}): the scheduler and every worker need daejnea "
                                         f"{expected['daejnea']} with its dependencies") from None
                    writer.writerow(row)
                    f.flush()
                    bar.update(1)
                    if on_row is not None:
                        on_row(row, written)
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
    rows = sorted(_read_table(table).values(), key=lambda r: int(r["run"]))
    with table.open("w", newline="") as f:  # the finished table, in run order
        writer = csv.DictWriter(f, columns)
        writer.writeheader()
        writer.writerows(rows)
    plot_sweep(rows, spec, out)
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
