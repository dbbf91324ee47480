"""Studies: scenarios (a robot, a task, controllers), their plans and closed-loop experiments, and the
provenance every written file records.

The names below are loaded on first use, so that the command line can read the scenario options
(:data:`daejnea.study.scenario.OPTIONS`) without importing the experiment's dynamics.
"""

from importlib import import_module

_EXPORTS = {
    "ExperimentResult": "experiment", "plan_scenario": "experiment", "run_experiment": "experiment",
    "ControlSettings": "scenario", "Scenario": "scenario", "SinusoidMotion": "scenario", "Task": "scenario",
    "Waypoint": "scenario", "WaypointMotion": "scenario", "load_scenario": "scenario",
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
