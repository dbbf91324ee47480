"""Studies: scenarios (a robot, a task, controllers), their plans and closed-loop experiments, their
metrics and the files they write, and sweeps of them.

One module per concept: :mod:`~daejnea.study.task` (the object's motion), :mod:`~daejnea.study.control`
(the controllers' settings), :mod:`~daejnea.study.options` (:data:`~daejnea.study.options.OPTIONS`,
what the command line and the sweeps set), :mod:`~daejnea.study.scenario` (the scenario and its file),
:mod:`~daejnea.study.experiment` (plan and closed-loop runs), :mod:`~daejnea.study.metrics` (tracking
metrics, lost runs), :mod:`~daejnea.study.outputs` (the table and the files), :mod:`~daejnea.study.sweep`.

The names below are loaded on first use, so that the command line can read the scenario options
without importing the experiment's dynamics.
"""

from importlib import import_module

_EXPORTS = {
    "ExperimentResult": "experiment", "plan_scenario": "experiment", "run_experiment": "experiment",
    "ControlSettings": "control", "OPTIONS": "options", "Scenario": "scenario", "load_scenario": "scenario",
    "SinusoidMotion": "task", "Task": "task", "Waypoint": "task", "WaypointMotion": "task",
    "is_lost": "metrics", "lost_reason": "metrics", "format_table": "outputs", "load_runs": "outputs",
    "write_outputs": "outputs",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'daejnea.study' has no attribute {name!r}")
    value = getattr(import_module(f"daejnea.study.{module}"), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))
