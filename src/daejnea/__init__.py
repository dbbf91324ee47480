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
  :class:`DualArmSystem`, :class:`Plan`, :class:`LoadDistribution`, trajectories (the paper's,
  sinusoids, polynomials, waypoints);
* simulation and control: :class:`ElasticPlant`, :class:`FeedbackLinearization`,
  :class:`ComputedTorque`, :class:`ClosedChainModel`, :class:`FLGains`, :class:`PDGains`;
* studies: :class:`Scenario`, :func:`load_scenario`, :func:`run_experiment`;
* control under model error: :class:`RobustTracking`, :class:`RobustGains` (``--controller robust``);
* identification: :func:`identify` -> :class:`Identification`, :func:`read_log`;
* errors: :class:`DaejneaError` and its subclasses in :mod:`daejnea.errors`.
"""

from importlib import import_module

__version__ = "0.1.0"

_EXPORTS = {
    "rnea_derivatives": "recursion", "rnea_derivatives_batch": "recursion", "frame_motion": "recursion",
    "jacobian_transpose_derivatives": "recursion", "kernel_model": "recursion",
    "ejnea": "elastic", "EJNEAResult": "elastic",
    "ElasticJoints": "robots", "JointLosses": "robots", "Payload": "robots", "DualArm": "robots",
    "load_robot": "robots",
    "ClosedChainSystem": "system", "Grasp": "system", "ClosedChainIK": "closed_chain",
    "DualArmSystem": "planner", "Plan": "planner",
    "LoadDistribution": "payload", "object_wrench": "payload",
    "ObjectTrajectory": "trajectory", "PaperTrajectory": "trajectory", "WaypointTrajectory": "trajectory",
    "SinusoidalTrajectory": "trajectory", "PolynomialTrajectory": "trajectory",
    "ElasticPlant": "sim.plant",
    "FeedbackLinearization": "control", "ComputedTorque": "control", "ClosedChainModel": "control",
    "FLGains": "control", "PDGains": "control",
    "Scenario": "study", "load_scenario": "study", "run_experiment": "study",
    "identify": "identification", "Identification": "identification", "read_log": "identification",
    "RobustTracking": "robust", "RobustGains": "robust",
    "DaejneaError": "errors",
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
