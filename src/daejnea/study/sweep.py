"""Robustness studies: a grid and Monte Carlo sweep of closed-loop runs on Dask (``daejnea sweep``).

A sweep spec (TOML) names a base scenario, the number of Monte Carlo ``draws`` per grid point, a
``seed``, and a ``[grid]`` of axes whose every combination is run::

    scenario = "lift.toml"          # optional base scenario file (default: the paper's experiment)
    draws = 100                     # runs per grid point, with seeds seed + 0 .. seed + draws - 1
    seed = 0
    duration = 2.0                  # optional: overrides the scenario's task duration [s]

    [grid]                          # every axis optional; one value = fixed for every run
    controller = ["fl", "ct"]
    model_spread = [0.1]            # each mass, inertia, K and B of the controllers' model off by its own
                                    # random fraction in [-spread, spread] (drawn from the run's seed)
    sigma_q = [1e-5]                # [rad] position noise, link and motor side
    sigma_dq = [1e-3]               # [rad/s] velocity noise, link and motor side
    encoder_counts = [1048576]      # counts per revolution, link and motor side (0: exact positions)
    velocity = ["difference"]       # "measured" or "difference"
    delay = [0]                     # [samples]
    observer = [0.0, 300.0]         # [rad/s] model-based state observer (0: none)
    stiffness_scale = [0.5, 1.0]    # the robot's joint stiffness (plant and model) times this
    spring_damping = [0.0]          # [N m s/rad] in the plant only
    fl_poles = [[-20, -20, -20, -20]]
    ct_poles = [[-20, -20]]
    robot = ["paper"]               # built-in robots or robot files (relative to the spec)
    scenario = ["a.toml", "b.toml"] # scenario files (relative to the spec), instead of the top-level one

Every run is one controller on one scenario: it plans, simulates (a diverging loop is a result: its
time is in the table) and returns one row of the results table: the run number, the draw, the seed,
every axis value and every metric. Runs with the same draw share the seed, hence the same model
errors and the same measurement noise (common random numbers: controllers and axis values are
compared on the same draws). ``daejnea simulate`` with the row's options and ``--seed`` reproduces a
row.

:func:`load_sweep` loads every scenario and robot of the sweep once and keeps the contents of the
files a run reads: the scenario files, the robot files and their URDFs (not their meshes: a run
loads no visuals). :func:`run_sweep` submits the runs to a ``distributed.Client``: an embedded
``LocalCluster`` (one single-threaded worker process per core) or an existing scheduler, on any
machines. The runs carry those contents; each worker process writes them once into a private
temporary folder and loads from there (a built-in robot, and a URDF named by a ``package://`` URI
of an installed package such as example-robot-data, resolve on the worker), so the workers need
daejnea but not the spec's folder. Each worker's daejnea, Pinocchio and numpy must be the client's
(``sweep.json`` records them), and the URDF it loads must have the client's SHA-256.

A run that cannot start on a worker (another version, a file, an import, a package the worker lacks)
is no result: the sweep stops with a :class:`SweepError` that says what to fix (``daejnea sweep``
exits 1), and no row is written for it. A run that fails as a run (an unreachable plan, a singular
chain) is a row with its error; a diverging run is a row with its divergence time.

Rows are appended to ``results.csv`` as they arrive, so an interrupted sweep resumes from its table
(``sweep.json`` keeps the spec it belongs to); a worker that dies loses nothing (the scheduler runs
its tasks again).
"""

from __future__ import annotations

import csv
import functools
import hashlib
import itertools
import json
import logging
import math
import os
import re
import socket
import tempfile
import threading
import time
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from daejnea.checks import optional_import
from daejnea.config_file import Table, read_toml
from daejnea.errors import ConfigFileError, DaejneaError, ParameterError, RobotFileError, SweepFileError
from daejnea.study.scenario import CONTROLLERS, ENGINES

__all__ = ["AXES", "METRICS", "SweepError", "SweepSpec", "estimate_seconds", "load_sweep", "plot_sweep",
           "run_one", "run_sweep", "scenario_of", "summarize", "swept_axes", "sweep_runs", "versions"]

log = logging.getLogger(__name__)


#: The axes of a sweep grid and what each takes.
AXES = {
    "controller": "fl, ct or robust",
    "plant": "own or mujoco (the engine the loop closes on)",
    "model_spread": "a fraction in [0, 0.9)",
    "sigma_q": "a noise level >= 0 [rad]",
    "sigma_dq": "a noise level >= 0 [rad/s]",
    "encoder_counts": "counts per revolution (0: exact positions)",
    "velocity": "measured or difference",
    "delay": "whole samples >= 0",
    "observer": "an observer bandwidth [rad/s] (0: none)",
    "stiffness_scale": "a factor > 0",
    "spring_damping": "[N m s/rad] >= 0",
    "fl_poles": "4 poles [1/s]",
    "ct_poles": "2 poles [1/s]",
    "robot": "a built-in robot or a robot file",
    "scenario": "a scenario file",
}
#: The metrics of a row (``daejnea.study.experiment`` names), then the run's own.
METRICS = ("object_position_error_max_m", "object_position_error_rms_m", "object_position_error_late_max_m",
           "object_position_error_final_m", "object_velocity_error_max_m_s", "object_orientation_error_max_rad",
           "joint_error_max_rad", "motor_torque_peak_Nm", "internal_force_peak_N", "saturated_fraction",
           "diverged_at_s", "wall_time_s")
_DEFAULTS = {"controller": "fl", "plant": "own", "model_spread": 0.0, "sigma_q": 0.0, "sigma_dq": 0.0, "encoder_counts": 0,
             "velocity": "measured", "delay": 0, "observer": 0.0, "stiffness_scale": 1.0, "spring_damping": 0.0,
             "fl_poles": None, "ct_poles": None, "robot": None, "scenario": None}
_TOP_KEYS = ("scenario", "robot", "draws", "seed", "duration", "grid")


class SweepError(DaejneaError):
    """A run could not start or finish for a reason that is not a result of the run (a worker's
    installation or version, a file, an import): the sweep stops; ``daejnea sweep`` exits 1."""


@dataclass(frozen=True)
class SweepSpec:
    """A parsed sweep: the base ``scenario`` file (or None), ``draws``, ``seed``, ``duration`` (or None),
    the ``grid`` (axis -> tuple of values, in the spec's order), ``path`` and ``text`` of the file.

    What the runs need on a worker (filled by :func:`load_sweep`): ``files``, the contents of every
    scenario file, robot file and URDF a run reads (path without its root -> bytes), and ``bases``,
    per ``(scenario, robot)`` of the runs: the scenario file (or None), the robot (a built-in name or
    its robot file) and the SHA-256 of its URDF."""

    grid: dict
    draws: int = 1
    seed: int = 0
    scenario: str | None = None
    robot: str | None = None
    duration: float | None = None
    path: Path | None = None
    text: str = ""
    files: dict = field(default_factory=dict, repr=False, compare=False)
    bases: dict = field(default_factory=dict, repr=False, compare=False)

    @property
    def n_runs(self) -> int:
        return self.draws * math.prod(len(v) for v in self.grid.values())

    @property
    def digest(self) -> str:
        """What a results table belongs to: the spec's content (not its formatting)."""
        doc = {"grid": {k: list(v) for k, v in self.grid.items()}, "draws": self.draws, "seed": self.seed,
               "scenario": self.scenario, "robot": self.robot, "duration": self.duration}
        return hashlib.sha256(json.dumps(doc, sort_keys=True, default=str).encode()).hexdigest()[:16]

    @functools.cached_property
    def files_digest(self) -> str:
        """What ``files`` hold: their paths and contents."""
        contents = {k: hashlib.sha256(v).hexdigest() for k, v in sorted(self.files.items())}
        return hashlib.sha256(json.dumps(contents).encode()).hexdigest()[:16]


def _check_value(axis: str, value, folder: Path):
    """The value of ``axis`` as a run takes it (files made absolute); ParameterError naming what is valid."""
    def bad(what=AXES[axis]):
        return ParameterError(f"grid axis {axis!r}: value {value!r} is not {what}")

    number = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    if axis == "controller":
        if value not in CONTROLLERS:
            raise bad()
        return value
    if axis == "plant":
        if value not in ENGINES:
            raise bad()
        return value
    if axis == "velocity":
        if value not in ("measured", "difference"):
            raise bad()
        return value
    if axis in ("robot", "scenario"):
        if not isinstance(value, str) or not value:
            raise bad()
        if value.endswith(".toml") and not Path(value).is_absolute():
            value = str((folder / value).resolve())
        return value
    if axis in ("fl_poles", "ct_poles"):
        n = 4 if axis == "fl_poles" else 2
        if not (isinstance(value, list) and len(value) == n and all(
                isinstance(p, (int, float)) and not isinstance(p, bool) for p in value)):
            raise bad()
        from daejnea.control import hurwitz_coefficients

        hurwitz_coefficients(value)  # GainError for a pole in the right half-plane
        return tuple(float(p) for p in value)
    if not number:
        raise bad()
    if axis in ("encoder_counts", "delay"):
        if int(value) != value or value < 0 or (axis == "encoder_counts" and value == 1):
            raise bad()
        return int(value)
    if axis == "model_spread" and not 0.0 <= value < 0.9:
        raise bad()
    if axis == "stiffness_scale" and not value > 0:
        raise bad()
    if value < 0:
        raise bad()
    return float(value)


def load_sweep(path) -> SweepSpec:
    """The :class:`SweepSpec` of a sweep file (see the module docstring). Raises :class:`SweepFileError`
    for an unknown key or axis, a value out of range, or an empty grid."""
    path = Path(path).expanduser().resolve()
    data, text = read_toml(path, SweepFileError)
    top = Table(path, data, "", _TOP_KEYS, SweepFileError)
    folder = path.parent
    grid_t = top.table("grid", tuple(AXES), what="a table of axis = [values]")
    grid = {}
    for axis in (grid_t.keys() if grid_t is not None else []):
        values = grid_t.get(axis)
        if not isinstance(values, list):
            values = [values]
        if not values:
            raise grid_t.fail(axis, f"an empty list of values: the grid would have no run ({AXES[axis]})")
        try:
            grid[axis] = tuple(_check_value(axis, v, folder) for v in values)
        except DaejneaError as exc:
            raise grid_t.fail(axis, str(exc)) from None
    draws = top.integer("draws", default=1, minimum=1)
    seed = top.integer("seed", default=0, minimum=0)
    scenario = top.string("scenario")
    if scenario is not None and not Path(scenario).is_absolute():
        scenario = str((folder / scenario).resolve())
    robot = top.string("robot")
    if robot is not None and robot.endswith(".toml") and not Path(robot).is_absolute():
        robot = str((folder / robot).resolve())
    duration = top.number("duration", unit="s", positive=True)
    return _with_files(SweepSpec(grid, draws, seed, scenario, robot, duration, path, text))


def _with_files(spec: SweepSpec) -> SweepSpec:
    """``spec`` with the ``files`` and ``bases`` of its runs (if it has none yet): every base scenario
    loaded here from its files as they are now."""
    if spec.bases:
        return spec
    files, bases = {}, {}
    for refs in dict.fromkeys(_refs(run, spec.scenario, spec.robot) for run in sweep_runs(spec)):
        try:
            base = _base.__wrapped__(*refs, spec.duration)  # not the cache: the files may have changed
        except ConfigFileError:  # names its file
            raise
        except DaejneaError as exc:
            with_scenario = f"with the scenario {refs[0]}: " if refs[0] else ""
            raise SweepFileError(spec.path, None, with_scenario + str(exc)) from None
        bases[refs] = _pack(base, files)
    return replace(spec, files=files, bases=bases)


def sweep_runs(spec: SweepSpec) -> list[dict]:
    """Every run of the sweep, in a stable order (the grid's axes in the spec's order, the draws
    innermost): ``{"run", "draw", "seed", <every axis>}``."""
    axes = list(spec.grid)
    out = []
    for values in itertools.product(*(spec.grid[a] for a in axes)):
        for draw in range(spec.draws):
            run = dict(_DEFAULTS)
            run.update(zip(axes, values))
            run.update(run=len(out), draw=draw, seed=spec.seed + draw)
            out.append(run)
    return out


# ------------------------------------------------------------------ the files a run reads, shipped


def _key(path) -> str:
    """A file's place in the shipped files (and in a worker's folder): its absolute path without the root,
    so that the files keep their relative places."""
    path = Path(path)
    return path.relative_to(path.anchor).as_posix()


def _inside(folder: Path, path: str) -> str:
    """Where the shipped file ``path`` is in ``folder``."""
    return str(folder / _key(path))


def _with_string(text: str, key: str, value: str, path: Path) -> str:
    """``text`` (TOML) with its top-level string ``key`` set to ``value``, checked by reading it back."""
    line = re.compile(rf"""^([ \t]*{re.escape(key)}[ \t]*=[ \t]*)("(?:[^"\\\n]|\\.)*"|'[^'\n]*')""", re.M)
    new = line.sub(lambda m: m.group(1) + json.dumps(value), text, count=1)
    if tomllib.loads(new) != {**tomllib.loads(text), key: value}:
        raise RobotFileError(path, key, f"the sweep ships this file to its workers and cannot rewrite this "
                                        f"key; give it as {value!r}")
    return new


def _pack(base, files: dict) -> tuple[str | None, str, str]:
    """Add the files ``base`` (a loaded base scenario) was read from to ``files``; return what a worker
    loads it from: ``(scenario file or None, built-in robot name or robot file, SHA-256 of the URDF)``.

    A built-in robot is not shipped, nor a URDF named by a ``package://`` URI found in an installed
    package (example-robot-data, ``$ROS_PACKAGE_PATH``): the worker resolves them. Otherwise the robot
    file ships with its URDF, its ``urdf`` key rewritten (if need be) to the URDF's path relative to it."""
    from daejnea.robots.builtin import BUILTIN_ROBOTS, builtin_robot_file
    from daejnea.robots.urdf import package_dirs

    robot = base.robot
    if base.file is not None:
        files[_key(base.file)] = base.file_text.encode()
    name = next((n for n in BUILTIN_ROBOTS if builtin_robot_file(n).resolve() == robot.robot_file), None)
    if name is None:
        text, urdf = robot.robot_file_text, robot.source.path
        reference = tomllib.loads(text)["urdf"]
        if not (reference.startswith("package://")
                and any(urdf.is_relative_to(Path(d).resolve()) for d in package_dirs())):
            files[_key(urdf)] = urdf.read_bytes()
            relative = os.path.relpath(urdf, robot.robot_file.parent)
            if reference != relative:
                text = _with_string(text, "urdf", relative, robot.robot_file)
        files[_key(robot.robot_file)] = text.encode()
    return (None if base.file is None else str(base.file), name or str(robot.robot_file), robot.source.sha256)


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


def _unpacked(spec: SweepSpec, expected_versions: dict) -> Path:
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


def _run_task(run: dict, spec: SweepSpec, expected_versions: dict) -> dict:
    """One run of ``spec`` on a Dask worker, loaded from the shipped files: its row, or a :class:`SweepError`
    when it cannot start there."""
    from daejnea.robots.builtin import BUILTIN_ROBOTS

    try:
        folder = _unpacked(spec, expected_versions)
        scenario, robot, sha256 = spec.bases[_refs(run, spec.scenario, spec.robot)]
        base = _base(scenario and _inside(folder, scenario), robot if robot in BUILTIN_ROBOTS else
                     _inside(folder, robot), spec.duration)
        if base.robot.source.sha256 != sha256:
            raise SweepError(f"the URDF {base.robot.source.path} has SHA-256 {base.robot.source.sha256} on "
                             f"{_here()}, {sha256} on the client: install the client's packages on every "
                             f"worker")
    except SweepError:
        raise
    except Exception as exc:  # a file, an import, the worker's installation: no result of the run
        raise SweepError(f"run {run['run']} cannot start on {_here()}: {_described(exc)}") from None
    return _row(run, base)


# ------------------------------------------------------------------ one run


def _refs(run: dict, spec_scenario: str | None, spec_robot: str | None) -> tuple[str | None, str | None]:
    """The ``(scenario, robot)`` a run loads: its grid values, else the spec's."""
    return run["scenario"] or spec_scenario, run["robot"] or spec_robot


@functools.lru_cache(maxsize=8)
def _base(scenario: str | None, robot: str | None, duration: float | None):
    """The base scenario of a run (cached per worker process: loading a robot parses its URDF)."""
    from daejnea.robots import load_robot
    from daejnea.study.scenario import Scenario, load_scenario

    robot_obj = None if robot is None else load_robot(robot, visuals=False)
    base = load_scenario(scenario, robot=robot_obj) if scenario else Scenario(
        robot_obj if robot_obj is not None else load_robot("paper", visuals=False))
    return base if duration is None else base.with_options(duration=duration)


def scenario_of(run: dict, spec_scenario: str | None = None, spec_robot: str | None = None,
                duration: float | None = None):
    """The :class:`~daejnea.study.scenario.Scenario` of one run of a sweep."""
    return _perturbed(_base(*_refs(run, spec_scenario, spec_robot), duration), run)


def _perturbed(base, run: dict):
    """The scenario of ``run`` from its base scenario: the run's axis values and seed applied."""
    robot = base.robot
    if run["stiffness_scale"] != 1.0:  # the robot's own stiffness: plant, plan and controllers' model
        robot = replace(robot, elastic=robot.elastic.scaled(stiffness_factor=run["stiffness_scale"]))
    counts = run["encoder_counts"] or None
    sensing = replace(base.sensing, seed=run["seed"], delay=run["delay"], velocity=run["velocity"],
                      sigma_q=run["sigma_q"], sigma_theta=run["sigma_q"], sigma_dq=run["sigma_dq"],
                      sigma_dtheta=run["sigma_dq"],
                      link_counts=counts if counts else base.sensing.link_counts,
                      motor_counts=counts if counts else base.sensing.motor_counts)
    dissipation = base.dissipation if not run["spring_damping"] else replace(
        base.dissipation, spring_damping=run["spring_damping"])
    options = {"controllers": (run["controller"],), "model_spread": run["model_spread"], "model_seed": run["seed"],
               "observer": run["observer"] or None, "sensing": sensing, "dissipation": dissipation,
               "engine": run["plant"]}
    if run["fl_poles"] is not None:
        options["fl_poles"] = run["fl_poles"]
    if run["ct_poles"] is not None:
        options["ct_poles"] = run["ct_poles"]
    return replace(base, robot=robot).with_options(**options)


def run_one(run: dict, spec_scenario: str | None = None, spec_robot: str | None = None,
            duration: float | None = None) -> dict:
    """One run of a sweep, here -> its row (the run's parameters, then :data:`METRICS`, then ``error``). A
    :class:`~daejnea.errors.DaejneaError` of the run (an unreachable plan, a singular chain) is a result:
    its row says so, with NaN metrics. An error loading its scenario or robot is raised."""
    return _row(run, _base(*_refs(run, spec_scenario, spec_robot), duration))


def _row(run: dict, base) -> dict:
    """The row of ``run`` from its loaded base scenario (``wall_time_s``: the run, without the loading)."""
    from daejnea.study.experiment import run_experiment

    row = {k: (json.dumps(list(v)) if isinstance(v, tuple) else v) for k, v in run.items()}
    start = time.perf_counter()
    try:
        result = run_experiment(_perturbed(base, run), progress=False)
        metrics = result.runs[run["controller"]].metrics
        row.update({m: metrics.get(m) for m in METRICS})
        row["error"] = ""
    except DaejneaError as exc:
        row.update({m: math.nan for m in METRICS})
        row["error"] = " ".join(str(exc).split())
    row["wall_time_s"] = time.perf_counter() - start
    row["worker_pid"] = os.getpid()
    return row


# ------------------------------------------------------------------ the sweep


def _columns(spec: SweepSpec) -> list[str]:
    return ["run", "draw", "seed", *AXES, *METRICS, "error", "worker_pid"]


def _read_table(path: Path) -> dict[int, dict]:
    with path.open(newline="") as f:
        return {int(r["run"]): r for r in csv.DictReader(f)}


def _connect(scheduler: str | None, workers: int | None, timeout: float):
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
    spec = _with_files(spec)
    first, expected = sweep_runs(spec)[0], versions()
    row = _run_task(first, spec, expected)
    if row["error"]:
        raise SweepError(f"the first run of the sweep fails, so it cannot be timed: {row['error']}")
    if math.isfinite(_number(row["diverged_at_s"])):
        log.warning("the first run of the sweep diverges at %s s and stops there: the estimate is too short",
                    row["diverged_at_s"])
    per_run = _run_task(first, spec, expected)["wall_time_s"]
    return per_run, per_run * spec.n_runs / max(1, workers)


def run_sweep(spec: SweepSpec, out_dir, *, scheduler: str | None = None, workers: int | None = None,
              restart: bool = False, progress: bool | None = None, timeout: float = 5.0) -> Path:
    """Run the sweep on Dask; write ``results.csv`` (one row a run, sorted by run), ``sweep.json`` (the spec,
    the client's and the workers' versions) and the plots in ``out_dir``; return the table's path. Runs
    already in the table are not run again (unless ``restart``). Raises :class:`SweepError` (after the
    rows of the runs done) when a worker has other versions than the client or a run cannot start."""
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
    spec = _with_files(spec)
    runs = [r for r in sweep_runs(spec) if r["run"] not in done]
    columns = _columns(spec)
    log.info("sweep: %d runs, %d already in %s", spec.n_runs, len(done), table)
    if runs:
        client, cluster = _connect(scheduler, workers, timeout)
        try:
            from distributed import as_completed

            expected = versions()
            found = _worker_versions(client, expected)
            out.mkdir(parents=True, exist_ok=True)
            meta.write_text(json.dumps({"digest": spec.digest, "spec_file": str(spec.path), "spec": spec.text,
                                        "runs": spec.n_runs,
                                        "versions": {"client": expected, "workers": found}}, indent=2))
            if restart or not table.exists():
                with table.open("w", newline="") as f:
                    csv.DictWriter(f, columns).writeheader()
            # the spec and its files as a dependency of every run: sent once per worker, not with each run
            shipped = client.submit(_with_files, spec, pure=False,
                                    key=f"daejnea-spec-{spec.digest}-{spec.files_digest}")
            futures = client.map(_run_task, runs, spec=shipped, expected_versions=expected, pure=False,
                                 retries=2, key=[f"daejnea-run-{spec.digest}-{r['run']}" for r in runs])
            with table.open("a", newline="") as f, tqdm(total=spec.n_runs, initial=len(done), desc="sweep",
                                                        disable=True if progress is False else None) as bar:
                writer = csv.DictWriter(f, columns)
                for future in as_completed(futures):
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


def swept_axes(spec: SweepSpec) -> list[str]:
    """The grid axes other than the controller that take more than one value."""
    return [a for a, v in spec.grid.items() if len(v) > 1 and a != "controller"]


def summarize(rows: list[dict], by: Sequence[str] = ("controller",),
              metrics: Sequence[str] = ("object_position_error_late_max_m", "motor_torque_peak_Nm")) -> dict:
    """Per group of rows with the same values of ``by`` (a tuple key, in the rows' order): the number of
    runs, of diverged (or failed) ones, of lost ones (diverged, failed, or lost by
    :func:`~daejnea.study.experiment.is_lost`: a late error above 5 cm or more than 5% of the torques
    saturated), and per metric the median, 90th percentile and max over the runs that did not diverge."""
    from daejnea.study.experiment import is_lost

    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault(tuple(r[a] for a in by), []).append(r)
    out = {}
    for key, mine in groups.items():
        kept = [r for r in mine if not _failed(r)]
        entry = {"runs": len(mine), "diverged": len(mine) - len(kept),
                 "lost": sum(_failed(r) or is_lost(r) for r in mine)}
        for m in metrics:
            vals = np.array([_number(r[m]) for r in kept])
            vals = vals[np.isfinite(vals)]
            q = np.percentile(vals, [50, 90, 100]) if vals.size else [math.nan] * 3
            entry[m] = {"median": float(q[0]), "p90": float(q[1]), "max": float(q[2])}
        out[key] = entry
    return out


def plot_sweep(rows: list[dict], spec: SweepSpec, out: Path) -> list[Path]:
    """Per swept axis (more than one value) and metric (the late tracking error, the peak torque): the
    distribution over the runs per controller (box plots, log scale; diverged runs left out and counted
    in the title). Without a swept axis, one panel of every run."""
    from daejnea.plots import DPI

    try:
        from matplotlib.figure import Figure
    except ImportError:  # pragma: no cover - matplotlib is a dependency
        return []
    axes = swept_axes(spec) or [None]
    controllers = sorted({r["controller"] for r in rows})
    written = []
    for axis in axes:
        values = list(dict.fromkeys(r[axis] for r in rows)) if axis else [None]
        fig = Figure(figsize=(8.0, 6.0))
        panels = fig.subplots(2, 1, sharex=True)
        for ax, (metric, label) in zip(panels, (("object_position_error_late_max_m", "late max object error [m]"),
                                                ("motor_torque_peak_Nm", "peak motor torque [N m]"))):
            data, positions, ticks = [], [], []
            for i, v in enumerate(values):
                for j, c in enumerate(controllers):
                    sel = [r for r in rows if r["controller"] == c and (axis is None or r[axis] == v)
                           and not _failed(r)]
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
        panels[0].set_title(f"{len(rows)} runs; diverged: "
                            + ", ".join(f"{c} {s['diverged']}/{s['runs']}" for (c,), s in summary.items()))
        panels[1].set_xlabel(axis or "")
        fig.tight_layout()
        path = out / f"sweep_{axis or 'runs'}.png"
        fig.savefig(path, dpi=DPI)
        written.append(path)
    return written
