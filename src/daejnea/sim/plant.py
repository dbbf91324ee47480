"""Forward dynamics of the elastic-joint (dual-arm, closed-chain) system and its integrator.

The plant is the "real robot" the controllers of :mod:`daejnea.control` act on.
It is Spong's reduced elastic-joint model, the paper's eq. (26), with ``K`` and
``B`` diagonal:

* link side   ``M(q) q'' + n(q, q') + J^T F = tau_e = K (theta - q)``   (eqs 14, 24-26)
* motor side  ``B theta'' + K (theta - q) = tau``                        (eq. 26)

State ``(q, q', theta, theta')``, all in joint space [rad, rad/s] (prismatic
joints [m, m/s]); input the motor torque ``tau`` [N m].

Three modes:

* **open chain** -- any model (a single arm, two free arms), no external wrench;
* **closed chain** -- two hands rigidly holding one object: the object is given
  to the model as a body rigidly attached to hand ``a`` (its inertia is added to
  the joint carrying frame ``a_ee``, and a frame ``object`` is added), so the
  only constraint is the loop closure "the pose of frame ``b_ee`` relative to
  the object stays at its grasp value" (6 equations). It is solved at the
  acceleration level with a KKT system and Baumgarte stabilisation, see
  :meth:`ElasticPlant.link_acceleration`;
* **rigid joints** (``rigid=True``) -- the baseline of the paper:
  ``theta = q`` and the motor inertia acts as armature,
  ``(M + B) q'' + n + J^T F = tau``, open or closed chain.

The integrator is a fixed-step classical Runge-Kutta 4 with ``substeps`` steps
per control period ``dt``. A controller callback
``controller(t, q, dq, theta, dtheta) -> tau`` is sampled at the start of every
period and its torque is held over the period (zero-order hold, as a digital
controller does); alternatively ``tau_of_t(t)`` is evaluated at every RK stage
(continuous open-loop torque).

Wrench convention (COMMON): ``F_k`` is the wrench hand ``k`` applies ON the
object, ``[force; moment]``, base axes, moment about the hand's origin (the
origin of frame ``a_ee`` / ``b_ee``); the arm receives ``-F_k``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from daejnea import _kernels as kn
from daejnea.checks import check_array
from daejnea.errors import ModelError, ParameterError, SingularConfiguration, UnsupportedJoint
from daejnea.recursion import kernel_model
from daejnea.schema import describe, floats, param
from daejnea.system import ClosedChainSystem, Grasp, payload_inertia

__all__ = [
    "BAUMGARTE_OMEGA",
    "Dissipation",
    "ElasticPlant",
    "SimulationResult",
    "payload_inertia",
]

#: Natural frequency [rad/s] of the Baumgarte stabilisation of the loop closure,
#: critically damped: ``e'' + 2 w e' + w^2 e = 0`` for the closure error ``e``.
#: With the exact drift term the error stays at round-off level and the
#: stabilisation only removes the slow integration drift; 50 rad/s is far below
#: the RK4 stability limit (``w h << 2.8`` for the sub-steps used, ``h <= 1e-3`` s)
#: and fast enough to pull a 1e-9 error back within ~0.1 s.
BAUMGARTE_OMEGA = 50.0

#: RK4 sub-steps are chosen so that ``w_max * h <= SUBSTEP_OMEGA_H`` for the
#: fastest linearised mode ``w_max`` of the plant (see
#: :meth:`ElasticPlant.default_substeps`). Measured on the paper's robots (K = 1000,
#: B = 3; w_max = 82 rad/s for the Section V.A arm, 94 rad/s for the closed chain,
#: 138 rad/s for the two free arms), 2 s at dt = 1 ms:
#:
#: * Section V.A vs MuJoCo (1e-4 s): 1 sub-step 2.7e-8 rad, 2: 1.7e-9, 4: 1.0e-10;
#: * closed chain vs a 1e-4 s reference: 1 sub-step 1.1e-9 rad, 2: 7e-11, 4: 5e-12;
#: * energy drift from a violent state (no gravity, no input, links at ~1 rad/s,
#:   springs loaded), relative: closed chain 1 sub-step 1.8e-6, 2: 5.9e-8, 4: 2.1e-9;
#:   two free arms 1: 5.8e-7, 2: 1.8e-8.
#:
#: 0.05 gives 2 sub-steps for the Section V.A arm and the closed chain, 3 for the
#: free arms: errors ~1e-9 rad and energy drift < 1e-7 over 2 s.
SUBSTEP_OMEGA_H = 0.05

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
_LOCAL = pin.ReferenceFrame.LOCAL
_ONE_DOF_JOINTS = ("RX", "RY", "RZ", "RevoluteUnaligned", "PX", "PY", "PZ", "PrismaticUnaligned")


# --------------------------------------------------------------------------- helpers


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
        return tuple(_vector(f"dissipation {n}", getattr(self, n), nv)
                     for n in ("spring_damping", "viscous", "coulomb"))

    def describe(self) -> dict:
        return describe(self)


def _vector(name: str, value, nv: int) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        arr = np.full(nv, float(arr))
    return check_array(name, arr, (nv,)).copy()


def _check_one_dof(model: pin.Model) -> None:
    for jid in range(1, model.njoints):
        jm = model.joints[jid]
        short = jm.shortname().removeprefix("JointModel")
        if jm.nq != 1 or jm.nv != 1 or short not in _ONE_DOF_JOINTS:
            supported = ["JointModel" + s for s in _ONE_DOF_JOINTS]
            raise UnsupportedJoint(model.names[jid], jm.shortname(), supported)


# --------------------------------------------------------------------------- result


@dataclass(frozen=True)
class SimulationResult:
    """Samples of a simulation at the control instants ``t[k] = k dt``, ``k = 0..N``.

    Arrays (``T = N + 1`` rows, ``nv`` joints):

    * ``t`` (T,) [s]; ``q, dq, theta, dtheta`` (T, nv) the state [rad, rad/s];
      in rigid mode ``theta = q``.
    * ``tau`` (T, nv) [N m]: the motor torque applied from ``t[k]`` on (held over
      ``[t[k], t[k+1])`` with a controller; ``tau_of_t(t[k])`` otherwise). The last
      row repeats the previous one under a controller (no period follows it).
    * ``ddq`` (T, nv): the exact link acceleration at the sample (the dynamics
      evaluated at the sampled state and ``tau[k]``).
    * ``d3q`` (T, nv) or None: link jerk, elastic mode and ``jerk=True`` only. Open chain: exact,
      ``d/dt aba(q, q', K(theta - q))`` from Pinocchio's ABA derivatives.
      Closed chain: central difference of the acceleration map along the exact
      state derivative, step 1e-6 s (relative error ~1e-9).
    * closed chain only (else None): ``F`` (T, 12) = ``[F_a; F_b]`` the wrenches
      the hands apply ON the object (base axes, at each hand's origin) [N, N m];
      ``object_pose`` (T, 4, 4) the homogeneous pose of the object frame in the
      base; ``object_V`` (T, 6) its velocity ``[p_o'; omega]`` (base axes) [m/s, rad/s];
      ``closure_position`` (T, 6) the loop-closure error
      ``[p_b - p_b*; log3(R_b*^T R_b) in base axes]`` [m, rad] (``*``: where the grasp
      puts hand b); ``closure_velocity`` (T, 6) its rate ``J_c q'`` [m/s, rad/s].
    * ``substeps`` RK4 steps per period, ``wall_time`` [s] of the integration.
    """

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    theta: np.ndarray
    dtheta: np.ndarray
    tau: np.ndarray
    ddq: np.ndarray
    d3q: np.ndarray | None
    F: np.ndarray | None
    object_pose: np.ndarray | None
    object_V: np.ndarray | None
    closure_position: np.ndarray | None
    closure_velocity: np.ndarray | None
    substeps: int
    wall_time: float
    diverged_at: float | None = None

    @property
    def max_closure_error(self) -> tuple[float, float]:
        """``(max |position error| [m or rad], max |velocity error| [m/s or rad/s])`` over the run."""
        if self.closure_position is None:
            return 0.0, 0.0
        return float(np.abs(self.closure_position).max()), float(np.abs(self.closure_velocity).max())


# --------------------------------------------------------------------------- plant


class ElasticPlant:
    """Simulator of a robot with elastic (or rigid) joints, optionally closing a chain through an object.

    Attributes: ``model`` (link side, with the object in closed chain), ``K``,
    ``B``, ``nv``, ``rigid``, ``closed``.

    Parameters
    ----------
    model
        A :class:`~daejnea.system.ClosedChainSystem` (it carries K, B, gravity, frames, grasp and
        payload: pass none of those), or a Pinocchio model of the link side, every joint 1-DoF (revolute or
        prismatic), **zero armature** (the motor inertia is ``motor_inertia``).
        Its gravity is used unless ``gravity`` is given. The model is copied.
    stiffness, motor_inertia
        ``K`` [N m/rad] and ``B`` [kg m^2], per velocity index (nv,) or scalars.
    rigid
        Rigid-joint baseline: ``theta = q``, ``B`` as armature; ``stiffness`` unused.
    ee_frames, a_M_obj, b_M_obj, payload
        Closed chain: names ``(a_ee, b_ee)`` of the two hand frames, the object
        pose in each hand frame (a :class:`daejnea.closed_chain.Grasp`'s placements) and the
        object's inertia (see :func:`payload_inertia`). Omit all for an open chain.
    gravity
        (3,) [m/s^2] overriding the model's gravity (e.g. zeros, or ``[0, 0, -9.8]``).
    baumgarte_omega
        Natural frequency [rad/s] of the critically damped closure stabilisation.
    dissipation
        :class:`Dissipation`: spring damping and motor friction (default none).
    """

    def __init__(
        self,
        model: pin.Model | ClosedChainSystem,
        stiffness=None,
        motor_inertia=None,
        *,
        rigid: bool = False,
        ee_frames: tuple[str, str] | None = None,
        a_M_obj: pin.SE3 | None = None,
        b_M_obj: pin.SE3 | None = None,
        payload=None,
        gravity=None,
        baumgarte_omega: float = BAUMGARTE_OMEGA,
        dissipation: Dissipation | None = None,
    ):
        closure_args = (ee_frames, a_M_obj, b_M_obj, payload)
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
        if not isinstance(model, ClosedChainSystem):
            _check_one_dof(model)
            if np.any(np.asarray(model.armature) != 0.0):
                raise ModelError(
                    f"model {model.name!r} carries armature {np.asarray(model.armature)}; the plant adds the "
                    "motor inertia itself (as armature in rigid mode): pass a link-side model with zero armature"
                )
        nv = model.nv
        self.nv = nv
        self.rigid = bool(rigid)
        if motor_inertia is None:
            raise ParameterError("motor_inertia B is required (use 0 for a rigid model without rotors)")
        self.B = _vector("motor_inertia", motor_inertia, nv)
        if self.rigid:
            self.K = None if stiffness is None else _vector("stiffness", stiffness, nv)
            if np.any(self.B < 0.0):
                raise ParameterError(f"motor inertia must be >= 0 kg m^2, got {self.B}")
        else:
            if stiffness is None:
                raise ParameterError("stiffness K is required in elastic mode")
            self.K = _vector("stiffness", stiffness, nv)
            if np.any(self.K <= 0.0) or np.any(self.B <= 0.0):
                raise ParameterError(
                    f"elastic mode needs K > 0 [N m/rad] and B > 0 [kg m^2]; got K={self.K}, B={self.B}"
                )
        self.baumgarte_omega = float(baumgarte_omega)
        if not self.baumgarte_omega >= 0.0:
            raise ParameterError(f"baumgarte_omega must be >= 0 rad/s, got {baumgarte_omega}")
        if isinstance(model, pin.Model) and ee_frames is not None:
            system = ClosedChainSystem(model, ee_frames, Grasp(a_M_obj, b_M_obj), payload, self.K, self.B,
                                       gravity=gravity)
        elif isinstance(model, pin.Model):
            system = None
        #: The :class:`~daejnea.system.ClosedChainSystem` (None for an open chain).
        self.system = system
        self.closed = system is not None
        if self.closed:
            #: the link-side model as given (gravity applied, no armature, no object): what an
            #: independent engine (:mod:`daejnea.validation`) rebuilds the system from
            self.base_model = system.model.copy()
            om = system.object_model(self.rigid)
            m, arr, (frames, ii) = om.model, om.kernel, om.closure_rows
            self.payload = system.payload
            self.a_M_obj, self.b_M_obj = pin.SE3(system.grasp.a_M_obj), pin.SE3(system.grasp.b_M_obj)
            self._f_obj, self._f_tgt = om.object_id, om.target_id
            self._f_a, self._f_b = system.frame_ids
            self.ee_frames = system.frames
        else:
            m = model.copy()
            if gravity is not None:
                m.gravity = pin.Motion(np.r_[check_array("gravity", gravity, (3,)), np.zeros(3)])
            self.base_model = m.copy()
            if self.rigid:
                m.armature = self.B.copy()
            self.payload = None
            arr = kernel_model(m)
            frames, ii = np.zeros((2, kn.H_N)), np.zeros((2, 1 + arr.nj), np.int64)
        self.model = m
        self.data = m.createData()
        self._zero = np.zeros(nv)
        # the compiled dynamics (plant.hpp) on the packed model with the object (and B as armature, rigid)
        K = np.zeros(nv) if self.K is None else self.K
        self._kernel = kn.Plant(arr.core, frames, ii, self.closed, self.rigid, self.baumgarte_omega, K, self.B)
        if dissipation is not None and not isinstance(dissipation, Dissipation):
            raise ParameterError(f"dissipation: expected a Dissipation, got {type(dissipation).__name__}")
        self.dissipation = Dissipation() if dissipation is None else dissipation
        if self.dissipation.active:
            self._kernel.set_dissipation(*self.dissipation.vectors(nv), float(self.dissipation.coulomb_velocity))
        if self.closed:  # the object, for the per-sample wrenches and pose (plant.hpp: object_state)
            obj, hand_a = kn.frame(arr, "object"), kn.frame(arr, self.ee_frames[0])
            Y = self.payload
            self._kernel.attach_object(obj.chain, obj.ff, hand_a.joint, hand_a.ff, float(Y.mass),
                                       np.array(Y.inertia, float), np.array(Y.lever, float),
                                       np.array(m.gravity.linear, float))

    # ------------------------------------------------------------ constructors

    @classmethod
    def from_elastic(cls, model: pin.Model, elastic, **kwargs) -> ElasticPlant:
        """Open (or, with the closure keywords, closed) chain from an ``ElasticJoints``-like object."""
        nv = model.nv
        return cls(model, elastic.stiffness_vector(nv), elastic.motor_inertia_vector(nv), **kwargs)

    @classmethod
    def from_dual_arm(cls, arm, *, rigid: bool = False, grasp=None, gravity=None,
                      **kwargs) -> ElasticPlant:
        """The closed chain of a :class:`daejnea.robots.DualArm` holding its payload.

        ``grasp``: a :class:`daejnea.closed_chain.Grasp` (the planner's); default the arm's own
        (:meth:`Grasp.of`). ``gravity`` defaults to the arm's. Same as
        ``ElasticPlant(ClosedChainSystem.of(arm, grasp, gravity=gravity), rigid=rigid, ...)``.
        """
        return cls(ClosedChainSystem.of(arm, grasp, gravity=gravity), rigid=rigid, **kwargs)

    # ------------------------------------------------------------ closure kinematics

    def _closure_terms(self, q, v):
        """Constraint Jacobian, drift, position and velocity errors (all base axes) at (q, v).

        ``J_c = J_b - J_*`` with ``J_b``/``J_*`` the LOCAL_WORLD_ALIGNED Jacobians of
        frame ``b_ee`` and of its target on the object; ``J_c q'`` is exactly
        ``[d/dt (p_b - p_*); omega_b - omega_*]``, and
        ``d/dt (J_c q') = J_c q'' + drift`` with ``drift`` the difference of the two
        frames' classical accelerations at ``q'' = 0``.
        """
        m, d = self.model, self.data
        pin.forwardKinematics(m, d, q, v, self._zero)
        pin.computeJointJacobians(m, d)
        Jc = pin.getFrameJacobian(m, d, self._f_b, _LWA) - pin.getFrameJacobian(m, d, self._f_tgt, _LWA)
        drift = (pin.getFrameClassicalAcceleration(m, d, self._f_b, _LWA).vector
                 - pin.getFrameClassicalAcceleration(m, d, self._f_tgt, _LWA).vector)
        oMb = pin.updateFramePlacement(m, d, self._f_b)
        oMt = pin.updateFramePlacement(m, d, self._f_tgt)
        e = np.empty(6)
        e[:3] = oMb.translation - oMt.translation
        e[3:] = oMt.rotation @ pin.log3(oMt.rotation.T @ oMb.rotation)
        return Jc, drift, e, Jc @ v

    def constraint_jacobian(self, q) -> np.ndarray:
        """(6, nv) loop-closure Jacobian ``J_c`` (base axes; rows linear then angular)."""
        self._require_closed()
        q = check_array("q", q, (self.model.nq,))
        return self._closure_terms(q, self._zero)[0]

    def closure_error(self, q, dq) -> tuple[np.ndarray, np.ndarray]:
        """``(e, e')``: the loop-closure error (6,) [m, rad] and its rate (6,), base axes."""
        self._require_closed()
        q = check_array("q", q, (self.model.nq,))
        dq = check_array("dq", dq, (self.nv,))
        _, _, e, de = self._closure_terms(q, dq)
        return e, de

    def project_velocity(self, q, dq) -> np.ndarray:
        """The velocity closest to ``dq`` (Euclidean) that satisfies ``J_c dq = 0``."""
        self._require_closed()
        Jc = self.constraint_jacobian(q)
        dq = check_array("dq", dq, (self.nv,))
        return dq - np.linalg.pinv(Jc) @ (Jc @ dq)

    def project_configuration(self, q, *, tol: float = 1e-12, max_iter: int = 50) -> np.ndarray:
        """A configuration near ``q`` closing the loop (Gauss-Newton on the closure error)."""
        self._require_closed()
        q = check_array("q", q, (self.model.nq,)).copy()
        for _ in range(max_iter):
            Jc, _, e, _ = self._closure_terms(q, self._zero)
            if np.abs(e).max() < tol:
                return q
            q = pin.integrate(self.model, q, -np.linalg.pinv(Jc) @ e)
        raise SingularConfiguration(f"closure projection did not converge: error {np.abs(e).max():.3g} after "
                                    f"{max_iter} iterations")

    def _require_closed(self):
        if not self.closed:
            raise ParameterError("this plant is an open chain: no loop closure")

    # ------------------------------------------------------------ dynamics

    def link_acceleration(self, q, dq, tau_link) -> tuple[np.ndarray, np.ndarray | None]:
        """Link acceleration ``q''`` and (closed chain) loop multiplier ``F_b`` (6,).

        ``tau_link`` is ``tau_e = K (theta - q)`` in elastic mode, ``tau`` in rigid mode.
        Open chain: ``M q'' = tau_link - n(q, q')``. Closed chain, the KKT system

            [ M    J_c^T ] [ q'' ]   [ tau_link - n(q, q')                  ]
            [ J_c  0     ] [ F_b ] = [ -drift - 2 w J_c q' - w^2 e          ]

        (``w`` = ``baumgarte_omega``): the link equation is eq. (24)/(26) with the
        object inside ``M`` and ``n``, and ``F_b`` is the wrench hand b applies on the
        object (base axes, at the target of ``b_ee`` on the object, which coincides
        with the origin of ``b_ee`` up to the closure error). Compiled (plant.hpp).
        """
        nv = self.nv
        ddq, Fb, e, de = np.empty(nv), np.empty(6), np.empty(6), np.empty(6)
        q, dq, tau_link = (np.ascontiguousarray(a, dtype=float) for a in (q, dq, tau_link))
        if not self._kernel.link_acceleration(q, dq, tau_link, ddq, Fb, e, de):
            what = "closed-chain KKT matrix" if self.closed else "mass matrix"
            raise SingularConfiguration(
                f"the {what} is singular or the dynamics are not finite at q = {q}: the closure Jacobian has lost "
                "rank (a hand at a singular configuration?) or the state is far outside the model's range")
        if not self.closed:
            return ddq, None
        self._last_closure = (e, de)
        return ddq, Fb

    def accelerations(self, q, dq, theta, dtheta, tau):
        """``(q'', theta'')`` at a state under motor torque ``tau`` (eq. 26, with the plant's
        :class:`Dissipation`); rigid: ``theta'' = q''``. Compiled (plant.hpp)."""
        nv = self.nv
        if self.rigid:
            dx = self._derivative(np.concatenate([q, dq]), tau)
            return dx[nv:], dx[nv:]
        dx = self._derivative(np.concatenate([q, dq, theta, dtheta]), tau)
        return dx[nv:2 * nv], dx[3 * nv:]

    def object_wrenches(self, q, dq, ddq, F_b) -> np.ndarray:
        """``[F_a; F_b]`` (12,): wrenches the hands apply ON the object, base axes, at each hand's origin.

        ``F_a`` follows from the object's Newton-Euler equation (eq. 48) with the
        object's acceleration implied by ``(q, q', q'')``:
        ``F_a + F_b(at a) = Y a_obj + v_obj x* Y v_obj - (gravity wrench)``.
        """
        self._require_closed()
        m, d = self.model, self.data
        pin.forwardKinematics(m, d, q, dq, ddq)
        oMo = pin.updateFramePlacement(m, d, self._f_obj)
        oMa = pin.updateFramePlacement(m, d, self._f_a)
        oMt = pin.updateFramePlacement(m, d, self._f_tgt)
        v = pin.getFrameVelocity(m, d, self._f_obj, _LOCAL)
        a = pin.getFrameAcceleration(m, d, self._f_obj, _LOCAL)  # spatial acceleration, object axes
        Y = self.payload
        g_local = pin.Motion(oMo.rotation.T @ m.gravity.linear, np.zeros(3))
        W = (Y * a + v.cross(Y * v) - Y * g_local).vector  # eq. (48): total contact wrench, object frame
        R, po = oMo.rotation, oMo.translation
        f_tot, n_tot = R @ W[:3], R @ W[3:]  # base axes, about the object origin
        f_b, m_b = F_b[:3], F_b[3:]
        n_b_o = m_b + np.cross(oMt.translation - po, f_b)
        f_a = f_tot - f_b
        m_a = (n_tot - n_b_o) + np.cross(po - oMa.translation, f_a)
        return np.concatenate([f_a, m_a, F_b])

    def object_pose(self, q) -> np.ndarray:
        """(4, 4) homogeneous pose of the object frame in the base (:meth:`ClosedChainSystem.object_pose`)."""
        self._require_closed()
        return self.system.object_pose(q)

    def energy(self, q, dq, theta=None, dtheta=None) -> float:
        """Total energy [J]: links (with the object) + rotors + springs + gravity.

        ``1/2 q'^T M q' + 1/2 theta'^T B theta' + 1/2 (theta - q)^T K (theta - q) + U_g(q)``
        (rigid mode: ``1/2 q'^T (M + B) q' + U_g(q)``, theta ignored).
        """
        m, d = self.model, self.data
        q = check_array("q", q, (m.nq,))
        dq = check_array("dq", dq, (self.nv,))
        M = pin.crba(m, d, q)  # with the armature in rigid mode
        e = 0.5 * dq @ M @ dq + pin.computePotentialEnergy(m, d, q)
        if not self.rigid:
            theta = check_array("theta", theta, (self.nv,))
            dtheta = check_array("dtheta", dtheta, (self.nv,))
            e += 0.5 * dtheta @ (self.B * dtheta) + 0.5 * (theta - q) @ (self.K * (theta - q))
        return float(e)

    def static_torque(self, q, hand_wrenches=None) -> tuple[np.ndarray, np.ndarray]:
        """``(tau, theta)`` holding the robot at rest at ``q`` against gravity.

        Closed chain: the static torques are ``g(q) + J_c^T F_b`` for any wrench ``F_b``
        of hand b (hand a's follows from the object's balance). Without
        ``hand_wrenches``, the one of minimum norm (no squeezing beyond what minimises
        the torques). With ``hand_wrenches`` (12,) ``[F_a; F_b]`` (ON the object, base
        axes at the hands' origins, e.g. a plan's ``F(0)``), the one whose hand
        wrenches are the closest (Euclidean) to them that balance the object at rest:
        their internal part (in the null space of the grasp matrix) is kept exactly,
        and they are reproduced exactly when they balance the object at rest.
        ``theta = q + K^-1 tau`` (elastic, eq. 14: the springs deflected to hold the
        load; rigid: ``theta = q``).
        """
        m, d = self.model, self.data
        q = check_array("q", q, (m.nq,))
        tau = pin.computeGeneralizedGravity(m, d, q).copy()
        if self.closed:
            Jc = self.constraint_jacobian(q)
            if hand_wrenches is None:
                Fb = -np.linalg.lstsq(Jc.T, tau, rcond=None)[0]
            else:
                wanted = check_array("hand_wrenches", hand_wrenches, (12,))
                # the balanced hand wrenches at rest are affine in F_b: F(F_b) = F(0) + L F_b
                zero = np.zeros(self.nv)
                base = self.object_wrenches(q, zero, zero, np.zeros(6))
                L = np.stack([self.object_wrenches(q, zero, zero, e) - base for e in np.eye(6)], axis=1)
                Fb = np.linalg.lstsq(L, wanted - base, rcond=None)[0]
            tau = tau + Jc.T @ Fb
        elif hand_wrenches is not None:
            raise ParameterError("static_torque: hand_wrenches need a closed chain (an open chain holds no object)")
        theta = q.copy() if self.rigid else q + tau / self.K
        return tau, theta

    # ------------------------------------------------------------ frequencies and steps

    def natural_frequencies(self, q) -> np.ndarray:
        """Angular frequencies [rad/s] of the plant linearised at rest at ``q`` (gravity stiffness ignored).

        Elastic: ``[M 0; 0 B] x'' + [K -K; -K K] x = 0`` (``M`` restricted to the
        closure's null space in closed chain). Rigid mode has no spring: the only
        fixed rate is the Baumgarte stabilisation (closed chain).
        """
        from scipy.linalg import eigh, null_space

        q = check_array("q", q, (self.model.nq,))
        if self.rigid:
            return np.array([self.baumgarte_omega]) if self.closed else np.zeros(1)
        M = pin.crba(self.model, self.data, q)
        N = null_space(self.constraint_jacobian(q)) if self.closed else np.eye(self.nv)
        K = np.diag(self.K)
        r = N.shape[1]
        mass = np.zeros((r + self.nv, r + self.nv))
        stiff = np.zeros_like(mass)
        mass[:r, :r] = N.T @ M @ N
        mass[r:, r:] = np.diag(self.B)
        stiff[:r, :r] = N.T @ K @ N
        stiff[:r, r:] = -N.T @ K
        stiff[r:, :r] = -K @ N
        stiff[r:, r:] = K
        lam = eigh(stiff, mass, eigvals_only=True)
        return np.sqrt(np.clip(lam, 0.0, None))

    def default_substeps(self, q, dt: float = 1e-3) -> int:
        """RK4 steps per period so that ``w_max h <= SUBSTEP_OMEGA_H`` (at least 1)."""
        w = max(float(self.natural_frequencies(q).max()), self.baumgarte_omega if self.closed else 0.0)
        if self.dissipation.active and not self.rigid:  # the fastest decay rate of a loss on a rotor
            D, bv, fc = self.dissipation.vectors(self.nv)
            w = max(w, float(np.max((D + bv + fc / self.dissipation.coulomb_velocity) / self.B)))
        return max(1, int(np.ceil(w * dt / SUBSTEP_OMEGA_H - 1e-9)))

    # ------------------------------------------------------------ simulation

    def _derivative(self, x, tau):
        """Time derivative of the state vector ``x = [q, q', theta, theta']`` (rigid: ``[q, q']``), compiled."""
        dx = np.empty_like(x)
        if not self._kernel.derivative(np.ascontiguousarray(x), np.ascontiguousarray(tau, dtype=float), dx):
            raise SingularConfiguration("the plant's dynamics are singular or not finite at this state")
        return dx

    def object_state(self, q, dq, theta, dtheta, tau) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(F, object_pose, object_V)`` at a state under the motor torque ``tau``: the hand wrenches
        ON the object (12,) this plant's dynamics give there, the object's pose (4, 4) and velocity
        ``[p_o'; omega]`` (6,), base axes (closed chain; e.g. to read another engine's state)."""
        self._require_closed()
        x = np.concatenate([q, dq]) if self.rigid else np.concatenate([q, dq, theta, dtheta])
        s = self._sample(np.asarray(x, float), np.asarray(tau, float), False)
        return s["F"], s["pose"], s["V"]

    def _sample(self, x, tau, with_d3q):
        """Diagnostics at a sample: ddq, d3q, F, object pose, closure errors (compiled but d3q)."""
        nv = self.nv
        q, v = x[:nv], x[nv:2 * nv]
        ddq, Fb, e, de, F, V = np.empty(nv), np.empty(6), np.empty(6), np.empty(6), np.empty(12), np.empty(6)
        pose = np.empty((4, 4))
        if not self._kernel.diagnostics(np.ascontiguousarray(x), np.ascontiguousarray(tau, dtype=float), ddq, Fb,
                                        e, de, F, pose, V):
            raise SingularConfiguration("the plant's dynamics are singular or not finite at a sampled state")
        d3q = None
        if with_d3q and self.dissipation.active:
            raise ParameterError("jerk=True: the logged jerk assumes a plant without dissipation")
        if with_d3q:
            dth = x[3 * nv:]
            if not self.closed:
                tl = tau if self.rigid else self.K * (x[2 * nv:3 * nv] - q)
                dqq, dqv, minv = pin.computeABADerivatives(self.model, self.data, q, v, tl)
                d3q = dqq @ v + dqv @ ddq + minv @ (self.K * (dth - v))
            else:
                eps = 1e-6  # [s] along the exact state derivative (central difference)
                th = x[2 * nv:3 * nv]
                K, acc = self.K, self.link_acceleration
                ap = acc(q + eps * v, v + eps * ddq, K * (th + eps * dth - q - eps * v))[0]
                am = acc(q - eps * v, v - eps * ddq, K * (th - eps * dth - q + eps * v))[0]
                d3q = (ap - am) / (2.0 * eps)
        out = {"ddq": ddq, "d3q": d3q}
        if self.closed:
            out["F"], out["pose"], out["V"], out["e"], out["de"] = F, pose, V, e, de
        return out

    def simulate(
        self,
        q0,
        dq0=None,
        theta0=None,
        dtheta0=None,
        *,
        duration: float,
        dt: float = 1e-3,
        substeps: int | None = None,
        controller: Callable | None = None,
        tau_of_t: Callable | None = None,
        diagnostics: bool = True,
        jerk: bool = False,
        closure_tol: float = 1e-6,
        progress: bool | str = False,
        stop_on_divergence: bool = False,
        divergence_limit: float = 1e4,
    ) -> SimulationResult:
        """Integrate from ``(q0, dq0, theta0, dtheta0)`` for ``duration`` [s], sampling every ``dt``.

        Exactly one of ``controller(t, q, dq, theta, dtheta) -> tau`` (sampled at
        each ``t[k]``, held over the period: :func:`~daejnea.sim.integrator.zero_order_hold`) and
        ``tau_of_t(t) -> tau`` (evaluated at every RK4 stage) gives the motor torque [N m]. Defaults:
        ``dq0 = 0``, ``theta0 = q0`` (springs unloaded), ``dtheta0 = dq0``; theta is ignored in
        rigid mode. ``substeps`` defaults to :meth:`default_substeps` at ``q0``.
        A closed-chain initial state must close the loop within ``closure_tol``
        (use :meth:`project_configuration` / :meth:`project_velocity`).
        ``diagnostics=False`` skips the per-sample ddq, F, pose and closure logs
        (ddq is then NaN, the others None) to save time; ``jerk=True`` adds d3q
        (elastic mode). With a controller, each period is one compiled call (plant.hpp: RK4 with the
        torque held). ``progress``: a progress bar on stderr when it is a terminal (a string is its
        label; False: none).
        ``stop_on_divergence``: instead of raising when the state blows up (non-finite,
        or a component beyond ``divergence_limit``), return the samples before it, with
        ``diverged_at`` set to the time [s] (an unstable controller is a result, not an error).
        """
        from tqdm import tqdm

        from daejnea.sim.integrator import rk4_step, zero_order_hold

        nv, nq = self.nv, self.model.nq
        if (controller is None) == (tau_of_t is None):
            raise ParameterError("give exactly one of controller= and tau_of_t=")
        if not (dt > 0.0 and duration >= 0.0):
            raise ParameterError(f"need dt > 0 and duration >= 0, got dt={dt}, duration={duration}")
        n_steps = int(round(duration / dt))
        if abs(n_steps * dt - duration) > 1e-9 * max(1.0, duration):
            raise ParameterError(f"duration {duration} s is not a multiple of dt {dt} s")
        q0 = check_array("q0", q0, (nq,))
        dq0 = np.zeros(nv) if dq0 is None else check_array("dq0", dq0, (nv,))
        if self.rigid:
            theta0, dtheta0 = q0, dq0
        else:
            theta0 = q0.copy() if theta0 is None else check_array("theta0", theta0, (nv,))
            dtheta0 = dq0.copy() if dtheta0 is None else check_array("dtheta0", dtheta0, (nv,))
        if self.closed:
            e, de = self.closure_error(q0, dq0)
            if np.abs(e).max() > closure_tol or np.abs(de).max() > closure_tol:
                raise ParameterError(
                    f"initial state violates the loop closure: |e| = {np.abs(e).max():.3g}, |e'| = "
                    f"{np.abs(de).max():.3g} > {closure_tol}; use project_configuration / project_velocity"
                )
        if substeps is None:
            substeps = self.default_substeps(q0, dt)
        substeps = int(substeps)
        if substeps < 1:
            raise ParameterError(f"substeps must be >= 1, got {substeps}")
        h = dt / substeps
        with_d3q = diagnostics and jerk and not self.rigid

        T = n_steps + 1
        t = dt * np.arange(T)
        Q, DQ, TH, DTH, TAU = (np.empty((T, nv)) for _ in range(5))
        DDQ = np.full((T, nv), np.nan)
        D3Q = np.empty((T, nv)) if with_d3q else None
        logs_closed = self.closed and diagnostics
        F = np.empty((T, 12)) if logs_closed else None
        POSE = np.empty((T, 4, 4)) if logs_closed else None
        VEL = np.empty((T, 6)) if logs_closed else None
        E = np.empty((T, 6)) if logs_closed else None
        DE = np.empty((T, 6)) if logs_closed else None

        x = np.concatenate([q0, dq0]) if self.rigid else np.concatenate([q0, dq0, theta0, dtheta0])

        def state():
            q, v = x[:nv], x[nv:2 * nv]
            return (q, v, q, v) if self.rigid else (q, v, x[2 * nv:3 * nv], x[3 * nv:])

        def record(k, tk, xs, tau):
            Q[k], DQ[k], TH[k], DTH[k] = xs
            TAU[k] = tau
            if diagnostics:
                s = self._sample(x, tau, with_d3q)
                DDQ[k] = s["ddq"]
                if with_d3q:
                    D3Q[k] = s["d3q"]
                if logs_closed:
                    F[k], POSE[k], VEL[k], E[k], DE[k] = s["F"], s["pose"], s["V"], s["e"], s["de"]

        def bounded():
            return bool(np.all(np.isfinite(x)) and np.abs(x).max() < divergence_limit)

        if tau_of_t is not None:
            def torque(tk, *_):
                return check_array("tau_of_t(t)", tau_of_t(tk), (nv,))

            def advance(tau, tk):
                for i in range(substeps):  # classical RK4, the torque evaluated at every stage
                    x[:] = rk4_step(lambda ts, y: self._derivative(y, tau_of_t(ts)), tk + i * h, x, h)
                return bounded()
        else:
            torque = controller

            def advance(tau, tk):
                ok = self._kernel.period(x, np.ascontiguousarray(tau, dtype=float), dt, substeps)  # plant.hpp
                return ok and bounded()

        label = progress if isinstance(progress, str) else "simulate"
        start = time.perf_counter()
        with tqdm(total=n_steps, desc=label, disable=True if progress is False else None, leave=False) as bar:
            n, diverged_at = zero_order_hold(n_steps, dt, state=state, controller=torque, advance=advance,
                                             record=record, nv=nv, stop_on_divergence=stop_on_divergence, bar=bar)
        wall = time.perf_counter() - start
        if diverged_at is not None:  # keep the samples before the blow-up
            t, Q, DQ, TH, DTH, TAU, DDQ = (a[:n] for a in (t, Q, DQ, TH, DTH, TAU, DDQ))
            D3Q, F, POSE, VEL, E, DE = (None if a is None else a[:n] for a in (D3Q, F, POSE, VEL, E, DE))
        return SimulationResult(t=t, q=Q, dq=DQ, theta=TH, dtheta=DTH, tau=TAU, ddq=DDQ, d3q=D3Q, F=F,
                                object_pose=POSE, object_V=VEL, closure_position=E, closure_velocity=DE,
                                substeps=substeps, wall_time=wall, diverged_at=diverged_at)
