"""Model error: a copy of a robot whose dynamic parameters are off, the controllers' model when it is not
the plant's (``--model-error``, ``model_spread``)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pinocchio as pin

from daejnea.config.schema import keys
from daejnea.core.errors import ParameterError
from daejnea.robots.losses import JointLosses

#: The drive losses a model error scales, in the order of their draws.
LOSS_FIELDS = keys(JointLosses)

__all__ = ["perturbed_robot", "randomly_perturbed_robot"]


def perturbed_robot(robot, fraction: float):
    """A copy of ``robot`` whose dynamic parameters are off by ``fraction`` (model error).

    Link masses and inertias, the payload's mass and inertia, the motor
    inertias and the drives' losses (:class:`~daejnea.robots.JointLosses`) are scaled by
    ``1 + fraction``; the joint stiffnesses by ``1 - fraction`` (the errors do not cancel).
    Kinematics are unchanged.
    """
    f = float(fraction)
    if not np.isfinite(f) or not -0.9 < f < 0.9:
        raise ParameterError(f"model error fraction {fraction!r} must be finite and within (-0.9, 0.9)")
    model = robot.model.copy()
    for i in range(1, model.njoints):
        I = model.inertias[i]
        model.inertias[i] = pin.Inertia(I.mass * (1 + f), I.lever, I.inertia * (1 + f))
    elastic = robot.elastic.scaled(stiffness_factor=1 - f, motor_inertia_factor=1 + f)
    losses = robot.elastic.losses
    if losses.active:
        elastic = replace(elastic, losses=losses.scaled(**{n: 1 + f for n in LOSS_FIELDS}))
    return replace(robot, model=model, payload=robot.payload.scaled(1 + f), elastic=elastic)


def randomly_perturbed_robot(robot, spread: float, rng):
    """A copy of ``robot`` with each dynamic parameter off by its own random fraction (model error).

    Every link's mass and rotational inertia (about its centre of mass), the payload's mass and inertia,
    each joint's stiffness and motor inertia and, for drives with losses, each joint's
    :class:`~daejnea.robots.JointLosses` (spring damping, viscous, Coulomb, the static level's excess over
    the Coulomb level, the Stribeck velocity, the load-dependent coefficient) are multiplied by their own
    ``1 + e``, ``e`` uniform in ``[-spread, spread]`` (a scaled inertia stays physically valid). ``rng``: a
    ``numpy.random.Generator`` (the draws are made in that order, the losses' last: a lossless robot's
    draws are those of the robot alone). Kinematics are unchanged.
    """
    f = float(spread)
    if not np.isfinite(f) or not 0.0 <= f < 0.9:
        raise ParameterError(f"model spread {spread!r} must be a fraction in [0, 0.9)")
    model = robot.model.copy()
    nv = model.nv

    def factor(*shape):
        return 1.0 + rng.uniform(-f, f, shape)

    for i in range(1, model.njoints):
        I = model.inertias[i]
        fm, fi = factor(2)
        model.inertias[i] = pin.Inertia(I.mass * fm, I.lever, I.inertia * fi)
    p = robot.payload
    fm, fi = factor(2)
    payload = type(p)(p.mass * fm, p.inertia * fi, p.size, p.com)
    elastic = robot.elastic.scaled(stiffness_factor=factor(nv), motor_inertia_factor=factor(nv))
    losses = robot.elastic.losses
    if losses.active:
        elastic = replace(elastic, losses=losses.scaled(**{n: factor(nv) for n in LOSS_FIELDS}))
    return replace(robot, model=model, payload=payload, elastic=elastic)
