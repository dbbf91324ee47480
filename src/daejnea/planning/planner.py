"""The DA-EJNEA over a time grid: from a desired object motion to the motor torques (eq. 55).

Per sample (Section III.D):

1. high-order closed-chain IK: ``q_d .. q_d''''`` (eqs 8-13, :mod:`daejnea.planning.ik`);
2. object dynamics and load distribution: ``F, F', F''`` (eqs 48-51, :mod:`daejnea.dynamics.object`);
3. the arms receive ``-F_k`` at their end-effector frames (eqs 52-54, base axes) and the
   elastic-joint Newton-Euler algorithm gives ``tau_e, tau_e', tau_e''``, the motor
   motion ``theta .. theta''`` and the motor torque ``tau`` (eqs 14-47, :func:`daejnea.dynamics.elastic.ejnea`):

       tau_d = DA-EJNEA(q_d, q_d', q_d'', q_d''', q_d'''', F, F', F'')      (eq. 55)

The link-side model carries no armature; the motor inertia ``B`` acts through the
motor side ``tau = B theta'' + tau_e`` (eq. 45).
"""

from __future__ import annotations

import dataclasses
import threading
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pinocchio as pin

from daejnea import _kernels as kn
from daejnea.core.checks import check_array
from daejnea.core.errors import DaejneaError, ParameterError, ShapeError
from daejnea.core.geometry import rotation_derivatives
from daejnea.dynamics.elastic import ejnea
from daejnea.dynamics.object import LoadDistribution, grasp_matrix_derivatives, object_wrench
from daejnea.planning.ik import IK_METHODS, ClosedChainIK
from daejnea.planning.trajectory import ObjectTrajectory
from daejnea.robots.contact import GraspContact
from daejnea.system import ClosedChainSystem

__all__ = ["Plan", "Planner", "PLAN_KEYS", "joint_names", "sampled_grid"]

PLAN_KEYS = ("t", "joint_names", "q", "F", "tau", "tau_e", "theta", "object_pose", "object_V",
             "stiffness", "motor_inertia")
"""The arrays of a plan file (``Plan.save``), exactly."""


def joint_names(model: pin.Model) -> np.ndarray:
    """Joint names in velocity order (nv,) (one entry per 1-DoF joint)."""
    names = [""] * model.nv
    for j in range(1, model.njoints):
        jm = model.joints[j]
        for k in range(jm.nv):
            names[jm.idx_v + k] = model.names[j]
    return np.array(names)


#: Per thread: the latest sampled grids (:func:`sampled_grid`), ``[(key, grid), ...]``, newest first.
_GRIDS = threading.local()
_MAX_GRIDS = 4


def _trajectory_key(trajectory) -> tuple | None:
    """What defines ``trajectory``, compared exactly: its type and the values of its dataclass fields set at
    construction (arrays by dtype, shape and bytes, scalars by their ``repr``: -0.0 is not 0.0); None if it
    is not a dataclass or a field is of another type (it is not shared)."""
    if not dataclasses.is_dataclass(trajectory):
        return None
    key: list = [type(trajectory)]
    for f in dataclasses.fields(trajectory):
        if not f.init:
            continue  # derived in __post_init__ from the others
        v = getattr(trajectory, f.name)
        if isinstance(v, np.ndarray):
            key.append((f.name, v.dtype.str, v.shape, v.tobytes()))
        elif v is None or isinstance(v, (bool, int, float, str, tuple)):
            if isinstance(v, tuple) and not all(x is None or isinstance(x, (bool, int, float, str)) for x in v):
                return None
            key.append((f.name, type(v), repr(v)))
        else:
            return None
    return tuple(key)


def sampled_grid(ik: ClosedChainIK, trajectory: ObjectTrajectory, times):
    """``ik.sample_grid(trajectory, times)`` (:meth:`~daejnea.planning.ik.ClosedChainIK.sample_grid`), sampled
    once per thread for the plans along one trajectory and one time grid with the same IK step
    (``max_step``): the plans of one motion with two models of a robot (a sweep run's scenario's and its
    controller's perturbed model's) read the same samples. The grid depends on nothing else, so a plan's
    numbers are those it gives sampling its own. Returns copies (a caller may write to them)."""
    key = _trajectory_key(trajectory)
    try:
        t = np.asarray(times, dtype=float)
    except (TypeError, ValueError):
        key = None
    if key is None:
        return ik.sample_grid(trajectory, times)
    key = (key, t.dtype.str, t.shape, t.tobytes(), repr(float(ik.max_step)))
    grids = _GRIDS.__dict__.setdefault("grids", [])
    found = next((i for i, (k, _) in enumerate(grids) if k == key), None)
    if found is None:
        grid = ik.sample_grid(trajectory, times)
    else:
        grid = grids.pop(found)[1]
    grids.insert(0, (key, grid))
    del grids[_MAX_GRIDS:]
    return tuple(a.copy() for a in grid)


@dataclass(frozen=True, eq=False)
class Plan:
    """A planned motion of the dual arm and its feedforward torques (T samples, nv joints).

    t (T,) [s]; joint_names (nv,) in velocity order; q (T, 5, nv) ``q_d .. q_d''''``
    [rad, rad/s, ...]; F (T, 3, 12) ``[F_a; F_b]`` and its first two derivatives
    (wrenches ON the object, base axes at each hand origin, [N, N m]); tau (T, nv)
    motor torque [N m] (eq. 45); tau_e (T, 3, nv) elastic torque and two derivatives;
    theta (T, 3, nv) motor position, velocity, acceleration; object_pose (T, 4, 4)
    ``oMc``; object_V (T, 4, 6) ``V_c .. V_c'''`` (base axes); stiffness, motor_inertia
    (nv,) K [N m/rad], B [kg m^2]; closure_residual (T,) worst hand pose error
    [m, rad] (not stored in the file: None after :meth:`load`); provenance: the robot and scenario
    that made it (:mod:`daejnea.config.provenance`; stored as JSON in the file), or None; cone_margin
    (T, 2) [N]: with a grasp held by friction, each hand's cone margin
    (:mod:`daejnea.dynamics.friction_grasp`; stored in the file as ``cone_margin``), else None.
    """

    t: np.ndarray
    joint_names: np.ndarray
    q: np.ndarray
    F: np.ndarray
    tau: np.ndarray
    tau_e: np.ndarray
    theta: np.ndarray
    object_pose: np.ndarray
    object_V: np.ndarray
    stiffness: np.ndarray
    motor_inertia: np.ndarray
    closure_residual: np.ndarray | None = None
    provenance: dict | None = None
    cone_margin: np.ndarray | None = None

    def __post_init__(self):
        t = check_array("t", self.t, (None,))
        T = t.size
        names = np.asarray(self.joint_names).astype(str)
        if names.ndim != 1:
            raise ShapeError(f"joint_names: expected a 1-D array, got shape {names.shape}")
        nv = names.size
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "joint_names", names)
        shapes = {"q": (T, 5, nv), "F": (T, 3, 12), "tau": (T, nv), "tau_e": (T, 3, nv),
                  "theta": (T, 3, nv), "object_pose": (T, 4, 4), "object_V": (T, 4, 6),
                  "stiffness": (nv,), "motor_inertia": (nv,)}
        for name, shape in shapes.items():
            object.__setattr__(self, name, check_array(name, getattr(self, name), shape))
        if self.closure_residual is not None:
            object.__setattr__(self, "closure_residual",
                               check_array("closure_residual", self.closure_residual, (T,)))
        if self.cone_margin is not None:
            object.__setattr__(self, "cone_margin", check_array("cone_margin", self.cone_margin, (T, 2)))

    @property
    def n_samples(self) -> int:
        return int(self.t.size)

    def save(self, path) -> Path:
        """Write the arrays :data:`PLAN_KEYS` (and the provenance, and ``cone_margin`` with a grasp held by
        friction) to an ``.npz`` file (uncompressed); return its path."""
        from daejnea.config.provenance import PROVENANCE_KEY, provenance_array

        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        arrays: dict[str, Any] = {k: getattr(self, k) for k in PLAN_KEYS}
        if self.provenance is not None:
            arrays[PROVENANCE_KEY] = provenance_array(self.provenance)
        if self.cone_margin is not None:  # a grasp held by friction
            arrays["cone_margin"] = self.cone_margin
        np.savez(path, **arrays)
        return path if path.suffix == ".npz" else path.with_name(path.name + ".npz")

    @classmethod
    def load(cls, path, *, allow_changed_urdf: bool = False) -> Plan:
        """Read a plan written by :meth:`save` (``closure_residual`` is None); raise if the URDF it
        records changed since (:func:`~daejnea.config.provenance.check_urdf`)."""
        from daejnea.config.provenance import check_urdf, read_provenance

        path = Path(path)
        where = f"plan file {str(path)!r}"
        if not path.is_file():
            raise DaejneaError(f"{where} not found")
        with np.load(path, allow_pickle=False) as z:
            missing = [k for k in PLAN_KEYS if k not in z.files]
            if missing:
                raise DaejneaError(f"{where} lacks arrays {missing}; a plan holds {', '.join(PLAN_KEYS)}")
            provenance = read_provenance(z, where)
            plan = cls(**{k: z[k] for k in PLAN_KEYS}, provenance=provenance,
                       cone_margin=z["cone_margin"] if "cone_margin" in z.files else None)
        if provenance is not None:
            check_urdf(provenance["robot"], where, allow_changed=allow_changed_urdf)
        return plan


class PlanSamples:
    """The sample index of a time on a plan's uniform grid (a controller's clock; fast: Python floats, no
    array indexing). ``who`` names the caller in the error of a time off the grid."""

    def __init__(self, plan: Plan, who: str = "controller"):
        t = np.asarray(plan.t, float)
        self._t0 = float(t[0])
        self._dt = float(t[1] - t[0]) if t.size > 1 else 1.0
        self._times = t.tolist()
        self._describe = f"t = {t[0]} .. {t[-1]} s, step {self._dt} s"
        self._who = who

    def index(self, t: float) -> int:
        """``k`` with ``plan.t[k] = t`` (within 1 ns), else :class:`~daejnea.core.errors.ParameterError`."""
        k = int(round((t - self._t0) / self._dt))
        if not 0 <= k < len(self._times) or abs(self._times[k] - t) > 1e-9:
            raise ParameterError(f"{self._who} called at t = {t} s, which is not a sample of its plan "
                                 f"({self._describe})")
        return k


class Planner:
    """A dual arm holding its payload: plans motor torques with the DA-EJNEA.

    With a welded grasp (the default) the hands' wrenches are the load distribution of eq. (49); with a
    grasp held by friction (``contact``, by default the system's grasp's: the robot file's ``[grasp]``),
    the least squeeze that keeps each wrench inside its friction cone with the grasp's margin
    (:class:`~daejnea.dynamics.friction_grasp.FrictionLoadDistribution`), and ``squeeze`` is a floor.

    Parameters
    ----------
    system:
        The :class:`~daejnea.system.ClosedChainSystem` (:meth:`daejnea.robots.DualArm.closed_chain`): the
        robot, its grasp and gravity.
    squeeze:
        Internal squeeze force s [N] of the load distribution (eq. 49).
    ik_method:
        ``"exact"`` (consistent derivatives, default) or ``"paper"`` (eqs 10-13 as printed).
    weight:
        Optional load-distribution weight (see :class:`~daejnea.dynamics.object.LoadDistribution`).
    contact:
        :class:`~daejnea.robots.contact.GraspContact`; default the system's grasp's (``system.grasp.contact``:
        the robot file's).
    ik_options:
        Extra keyword arguments for :class:`~daejnea.planning.ik.ClosedChainIK`.
    """

    def __init__(self, system: ClosedChainSystem, squeeze: float = 0.0, ik_method: str = "exact", *, weight=None,
                 contact: GraspContact | None = None, **ik_options):
        if ik_method not in IK_METHODS:
            raise ParameterError(f"ik_method: {ik_method!r} is not one of {', '.join(IK_METHODS)}")
        #: The :class:`~daejnea.system.ClosedChainSystem` planned for.
        self.system = system
        self.ik = ClosedChainIK(system, method=ik_method, **ik_options)  # (it checks the system's type)
        if system.K is None:
            raise ParameterError(f"{system.name}: the DA-EJNEA plans an elastic robot; the system has no stiffness")
        self.load = LoadDistribution(squeeze, weight)
        if contact is None:
            contact = system.grasp.contact
        #: How the hands hold the object (:class:`~daejnea.robots.contact.GraspContact`).
        self.contact = contact
        #: The friction grasp's load distribution, or None for a weld.
        self.held = None
        if contact.held_by_friction:
            from daejnea.dynamics.friction_grasp import FrictionLoadDistribution, contact_frames

            self.held = FrictionLoadDistribution(contact, contact_frames(*system.grasp.placements),
                                                 weight=self.load.weight, squeeze=squeeze)

    def initial_object_pose(self) -> np.ndarray:
        """``oMc`` (4, 4) at the system's ``q0`` under the grasp."""
        return self.system.object_pose(self.system.q0)

    def forces(self, oMc, Vs) -> np.ndarray:
        """``F, F', F''`` (3, 12) at one sample from the object pose and V_c .. V_c^(3) (4, 6)."""
        if self.held is not None:
            return self.held_forces(oMc, Vs).F
        s = self.system
        # eq. (48) (object wrench and 2 derivatives), eqs (49)-(51) (exact derivatives of the law)
        return self.load.forces_from_motion(s.mass, s.payload_rotational_inertia, s.payload_com, oMc, Vs,
                                            s.lever_arms, s.gravity, 2)

    def held_forces(self, oMc, Vs, time: float = float("nan")):
        """The friction grasp at one sample (:class:`~daejnea.dynamics.friction_grasp.HeldForces`: ``F, F',
        F''`` (3, 12) and each hand's cone margin [N]) from the object pose and V_c .. V_c^(3) (4, 6); raises
        :class:`~daejnea.core.errors.GraspNotHeld` (naming ``time`` [s]) if no squeeze holds the object."""
        if self.held is None:
            raise ParameterError("held_forces: the grasp is a weld (contact = \"weld\")")
        s = self.system
        oMc, Vs = np.asarray(oMc, float), np.asarray(Vs, float)
        omegas = Vs[:2, 3:]  # omega_c, omega_c'
        Rs = rotation_derivatives(oMc[:3, :3], omegas)  # R_c .. R_c''
        r = s.grasp.lever_arms(oMc, omegas)  # r_k .. r_k'' (2, 3, 3)
        payload = SimpleNamespace(mass=s.mass, inertia=s.payload_rotational_inertia, com=s.payload_com)
        w = object_wrench(payload, oMc, Vs, s.gravity, 2)  # eq. (48)
        return self.held.forces(Rs, r, w, grasp_matrix_derivatives(r), time=time)

    def step(self, qs, oMc, Vs):
        """DA-EJNEA at one sample (eq. 55): ``(EJNEAResult, F (3, 12))`` from ``qs`` (5, nv)."""
        F = self.forces(oMc, Vs)
        fa, fb = self.system.frames
        wrenches = {fa: -F[:, :6].copy(), fb: -F[:, 6:].copy()}  # the arms feel -F_k, eqs (52)-(54)
        return ejnea(self.system.kernel, qs, (self.system.K, self.system.B), wrenches), F

    def plan(self, trajectory: ObjectTrajectory, times, q_init=None, progress: bool | None = None) -> Plan:
        """Plan the motor torques along ``trajectory`` sampled at ``times`` [s] (strictly increasing).

        The samples run in compiled chunks (``plan.hpp``: the IK with its Taylor sub-steps and the
        DA-EJNEA); a sample the kernel cannot finish (a hand error angle near pi, an unconverged or
        singular IK step, a non-finite value) is redone alone by the checked path, which goes on if the
        sample passes its checks and else names what failed. Raises
        :class:`~daejnea.core.errors.SingularConfiguration` or :class:`~daejnea.core.errors.UnreachableTrajectory`
        (with the time and the arm) if the closed-chain IK cannot follow the object. ``progress``: a bar
        on stderr when it is a terminal (tqdm's rule; False: none).
        """
        from tqdm import tqdm

        ik = self.ik
        times, subs, grid, poses, Vss = sampled_grid(ik, trajectory, times)
        s = self.system
        assert s.K is not None  # an elastic system (checked at construction)
        T, nv = times.size, s.nv
        q = check_array("q_init", s.q0 if q_init is None else q_init, (nv,)).copy()
        qs_prev = np.zeros((5, nv))
        Q, F, tau = np.empty((T, 5, nv)), np.empty((T, 3, 12)), np.empty((T, nv))
        tau_e, theta, res, sig = np.empty((T, 3, nv)), np.empty((T, 3, nv)), np.empty(T), np.empty((T, 2))
        problem = self._problem()  # the plan's fixed part, built once (plan.hpp)
        ik_out = np.empty(17)
        g_of = np.concatenate(([0], np.cumsum(subs[1:])))  # grid index of each sample
        chunk = max(1, T // 50)
        i = 0
        with tqdm(total=T, desc="DA-EJNEA plan", disable=True if progress is False else None, leave=False) as bar:
            while i < T:
                stop = min(T, i + chunk)
                reached, status = problem.samples(times, subs, poses, Vss, i, stop, q, qs_prev, Q, F, tau,
                                                  tau_e, theta, res, sig, ik_out)  # plan.hpp
                bar.update(reached - i)
                i = reached
                if status != kn.Status.OK:  # the checked path for this sample: it names the error
                    g_prev = g_of[i - 1] if i > 0 else 0
                    q, qs_prev, Q[i], res[i], sig[i], _ = ik.sample(i, q, qs_prev, times, subs, g_prev, grid, poses,
                                                                     Vss, sigma=False)
                    result, F[i] = self.step(Q[i], poses[g_of[i]], Vss[g_of[i]])
                    tau[i], tau_e[i], theta[i] = result.tau, result.tau_e, result.theta
                    bar.update(1)
                    i += 1
        margin = None
        if self.held is not None:  # the friction grasp's wrenches, and the DA-EJNEA again with them
            margin = self._held_dynamics(times, Q, poses[g_of], Vss[g_of], F, tau, tau_e, theta)
        return Plan(t=times.copy(), joint_names=joint_names(s.model), q=Q, F=F, tau=tau, tau_e=tau_e, theta=theta,
                    object_pose=poses[g_of], object_V=Vss[g_of], stiffness=s.K, motor_inertia=s.B,
                    closure_residual=res, cone_margin=margin)

    def _problem(self):
        """The plan's fixed part for the kernel (``plan.hpp``: the closed chain, the object, the load distribution,
        K and B, the IK's parameters)."""
        s, ik = self.system, self.ik
        hands, ii = s.hand_rows
        return kn.PlanProblem(s.kernel.core, hands, ii, s.hand_heads, s.mass, s.payload_rotational_inertia,
                              s.payload_com, s.gravity, self.load.weight_inverse, float(self.load.squeeze), s.K, s.B,
                              ik.ik_params(sigma=False), ik.method == "paper", ik.bounds)

    def _held_dynamics(self, times, Q, poses, Vs, F, tau, tau_e, theta) -> np.ndarray:
        """The friction grasp's wrenches at each sample (``poses`` (T, 4, 4), ``Vs`` (T, 4, 6) the object's
        at the samples) and the DA-EJNEA with them on the levels ``Q``: ``F, tau, tau_e, theta`` written; returns
        the hands' cone margins (T, 2) [N]."""
        s = self.system
        margin = np.empty((times.size, 2))
        fa, fb = s.frames
        for i in range(times.size):
            held = self.held_forces(poses[i], Vs[i], float(times[i]))
            F[i], margin[i] = held.F, held.margin
            result = ejnea(s.kernel, Q[i], (s.K, s.B), {fa: -F[i, :, :6].copy(), fb: -F[i, :, 6:].copy()})
            tau[i], tau_e[i], theta[i] = result.tau, result.tau_e, result.theta
        return margin

    def same_kinematics(self, other: Planner) -> bool:
        """True if ``other`` solves the same IK as this planner, so that both plan the same joint motion
        ``q_d .. q_d''''`` along any object motion: the same IK settings (method, tolerances, Taylor step,
        null-space term and its rows), the same kinematic tree (each joint's parent, kind, axis, velocity index
        and placement), the same hands (their joints and placements, the object's placement in them) and the
        same ``q0``, all compared exactly. The dynamic parameters (link and payload inertias, K, B, the drives'
        losses, gravity, the squeeze) may differ: a model error (:mod:`daejnea.control.model_error`) changes
        only those; a robot with other link lengths or frames is not the same."""
        if other is self:
            return True
        return _ik_key(self.ik) == _ik_key(other.ik)

    def replan(self, plan: Plan, planner: Planner) -> Plan:
        """The plan this planner makes along the object motion and the times of ``plan``, a plan of ``planner``
        (:meth:`plan`), when both solve the same IK (:meth:`same_kinematics`, e.g. the same robot with other
        dynamic parameters): the IK's levels ``q_d .. q_d''''``, the object's motion and the closure residuals
        are ``plan``'s, and only the dynamics is computed with this planner's model: the object's wrench, the
        load distribution (or the friction grasp's) and the DA-EJNEA (eqs 48-55, the kernel's per-sample
        DA-EJNEA of ``plan.hpp`` on the same levels: the plan that :meth:`plan` gives, to the bit). A sample
        the kernel cannot finish goes through the checked path (:meth:`step`), which names what failed.
        Raises :class:`~daejnea.core.errors.ParameterError` if the two planners' kinematics differ."""
        if not self.same_kinematics(planner):
            raise ParameterError(f"replan: {self.system.name} and {planner.system.name} do not solve the same IK "
                                 "(their kinematics or IK settings differ): plan the motion anew")
        s = self.system
        assert s.K is not None  # an elastic system (checked at construction)
        T, nv = plan.n_samples, s.nv
        if plan.q.shape != (T, 5, nv):
            raise ShapeError(f"replan: the plan's q has shape {plan.q.shape}, expected ({T}, 5, {nv})")
        c = np.ascontiguousarray
        Q, poses, Vs = c(plan.q, float).copy(), c(plan.object_pose, float), c(plan.object_V, float)
        F, tau = np.empty((T, 3, 12)), np.empty((T, nv))
        tau_e, theta = np.empty((T, 3, nv)), np.empty((T, 3, nv))
        margin = None
        if self.held is not None:  # the friction grasp: its wrenches per sample, as plan() computes them
            margin = self._held_dynamics(plan.t, Q, poses, Vs, F, tau, tau_e, theta)
        else:
            problem, i = self._problem(), 0
            while i < T:
                i = problem.dynamics(Q, poses, Vs, i, T, F, tau, tau_e, theta)  # plan.hpp: da_ejnea per sample
                if i < T:  # the checked path for this sample: it names the error
                    result, F[i] = self.step(Q[i], poses[i], Vs[i])
                    tau[i], tau_e[i], theta[i] = result.tau, result.tau_e, result.theta
                    i += 1
        residual = None if plan.closure_residual is None else plan.closure_residual.copy()
        return Plan(t=plan.t.copy(), joint_names=joint_names(s.model), q=Q, F=F, tau=tau, tau_e=tau_e, theta=theta,
                    object_pose=poses.copy(), object_V=Vs.copy(), stiffness=s.K, motor_inertia=s.B,
                    closure_residual=residual, cone_margin=margin)


def _ik_key(ik: ClosedChainIK) -> tuple:
    """What the closed-chain IK of ``ik`` reads, for an exact comparison (:meth:`Planner.same_kinematics`): its
    settings and null-space rows, the packed model's kinematic tree (its integer rows: parents, velocity indices,
    kinds; each joint's Pinocchio kind, axis and placement), the hands' rows and ``q0`` (arrays as bytes)."""
    s = ik.system
    m = s.kernel.model  # the model the kernel packed (its snapshot)
    joints = []
    for j in range(1, m.njoints):
        jm = m.joints[j]
        kind = jm.shortname()
        axis = tuple(np.asarray(jm.extract().axis, float).tolist()) if kind.endswith("Unaligned") else None
        joints.append((kind, axis, m.jointPlacements[j].homogeneous.tobytes()))
    hands, ii = s.hand_rows
    bounds = None if ik.bounds is None else ik.bounds.tobytes()
    return (ik.method, ik.sigma_min_threshold, ik.closure_tol, ik.max_newton, ik.max_step, ik.redundancy,
            ik.limit_gain, ik.limit_margin, bounds, s.kernel.ip.tobytes(), tuple(joints), hands.tobytes(),
            ii.tobytes(), np.asarray(s.q0, float).tobytes())
