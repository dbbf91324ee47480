"""What a robot logs, the input of identification: a table of named columns (npz or CSV).

Columns, SI units (rad, rad/s, N m, s), joint names as in the URDF:

* ``t``: sample times [s], strictly increasing; the sampling may be uneven and may have gaps (see
  :func:`daejnea.identification.motor.segments`);
* per arm joint ``J``: ``q_J`` (link encoder), ``theta_J`` (motor encoder, the motor position
  reflected to the joint), ``tau_J`` (the commanded motor torque [N m]);
* optional, per joint: ``dq_J``, ``dtheta_J`` (measured velocities; identification differentiates the
  positions itself and does not need them).

``daejnea simulate`` writes such a log of each run into ``runs.npz`` beside the plant's true state,
as ``<run>_log_<column>``: what the encoders measured (quantized, noisy, delayed when sensing is on)
and the torque commanded. :func:`read_log` reads a log file (npz or CSV, or one run of a
``runs.npz``) and checks it, naming the file and the column of any problem.
"""

from __future__ import annotations

import csv
import hashlib
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from daejnea.core.errors import DaejneaError

__all__ = ["LogError", "RobotLog", "log_columns", "read_log", "write_log"]

#: Fewer samples than this cannot be fitted (the derivative filter's start-up and the parameters).
MIN_SAMPLES = 200


class LogError(DaejneaError):
    """A robot log that cannot be used: the message names the file and the column or joint."""


@dataclass(frozen=True, eq=False)
class RobotLog:
    """A robot log: ``t`` (T,) [s], ``joints`` (n,) names, ``q``, ``theta``, ``tau`` (T, n) [rad, rad, N m],
    ``dq``, ``dtheta`` (T, n) or None; ``source``: where it was read (for messages and records),
    ``sha256`` of that file and ``run`` (the run of a ``runs.npz``) or None."""

    t: np.ndarray
    joints: tuple[str, ...]
    q: np.ndarray
    theta: np.ndarray
    tau: np.ndarray
    dq: np.ndarray | None = None
    dtheta: np.ndarray | None = None
    source: str = "<memory>"
    sha256: str | None = None
    run: str | None = None

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])

    def select(self, joints) -> RobotLog:
        """The log of ``joints`` (names, in that order); a joint it lacks is a :class:`LogError`."""
        missing = [j for j in joints if j not in self.joints]
        if missing:
            raise LogError(f"log {self.source}: no columns for joint(s) {missing} (it has "
                           f"{', '.join(self.joints)}): expected q_<joint>, theta_<joint>, tau_<joint>")
        idx = [self.joints.index(j) for j in joints]

        def pick(a):
            return None if a is None else a[:, idx]

        return RobotLog(self.t, tuple(joints), pick(self.q), pick(self.theta), pick(self.tau), pick(self.dq),
                        pick(self.dtheta), self.source, self.sha256, self.run)


def log_columns(t, joints, q, theta, tau, dq=None, dtheta=None) -> dict[str, np.ndarray]:
    """The named columns of a log (see the module doc)."""
    out = {"t": np.asarray(t, float)}
    for name, a in (("q", q), ("theta", theta), ("tau", tau), ("dq", dq), ("dtheta", dtheta)):
        if a is not None:
            a = np.asarray(a, float)
            for k, j in enumerate(joints):
                out[f"{name}_{j}"] = a[:, k]
    return out


def write_log(path, columns: Mapping[str, np.ndarray]) -> Path:
    """Write ``columns`` (:func:`log_columns`) as npz, or CSV when ``path`` ends in ``.csv``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix.lower() == ".csv":
        names = list(columns)
        with path.open("w", newline="") as f:
            w = csv.writer(f)
            w.writerow(names)
            for row in zip(*(columns[n] for n in names), strict=True):
                w.writerow([repr(float(x)) for x in row])
    else:
        arrays: dict[str, Any] = dict(columns)
        np.savez(path, **arrays)
    return path


def _read_columns(path: Path, run: str | None) -> dict[str, np.ndarray]:
    where = f"log {str(path)!r}"
    if not path.is_file():
        raise LogError(f"{where}: file not found")
    if path.suffix.lower() == ".csv":
        with path.open(newline="") as f:
            rows = list(csv.reader(f))
        if len(rows) < 2:
            raise LogError(f"{where}: no samples (expected a header line of column names, then one line a sample)")
        head = [h.strip() for h in rows[0]]
        try:
            data = np.array([[float(x) for x in r] for r in rows[1:] if r], float)
        except ValueError as exc:
            raise LogError(f"{where}: a value is not a number ({exc})") from None
        if data.shape[1] != len(head):
            raise LogError(f"{where}: {data.shape[1]} values a line for {len(head)} column names")
        return {h: data[:, k] for k, h in enumerate(head)}
    try:
        with np.load(path, allow_pickle=False) as z:
            files = list(z.files)
            runs = sorted({f.split("_log_")[0] for f in files if f.endswith("_log_t")})  # a runs.npz
            if run is None and runs and not any(f.startswith("q_") for f in files):
                if len(runs) > 1:
                    raise LogError(f"{where} holds the logs of runs {runs}: pick one with --run")
                run = runs[0]
            if run is None:
                return {f: z[f] for f in files}
            if run not in runs:
                raise LogError(f"{where} has no log of run {run!r} (runs with a log: {', '.join(runs) or 'none'})")
            prefix = f"{run}_log_"
            return {f[len(prefix):]: z[f] for f in files if f.startswith(prefix)}
    except (OSError, ValueError) as exc:
        raise LogError(f"{where}: not an npz or CSV log ({exc})") from None


def read_log(path, *, run: str | None = None) -> RobotLog:
    """Read and check a log (npz, CSV, or the log of ``run`` in a ``runs.npz``); see the module doc."""
    path = Path(path).expanduser().resolve()
    cols = _read_columns(path, run)
    where = f"log {str(path)!r}" + (f" (run {run!r})" if run else "")
    if "t" not in cols:
        raise LogError(f"{where}: no column 't' (the sample times [s]); it has {sorted(cols)[:12]}")
    joints = tuple(c[2:] for c in cols if c.startswith("q_"))
    if not joints:
        raise LogError(f"{where}: no joint columns (expected q_<joint>, theta_<joint>, tau_<joint> per arm joint)")
    for j in joints:
        for kind in ("theta", "tau"):
            if f"{kind}_{j}" not in cols:
                raise LogError(f"{where}: joint {j!r} has q_{j} but no column {kind}_{j}")
    t = np.asarray(cols["t"], float).ravel()
    data: dict[str, np.ndarray | None] = {}
    for kind in ("q", "theta", "tau", "dq", "dtheta"):
        if kind in ("dq", "dtheta") and not all(f"{kind}_{j}" in cols for j in joints):
            data[kind] = None
            continue
        a = np.stack([np.asarray(cols[f"{kind}_{j}"], float).ravel() for j in joints], axis=1)
        if a.shape[0] != t.size:
            raise LogError(f"{where}: column {kind}_{joints[0]} has {a.shape[0]} samples, t has {t.size}")
        data[kind] = a
    _check(where, t, joints, data)
    digest = hashlib.sha256(path.read_bytes()).hexdigest()
    q, theta, tau = data["q"], data["theta"], data["tau"]
    assert q is not None and theta is not None and tau is not None  # required columns, checked above
    return RobotLog(t, joints, q, theta, tau, data["dq"], data["dtheta"], str(path), digest, run)


def _check(where: str, t, joints, data) -> None:
    if t.size < MIN_SAMPLES:
        raise LogError(f"{where}: {t.size} samples; at least {MIN_SAMPLES} are needed to fit")
    bad = np.flatnonzero(~np.isfinite(t))
    if bad.size:
        raise LogError(f"{where}: column t has a non-finite value at sample {bad[0]}")
    step = np.diff(t)
    if np.any(step <= 0):
        k = int(np.flatnonzero(step <= 0)[0])
        raise LogError(f"{where}: t must increase strictly: t[{k}] = {t[k]:.9g} s, t[{k + 1}] = {t[k + 1]:.9g} s")
    for kind, a in data.items():
        if a is None:
            continue
        rows, cols = np.nonzero(~np.isfinite(a))
        if rows.size:
            raise LogError(f"{where}: column {kind}_{joints[cols[0]]} has a non-finite value ({a[rows[0], cols[0]]}) "
                           f"at t = {t[rows[0]]:.6g} s")
    for kind in ("q", "theta"):
        jumps = np.abs(np.diff(data[kind], axis=0))
        if np.any(jumps > math.pi):
            r, c = np.unravel_index(int(np.argmax(jumps)), jumps.shape)
            raise LogError(f"{where}: column {kind}_{joints[c]} jumps by {jumps[r, c]:.4g} between two samples "
                           f"(t = {t[r]:.6g} s): angles are in radians; degrees, or a wrapped continuous joint?")
    silent = [j for k, j in enumerate(joints) if not np.any(data["tau"][:, k])]
    if silent:
        raise LogError(f"{where}: the torque column tau_{silent[0]} is all zeros: it must hold the commanded motor "
                       f"torque [N m]")
