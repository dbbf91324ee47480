"""Studies: scenarios (a robot, a task, controllers), their plans and closed-loop experiments, and the
provenance every written file records."""

from daejnea.study.experiment import ExperimentResult, plan_scenario, run_experiment
from daejnea.study.scenario import (
    ControlSettings,
    Scenario,
    SinusoidMotion,
    Task,
    Waypoint,
    WaypointMotion,
    load_scenario,
)

__all__ = ["ControlSettings", "ExperimentResult", "Scenario", "SinusoidMotion", "Task", "Waypoint", "WaypointMotion",
           "load_scenario", "plan_scenario", "run_experiment"]
