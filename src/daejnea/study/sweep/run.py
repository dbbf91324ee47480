"""One run of a sweep: from its row of the spec (its axis values and seed) to the scenario it runs,
:func:`~daejnea.study.experiment.run_experiment`, and its row of the results table.

Every run is one controller on one scenario: it plans, simulates (a diverging loop is a result: its
time is in the table) and returns one row: the run number, the draw, the seed, every axis value (the
plant's losses as its plant had them, :data:`LOSS_COLUMNS`) and every metric (:data:`METRICS`). A
:class:`~daejnea.core.errors.DaejneaError` of the run (an unreachable
plan, a singular chain) is a result too: its row holds the error, with NaN metrics.
"""

from __future__ import annotations

import copy
import functools
import json
import math
import os
import threading
import time

import numpy as np

from daejnea.core.errors import DaejneaError
from daejnea.study.options import OPTIONS

__all__ = ["AXIS_OPTIONS", "LOSS_COLUMNS", "METRICS", "SweepError", "base_scenario", "loss_record", "run_one",
           "run_refs", "run_row", "scenario_of", "shared_plan"]


#: The metrics of a run that its row of the results table holds, in column order.
METRICS = ("object_position_error_max_m", "object_position_error_rms_m", "object_position_error_late_max_m",
           "object_position_error_final_m", "object_velocity_error_max_m_s", "object_orientation_error_max_rad",
           "joint_error_max_rad", "motor_torque_peak_Nm", "internal_force_peak_N", "internal_force_error_max_N",
           "saturated_fraction", "diverged_at_s", "grasp_slip_max_m", "wall_time_s")


class SweepError(DaejneaError):
    """A run could not start or finish for a reason that is not a result of the run (a worker's
    installation or version, a file, an import): the sweep stops; ``daejnea sweep`` exits 1."""


def run_refs(run: dict, spec_scenario: str | None, spec_robot: str | None) -> tuple[str | None, str | None]:
    """The ``(scenario, robot)`` a run loads: its grid values, else the spec's."""
    return run["scenario"] or spec_scenario, run["robot"] or spec_robot


@functools.lru_cache(maxsize=8)
def base_scenario(scenario: str | None, robot: str | None, duration: float | None):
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
    return _perturbed(base_scenario(*run_refs(run, spec_scenario, spec_robot), duration), run)


#: The axes that are scenario options (:data:`~daejnea.study.options.OPTIONS`), and the value of each
#: that leaves the base scenario's own (0 encoder counts: its encoders; no poles: its poles; None: the
#: base's, e.g. a loss the grid does not set).
AXIS_OPTIONS = tuple(name for name, option in OPTIONS.items() if option.axis)
_KEEP_BASE = {"encoder_counts": 0, "stiffness_scale": 1.0, "fl_poles": None, "ct_poles": None}
#: The plant's losses, the columns of a row that record them as the run's plant had them (whatever set them:
#: the scenario, the robot file, a flag, an axis): per joint, one number when every joint has the same,
#: else a JSON list in the robot's velocity order.
LOSS_COLUMNS = ("spring_damping", "viscous", "coulomb", "static_friction", "stribeck_velocity", "load_friction",
                "friction_model", "coulomb_velocity")


def _perturbed(base, run: dict):
    """The scenario of ``run`` from its base scenario: the run's axis values and seed applied (a stiffness
    scale first, on the base: :func:`_scaled`)."""
    options = {"controllers": (run["controller"],), "seed": run["seed"]}
    for axis in AXIS_OPTIONS:
        if run[axis] is not None and (axis not in _KEEP_BASE or run[axis] != _KEEP_BASE[axis]):
            options[axis] = run[axis]
    options["observer"] = options.get("observer") or None  # 0: no observer
    if "stiffness_scale" in options:
        base = _scaled(base, options.pop("stiffness_scale"))
    return base.with_options(**options)


@functools.lru_cache(maxsize=32)
def _scaled(base, scale: float):
    """``base`` with its robot's stiffness times ``scale``, made once per worker process and base (a
    scenario is hashed by identity): the runs of one scale then share one robot object, hence one plan
    (:func:`shared_plan`). The stiffness scale sets the robot alone, so applying it first and the other
    options after gives the scenario that applying them all at once gives."""
    return base.with_options(stiffness_scale=scale)


#: Per thread of a worker process: the plans of the scenarios of its latest runs, ``plans``, a list of
#: ``(robot, task, PlanResult)`` (per thread: a plan's closed chain is not shared by runs at the same time).
_PLANS = threading.local()
_MAX_PLANS = 8


def shared_plan(scenario):
    """``plan_scenario(scenario)`` (:func:`~daejnea.study.experiment.plan_scenario`), made once per worker
    thread for the runs whose scenarios have the same robot object and an equal task: the plan reads
    nothing else of the scenario (its robot's model, grasp, limits and stiffness, its task's motion,
    timing and IK), so the runs that differ in their controller, its model's errors, the sensing or the
    plant's losses share it. Returned for ``scenario``: its task retimed as the plan's, the plan's
    provenance this scenario's. An error of the plan is raised (and not kept)."""
    from dataclasses import replace

    from daejnea.study.experiment import plan_scenario

    plans = _PLANS.__dict__.setdefault("plans", [])
    found = next((p for robot, task, p in plans if robot is scenario.robot and task == scenario.task), None)
    if found is None:
        found = plan_scenario(scenario, progress=False)
        plans.insert(0, (scenario.robot, scenario.task, found))  # the robot kept: its identity stays its own
        del plans[_MAX_PLANS:]
    mine = replace(scenario, task=found.scenario.task)
    plan = copy.copy(found.plan)  # its arrays the shared plan's, checked when it was made: not checked again
    object.__setattr__(plan, "provenance", mine.describe())
    return replace(found, scenario=mine, plan=plan)


def loss_record(scenario) -> dict:
    """The :data:`LOSS_COLUMNS` of a run of ``scenario``: the losses its plant has
    (:attr:`~daejnea.study.scenario.Scenario.plant_dissipation`), each joint's resolved (the static level
    where none is given is the Coulomb level)."""
    d = scenario.plant_dissipation
    v = d.vectors(scenario.robot.nv)
    out: dict = {}
    for name in LOSS_COLUMNS[:6]:
        a = getattr(v, name)
        out[name] = float(a[0]) if a.size and np.all(a == a[0]) else json.dumps(a.tolist())
    out["friction_model"], out["coulomb_velocity"] = d.friction_model, float(d.coulomb_velocity)
    return out


def run_one(run: dict, spec_scenario: str | None = None, spec_robot: str | None = None,
            duration: float | None = None) -> dict:
    """One run of a sweep, here -> its row (the run's parameters, then :data:`METRICS`, then ``error``). A
    :class:`~daejnea.core.errors.DaejneaError` of the run (an unreachable plan, a singular chain) is a result:
    its row says so, with NaN metrics. An error loading its scenario or robot is raised."""
    return run_row(run, base_scenario(*run_refs(run, spec_scenario, spec_robot), duration))


def run_row(run: dict, base) -> dict:
    """The row of ``run`` from its loaded base scenario (``wall_time_s``: the run, without the loading, and
    without the scenario's plan when an earlier run of this thread made it: :func:`shared_plan`)."""
    from daejnea.study.experiment import run_experiment

    row = {k: (json.dumps(list(v)) if isinstance(v, tuple) else v) for k, v in run.items()}
    start = time.perf_counter()
    try:
        scenario = _perturbed(base, run)
        row.update(loss_record(scenario))
        result = run_experiment(scenario, progress=False, planned=shared_plan(scenario))
        metrics = result.runs[run["controller"]].metrics
        row.update({m: metrics.get(m) for m in METRICS})
        row["error"] = ""
    except DaejneaError as exc:
        row.update({m: math.nan for m in METRICS})
        row["error"] = " ".join(str(exc).split())
    row["wall_time_s"] = time.perf_counter() - start
    row["worker_pid"] = os.getpid()
    return row
