"""The results of a sweep as a Parquet dataset: one file per batch of runs, written whole or not at all.

The dataset is the folder ``results.parquet`` of the sweep's output folder, one file a batch,
``part-<first run>.parquet`` (the run numbers of a batch are disjoint from every other's, so the names
are too), every file of the same schema (:func:`schema`: one Arrow type per column). A file is written
under a temporary name that starts with a dot (which Arrow's and pandas' dataset readers skip), flushed
to disk, then renamed: a sweep killed at any point leaves whole files only, and :func:`read_rows` on
resume finds each row that was written exactly once. ``pandas.read_parquet(folder)`` or
``pyarrow.dataset.dataset(folder)`` read the whole table; ``results.csv`` is its export
(:func:`write_csv`), with the same columns and the same text per cell as the rows of the runs.
"""

from __future__ import annotations

import csv
import os
from pathlib import Path

from daejnea.core.checks import optional_import
from daejnea.core.errors import DaejneaError
from daejnea.study.options import OPTIONS
from daejnea.study.sweep.run import AXIS_OPTIONS, LOSS_COLUMNS, METRICS
from daejnea.study.sweep.spec import AXES

__all__ = ["COLUMNS", "DATASET", "read_rows", "remove_dataset", "remove_temporary", "schema", "write_batch",
           "write_csv"]

#: The dataset's folder in a sweep's output folder.
DATASET = "results.parquet"
#: The columns of the results table, in order (the dataset's and ``results.csv``'s).
COLUMNS = ("run", "draw", "seed", *AXES, *METRICS, "error", "worker_pid")
#: The integer columns (the axes whose option is declared an integer); the float ones (the metrics, the axes
#: declared numbers but the losses); every other column is text (a file name, a word, a JSON list of
#: poles, a loss: a number's text or a JSON list per joint as :func:`~daejnea.study.sweep.run.loss_record`
#: gives it). A missing value (no poles, a metric a run has not) is null.
_INTEGERS = ("run", "draw", "seed", *(a for a in AXIS_OPTIONS if OPTIONS[a].param.kind == "integer"), "worker_pid")
_FLOATS = (*(a for a in AXIS_OPTIONS if OPTIONS[a].param.kind == "number" and a not in LOSS_COLUMNS), *METRICS)
_PREFIX = "part-"


def _pa():
    return optional_import("pyarrow", "sweep", "daejnea sweep's results (a Parquet dataset)")


def _pq():
    return optional_import("pyarrow.parquet", "sweep", "daejnea sweep's results (a Parquet dataset)")


def schema():
    """The Arrow schema of every file of the dataset (:data:`COLUMNS` in order, each nullable)."""
    pa = _pa()

    def kind(name):
        return pa.int64() if name in _INTEGERS else pa.float64() if name in _FLOATS else pa.string()

    return pa.schema([pa.field(name, kind(name)) for name in COLUMNS])


def _cell(name: str, value):
    """A row's value as its column holds it (None: null)."""
    if value is None:
        return None
    if name in _INTEGERS:
        return int(value)
    if name in _FLOATS:
        return float(value)
    return value if isinstance(value, str) else str(value)


def write_batch(folder: Path, rows: list[dict]) -> Path:
    """Write the rows of one batch as one file of the dataset in ``folder`` (created if need be), atomically:
    to a temporary name, flushed to disk, then renamed. Returns the file's path."""
    pa, pq = _pa(), _pq()
    folder.mkdir(parents=True, exist_ok=True)
    first = min(int(r["run"]) for r in rows)
    path = folder / f"{_PREFIX}{first:07d}.parquet"
    table = pa.Table.from_pylist([{c: _cell(c, r.get(c)) for c in COLUMNS} for r in rows], schema=schema())
    temporary = folder / f".{path.name}.{os.getpid()}.tmp"
    with temporary.open("wb") as f:
        pq.write_table(table, f)
        f.flush()
        os.fsync(f.fileno())
    _publish(temporary, path)
    return path


def _publish(temporary: Path, path: Path) -> None:
    """The file written under its temporary name becomes the dataset's (an atomic rename)."""
    os.replace(temporary, path)


def _files(folder: Path) -> list[Path]:
    return sorted(folder.glob(f"{_PREFIX}*.parquet"))


def read_rows(folder: Path) -> dict[int, dict]:
    """The rows of the dataset in ``folder`` (run -> row), none if there is none (a temporary file is not
    read: its batch was not written). Raises :class:`~daejnea.core.errors.DaejneaError` for a file of
    another schema or a run found twice."""
    if not folder.is_dir():
        return {}
    pq = _pq()
    rows: dict[int, dict] = {}
    expected = schema()
    where: dict[int, Path] = {}
    for path in _files(folder):
        table = pq.read_table(path)
        if not table.schema.equals(expected):
            raise DaejneaError(f"{path} is not a file of a daejnea sweep's results (its columns differ); give "
                               f"another --out, or --restart to replace them")
        for row in table.to_pylist():
            run = row["run"]
            if run in rows:
                raise DaejneaError(f"run {run} is in both {where[run]} and {path}: remove one of the files")
            rows[run], where[run] = row, path
    return rows


def remove_temporary(folder: Path) -> None:
    """Remove the temporary files of ``folder`` that a sweep killed while it wrote a batch left behind."""
    for stale in folder.glob(f".{_PREFIX}*.tmp"):
        stale.unlink()


def remove_dataset(folder: Path) -> None:
    """Remove the dataset's files (and its temporary ones) from ``folder``, then the folder if it is empty."""
    if not folder.is_dir():
        return
    for path in [*_files(folder), *folder.glob(f".{_PREFIX}*.tmp")]:
        path.unlink()
    if not any(folder.iterdir()):
        folder.rmdir()


def write_csv(rows: list[dict], path: Path) -> None:
    """``results.csv``: the rows in run order, :data:`COLUMNS`, a null as an empty cell."""
    temporary = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with temporary.open("w", newline="") as f:
        writer = csv.DictWriter(f, COLUMNS)
        writer.writeheader()
        writer.writerows(sorted(rows, key=lambda r: int(r["run"])))
    os.replace(temporary, path)
