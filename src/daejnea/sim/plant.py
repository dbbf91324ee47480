"""The plant: forward dynamics of the elastic-joint (dual-arm, closed-chain) system.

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

The plant's losses (:class:`Dissipation`: spring damping, and the motors' viscous and dry friction,
:mod:`daejnea.robots.losses`) enter the motor side, ``B theta'' + tau_e + f = tau``.

The simulation (:func:`daejnea.sim.loop.simulate`, :meth:`ElasticPlant.simulate`) is a fixed-step
classical Runge-Kutta 4 with ``substeps`` steps per control period ``dt``; with the stick-slip friction
model each motor has a mode over a substep (sliding, held by its stiction, free at rest:
:meth:`ElasticPlant.friction_modes`) and an implicit friction step after it resolves its stick and slip
events (:meth:`ElasticPlant.friction_step`). A controller callback
``controller(t, q, dq, theta, dtheta) -> tau`` is sampled at the start of every
period and its torque is held over the period (zero-order hold, as a digital
controller does); alternatively ``tau_of_t(t)`` is evaluated at every RK stage
(continuous open-loop torque).

Wrench convention (COMMON): ``F_k`` is the wrench hand ``k`` applies ON the
object, ``[force; moment]``, base axes, moment about the hand's origin (the
origin of frame ``a_ee`` / ``b_ee``); the arm receives ``-F_k``.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from daejnea import _kernels as kn
from daejnea.core.checks import check_array
from daejnea.core.errors import ParameterError, SingularConfiguration
from daejnea.robots.losses import JointLosses
from daejnea.sim.assembly import FRICTION_MODELS, Dissipation, assemble
from daejnea.sim.loop import SimulationResult, simulate
from daejnea.system import ClosedChainSystem, payload_inertia

__all__ = [
    "BAUMGARTE_OMEGA",
    "FRICTION_MODELS",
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

_LOCAL = pin.ReferenceFrame.LOCAL


class ElasticPlant:
    """Simulator of a robot with elastic (or rigid) joints, optionally closing a chain through an object.

    Attributes: ``model`` (link side, with the object in closed chain), ``K``,
    ``B``, ``nv``, ``rigid``, ``closed``, ``system`` (closed chain: the grasp, the payload and the hand
    frames are its).

    Parameters
    ----------
    model
        A :class:`~daejnea.system.ClosedChainSystem` for a closed chain (:meth:`daejnea.robots.DualArm.closed_chain`;
        it carries K, B, gravity, frames, grasp and payload, and the plant's ``K`` and ``B`` are its), or, for an
        open chain, a Pinocchio model of the link side, every joint 1-DoF (revolute or prismatic), **zero
        armature** (the motor inertia is ``motor_inertia``), its gravity used unless ``gravity`` is given.
        A Pinocchio model is copied; a system's models are its own (shared by the plants built from it, and
        not to be modified).
    stiffness, motor_inertia
        Open chain: ``K`` [N m/rad] and ``B`` [kg m^2], per velocity index (nv,) or scalars.
    rigid
        Rigid-joint baseline: ``theta = q``, ``B`` as armature; ``stiffness`` unused.
    gravity
        Open chain: (3,) [m/s^2] overriding the model's gravity (e.g. zeros, or ``[0, 0, -9.8]``).
    baumgarte_omega
        Natural frequency [rad/s] of the critically damped closure stabilisation.
    dissipation
        The plant's losses: a :class:`Dissipation` (a :class:`~daejnea.robots.losses.JointLosses` and the
        model of its dry friction), or a :class:`~daejnea.robots.losses.JointLosses` (integrated with the
        stick-slip model); default none.
    """

    def __init__(
        self,
        model: pin.Model | ClosedChainSystem,
        stiffness=None,
        motor_inertia=None,
        *,
        rigid: bool = False,
        gravity=None,
        baumgarte_omega: float = BAUMGARTE_OMEGA,
        dissipation: Dissipation | JointLosses | None = None,
    ):
        a = assemble(model, stiffness, motor_inertia, rigid=rigid, gravity=gravity)
        self.baumgarte_omega = float(baumgarte_omega)
        if not self.baumgarte_omega >= 0.0:
            raise ParameterError(f"baumgarte_omega must be >= 0 rad/s, got {baumgarte_omega}")
        if isinstance(dissipation, JointLosses):
            dissipation = Dissipation.of(dissipation)
        if dissipation is not None and not isinstance(dissipation, Dissipation):
            raise ParameterError(f"dissipation: expected a Dissipation or a JointLosses, got "
                                 f"{type(dissipation).__name__}")
        self._assembled = a
        self.nv, self.rigid = a.model.nv, a.rigid
        #: The :class:`~daejnea.system.ClosedChainSystem` (None for an open chain).
        self.system = system = a.system
        self.closed = a.closed
        #: the link-side model as given (gravity applied, no armature, no object): what an
        #: independent engine (:mod:`daejnea.sim.validation`) rebuilds the system from
        self.base_model = a.base_model
        self.model = m = a.model
        self.data = m.createData()
        # the compiled dynamics (plant.hpp) on the packed model with the object (and B as armature, rigid)
        K = np.zeros(self.nv) if self.K is None else self.K
        self._kernel = kn.Plant(a.kernel.core, *a.closure_rows, self.closed, self.rigid, self.baumgarte_omega, K,
                                self.B)
        #: the plant's losses (:class:`Dissipation`)
        self.dissipation = Dissipation() if dissipation is None else dissipation
        if self.dissipation.active:
            v = self.dissipation.vectors(self.nv)
            # without dry friction both models are the same plant: the kernel runs it as the tanh one (whose
            # dry term is then exactly 0), with no friction step
            stick_slip = self.dissipation.stick_slip and bool(np.any(v.static_friction) or np.any(v.load_friction))
            if self.rigid and stick_slip:
                raise ParameterError("the stick-slip friction model needs elastic joints (a rigid joint's dry "
                                     "friction is coupled through the mass matrix): use friction_model = 'tanh' "
                                     "in rigid mode")
            self._kernel.set_losses(v.spring_damping, v.viscous, v.coulomb, v.static_friction, v.stribeck_velocity,
                                    v.load_friction, stick_slip, float(self.dissipation.coulomb_velocity))
        if system is not None:  # the object, for the per-sample wrenches and pose (plant.hpp: object_state)
            obj, hand_a = kn.frame(a.kernel, "object"), kn.frame(a.kernel, system.frames[0])
            self._kernel.attach_object(obj.chain, obj.ff, hand_a.joint, hand_a.ff, system.mass,
                                       system.payload_rotational_inertia, system.payload_com, system.gravity)

    @property
    def kernel(self) -> kn.Plant:
        """The compiled plant (``kn.Plant``, plant.hpp) the compiled closed loop runs
        (:func:`daejnea.sim.loop.simulate`)."""
        return self._kernel

    @property
    def K(self) -> np.ndarray | None:
        """``K`` (nv,) [N m/rad]: a closed chain's is its system's (None: rigid without stiffness)."""
        return self._assembled.K

    @property
    def B(self) -> np.ndarray:
        """``B`` (nv,) [kg m^2]: a closed chain's is its system's."""
        return self._assembled.B

    # ------------------------------------------------------------ constructors

    @classmethod
    def from_elastic(cls, model: pin.Model, elastic, **kwargs) -> ElasticPlant:
        """An open chain from an ``ElasticJoints``-like object."""
        nv = model.nv
        return cls(model, elastic.stiffness_vector(nv), elastic.motor_inertia_vector(nv), **kwargs)

    # ------------------------------------------------------------ closure kinematics

    def constraint_jacobian(self, q) -> np.ndarray:
        """(6, nv) loop-closure Jacobian ``J_c`` (base axes; rows linear then angular):
        :meth:`ClosedChainSystem.closure_jacobian <daejnea.system.ClosedChainSystem.closure_jacobian>`."""
        return self._require_closed().closure_jacobian(q)

    def closure_error(self, q, dq) -> tuple[np.ndarray, np.ndarray]:
        """``(e, J_c q')``: the loop-closure error (6,) [m, rad]
        (:meth:`ClosedChainSystem.closure_error <daejnea.system.ClosedChainSystem.closure_error>`) and its
        rate (6,), base axes."""
        system = self._require_closed()
        dq = check_array("dq", dq, (self.nv,))
        return system.closure_error(q), system.closure_jacobian(q) @ dq

    def project_velocity(self, q, dq) -> np.ndarray:
        """The velocity closest to ``dq`` (Euclidean) that satisfies ``J_c dq = 0``."""
        self._require_closed()
        Jc = self.constraint_jacobian(q)
        dq = check_array("dq", dq, (self.nv,))
        return dq - np.linalg.pinv(Jc) @ (Jc @ dq)

    def project_configuration(self, q, *, tol: float = 1e-12, max_iter: int = 50) -> np.ndarray:
        """A configuration near ``q`` closing the loop (Gauss-Newton on the closure error)."""
        system = self._require_closed()
        q = check_array("q", q, (self.model.nq,)).copy()
        for _ in range(max_iter):
            Jc, e = system.closure_jacobian(q), system.closure_error(q)
            if np.abs(e).max() < tol:
                return q
            q = pin.integrate(self.model, q, -np.linalg.pinv(Jc) @ e)
        raise SingularConfiguration(f"closure projection did not converge: error {np.abs(e).max():.3g} after "
                                    f"{max_iter} iterations")

    def _require_closed(self) -> ClosedChainSystem:
        """The closed-chain system, or :class:`~daejnea.core.errors.ParameterError` for an open chain."""
        if self.system is None:
            raise ParameterError("this plant is an open chain: no loop closure")
        return self.system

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
        return ddq, Fb

    def accelerations(self, q, dq, theta, dtheta, tau):
        """``(q'', theta'')`` at a state under motor torque ``tau`` (eq. 26, with the plant's
        :class:`Dissipation`; with the stick-slip model, a motor at rest feels no dry friction here: the
        integrator resolves it, :meth:`friction_step`); rigid: ``theta'' = q''``. Compiled (plant.hpp)."""
        nv = self.nv
        if self.rigid:
            dx = self.derivative(np.concatenate([q, dq]), tau)
            return dx[nv:], dx[nv:]
        dx = self.derivative(np.concatenate([q, dq, theta, dtheta]), tau)
        return dx[nv:2 * nv], dx[3 * nv:]

    def object_wrenches(self, q, dq, ddq, F_b) -> np.ndarray:
        """``[F_a; F_b]`` (12,): wrenches the hands apply ON the object, base axes, at each hand's origin.

        ``F_a`` follows from the object's Newton-Euler equation (eq. 48) with the
        object's acceleration implied by ``(q, q', q'')``:
        ``F_a + F_b(at a) = Y a_obj + v_obj x* Y v_obj - (gravity wrench)``.
        """
        system = self._require_closed()
        m, d = self.model, self.data
        f_obj, f_tgt = self._assembled.object_id, self._assembled.target_id
        pin.forwardKinematics(m, d, q, dq, ddq)
        oMo = pin.updateFramePlacement(m, d, f_obj)
        oMa = pin.updateFramePlacement(m, d, system.frame_ids[0])
        oMt = pin.updateFramePlacement(m, d, f_tgt)
        v = pin.getFrameVelocity(m, d, f_obj, _LOCAL)
        a = pin.getFrameAcceleration(m, d, f_obj, _LOCAL)  # spatial acceleration, object axes
        Y = system.payload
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
        return self._require_closed().object_pose(q)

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
        assert self.K is not None  # an elastic plant has its stiffness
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
            v = self.dissipation.vectors(self.nv)
            rate = v.spring_damping + v.viscous  # the stick-slip step is implicit: its dry friction adds none
            if not self.dissipation.stick_slip:  # the tanh's slope at rest
                rate = rate + v.static_friction / self.dissipation.coulomb_velocity
            w = max(w, float(np.max(rate / self.B)))
        return max(1, int(np.ceil(w * dt / SUBSTEP_OMEGA_H - 1e-9)))

    # ------------------------------------------------------------ simulation

    def derivative(self, x, tau, modes=None) -> np.ndarray:
        """Time derivative of the state vector ``x = [q, q', theta, theta']`` (rigid: ``[q, q']``), compiled. With
        the stick-slip model each motor is in the mode ``modes`` (nv,) gives it (:meth:`friction_modes`;
        default: sliding with the sign of its velocity, no dry friction at rest)."""
        dx = np.empty_like(x)
        m = None if modes is None else np.ascontiguousarray(modes, dtype=float)
        if not self._kernel.derivative(np.ascontiguousarray(x), np.ascontiguousarray(tau, dtype=float), dx, m):
            raise SingularConfiguration("the plant's dynamics are singular or not finite at this state")
        return dx

    def friction_modes(self, x, tau) -> np.ndarray:
        """The motors' modes (nv,) over an RK4 substep from ``x`` under ``tau`` with the stick-slip model (``1``,
        ``-1`` sliding, ``0`` free at rest, ``2`` held at rest by its stiction; plant.hpp ``friction_modes``);
        all 1 without stick-slip friction."""
        modes = np.empty(self.nv)
        self._kernel.friction_modes(np.ascontiguousarray(x, dtype=float), np.ascontiguousarray(tau, dtype=float),
                                    modes)
        return modes

    def friction_step(self, x0, x, h: float, tau, modes) -> None:
        """The stick-slip step of the dry friction (compiled: plant.hpp ``dry_friction``) on the state ``x``
        (in place) after an RK4 substep of ``h`` [s] from ``x0`` in the ``modes`` of :meth:`friction_modes`,
        ``tau`` the torque at its end; nothing without stick-slip friction."""
        self._kernel.dry_friction(np.ascontiguousarray(x0, dtype=float), x, float(h),
                                  np.ascontiguousarray(tau, dtype=float), np.ascontiguousarray(modes, dtype=float))

    def advance(self, x, tau, dt: float, substeps: int) -> bool:
        """Move the state ``x`` (in place) over one control period ``dt`` [s] with ``tau`` held (``substeps``
        RK4 steps, each followed by :meth:`friction_step`, compiled: plant.hpp). False if the state blew up
        (non-finite)."""
        return bool(self._kernel.period(x, np.ascontiguousarray(tau, dtype=float), dt, substeps))

    def set_push(self, q, wrench=None) -> None:
        """Apply the external wrench ``wrench`` (6,) ``[force; moment about the object's origin]`` (base axes)
        [N, N m] to the held object from now on (None or zeros: none), its generalized force on the links
        ``J_obj(q)^T wrench`` taken at ``q`` and held (the loop sets it once per control period,
        :class:`~daejnea.sim.loop.Push`). The logged hand wrenches ``F`` are then the hands' share only."""
        self._require_closed()
        if wrench is None or not np.any(wrench):
            self._kernel.clear_push()
            return
        W = check_array("push wrench", wrench, (6,))
        q = check_array("q", q, (self.nv,))
        # J_obj(q)^T W (the object frame's Jacobian, base axes at its origin), compiled: the compiled loop's
        if not self._kernel.push_at(np.ascontiguousarray(q), np.ascontiguousarray(W)):
            raise SingularConfiguration(f"push: its generalized force is not finite at q = {q}")

    def object_state(self, q, dq, theta, dtheta, tau) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(F, object_pose, object_V)`` at a state under the motor torque ``tau``: the hand wrenches
        ON the object (12,) this plant's dynamics give there, the object's pose (4, 4) and velocity
        ``[p_o'; omega]`` (6,), base axes (closed chain; e.g. to read another engine's state)."""
        self._require_closed()
        x = np.concatenate([q, dq]) if self.rigid else np.concatenate([q, dq, theta, dtheta])
        s = self.sample(np.asarray(x, float), np.asarray(tau, float), False)
        return s["F"], s["pose"], s["V"]

    def sample(self, x, tau, with_d3q: bool) -> dict:
        """What the loop logs at a sample of the state ``x`` under ``tau``: ``ddq``, ``d3q`` (or None) and, closed
        chain, ``F``, the object's ``pose`` and ``V``, the closure errors ``e``, ``de`` (compiled but d3q)."""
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

    def simulate(self, q0, dq0=None, theta0=None, dtheta0=None, **options) -> SimulationResult:
        """Integrate from ``(q0, dq0, theta0, dtheta0)``: :func:`daejnea.sim.loop.simulate` on this plant
        (the options and the result are described there)."""
        return simulate(self, q0, dq0, theta0, dtheta0, **options)
