"""A sweep spec: the file (TOML), its validation, and the files its runs read.

:func:`load_sweep` reads a sweep file (see :mod:`daejnea.study.sweep`) into a :class:`SweepSpec`,
checking every grid value against what its axis takes (:data:`AXES`), then loads every base
scenario of the runs once and keeps the contents of the files a run reads (the scenario files, the
robot files and their URDFs), to be shipped to the workers. :func:`sweep_runs` lists the runs.
"""

from __future__ import annotations

import functools
import hashlib
import itertools
import json
import math
import os
import re
import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path

from daejnea.config.toml import Table, read_toml
from daejnea.core.errors import ConfigFileError, DaejneaError, ParameterError, RobotFileError, SweepFileError
from daejnea.study.control import CONTROLLERS
from daejnea.study.options import ENGINES, OPTIONS
from daejnea.study.sweep.run import AXIS_OPTIONS, LOSS_COLUMNS, base_scenario, run_refs

__all__ = ["AXES", "RUN_DEFAULTS", "SweepSpec", "base_texts", "load_sweep", "shipped_path", "sweep_runs", "swept_axes",
           "with_files"]


#: The axes of a sweep grid and what each takes: the controller, the scenario options that are axes
#: (:data:`~daejnea.study.options.OPTIONS`), the robot and the scenario file.
AXES = {"controller": ", ".join(CONTROLLERS), **{name: OPTIONS[name].axis for name in AXIS_OPTIONS},
        "robot": "a built-in robot or a robot file", "scenario": "a scenario file"}
#: The value of every axis in a run where the grid does not set it (the base scenario's own).
RUN_DEFAULTS = {"controller": "fl", "plant": "own", "model_spread": 0.0, "sigma_q": 0.0, "sigma_dq": 0.0,
                "encoder_counts": 0, "velocity": "measured", "delay": 0, "observer": 0.0,
                "stiffness_scale": 1.0, "fl_poles": None, "ct_poles": None, "robot": None, "scenario": None,
                **dict.fromkeys(LOSS_COLUMNS)}
_TOP_KEYS = ("scenario", "robot", "draws", "seed", "duration", "batch_size", "grid")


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
    #: Runs per Dask task (None: :func:`~daejnea.study.sweep.engine.batch_size`'s rule); not part of the
    #: :attr:`digest`: a row does not depend on the batch it ran in.
    batch_size: int | None = None
    #: What the runs need on a worker: file name -> contents (see the class doc).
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
    if axis == "friction_model":
        from daejnea.sim.plant import FRICTION_MODELS

        if value not in FRICTION_MODELS:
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
        from daejnea.control.gains import hurwitz_coefficients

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
    if axis in ("stiffness_scale", "stribeck_velocity", "coulomb_velocity") and not value > 0:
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
    grid: dict[str, tuple] = {}
    for axis in (grid_t.keys() if grid_t is not None else []):
        assert grid_t is not None  # an axis is one of its keys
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
    batch = top.integer("batch_size", default=None, minimum=1)
    return with_files(SweepSpec(grid, draws, seed, scenario, robot, duration, path, text, batch_size=batch))


def with_files(spec: SweepSpec) -> SweepSpec:
    """``spec`` with the ``files`` and ``bases`` of its runs (if it has none yet): every base scenario
    loaded here from its files as they are now."""
    if spec.bases:
        return spec
    files: dict[str, bytes] = {}
    bases: dict[tuple, tuple[str | None, str, str]] = {}
    runs = sweep_runs(spec)
    for refs in dict.fromkeys(run_refs(run, spec.scenario, spec.robot) for run in runs):
        with_scenario = f"with the scenario {refs[0]}: " if refs[0] else ""
        try:
            # not the cache: the files may have changed
            base = base_scenario.__wrapped__(*refs, spec.duration)
        except ConfigFileError:  # names its file
            raise
        except DaejneaError as exc:
            raise SweepFileError(spec.path, None, with_scenario + str(exc)) from None
        if "controller" not in spec.grid and refs[0] is not None:
            _check_controllers(spec, refs[0])
        # the plant's losses of every run (a static level below the Coulomb level, ...): an error here
        for losses in dict.fromkeys(tuple((a, r[a]) for a in LOSS_COLUMNS if r[a] is not None) for r in runs
                                    if run_refs(r, spec.scenario, spec.robot) == refs):
            try:
                base.with_options(**dict(losses))
            except DaejneaError as exc:
                raise SweepFileError(spec.path, "[grid]", with_scenario + str(exc)) from None
        bases[refs] = _pack(base, files)
    return replace(spec, files=files, bases=bases)


def _check_controllers(spec: SweepSpec, scenario: str) -> None:
    """A sweep runs its grid's ``controller`` axis (``RUN_DEFAULTS``' fl where the grid has none), never a
    scenario's ``[control] controllers``: refuse a scenario that names others rather than run fl in their
    place."""
    with open(scenario, "rb") as f:
        named = tomllib.load(f).get("control", {}).get("controllers")
    if named is not None and list(named) != [RUN_DEFAULTS["controller"]]:
        default = RUN_DEFAULTS["controller"]
        raise SweepFileError(spec.path, "[grid]", f"the scenario {scenario} sets [control] controllers = "
                             f"{list(named)}, but a sweep runs the grid's controller axis ({default} without "
                             f"one): add controller = {list(named)} to [grid]")


def base_texts(spec: SweepSpec) -> list[dict]:
    """Per base scenario of the runs (``spec`` with its files): the scenario file and its text (None: the
    paper's experiment), the robot (a built-in name or its robot file) and the robot file's text, as the
    runs read them (for ``sweep.json``)."""
    from daejnea.robots.builtin import BUILTIN_ROBOTS, builtin_robot_file

    out = []
    for scenario, robot, urdf_sha in with_files(spec).bases.values():
        robot_text = (builtin_robot_file(robot).read_text() if robot in BUILTIN_ROBOTS
                      else spec.files[_key(robot)].decode())
        out.append({"scenario": scenario,
                    "scenario_text": None if scenario is None else spec.files[_key(scenario)].decode(),
                    "robot": robot, "robot_text": robot_text, "urdf_sha256": urdf_sha})
    return out


def sweep_runs(spec: SweepSpec) -> list[dict]:
    """Every run of the sweep, in a stable order (the grid's axes in the spec's order, the draws
    innermost): ``{"run", "draw", "seed", <every axis>}``."""
    axes = list(spec.grid)
    out: list[dict] = []
    for values in itertools.product(*(spec.grid[a] for a in axes)):
        for draw in range(spec.draws):
            run = dict(RUN_DEFAULTS)
            run.update(zip(axes, values, strict=True))
            run.update(run=len(out), draw=draw, seed=spec.seed + draw)
            out.append(run)
    return out


def swept_axes(spec: SweepSpec) -> list[str]:
    """The grid axes other than the controller that take more than one value."""
    return [a for a, v in spec.grid.items() if len(v) > 1 and a != "controller"]


def _key(path) -> str:
    """A file's place in the shipped files (and in a worker's folder): its absolute path without the root,
    so that the files keep their relative places."""
    path = Path(path)
    return path.relative_to(path.anchor).as_posix()


def shipped_path(folder: Path, path: str) -> str:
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
