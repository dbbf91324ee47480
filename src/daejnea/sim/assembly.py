"""Assembly of the simulated robot: the models, parameters and compiled model the plant integrates.

:func:`assemble` turns a plant's description (a :class:`~daejnea.system.ClosedChainSystem` for a closed
chain, or an open chain's link-side Pinocchio model with its stiffness and motor inertia) into a
:class:`PlantModel`: the checked ``K`` and ``B`` (a closed chain's are its system's), the model the
dynamics run on (the object appended to hand a's body in closed chain, ``B`` as armature in rigid
mode) and its packed form for the kernels (``plant.hpp``). :class:`Dissipation` holds the plant's
losses (a :class:`~daejnea.robots.losses.JointLosses`) and the model of its dry friction.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from daejnea import _kernels as kn
from daejnea.config.schema import describe, floats, param
from daejnea.core.checks import check_array, per_joint
from daejnea.core.errors import ModelError, ParameterError, ShapeError, UnsupportedJoint
from daejnea.dynamics.recursion import kernel_model
from daejnea.robots.losses import JointLosses, LossVectors
from daejnea.system import ClosedChainSystem

__all__ = ["FRICTION_MODELS", "Dissipation", "PlantModel", "assemble"]

#: The plant's models of the dry friction (:class:`Dissipation`).
FRICTION_MODELS = ("stick-slip", "tanh")

_LOSS_FIELDS = {f.name: f for f in dataclasses.fields(JointLosses)}


def _loss_field(name: str):
    """:class:`~daejnea.robots.losses.JointLosses`' field ``name``, declared again (default, unit, help)."""
    f = _LOSS_FIELDS[name]
    return dataclasses.field(default=f.default, metadata=f.metadata)


@dataclass(frozen=True, eq=False)
class Dissipation:
    """The losses of the plant: per joint a :class:`~daejnea.robots.losses.JointLosses` (its fields, flat:
    spring damping, viscous, Coulomb, static friction, Stribeck velocity, load friction; that module gives
    the friction law) and the model the plant integrates its dry friction with. All zero by default.

    ``friction_model``:

    * ``"stick-slip"`` (default): the dry friction (Coulomb, static with its Stribeck dip, load-dependent) as
      a drive has it, stiction included: each motor slides, is held by its stiction or is free at rest over
      each RK4 substep, and an implicit friction step after the substep resolves its stops, reversals and
      breakaways (``plant.hpp``: ``friction_modes``, ``dry_friction``; the docs' loop page gives the scheme,
      its order and its accuracy). Elastic joints only (in rigid mode the joint's friction is coupled
      through the mass matrix).
    * ``"tanh"``: ``sign(w)`` replaced by ``tanh(w / coulomb_velocity)`` in the smooth dynamics (76% of the
      level at ``w = coulomb_velocity`` [rad/s], 99.9% at 4x): no stiction (a joint under a torque below
      the breakaway creeps), and a slope ``level / coulomb_velocity`` that makes RK4 need short steps. Kept
      to compare with earlier results.

    The viscous part and the spring damping are in the smooth dynamics in both. :meth:`of` builds one
    from a :class:`~daejnea.robots.losses.JointLosses`; :attr:`losses` gives it back.
    """

    spring_damping: float | np.ndarray = _loss_field("spring_damping")
    viscous: float | np.ndarray = _loss_field("viscous")
    coulomb: float | np.ndarray = _loss_field("coulomb")
    static_friction: float | np.ndarray | None = _loss_field("static_friction")
    stribeck_velocity: float | np.ndarray = _loss_field("stribeck_velocity")
    load_friction: float | np.ndarray = _loss_field("load_friction")
    friction_model: str = param("stick-slip", kind="string", choices=FRICTION_MODELS,
                                help="how the plant integrates the dry friction: stick-slip (stiction, "
                                     "implicit per substep) or tanh (smoothed, for comparison)")
    coulomb_velocity: float = param(0.01, kind="number", unit="rad/s", minimum="> 0", plain=floats,
                                    help="the velocity scale of the tanh friction model")

    def __post_init__(self):
        try:
            losses = JointLosses(**{n: getattr(self, n) for n in _LOSS_FIELDS})
        except (ParameterError, ShapeError) as exc:  # the plant's key, not the record's class
            raise type(exc)(str(exc).replace("JointLosses.", "plant ")) from None
        for n in _LOSS_FIELDS:  # as the record holds them: floats or read-only arrays
            object.__setattr__(self, n, getattr(losses, n))
        object.__setattr__(self, "_losses", losses)
        if self.friction_model not in FRICTION_MODELS:
            raise ParameterError(f"plant friction_model: {self.friction_model!r} is not one of "
                                 f"{', '.join(FRICTION_MODELS)}")
        vs = float(self.coulomb_velocity)
        if not (math.isfinite(vs) and vs > 0.0):
            raise ParameterError(f"plant coulomb_velocity: must be > 0 [rad/s], got {self.coulomb_velocity!r}")

    @classmethod
    def of(cls, losses: JointLosses, *, friction_model: str = "stick-slip",
           coulomb_velocity: float = 0.01) -> Dissipation:
        """The plant's losses ``losses`` (e.g. a robot file's), integrated with ``friction_model``."""
        if not isinstance(losses, JointLosses):
            raise ParameterError(f"Dissipation.of: expected a JointLosses, got {type(losses).__name__}")
        return cls(**{n: getattr(losses, n) for n in _LOSS_FIELDS}, friction_model=friction_model,
                   coulomb_velocity=coulomb_velocity)

    def __eq__(self, other):
        if not isinstance(other, Dissipation):
            return NotImplemented
        return (self.losses == other.losses and self.friction_model == other.friction_model
                and self.coulomb_velocity == other.coulomb_velocity)

    __hash__ = None  # type: ignore[assignment]  # arrays are not hashable

    @property
    def losses(self) -> JointLosses:
        """The losses as a :class:`~daejnea.robots.losses.JointLosses`."""
        return self._losses  # type: ignore[attr-defined]  # set in __post_init__

    @property
    def active(self) -> bool:
        """Whether any loss is nonzero."""
        return self.losses.active

    @property
    def stick_slip(self) -> bool:
        return self.friction_model == "stick-slip"

    def vectors(self, nv: int) -> LossVectors:
        """Every loss as a read-only (nv,) array (:meth:`JointLosses.vectors`)."""
        return self.losses.vectors(nv)

    def describe(self) -> dict:
        return describe(self)


def _check_one_dof(model: pin.Model) -> None:
    for jid in range(1, model.njoints):
        jm = model.joints[jid]
        if jm.nq != 1 or jm.nv != 1 or jm.shortname() not in kn.SUPPORTED_JOINTS:
            raise UnsupportedJoint(model.names[jid], jm.shortname(), list(kn.SUPPORTED_JOINTS))




@dataclass(frozen=True, eq=False)
class PlantModel:
    """What the plant integrates (see :func:`assemble`).

    ``model`` the model the dynamics run on (closed chain: the object appended to hand a's body, with the
    frames ``"object"`` and ``"object_b_ee"``; rigid: ``B`` as armature) and ``kernel`` its packed form;
    ``base_model`` the link side as given (gravity applied, no armature, no object; a closed chain's is its
    system's, not to be modified); ``K`` [N m/rad]
    (None: rigid without stiffness) and ``B`` [kg m^2] (nv,); ``system`` the closed chain (None: open);
    ``closure_rows`` the kernel rows of hand b and its target on the object (zeros when open).
    """

    model: pin.Model
    kernel: kn.PackedModel
    base_model: pin.Model
    K: np.ndarray | None
    B: np.ndarray
    rigid: bool
    system: ClosedChainSystem | None
    closure_rows: tuple[np.ndarray, np.ndarray]
    object_id: int = -1
    target_id: int = -1

    @property
    def closed(self) -> bool:
        return self.system is not None


def assemble(model: pin.Model | ClosedChainSystem, stiffness=None, motor_inertia=None, *, rigid: bool = False,
             gravity=None) -> PlantModel:
    """The :class:`PlantModel` of a plant (the arguments of :class:`~daejnea.sim.plant.ElasticPlant`): a closed
    chain's :class:`~daejnea.system.ClosedChainSystem` (it carries K, B and gravity), or an open chain's
    link-side model with ``stiffness``, ``motor_inertia`` and optionally ``gravity``."""
    system: ClosedChainSystem | None = None
    if isinstance(model, ClosedChainSystem):
        if any(x is not None for x in (stiffness, motor_inertia, gravity)):
            raise ParameterError("a ClosedChainSystem carries its stiffness, motor inertia and gravity: pass none "
                                 "of them")
        system = model
        K, B = system.K, system.B
        if not rigid and K is None:
            raise ParameterError(f"{system.name}: an elastic plant needs the stiffness K; the system has none")
        om = system.object_model(rigid)
        return PlantModel(om.model, om.kernel, system.model, K, B, bool(rigid), system, om.closure_rows,
                          om.object_id, om.target_id)
    if not isinstance(model, pin.Model):
        raise ModelError(f"model must be a pinocchio.Model or a ClosedChainSystem, got {type(model).__name__}")
    _check_one_dof(model)
    if np.any(np.asarray(model.armature) != 0.0):
        raise ModelError(
            f"model {model.name!r} carries armature {np.asarray(model.armature)}; the plant adds the "
            "motor inertia itself (as armature in rigid mode): pass a link-side model with zero armature"
        )
    nv = model.nv
    if motor_inertia is None:
        raise ParameterError("motor_inertia B is required (use 0 for a rigid model without rotors)")
    B = per_joint("motor_inertia", motor_inertia, nv)
    if rigid:
        K = None if stiffness is None else per_joint("stiffness", stiffness, nv)
        if np.any(B < 0.0):
            raise ParameterError(f"motor inertia must be >= 0 kg m^2, got {B}")
    else:
        if stiffness is None:
            raise ParameterError("stiffness K is required in elastic mode")
        K = per_joint("stiffness", stiffness, nv)
        if np.any(K <= 0.0) or np.any(B <= 0.0):
            raise ParameterError(f"elastic mode needs K > 0 [N m/rad] and B > 0 [kg m^2]; got K={K}, B={B}")
    m = model.copy()
    if gravity is not None:
        m.gravity = pin.Motion(np.r_[check_array("gravity", gravity, (3,)), np.zeros(3)])
    base = m.copy()
    if rigid:
        m.armature = B.copy()
    arr = kernel_model(m)
    return PlantModel(m, arr, base, K, B, bool(rigid), None,
                      (np.zeros((2, kn.H_N)), np.zeros((2, 1 + arr.nj), np.int64)))
