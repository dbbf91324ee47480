"""daejnea: dynamics and control of dual-arm robots with elastic joints (the DA-EJNEA).

The public API, importable from the package (loaded lazily, so ``import daejnea``
and the command line start fast):

* recursion: :func:`rnea_derivatives` (and :func:`rnea_derivatives_batch`), :func:`frame_motion`,
  :func:`jacobian_transpose_derivatives`, on a ``pinocchio.Model`` or, in a loop, its
  :func:`kernel_model` (packed once); elastic joints: :func:`ejnea`, :class:`EJNEAResult`;
* robots: :class:`ElasticJoints` (with its :class:`JointLosses`), :class:`Payload`, :class:`DualArm`,
  :func:`load_robot` (a built-in robot or a robot file);
* the closed chain: :class:`ClosedChainSystem` (built once from a dual arm, a grasp and gravity; the
  IK, the planner, the controllers and the plant take it), :class:`Grasp`;
* planning: :class:`ClosedChainIK`,
  :class:`Planner`, :class:`Plan`, :class:`LoadDistribution`, trajectories (the paper's,
  sinusoids, polynomials, waypoints);
* simulation and control: :class:`ElasticPlant`, :class:`FeedbackLinearization`,
  :class:`ComputedTorque`, :class:`FLEstimator`, :class:`FLGains`, :class:`PDGains`;
* studies: :class:`Scenario`, :func:`load_scenario`, :func:`run_experiment`;
* control under model error: :class:`RobustTracking`, :class:`RobustGains` (``--controller robust``);
* identification: :func:`identify` -> :class:`Identification`, :func:`read_log`;
* errors: :class:`DaejneaError` and its subclasses in :mod:`daejnea.core.errors`.
"""

from importlib import import_module

__version__ = "0.1.0"

_EXPORTS = {
    "rnea_derivatives": "dynamics.recursion", "rnea_derivatives_batch": "dynamics.recursion",
    "frame_motion": "dynamics.recursion", "jacobian_transpose_derivatives": "dynamics.recursion",
    "kernel_model": "dynamics.recursion",
    "ejnea": "dynamics.elastic", "EJNEAResult": "dynamics.elastic",
    "ElasticJoints": "robots", "JointLosses": "robots", "Payload": "robots", "DualArm": "robots",
    "load_robot": "robots",
    "ClosedChainSystem": "system", "Grasp": "system", "ClosedChainIK": "planning.ik",
    "Planner": "planning.planner", "Plan": "planning.planner",
    "LoadDistribution": "dynamics.object", "object_wrench": "dynamics.object",
    "ObjectTrajectory": "planning.trajectory", "PaperTrajectory": "planning.trajectory",
    "WaypointTrajectory": "planning.waypoints", "SinusoidalTrajectory": "planning.trajectory",
    "PolynomialTrajectory": "planning.trajectory",
    "ElasticPlant": "sim.plant",
    "FeedbackLinearization": "control.fl", "ComputedTorque": "control.ct", "FLEstimator": "control.fl",
    "FLGains": "control.gains", "PDGains": "control.gains",
    "Scenario": "study", "load_scenario": "study", "run_experiment": "study",
    "identify": "identification", "Identification": "identification", "read_log": "identification",
    "RobustTracking": "control.robust", "RobustGains": "control.robust",
    "DaejneaError": "core.errors",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'daejnea' has no attribute {name!r}")
    value = getattr(import_module(f"daejnea.{module}"), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))
