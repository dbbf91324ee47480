"""The dual arm: two serial arms on a common fixed base, as one Pinocchio model, with everything the
DA-EJNEA needs to know about the robot (hands, elastic joints, payload, grasp, limits, q0).

Build one from a robot file (:func:`daejnea.robots.load_robot`) or directly with
:meth:`DualArm.from_urdf`, which takes every physical parameter explicitly: a foreign robot gets no
silent defaults.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
import pinocchio as pin

from daejnea.core.checks import check_array
from daejnea.core.errors import JointNotFound, ParameterError, ShapeError
from daejnea.core.geometry import as_homogeneous
from daejnea.robots.contact import GraspContact
from daejnea.robots.limits import JointLimits
from daejnea.robots.parameters import ElasticJoints, Payload, readonly, validate_inertia
from daejnea.robots.reduction import arm_chains, reduced_model
from daejnea.robots.urdf import URDFSource

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

    from daejnea.system import ClosedChainSystem, Grasp

__all__ = ["DualArm", "JointSummary", "base_aligned_grasp"]


class JointSummary(NamedTuple):
    """One movable joint: name, kind ("revolute", "continuous" or "prismatic"), unit axis (3,) in the
    joint's own frame, Pinocchio joint type, arm (0 = arm a, 1 = arm b) and velocity index."""

    name: str
    kind: str
    axis: np.ndarray
    pinocchio_type: str
    arm: int
    v_index: int


def _joint_kind(model: pin.Model, data: pin.Data, j: int, continuous: frozenset) -> tuple[str, np.ndarray]:
    """("revolute" | "continuous" | "prismatic", unit axis in the joint frame) of a 1-DoF joint."""
    S = np.asarray(data.joints[j].S).reshape(6)
    lin, ang = S[:3], S[3:]
    if np.linalg.norm(ang) > 1e-12:
        return ("continuous" if model.names[j] in continuous else "revolute"), ang / np.linalg.norm(ang)
    return "prismatic", lin / np.linalg.norm(lin)


def _pose(M) -> np.ndarray:
    return readonly(as_homogeneous("grasp", M))



log = logging.getLogger(__name__)


def base_aligned_grasp(oMa: np.ndarray, a_M_obj: np.ndarray) -> np.ndarray:
    """The grasp (4, 4, the object frame in hand a's frame) with the origin of ``a_M_obj`` and the base's
    axes, for hand a at ``oMa`` (4, 4, in the base): its rotation is ``R_a^T``."""
    out = np.array(a_M_obj, float)
    out[:3, :3] = np.asarray(oMa, float)[:3, :3].T
    return out


def _warn_hand_axes(robot: str, frame: str, oMa: np.ndarray, a_M_obj: np.ndarray) -> None:
    """Without a grasp the object frame has hand a's axes: if they are not the base's, say so, with the
    ``[grasp]`` that keeps the origin and aligns the axes with the base."""
    R = np.asarray(oMa, float)[:3, :3]
    angle = float(np.arccos(np.clip(0.5 * (np.trace(R) - 1.0), -1.0, 1.0)))
    if angle <= 1e-6:
        return
    aligned = base_aligned_grasp(oMa, a_M_obj)
    fmt = ", ".join
    rpy_a = pin.rpy.matrixToRpy(R)
    log.warning("robot %r: without [grasp], the object frame takes hand a's (%s) axes, rotated by rpy [%s] rad "
                "from the base's at q0, and the payload's com, inertia and box are in those axes; for the base's "
                "axes at the same point, give the robot file [grasp] xyz = [%s], rpy = [%s] (or grasp= in "
                "DualArm.from_urdf: daejnea.robots.dual_arm.base_aligned_grasp)", robot, frame,
                fmt(f"{x:.4f}" for x in rpy_a), fmt(f"{x:.6g}" for x in aligned[:3, 3]),
                fmt(f"{x:.6f}" for x in pin.rpy.matrixToRpy(aligned[:3, :3])))


@dataclass(frozen=True, eq=False)
class DualArm:
    """Two serial arms on a fixed base, as one Pinocchio model.

    Fields:

    * ``model``: every joint 1-DoF (continuous joints as angles), so ``nq == nv`` and joint i's
      position and velocity share one index; its gravity is the robot's;
    * ``visual_model`` (or None);
    * ``ee_frames``: the hand frame of arm a, of arm b;
    * ``arm_joints``: joint names of each arm, base to tip; ``arm_v_idx``: their velocity indices
      (int arrays; disjoint, together ``0..nv-1``);
    * ``elastic``: :class:`ElasticJoints` resolved to (nv,) arrays; ``payload``: :class:`Payload`;
    * ``q0`` (nq,) [rad or m]: the initial configuration;
    * ``a_M_obj``, ``b_M_obj`` (4, 4): the object frame in hand a's and hand b's frame (the rigid
      grasp; they agree at ``q0``: both hands hold the object there);
    * ``limits``: :class:`~daejnea.robots.limits.JointLimits`;
    * ``locked_joints``: joint -> value [rad or m] of the joints held fixed (neither arm's);
    * ``name``; ``source``: :class:`~daejnea.robots.urdf.URDFSource` (URDF path and hash);
      ``robot_file`` and ``robot_file_text``: the robot file it was loaded from (None if built in code);
      ``package_dirs``: the extra folders its ``package://`` URIs resolve in;
    * ``contact``: :class:`~daejnea.robots.contact.GraspContact`, how the hands hold the object (a weld
      by default, or contacts held by friction).

    Build it with :meth:`from_urdf` (or a robot file), which validates all of this.
    """

    model: pin.Model
    visual_model: pin.GeometryModel | None
    ee_frames: tuple[str, str]
    arm_joints: tuple[tuple[str, ...], tuple[str, ...]]
    arm_v_idx: tuple[np.ndarray, np.ndarray]
    elastic: ElasticJoints
    payload: Payload
    q0: np.ndarray
    a_M_obj: np.ndarray
    b_M_obj: np.ndarray
    limits: JointLimits
    locked_joints: Mapping[str, float]
    name: str
    source: URDFSource
    robot_file: Path | None = None
    robot_file_text: str | None = None
    package_dirs: tuple[str, ...] = ()
    contact: GraspContact = GraspContact()

    @classmethod
    def from_urdf(
        cls,
        path,
        ee_frames: tuple[str, str],
        *,
        elastic: ElasticJoints,
        payload: Payload,
        q0,
        locked_joints: Mapping[str, float] | None = None,
        grasp=None,
        limits: Mapping[str, Mapping[str, object]] | None = None,
        gravity=None,
        name: str | None = None,
        visuals: bool = True,
        package_dirs: Sequence = (),
        robot_file: Path | None = None,
        robot_file_text: str | None = None,
        contact: GraspContact | None = None,
    ) -> DualArm:
        """Load a URDF as a dual arm.

        ``ee_frames``: the hand frames of arm a and arm b. Arm k is the chain of joints that moves
        hand k. Every other joint (one that moves neither hand, or both, like a torso) must be held
        fixed by ``locked_joints`` (joint -> value [rad or m]); locking a joint of one arm is an
        error. ``elastic``: K and B (scalars, or (nv,) arrays in the velocity order of the reduced
        model, arm joints in model order); ``payload``: the grasped object; ``q0``: the initial
        configuration, a mapping joint -> value naming every arm joint, or an (nq,) array of the
        reduced model. ``grasp``: the object frame in hand a's frame (4, 4); default: midway between
        the hands at ``q0``, with hand a's axes. ``limits``: per-joint overrides of the URDF's,
        ``joint -> {"position": (lower, upper), "velocity": v, "effort": e}``. ``gravity`` (3,)
        [m/s^2], default Pinocchio's ``[0, 0, -9.81]``. ``visuals=False`` skips the visual meshes.
        ``package_dirs``: extra folders for ``package://`` mesh URIs.

        Raises :class:`~daejnea.core.errors.URDFError` (missing or malformed file),
        :class:`~daejnea.core.errors.JointNotFound`, :class:`~daejnea.core.errors.FrameNotFound`,
        :class:`~daejnea.core.errors.UnsupportedJoint` (a floating or planar joint left free),
        :class:`~daejnea.core.errors.ModelError` (arms that share joints, or joints left free in neither
        arm), :class:`~daejnea.core.errors.InertiaError` (a body whose inertia is not physical),
        :class:`~daejnea.core.errors.ParameterError`, :class:`~daejnea.core.errors.ShapeError`.
        """
        if not isinstance(elastic, ElasticJoints):
            raise ParameterError(f"elastic must be an ElasticJoints, got {type(elastic).__name__}")
        if not isinstance(payload, Payload):
            raise ParameterError(f"payload must be a Payload, got {type(payload).__name__}")
        if isinstance(ee_frames, str) or len(ee_frames) != 2:
            raise ParameterError(f"ee_frames must be two frame names (arm a, arm b), got {ee_frames!r}")
        fa, fb = (str(f) for f in ee_frames)
        if fa == fb:
            raise ParameterError(f"ee_frames: both arms use frame {fa!r}; give one frame per arm")
        if not isinstance(locked_joints or {}, Mapping):
            raise ParameterError("locked_joints must map joint names to values [rad or m]")
        locked = dict(locked_joints or {})
        path = Path(path)
        model, geom, source = reduced_model(path, (fa, fb), locked, visuals=visuals, package_dirs=package_dirs)
        if gravity is not None:
            model.gravity = pin.Motion(np.concatenate((check_array("gravity", gravity, (3,)), np.zeros(3))))

        # Every moving body must have a valid inertia.
        for j in range(1, model.njoints):
            links = [fr.name for fr in model.frames if fr.parentJoint == j and fr.type == pin.FrameType.BODY]
            where = f"body of joint {model.names[j]!r} (links {', '.join(links) or 'none'})"
            validate_inertia(model.inertias[j].mass, model.inertias[j].inertia, where)

        ch_a, ch_b = arm_chains(model, (fa, fb))[:2]
        arm_joints = (tuple(model.names[j] for j in ch_a), tuple(model.names[j] for j in ch_b))
        arm_v_idx = (np.array([model.joints[j].idx_v for j in ch_a], dtype=int),
                     np.array([model.joints[j].idx_v for j in ch_b], dtype=int))
        for idx in arm_v_idx:
            idx.setflags(write=False)
        vnames = [""] * model.nv
        for j in range(1, model.njoints):
            vnames[model.joints[j].idx_v] = model.names[j]
        joint_limits = _limits(source, vnames, limits or {})
        q0 = _configuration("q0", q0, vnames, model.nq)
        low = np.flatnonzero((q0 < joint_limits.lower) | (q0 > joint_limits.upper))
        if low.size:
            k = int(low[0])
            raise ParameterError(f"q0: joint {vnames[k]!r} = {q0[k]:.6g} is outside its position limits "
                                 f"[{joint_limits.lower[k]:.6g}, {joint_limits.upper[k]:.6g}]")
        data = model.createData()
        pin.framesForwardKinematics(model, data, q0)
        oMa, oMb = (data.oMf[model.getFrameId(f)].homogeneous for f in (fa, fb))
        if grasp is None:  # midway between the hands, hand a's axes
            a_M_obj = np.eye(4)
            a_M_obj[:3, 3] = oMa[:3, :3].T @ (0.5 * (oMb[:3, 3] - oMa[:3, 3]))
            _warn_hand_axes(name or model.name, fa, oMa, a_M_obj)
        else:
            a_M_obj = _pose(grasp)
        b_M_obj = np.linalg.solve(oMb, oMa @ a_M_obj)
        b_M_obj[3] = (0.0, 0.0, 0.0, 1.0)
        return cls(
            model=model,
            visual_model=geom,
            ee_frames=(fa, fb),
            arm_joints=arm_joints,
            arm_v_idx=arm_v_idx,
            elastic=elastic.resolve(model.nv),
            payload=payload,
            q0=readonly(q0),
            a_M_obj=_pose(a_M_obj),
            b_M_obj=_pose(b_M_obj),
            limits=joint_limits,
            locked_joints=MappingProxyType({k: float(v) for k, v in locked.items()}),
            name=name if name is not None else (model.name or path.stem),
            source=source,
            robot_file=robot_file,
            robot_file_text=robot_file_text,
            package_dirs=tuple(str(Path(d).resolve()) for d in package_dirs),
            contact=GraspContact() if contact is None else contact,
        )

    # ---- convenience --------------------------------------------------------------------

    @property
    def nv(self) -> int:
        """Number of velocity degrees of freedom (= nq: every joint is 1-DoF)."""
        return self.model.nv

    @property
    def nq(self) -> int:
        """Number of configuration coordinates (= nv)."""
        return self.model.nq

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Joint names in velocity order (nv,)."""
        return self.limits.names

    @property
    def gravity(self) -> np.ndarray:
        """The robot's gravity (3,) [m/s^2], base axes."""
        return np.array(self.model.gravity.linear, float)

    @property
    def ee_frame_ids(self) -> tuple[int, int]:
        """Pinocchio frame ids of the two end-effector frames."""
        return tuple(self.model.getFrameId(f) for f in self.ee_frames)

    @property
    def total_mass(self) -> float:
        """Mass of every moving body of both arms (tools included, fixed base excluded) [kg]."""
        return float(sum(self.model.inertias[j].mass for j in range(1, self.model.njoints)))

    def viewer_models(self) -> tuple[pin.Model, pin.GeometryModel]:
        """``(model, visual_model)`` for a viewer: the visual model loaded with the robot, else read now
        from the URDF and its meshes (robots load without them: ``load_robot(..., visuals=False)``, the
        default, skips reading the meshes, which takes seconds for a large robot)."""
        if self.visual_model is not None:
            return self.model, self.visual_model
        model, visuals, _ = reduced_model(self.source.path, self.ee_frames, self.locked_joints, visuals=True,
                                          package_dirs=self.package_dirs)
        return model, visuals

    def _arm_index(self, k) -> int:
        if k in (0, "a"):
            return 0
        if k in (1, "b"):
            return 1
        raise ParameterError(f"arm {k!r}: valid arms are 0 or 'a', 1 or 'b'")

    def arm_q(self, q, k) -> np.ndarray:
        """Entries of arm ``k`` (0/'a' or 1/'b') along the last axis of ``q`` (..., nv)."""
        q = np.asarray(q)
        if q.shape[-1:] != (self.nv,):
            raise ShapeError(f"arm_q: last axis of q must have length nv = {self.nv}, got shape {q.shape}")
        return q[..., self.arm_v_idx[self._arm_index(k)]]

    def ee_placements(self, q=None) -> tuple[pin.SE3, pin.SE3]:
        """Poses of the two end-effector frames in the base frame (``oMf``) at ``q`` (default q0)."""
        q = self.q0 if q is None else check_array("q", q, (self.nq,))
        data = self.model.createData()
        pin.framesForwardKinematics(self.model, data, q)
        return tuple(pin.SE3(data.oMf[i]) for i in self.ee_frame_ids)

    def object_pose(self, q=None) -> np.ndarray:
        """``oMo`` (4, 4): the object frame in the base at ``q`` (default q0), seen from hand a."""
        return self.ee_placements(q)[0].homogeneous @ self.a_M_obj

    def closed_chain(self, grasp: Grasp | None = None, gravity: ArrayLike | None = None) -> ClosedChainSystem:
        """The closed chain of this dual arm holding its payload: the
        :class:`~daejnea.system.ClosedChainSystem` every consumer takes (the IK, the planner, the controllers,
        the plant and its twins, the payload fit).

        ``grasp``: a :class:`~daejnea.system.Grasp`, default the arm's own (its robot file's, ``a_M_obj``,
        ``b_M_obj``); ``gravity`` (3,) [m/s^2] replacing the model's, for the arms and the object alike
        (default the model's)."""
        from daejnea.system import ClosedChainSystem, Grasp

        nv = self.model.nv
        return ClosedChainSystem(self.model, self.ee_frames, Grasp.of(self) if grasp is None else grasp, self.payload,
                                 self.elastic.stiffness_vector(nv), self.elastic.motor_inertia_vector(nv),
                                 gravity=gravity, q0=self.q0, name=self.name, losses=self.elastic.losses)

    def joint_summaries(self) -> list[JointSummary]:
        """One :class:`JointSummary` per movable joint, in model order."""
        data = self.model.createData()
        pin.forwardKinematics(self.model, data, self.q0)
        arm_of = {n: k for k, names in enumerate(self.arm_joints) for n in names}
        out = []
        for j in range(1, self.model.njoints):
            kind, axis = _joint_kind(self.model, data, j, self.source.continuous)
            name = self.model.names[j]
            out.append(JointSummary(name, kind, axis, self.model.joints[j].shortname(), arm_of[name],
                                    self.model.joints[j].idx_v))
        return out


def _configuration(what: str, q, names: Sequence[str], nq: int) -> np.ndarray:
    """An (nq,) configuration from an array, or from a mapping that names every joint exactly once."""
    if isinstance(q, Mapping):
        unknown = sorted(set(q) - set(names))
        if unknown:
            raise JointNotFound(unknown[0], names)
        missing = [n for n in names if n not in q]
        if missing:
            raise ParameterError(f"{what}: no value for arm joint(s) {missing}; give every arm joint: "
                                 f"{', '.join(names)}")
        try:
            out = np.array([float(q[n]) for n in names])
        except (TypeError, ValueError):
            raise ParameterError(f"{what}: every value must be a number [rad or m], got {dict(q)!r}") from None
        return check_array(what, out, (nq,))
    return check_array(what, q, (nq,)).copy()


_LIMIT_KEYS = ("position", "velocity", "effort", "torque_rate")


def _limits(source: URDFSource, names: Sequence[str], overrides: Mapping) -> JointLimits:
    """The URDF's limits per joint in velocity order, with the given overrides applied."""
    inf = np.inf
    n = len(names)
    lo, hi, vel, eff, rate = np.full(n, -inf), np.full(n, inf), np.full(n, inf), np.full(n, inf), np.full(n, inf)
    origin = {}
    for k, name in enumerate(names):
        j = source.joints[name]
        if j.lower is not None:
            lo[k], hi[k] = j.lower, j.upper
        vel[k] = inf if j.velocity is None else j.velocity
        eff[k] = inf if j.effort is None else j.effort
        origin[name] = {kind: "urdf" for kind in _LIMIT_KEYS[:3]}
    for name, table in overrides.items():
        if name not in names:
            raise JointNotFound(name, names)
        k = names.index(name)
        bad = sorted(set(table) - set(_LIMIT_KEYS))
        if bad:
            raise ParameterError(f"limits of joint {name!r}: unknown key {bad[0]!r}; valid keys: "
                                 f"{', '.join(_LIMIT_KEYS)}")
        if "position" in table:
            pair = np.asarray(table["position"], float)
            if pair.shape != (2,) or np.any(np.isnan(pair)) or not pair[0] < pair[1]:
                raise ParameterError(f"limits of joint {name!r}: position = {table['position']!r}; valid: "
                                     f"[lower, upper] with lower < upper [rad or m]")
            lo[k], hi[k] = pair
        for key, arr in (("velocity", vel), ("effort", eff), ("torque_rate", rate)):
            if key in table:
                v = table[key]
                if not (isinstance(v, (int, float)) and not isinstance(v, bool) and v > 0):
                    raise ParameterError(f"limits of joint {name!r}: {key} = {v!r}; valid: a number > 0")
                arr[k] = float(v)
        for key in table:
            origin[name][key] = "robot file"
    return JointLimits(tuple(names), lo, hi, vel, eff,
                       MappingProxyType({k: MappingProxyType(v) for k, v in origin.items()}), rate)
