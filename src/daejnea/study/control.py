"""The ``[control]`` of a scenario: the controllers to run and their settings."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from daejnea.config.schema import describe, param
from daejnea.config.toml import Table
from daejnea.control.friction import FRICTION_VELOCITY
from daejnea.control.passivity import PassivityGains
from daejnea.control.robust import RobustGains
from daejnea.core.errors import ParameterError

__all__ = ["CONTROLLERS", "CONTROLLER_NAMES", "DEFAULT_CONTROLLERS", "ControlSettings"]

CONTROLLERS = ("fl", "ct", "robust", "passivity")
CONTROLLER_NAMES = {"fl": "feedback linearization (DA-EJNEA)", "ct": "computed torque (rigid model)",
                    "robust": "robust (DA-EJNEA feedforward, LQR with integral action)",
                    "passivity": "passivity-based impedance (motor-side, object impedance)"}
#: The controllers a scenario runs when it names none.
DEFAULT_CONTROLLERS = ("fl", "ct", "robust")


def _read_controllers(t: Table, key: str) -> tuple[str, ...]:
    controllers = tuple(t.strings(key, required=True))  # read_table reads a key the table holds
    bad = [c for c in controllers if c not in CONTROLLERS]
    if bad:
        raise t.fail(key, f"unknown controller {bad[0]!r}; valid: {', '.join(CONTROLLERS)}")
    return controllers


def _poles(value, n: int, what: str) -> tuple:
    from daejnea.control.gains import hurwitz_coefficients

    if len(value) != n:
        raise ParameterError(f"{what}: needs {n} poles, got {len(value)}")
    hurwitz_coefficients(value)  # in the left half-plane, complex ones in pairs (GainError otherwise)
    return tuple(value)


@dataclass(frozen=True)
class ControlSettings:
    """The controllers to run and their settings: ``controllers`` (of ``CONTROLLERS``: ``fl``, ``ct``,
    ``robust``; default all three), ``robust`` (:class:`~daejnea.control.robust.RobustGains`),
    ``fl_poles`` (4 poles [1/s] of every joint's error quartic, eq. 56), ``ct_poles`` (2 poles of the
    computed-torque PD), ``model_error`` (fraction of error in the controllers' dynamic parameters,
    :func:`~daejnea.control.model_error.perturbed_robot`), ``hold_compensation`` (feedback linearization
    extrapolated to mid-period), ``model_spread`` and ``model_seed`` (each dynamic parameter of the
    controllers' model off by its own random fraction, :func:`~daejnea.control.model_error.randomly_perturbed_robot`,
    applied after ``model_error``), ``observer`` (the bandwidth [rad/s] of a model-based state observer
    between the measurements and the controllers, :class:`~daejnea.sim.sensing.ModelObserver`; None:
    the controllers get the measurements), ``compensate_friction`` and ``friction_velocity`` (the controllers
    add their model's drive friction along the plan, its sign smoothed over that velocity [rad/s],
    :mod:`daejnea.control.friction`)."""

    controllers: tuple[str, ...] = param(DEFAULT_CONTROLLERS, read=_read_controllers,
                                         help="fl, ct or robust: the controllers to run")
    fl_poles: tuple = param((-20.0, -20.0, -20.0, -20.0), unit="1/s",
                            help="4 poles of every joint's error dynamics (feedback linearization)")
    ct_poles: tuple = param((-20.0, -20.0), unit="1/s", help="2 poles of the computed-torque PD")
    model_error: float = param(0.0, kind="number",
                               help="fractional error of the controllers' masses, inertias, stiffness")
    hold_compensation: bool = param(True, help="feedback linearization extrapolated to mid-period")
    model_spread: float = param(0.0, kind="number", minimum=">= 0",
                                help="each dynamic parameter of the controllers' model off by its own random "
                                     "fraction in [-F, F]")
    model_seed: int = param(0, kind="integer", minimum=0, help="seed of the model spread")
    compensate_friction: bool = param(True, kind="boolean",
                                      help="the controllers compensate their model's drive friction along the plan")
    friction_velocity: float = param(FRICTION_VELOCITY, kind="number", unit="rad/s", minimum="> 0",
                                     help="the velocity over which the friction compensation passes through zero")
    observer: float | None = param(None, kind="number", unit="rad/s", minimum="> 0",
                                   help="a model-based state observer of this bandwidth between the sensors "
                                        "and the controllers")
    robust: RobustGains = param(default_factory=RobustGains, help="the robust controller's LQR weights")
    passivity: PassivityGains = param(default_factory=PassivityGains,
                                      help="the passivity controller's impedance and loops")

    def __post_init__(self):
        controllers = tuple(self.controllers)
        bad = [c for c in controllers if c not in CONTROLLERS]
        if bad or not controllers:
            raise ParameterError(f"unknown controller(s) {bad}; choose from {', '.join(CONTROLLERS)}")
        object.__setattr__(self, "controllers", controllers)
        object.__setattr__(self, "fl_poles", _poles(self.fl_poles, 4, "feedback-linearization poles"))
        object.__setattr__(self, "ct_poles", _poles(self.ct_poles, 2, "computed-torque poles"))
        f = float(self.model_error)
        if not (math.isfinite(f) and -0.9 < f < 0.9):
            raise ParameterError(f"model_error: {self.model_error!r} must be a fraction within (-0.9, 0.9)")
        f = float(self.model_spread)
        if not (math.isfinite(f) and 0.0 <= f < 0.9):
            raise ParameterError(f"model_spread: {self.model_spread!r} must be a fraction in [0, 0.9)")
        if (isinstance(self.model_seed, bool) or not isinstance(self.model_seed, (int, np.integer))
                or self.model_seed < 0):
            raise ParameterError(f"model_seed: a non-negative integer, got {self.model_seed!r}")
        object.__setattr__(self, "model_seed", int(self.model_seed))
        v = float(self.friction_velocity)
        if not (math.isfinite(v) and v > 0):
            raise ParameterError(f"friction_velocity: must be > 0 [rad/s], got {self.friction_velocity!r}")
        object.__setattr__(self, "friction_velocity", v)
        object.__setattr__(self, "compensate_friction", bool(self.compensate_friction))
        if self.observer is not None:
            b = float(self.observer)
            if not (math.isfinite(b) and b > 0):
                raise ParameterError(f"observer: the bandwidth must be > 0 [rad/s], got {self.observer!r}")
            object.__setattr__(self, "observer", b)

    def describe(self) -> dict:
        return describe(self)

    @property
    def compensation(self) -> float | None:
        """The controllers' ``friction_velocity`` argument: None without compensation."""
        return self.friction_velocity if self.compensate_friction else None

    def model(self, robot):
        """The controllers' model of ``robot``: off by ``model_error``, then by ``model_spread``."""
        from daejnea.control.model_error import perturbed_robot, randomly_perturbed_robot

        if self.model_error:
            robot = perturbed_robot(robot, self.model_error)
        if self.model_spread:
            robot = randomly_perturbed_robot(robot, self.model_spread, np.random.default_rng(self.model_seed))
        return robot

