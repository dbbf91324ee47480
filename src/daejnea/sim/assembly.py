"""Assembly of the simulated robot: the models, parameters and compiled model the plant integrates.

:func:`assemble` turns a plant's description (a :class:`~daejnea.system.ClosedChainSystem`, or a
link-side Pinocchio model with its stiffness, motor inertia and, for a closed chain, the hand frames,
the grasp and the payload) into a :class:`PlantModel`: the checked ``K`` and ``B``, the model the
dynamics run on (the object appended to hand a's body in closed chain, ``B`` as armature in rigid
mode) and its packed form for the kernels (``plant.hpp``). :class:`Dissipation` holds the plant's
losses that the controllers do not model.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from daejnea import _kernels as kn
from daejnea.config.schema import describe, floats, param
from daejnea.core.checks import check_array, per_joint
from daejnea.core.errors import ModelError, ParameterError, UnsupportedJoint
from daejnea.dynamics.recursion import kernel_model
from daejnea.system import ClosedChainSystem, Grasp

__all__ = ["Dissipation", "PlantModel", "assemble"]

@dataclass(frozen=True)
class Dissipation:
    """Losses of the plant that the controllers do not model (all zero by default).

    ``spring_damping`` D [N m s/rad]: the elastic torque becomes ``K (theta - q) + D (theta' - q')``;
    ``viscous`` [N m s/rad] and ``coulomb`` [N m]: friction on the motor (the joint in rigid mode),
    ``viscous w + coulomb tanh(w / coulomb_velocity)`` against its velocity ``w``. The tanh is a smooth
    stand-in for ``coulomb sign(w)`` (76% of it at ``w = coulomb_velocity`` [rad/s], 99.9% at 4x): it
    keeps the dynamics smooth for RK4, and at rest it is zero. Scalars or (nv,) arrays, all >= 0.
    """

    spring_damping: float | np.ndarray = param(
        0.0, kind="number", unit="N m s/rad", minimum=">= 0", plain=floats,
        help="plant spring damping: tau_e = K (theta - q) + D (theta' - q')")
    viscous: float | np.ndarray = param(0.0, kind="number", unit="N m s/rad", minimum=">= 0", plain=floats,
                                        help="plant motor viscous friction")
    coulomb: float | np.ndarray = param(0.0, kind="number", unit="N m", minimum=">= 0", plain=floats,
                                        help="plant motor Coulomb friction (smoothed by tanh)")
    coulomb_velocity: float = param(0.01, kind="number", unit="rad/s", minimum="> 0", plain=floats,
                                    help="the velocity scale of the Coulomb friction's tanh")

    def __post_init__(self):
        for name in ("spring_damping", "viscous", "coulomb"):
            v = np.asarray(getattr(self, name), float)
            if not np.all(np.isfinite(v)) or np.any(v < 0.0):
                raise ParameterError(f"dissipation {name}: every entry must be finite and >= 0, got {v.tolist()}")
        vs = float(self.coulomb_velocity)
        if not (math.isfinite(vs) and vs > 0.0):
            raise ParameterError(f"dissipation coulomb_velocity: must be > 0 [rad/s], got {self.coulomb_velocity!r}")

    @property
    def active(self) -> bool:
        return any(np.any(np.asarray(getattr(self, n)) != 0.0) for n in ("spring_damping", "viscous", "coulomb"))

    def vectors(self, nv: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(D, viscous, coulomb)`` as (nv,) arrays."""
        D, viscous, coulomb = (per_joint(f"dissipation {n}", getattr(self, n), nv)
                               for n in ("spring_damping", "viscous", "coulomb"))
        return D, viscous, coulomb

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
    ``base_model`` the link side as given (gravity applied, no armature, no object); ``K`` [N m/rad]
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
             ee_frames: tuple[str, str] | None = None, a_M_obj=None, b_M_obj=None, payload=None,
             gravity=None) -> PlantModel:
    """The :class:`PlantModel` of a plant (the arguments of :class:`~daejnea.sim.plant.ElasticPlant`)."""
    closure_args = (ee_frames, a_M_obj, b_M_obj, payload)
    system: ClosedChainSystem | None = None
    if isinstance(model, ClosedChainSystem):
        if any(x is not None for x in (stiffness, motor_inertia, gravity, *closure_args)):
            raise ParameterError("a ClosedChainSystem carries its stiffness, motor inertia, gravity, frames, "
                                 "grasp and payload: pass none of them")
        system = model
        stiffness, motor_inertia = system.K, system.B
    elif not isinstance(model, pin.Model):
        raise ModelError(f"model must be a pinocchio.Model, got {type(model).__name__}")
    elif ee_frames is not None:
        if any(x is None for x in closure_args):
            raise ParameterError("closed chain needs ee_frames, a_M_obj, b_M_obj and payload together")
    elif any(x is not None for x in closure_args):
        raise ParameterError("a_M_obj, b_M_obj and payload need ee_frames (closed chain)")
    if isinstance(model, pin.Model):
        _check_one_dof(model)
    if isinstance(model, pin.Model) and ee_frames is None:  # (a closed chain's system checks its own)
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
    if isinstance(model, pin.Model) and ee_frames is not None:
        system = ClosedChainSystem(model, ee_frames, Grasp(a_M_obj, b_M_obj), payload, K, B, gravity=gravity)
    if system is not None:
        om = system.object_model(rigid)
        return PlantModel(om.model, om.kernel, system.model.copy(), K, B, bool(rigid), system, om.closure_rows,
                          om.object_id, om.target_id)
    assert isinstance(model, pin.Model)
    m = model.copy()
    if gravity is not None:
        m.gravity = pin.Motion(np.r_[check_array("gravity", gravity, (3,)), np.zeros(3)])
    base = m.copy()
    if rigid:
        m.armature = B.copy()
    arr = kernel_model(m)
    return PlantModel(m, arr, base, K, B, bool(rigid), None,
                      (np.zeros((2, kn.H_N)), np.zeros((2, 1 + arr.nj), np.int64)))
