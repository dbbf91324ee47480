"""The closed chain of two arms holding one object: one object owns the models and their parameters.

:class:`ClosedChainSystem` is built once, by :meth:`daejnea.robots.DualArm.closed_chain` or its constructor, with a
:class:`Grasp` and gravity. It holds

* the link-side model and its data, the rigid model (the motor inertia ``B`` as armature) and, for the
  simulator, the model with the object appended to hand a's body (:meth:`ClosedChainSystem.object_model`);
* the joint stiffness ``K`` and motor inertia ``B`` (per velocity index), the drives' losses ``losses``
  (spring damping and friction, :class:`~daejnea.robots.losses.LossVectors`), the payload and its lever arms
  ``r_k^c`` in the object, the hand frames and their ids;
* the packed kernel models (:mod:`daejnea._kernels`) and the hands' rows of the closed-chain kernels;

and answers the object's pose and velocity, the hands' poses, the closure error and its Jacobian, and the
joint-space inertia of the arms carrying the object. The IK (:class:`daejnea.planning.ik.ClosedChainIK`),
the planner (:class:`daejnea.planning.planner.Planner`), the controllers (:mod:`daejnea.control`,
:mod:`daejnea.control.robust`) and the plant (:class:`daejnea.sim.plant.ElasticPlant`, and through it its twins)
take it. Its arrays are read only (the compiled controllers and plans keep references to them), its
``data`` is a workspace of its methods (one thread at a time).

Armature policy: the link side carries **no armature**. The motor inertia ``B`` acts on the motor side
of the elastic joint (eq. 45); it becomes the armature only of the rigid model (``theta = q``). A model
with a non-zero armature is refused (:class:`~daejnea.core.errors.ModelError`, naming the joints): its
armature would count the rotors twice.

Frames: every pose is in the base frame; ``oMc`` is the object frame, ``aMc``/``bMc`` (the grasp) the
object in hand a's / b's frame; velocities ``[p'; omega]`` in base axes (Pinocchio's
``LOCAL_WORLD_ALIGNED``) unless stated.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import Protocol

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from daejnea import _kernels as kn
from daejnea.core.checks import check_array, frame_id, per_joint
from daejnea.core.errors import ModelError, NumericalError, ParameterError
from daejnea.core.geometry import as_homogeneous, inverse_pose, rotation_derivatives
from daejnea.dynamics.recursion import kernel_model
from daejnea.robots.contact import GraspContact
from daejnea.robots.losses import JointLosses

__all__ = ["ClosedChainSystem", "Grasp", "ObjectModel", "SpatialInertiaSource", "payload_inertia"]

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
_LOCAL = pin.ReferenceFrame.LOCAL


@dataclass(frozen=True, eq=False)
class Grasp:
    """Fixed placements of the object frame in the two hand frames (rigid grasp, Fig. 2).

    ``a_M_obj`` (4, 4) is the object frame in hand a's frame (``aMc``),
    ``b_M_obj`` likewise for hand b. The hands' poses follow from the object's:
    ``oMk = oMc kMc^-1``. ``contact``: how the hands hold the object
    (:class:`~daejnea.robots.contact.GraspContact`: a weld, the default, or contacts held by friction).
    """

    a_M_obj: np.ndarray
    b_M_obj: np.ndarray
    contact: GraspContact = GraspContact()
    _r_obj: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        object.__setattr__(self, "a_M_obj", as_homogeneous("a_M_obj", self.a_M_obj))
        object.__setattr__(self, "b_M_obj", as_homogeneous("b_M_obj", self.b_M_obj))
        object.__setattr__(self, "_r_obj", np.array([-inverse_pose(M)[:3, 3] for M in self.placements]))

    @classmethod
    def of(cls, dual_arm) -> Grasp:
        """The dual arm's own grasp (``dual_arm.a_M_obj``, ``dual_arm.b_M_obj``, ``dual_arm.contact``: its robot
        file's)."""
        return cls(dual_arm.a_M_obj, dual_arm.b_M_obj, getattr(dual_arm, "contact", GraspContact()))

    @classmethod
    def from_configuration(cls, dual_arm, q=None) -> Grasp:
        """The grasp with the object frame at the midpoint of the two hand origins, base orientation.

        ``dual_arm`` provides ``model`` and ``ee_frames = (a_ee, b_ee)``; ``q``
        (nq,) defaults to ``dual_arm.q0``.
        """
        model = dual_arm.model
        q = check_array("q", dual_arm.q0 if q is None else q, (model.nq,))
        data = model.createData()
        fa, fb = (frame_id(model, f) for f in dual_arm.ee_frames)
        pin.framesForwardKinematics(model, data, q)
        oMa, oMb = data.oMf[fa].homogeneous, data.oMf[fb].homogeneous
        oMc = np.eye(4)
        oMc[:3, 3] = 0.5 * (oMa[:3, 3] + oMb[:3, 3])
        return cls(inverse_pose(oMa) @ oMc, inverse_pose(oMb) @ oMc)

    @property
    def placements(self) -> tuple[np.ndarray, np.ndarray]:
        """``(aMc, bMc)``."""
        return self.a_M_obj, self.b_M_obj

    @property
    def lever_arms_in_object(self) -> np.ndarray:
        """``r_k^c`` (2, 3) [m]: from hand k's origin to the object origin, object axes (fixed by the grasp):
        minus the translation of ``cMk``."""
        return self._r_obj.copy()

    def hand_poses(self, oMc: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Desired hand poses ``(oMa, oMb)`` (4, 4) for the object pose ``oMc``."""
        oMc = np.asarray(oMc, float)
        return oMc @ inverse_pose(self.a_M_obj), oMc @ inverse_pose(self.b_M_obj)

    def lever_arms(self, oMc: ArrayLike, omegas: ArrayLike) -> np.ndarray:
        """``r_k`` and derivatives: (2, K+1, 3), ``out[k, j] = r_k^(j)`` [m, m/s, ...], base axes.

        ``r_k = p_c - p_k`` goes from hand k's origin to the object origin; it is
        fixed in the object, ``r_k = R_c r_k^c``, so ``r_k^(j) = R_c^(j) r_k^c``.
        ``omegas`` (K, 3) is ``omega_c .. omega_c^(K-1)``.
        """
        M = check_array("oMc", oMc, (4, 4))
        Rs = rotation_derivatives(M[:3, :3], check_array("omegas", omegas, (None, 3)))  # R_c .. R_c^(K)
        return np.einsum("nij,kj->kni", Rs, self._r_obj)  # r_k^(n) = R_c^(n) r_k^c


class SpatialInertiaSource(Protocol):
    """What holds an object's spatial inertia (a :class:`daejnea.robots.Payload`): ``spatial_inertia``, a
    :class:`pinocchio.Inertia` in the object frame."""

    @property
    def spatial_inertia(self) -> pin.Inertia: ...


def payload_inertia(payload: SpatialInertiaSource | pin.Inertia) -> pin.Inertia:
    """A :class:`pinocchio.Inertia` (object frame) from a :class:`daejnea.robots.Payload` or an Inertia."""
    if isinstance(payload, pin.Inertia):
        return pin.Inertia(payload)
    try:
        return payload.spatial_inertia
    except AttributeError:
        raise ParameterError(
            f"payload must be a daejnea.robots.Payload or a pinocchio.Inertia, got {type(payload).__name__}"
        ) from None


def _readonly(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class ObjectModel:
    """The link-side model with the object appended to hand a's body (the simulator's model).

    ``model`` carries two added frames: ``"object"`` (the object frame) and ``"object_b_ee"`` (where
    hand b's frame must be, fixed on the object); ``kernel`` is its packed form; ``closure_rows`` the
    kernel rows ``(hands (2, H_N), ii)`` of hand b and its target; ``object_id``, ``target_id`` the two
    frames' ids. The armature is ``B`` for the rigid model, zero otherwise.
    """

    model: pin.Model
    kernel: kn.PackedModel
    closure_rows: tuple[np.ndarray, np.ndarray]
    object_id: int
    target_id: int


class ClosedChainSystem:
    """Two arms holding one object with a rigid grasp (see the module doc);
    :meth:`daejnea.robots.DualArm.closed_chain` builds it from a dual arm.

    Parameters
    ----------
    model:
        Link-side Pinocchio model: fixed base, 1-DoF joints (revolute or prismatic), zero armature.
        Copied; ``gravity`` (3,) [m/s^2], if given, replaces its gravity (the arms' and the object's).
    ee_frames:
        ``(a_ee, b_ee)``: the two hand frames, on different joints.
    grasp:
        :class:`Grasp` (the object in each hand's frame).
    payload:
        :class:`daejnea.robots.Payload` or :class:`pinocchio.Inertia` (object frame).
    stiffness, motor_inertia:
        ``K`` [N m/rad] (None: a rigid robot) and ``B`` [kg m^2], per velocity index (nv,) or scalars.
    q0:
        (nv,) [rad, m] the configuration a motion starts from by default (zeros if None).
    losses:
        The drives' spring damping and friction (:class:`daejnea.robots.JointLosses`; None: lossless),
        kept as :attr:`losses` (:class:`~daejnea.robots.losses.LossVectors`, (nv,) each): what the
        controllers' model compensates.
    name:
        The robot's name (default the model's).
    """

    def __init__(self, model: pin.Model, ee_frames: tuple[str, str], grasp: Grasp,
                 payload: SpatialInertiaSource | pin.Inertia, stiffness: ArrayLike | None, motor_inertia: ArrayLike,
                 *, gravity: ArrayLike | None = None, q0: ArrayLike | None = None, name: str | None = None,
                 losses: JointLosses | None = None):
        if not isinstance(model, pin.Model):
            raise ModelError(f"model must be a pinocchio.Model, got {type(model).__name__}")
        self.name = name or model.name
        if model.nq != model.nv:
            raise ModelError(f"{self.name}: the closed chain needs nq == nv (1-DoF joints only); the model "
                             f"has nq = {model.nq}, nv = {model.nv}")
        armed = [model.names[j] for j in range(1, model.njoints)
                 if model.joints[j].nv and np.any(np.asarray(model.armature)[model.joints[j].idx_v] != 0.0)]
        if armed:
            raise ModelError(
                f"{self.name}: joint(s) {', '.join(armed)} carry armature {np.asarray(model.armature)}; the link "
                "side carries no armature (the motor inertia B enters on the motor side, and as the rigid "
                "model's armature): pass a link-side model with zero armature")
        if not isinstance(grasp, Grasp):
            raise ParameterError(f"grasp: expected a Grasp, got {type(grasp).__name__}")
        m = model.copy()
        if gravity is not None:
            m.gravity = pin.Motion(np.r_[check_array("gravity", gravity, (3,)), np.zeros(3)])
        self.model = m
        self.data = m.createData()
        self.nv = m.nv
        self.frames = (str(ee_frames[0]), str(ee_frames[1]))
        self.frame_ids = tuple(frame_id(m, f) for f in self.frames)
        if m.frames[self.frame_ids[0]].parentJoint == m.frames[self.frame_ids[1]].parentJoint:
            raise ModelError(f"frames {self.frames[0]!r} and {self.frames[1]!r} are on the same joint: "
                             "no closed chain")
        self.grasp = grasp
        self.gravity = np.array(m.gravity.linear, float)
        # the arrays are read only: the compiled controllers and plans keep references to them
        self.gravity = _readonly(self.gravity)
        K = None if stiffness is None else per_joint("stiffness", stiffness, self.nv)
        B = per_joint("motor_inertia", motor_inertia, self.nv)
        if K is not None and not (np.all(K > 0.0) and np.all(B > 0.0)):
            raise ParameterError(f"{self.name}: elastic joints need K > 0 [N m/rad] and B > 0 [kg m^2] at every "
                                 f"joint; got K = {K}, B = {B}")
        if np.any(B < 0.0):
            raise ParameterError(f"{self.name}: motor inertia must be >= 0 kg m^2, got {B}")
        self.K = None if K is None else _readonly(K)
        self.B = _readonly(B)
        if losses is not None and not isinstance(losses, JointLosses):
            raise ParameterError(f"losses: expected a JointLosses, got {type(losses).__name__}")
        #: The drives' losses per joint (:class:`~daejnea.robots.losses.LossVectors`, read only).
        self.losses = (JointLosses() if losses is None else losses).vectors(self.nv)
        self.payload = payload_inertia(payload)
        self.q0 = _readonly(np.zeros(self.nv) if q0 is None else check_array("q0", q0, (self.nv,)).copy())
        #: ``r_k^c`` (2, 3) [m]: hand k's origin to the object origin, object axes.
        self.lever_arms = _readonly(grasp.lever_arms_in_object)
        #: The link-side model packed for the kernels (:mod:`daejnea._kernels`).
        self.kernel = kernel_model(m)
        #: The hands' rows for the closed-chain kernels: ``(hands (2, H_N), ii (2, 1 + nj))``.
        self.hand_rows = tuple(_readonly(a) for a in kn.hand_rows(self.kernel, self.frames, grasp.placements))
        #: The first row of a packed wrench at each hand (2, 6).
        self.hand_heads = _readonly(np.array([kn.frame(self.kernel, f).head for f in self.frames]))

    # ------------------------------------------------------------ the payload

    @property
    def mass(self) -> float:
        """The payload's mass [kg]."""
        return float(self.payload.mass)

    @cached_property
    def payload_com(self) -> np.ndarray:
        """(3,) [m] the payload's centre of mass, object frame."""
        return _readonly(np.array(self.payload.lever, float))

    @cached_property
    def payload_rotational_inertia(self) -> np.ndarray:
        """(3, 3) [kg m^2] the payload's rotational inertia about its centre of mass, object axes."""
        return _readonly(np.array(self.payload.inertia, float))

    # ------------------------------------------------------------ models

    @cached_property
    def rigid_model(self) -> pin.Model:
        """The rigid robot (``theta = q``): the link-side model with ``B`` as armature."""
        m = self.model.copy()
        m.armature = np.array(self.B)
        return m

    @cached_property
    def rigid_kernel(self) -> kn.PackedModel:
        """:attr:`rigid_model` packed for the kernels."""
        return kernel_model(self.rigid_model)

    def object_model(self, rigid: bool = False) -> ObjectModel:
        """The model with the object appended to hand a's body (armature ``B`` if ``rigid``), packed."""
        key = "_object_rigid" if rigid else "_object_elastic"
        hit = self.__dict__.get(key)
        if hit is not None:
            return hit
        m = (self.rigid_model if rigid else self.model).copy()
        fa, fb = self.frame_ids
        ja = m.frames[fa].parentJoint
        for name in ("object", "object_b_ee"):
            if m.existFrame(name):
                raise ModelError(f"model already has a frame named {name!r}")
        ja_M_obj = m.frames[fa].placement * pin.SE3(self.grasp.a_M_obj)
        m.appendBodyToJoint(ja, self.payload, ja_M_obj)  # the object becomes part of hand a's body
        f_obj = m.addFrame(pin.Frame("object", ja, fa, ja_M_obj, pin.FrameType.OP_FRAME))
        # where frame b_ee must be: fixed on the object, at the grasp pose b_M_obj
        f_tgt = m.addFrame(pin.Frame("object_b_ee", ja, fa, ja_M_obj * pin.SE3(self.grasp.b_M_obj).inverse(),
                                     pin.FrameType.OP_FRAME))
        arr = kernel_model(m)
        hit = ObjectModel(m, arr, kn.hand_rows(arr, (self.frames[1], "object_b_ee")), f_obj, f_tgt)
        self.__dict__[key] = hit
        return hit

    # ------------------------------------------------------------ kinematics

    def object_pose(self, q: ArrayLike) -> np.ndarray:
        """``oMc`` (4, 4): the object's pose carried by hand a at ``q``."""
        pin.framesForwardKinematics(self.model, self.data, check_array("q", q, (self.nv,)))
        return self.data.oMf[self.frame_ids[0]].homogeneous @ self.grasp.a_M_obj

    def hand_poses(self, oMc: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """The hands' poses ``(oMa, oMb)`` (4, 4) holding the object at ``oMc``."""
        return self.grasp.hand_poses(check_array("oMc", oMc, (4, 4)))

    @cached_property
    def _closure_kernel(self) -> kn.Plant:
        """The plant kernel on :meth:`object_model` (plant.hpp): the closure and the object's velocity."""
        om = self.object_model()
        K = np.zeros(self.nv) if self.K is None else self.K
        kernel = kn.Plant(om.kernel.core, *om.closure_rows, True, False, 0.0, K, self.B)
        obj, hand_a = kn.frame(om.kernel, "object"), kn.frame(om.kernel, self.frames[0])
        kernel.attach_object(obj.chain, obj.ff, hand_a.joint, hand_a.ff, self.mass, self.payload_rotational_inertia,
                             self.payload_com, self.gravity)
        return kernel

    def _closure(self, q: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        qa = check_array("q", q, (self.nv,))
        e, Jc = np.empty(6), np.empty((6, self.nv))
        if not self._closure_kernel.closure(qa, e, Jc):  # plant.hpp
            raise NumericalError(f"{self.name}: the closure at q = {qa.tolist()} is not finite")
        return e, Jc

    def object_velocity(self, q: ArrayLike, dq: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """``(oMc, V_c)``: the object's pose and velocity ``[p_c'; omega_c]`` (base axes) carried by hand a
        (compiled: plant.hpp)."""
        qa, dqa = check_array("q", q, (self.nv,)), check_array("dq", dq, (self.nv,))
        oMc, V = np.empty((4, 4)), np.empty(6)
        if not self._closure_kernel.object_velocity(qa, dqa, oMc, V):  # plant.hpp
            raise NumericalError(f"{self.name}: the object's velocity at q = {qa.tolist()}, dq = {dqa.tolist()} "
                                 "is not finite")
        return oMc, V

    def object_motion(self, q: ArrayLike, dq: ArrayLike, ddq: ArrayLike) -> tuple[pin.SE3, pin.Motion, pin.Motion]:
        """``(oMc, v_c, a_c)``: the object's pose and its spatial velocity and acceleration (linear,
        angular), in the object's own axes (Pinocchio's ``LOCAL``), carried by hand a at ``(q, q', q'')``."""
        m, d = self.model, self.data
        pin.forwardKinematics(m, d, q, dq, ddq)
        fa = self.frame_ids[0]
        aMc = pin.SE3(self.grasp.a_M_obj)
        oMc = pin.updateFramePlacement(m, d, fa) * aMc
        return (oMc, aMc.actInv(pin.getFrameVelocity(m, d, fa, _LOCAL)),
                aMc.actInv(pin.getFrameAcceleration(m, d, fa, _LOCAL)))

    def hand_jacobians(self, q: ArrayLike) -> np.ndarray:
        """(12, nv) ``[J_a; J_b]``: the hands' Jacobians (base axes at each hand's origin, eq. 10); the data's
        frame placements are left at ``q``."""
        m, d = self.model, self.data
        pin.computeJointJacobians(m, d, q)
        pin.updateFramePlacements(m, d)
        return np.vstack([pin.getFrameJacobian(m, d, f, _LWA) for f in self.frame_ids])

    def closure_error(self, q: ArrayLike) -> np.ndarray:
        """(6,) [m, rad] hand b's pose error against the object carried by hand a, base axes:
        ``[p_b - p_*; R_* log3(R_*^T R_b)]`` with ``*`` the pose ``oMa aMc bMc^-1`` hand b must have
        (compiled: plant.hpp)."""
        return self._closure(q)[0]

    def closure_jacobian(self, q: ArrayLike) -> np.ndarray:
        """(6, nv) the closure's Jacobian ``J_c = J_b - J_*`` at ``q`` (base axes, rows linear then angular):
        hand b's velocity at its origin minus that of its target ``*`` (:meth:`closure_error`), the point
        of the object carried by hand a where hand b must be: ``J_c q'`` is ``[d/dt (p_b - p_*); omega_b -
        omega_*]``, the closure error's rate where the chain is closed. Its null space is the closed chain's
        tangent space (compiled: plant.hpp)."""
        return self._closure(q)[1]

    def carried_inertia(self, q: ArrayLike) -> np.ndarray:
        """(nv, nv) [kg m^2] the arms' joint-space inertia with the object carried by hand a:
        ``M(q) + J_o^T Y J_o`` (``J_o`` the object frame's Jacobian in its own axes, ``Y`` its spatial
        inertia); no armature."""
        q = check_array("q", q, (self.nv,))
        m, d = self.model, self.data
        M = pin.crba(m, d, q)
        M = np.triu(M) + np.triu(M, 1).T
        pin.computeJointJacobians(m, d, q)
        pin.updateFramePlacements(m, d)
        Jo = (pin.SE3(self.grasp.a_M_obj).inverse().toActionMatrix()
              @ pin.getFrameJacobian(m, d, self.frame_ids[0], _LOCAL))
        return M + Jo.T @ self.payload.matrix() @ Jo

    def __repr__(self) -> str:
        return (f"ClosedChainSystem({self.name!r}, nv={self.nv}, frames={self.frames}, "
                f"payload {self.mass:.6g} kg)")
