"""A tracking controller for elastic dual arms whose model is not exact (``--controller robust``).

Feedback linearization (:class:`~daejnea.control.fl.FeedbackLinearization`, eqs 56-58) reconstructs
``q''`` and ``q'''`` from ``K (theta - q)`` through the model, and feeds them back with the large
gains of a fourth-order loop: a stiffness error times the springs' static deflection becomes an
acceleration bias, divided by the small inertia of light links (see ``docs/robustness.md``). This
controller keeps the DA-EJNEA where it is exact, as the feedforward, and closes the loop on what the
encoders measure:

    tau = tau_d(t_k + T/2) + f_hat + r - G x,
    x = [N^T e_q, N^T e_q', e_theta, e_theta', integral of N^T e_q, integral of e_f]

* ``f_hat``: the model's drive friction along the plan (:mod:`daejnea.control.friction`), smooth through
  zero velocity, its average over the held period (``tau`` gains ``+ f_hat``);
* ``tau_d``, ``q_d``, ``theta_d``: the DA-EJNEA plan of the task computed with the controller's own
  model (eqs 52-55), ``tau_d`` taken at mid-period (the average of the held period to O(T^2));
* ``e_q = q_d - q``, ``e_theta = theta_d - theta`` and their rates: encoders on both sides of each
  spring (velocities measured or differenced);
* ``e_f = C K (e_theta - e_q)``: the internal wrench's error against the plan (6: coordinates in a basis
  of the grasp matrix's null space), measured from the joint deflections through the hands' Jacobians and
  the controller's model (:mod:`~daejnea.control.internal_force`); the LQR weighs it (``force_weight``) and
  its integral (``force_integral``), so that the hands keep the plan's squeeze while the object tracks;
* with wrist force/torque sensors (``wrench_sensor``, the run's ``[sensing] wrist_sensor``),
  ``e_f = U_k^T (F_d - F)`` instead: the hands' measured wrenches ``F`` against the plan's ``F_d``, in the
  bases ``U_k`` of the internal wrenches along the plan (:func:`~daejnea.control.internal_force.internal_bases`),
  free of the model's bias (a wrong ``K`` reads a wrong deflection). It feeds the integral, and with
  ``sensed_state`` the state too: the motor error is corrected along the motor errors that shift the internal
  wrench alone,
  ``e_theta <- e_theta + K^-1 J^T U b``, ``b`` the sensors' ``e_f`` less the deflections' ``C K (e_theta - e_q)``
  (the model's bias) low-passed at ``SENSED_BIAS_RATE`` from its first sample's value (``C K K^-1 J^T U = I``,
  and ``N^T J^T U = 0``: an internal wrench does no work on the closure's motions), so that the state's
  internal wrench is the sensors' and the rest of it the encoders' (``WRIST_SENSED``: the setting for it);
* ``r``: optionally (``disturbance_observer`` [rad/s]) a momentum observer's estimate of the torque the motors'
  model misses, friction and stiction above all (:class:`~daejnea.control.friction.MotorDisturbanceObserver`),
  added to the command;
* optionally (``bumpless``) a bumpless start: at the first sample the integral of ``N^T e_q`` is preloaded
  so that the first command is the torque the drives were holding (``held_torque``), in the least-squares
  sense of the closure's tangent space (``docs/robustness.md``);
* ``N``: an orthonormal basis of the closure's tangent space (the motions that keep both hands on
  one rigid object), so that the link errors and their integral live where the chain can move;
* ``G``: the discrete-time LQR gain (zero-order hold at the control period ``T``) of the closed
  chain's linearization at the plan's start: link side ``N^T M_o N y'' = N^T K (e_theta - N y)``
  (``M_o`` the arms' inertia with the object carried by hand a), motor side
  ``B e_theta'' = -du - K (e_theta - N y)``. Its weights set the link bandwidth ``bandwidth``
  [rad/s] on the low-frequency inertia ``N^T (M_o + B) N``, the integral action at
  ``integral`` [rad/s], and a light damping of every motor mode (``motor_weight``), whatever the
  joint's ``sqrt(K/B)``: no pole is forced where the physics does not put it.

The integral term removes the static bias of a wrong K, B or payload; the LQR keeps its stability
margins under such errors, where the fourth-order pole placement of feedback linearization does not.
The controller needs only encoders and its own commands. The gains are constant (the linearization at
the plan's start), which suits motions of the size of a grasp's workspace.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from daejnea.config.schema import describe, param
from daejnea.control.checks import closed_chain, control_period
from daejnea.control.friction import FRICTION_VELOCITY, MotorDisturbanceObserver, period_average, planned_friction
from daejnea.core.errors import ParameterError, ShapeError, SingularConfiguration

if TYPE_CHECKING:
    from daejnea.system import ClosedChainSystem

__all__ = ["WRIST_SENSED", "WRIST_SENSED_FRICTION", "RobustGains", "RobustTracking", "error_dynamics", "lqr_gain",
           "sensed_gains", "state_blocks"]

#: The internal-force regulation of :class:`RobustGains` that ``docs/passivity.md`` measures: the weight [1/N^2]
#: of its errors and the rate [rad/s] of its integral action. It is opt-in on the deflections (the gains' defaults
#: are 0, the controller without the loop): under model error their measurement is biased and it costs tracking.
#: On wrist sensors the defaults are ``WRIST_SENSED``'s (:func:`~daejnea.control.robust.sensed_gains`).
FORCE_WEIGHT = 30.0
FORCE_INTEGRAL = 40.0
#: The bandwidth [rad/s] of the motor-side disturbance observer that ``docs/friction.md`` measures (opt-in: the
#: gains' default is 0, no observer).
DISTURBANCE_OBSERVER = 200.0


@dataclass(frozen=True)
class RobustGains:
    """Weights of the robust controller's LQR design.

    bandwidth [rad/s]: link-side tracking bandwidth on the closure's low-frequency inertia;
    integral [rad/s]: rate of the integral action on the link errors; motor_weight: weight of the
    motor-side errors relative to the springs' energy (damps the motor modes, e.g. the internal-force
    directions the link errors cannot see); velocity_weight: weight of the link velocity errors;
    force_weight [1/N^2]: weight of the internal wrench's errors against the springs' torques (0, the
    default: the internal force is not regulated; ``FORCE_WEIGHT`` regulates it); force_integral
    [rad/s]: rate of the integral action on them (0, the default: none; ``FORCE_INTEGRAL``);
    disturbance_observer [rad/s]: the bandwidth of a motor-side momentum observer whose estimate of the
    torque the motors' model misses (friction, stiction) is added to the command
    (:class:`~daejnea.control.friction.MotorDisturbanceObserver`; None, the default: ``DISTURBANCE_OBSERVER``
    when the controller's model has drive friction (viscous, Coulomb or static; the robot file's), none
    otherwise; 0: none);
    bumpless: at the first sample, the link-error integral is preloaded so that the first command equals the
    torque the drives were holding (the controller's ``held_torque``; least squares in the closure's tangent
    space, ``w = pinv(H_w) (ff_0 - H e_0 - H_f z_f - tau_held)``): a robot holding the object takes over without
    a step (False, the default: the integral starts at 0);
    sensed_state: on wrist sensors (``wrench_sensor``), the state's motor error is corrected along ``K^-1 J^T U`` so
    that its internal wrench is the sensors' (see the module doc; False, the default: the sensors feed the
    internal-force integral alone).
    """

    bandwidth: float = param(20.0, kind="number", unit="rad/s", minimum="> 0",
                             help="link-side tracking bandwidth")
    integral: float = param(10.0, kind="number", unit="rad/s", minimum="> 0",
                            help="integral action on the link errors")
    motor_weight: float = param(1.0, kind="number", minimum="> 0", help="weight of the motor-side errors")
    velocity_weight: float = param(1.0, kind="number", minimum="> 0",
                                   help="weight of the link velocity errors")
    force_weight: float = param(0.0, kind="number", minimum=">= 0",
                                help="weight of the internal-force errors [1/N^2] (0: not regulated)")
    force_integral: float = param(0.0, kind="number", unit="rad/s", minimum=">= 0",
                                  help="integral action on the internal-force errors (0: none)")
    disturbance_observer: float | None = param(None, kind="number", unit="rad/s", minimum=">= 0",
                                               help="bandwidth of the motor-side disturbance observer that cancels "
                                                    "the friction the model misses (default: 200 rad/s when the "
                                                    "model has drive friction, none otherwise; 0: none)")
    bumpless: bool = param(False, kind="boolean",
                           help="preload the link-error integral at the first sample so that the first command "
                                "equals the torque the drives were holding")
    sensed_state: bool = param(False, kind="boolean",
                               help="on wrist sensors, correct the state's motor error so that its internal wrench "
                                    "is the sensors' (not only the integral's)")

    def __post_init__(self):
        optional = ("force_weight", "force_integral", "disturbance_observer")
        for name in ("bandwidth", "integral", "motor_weight", "velocity_weight", *optional):
            v = getattr(self, name)
            if v is None and name == "disturbance_observer":  # chosen from the model's friction
                continue
            positive = name not in optional
            if (isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v)
                    or (v <= 0 if positive else v < 0)):
                kind = "positive" if positive else "non-negative"
                raise ParameterError(f"robust controller: {name} must be a {kind} number, got {v!r}")
            object.__setattr__(self, name, float(v))
        for name in ("bumpless", "sensed_state"):
            if not isinstance(getattr(self, name), bool):
                raise ParameterError(f"robust controller: {name} must be true or false, got {getattr(self, name)!r}")

    def describe(self) -> dict:
        return describe(self)


#: The rate [rad/s] of the low-pass on the sensors' internal wrench less the deflections' (the model's bias) that
#: corrects the state's motor error on wrist sensors (``RobustGains.sensed_state``): it passes the bias (a wrong K
#: or load, slow, and at the first sample whole) and stops the sample-rate oscillation that the sensors'
#: instantaneous wrench feeds back through the light links' fast modes (a G1's wrists diverge without it and at
#: 2000 rad/s, at a 1 ms period).
SENSED_BIAS_RATE = 300.0


#: ``robust`` on wrist force/torque sensors (``[sensing] wrist_sensor``), the setting ``docs/passivity.md`` measures on
#: every robot of its study (one rule, not per robot): the link bandwidth 40 rad/s and its integral 20 rad/s (under
#: model error the feedforward's error is what the feedback leaves, about ``(omega / bandwidth)^2`` of it at a task's
#: frequency ``omega``), the weight 30 [1/N^2] on the internal wrench's error and its integral at 120 rad/s (the
#: sensors' wrench, free of the model's bias, in the integral; ``sensed_state`` off: on the MuJoCo contact plant the
#: state's correction by the contact forces drops the PR2's and TALOS's objects).
WRIST_SENSED = RobustGains(bandwidth=40.0, integral=20.0, force_weight=30.0, force_integral=120.0)
#: ``WRIST_SENSED`` for a model with drive friction (whose motor-side observer is on by default): the weight on the
#: internal wrench's error itself 1 [1/N^2], the integral alone holding the squeeze (``docs/friction.md``: the
#: sensors' wrench jolts as the motors stick and slip at their reversals, and a large weight feeds it back).
WRIST_SENSED_FRICTION = RobustGains(bandwidth=40.0, integral=20.0, force_weight=1.0, force_integral=120.0)


def sensed_gains(gains: RobustGains, system: ClosedChainSystem) -> RobustGains:
    """The gains ``robust`` runs with on wrist force/torque sensors: ``gains`` as given, unless they are the
    defaults (``RobustGains()``, which do not regulate the internal force and would leave the sensors unread):
    then ``WRIST_SENSED``, or ``WRIST_SENSED_FRICTION`` when the controller's model ``system`` has drive
    friction."""
    if gains != RobustGains():
        return gains
    return WRIST_SENSED_FRICTION if system.losses.has_friction else WRIST_SENSED


def lqr_gain(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray, dt: float) -> np.ndarray:
    """The discrete-time LQR gain ``G`` (``u_k = -G x_k``) of ``x' = A x + B u`` under a zero-order
    hold of period ``dt`` [s], for the cost ``sum x^T Q x + u^T R u``."""
    from scipy.linalg import expm, solve_discrete_are

    nx, nu = B.shape
    E = expm(np.block([[A, B], [np.zeros((nu, nx + nu))]]) * dt)
    Ad, Bd = E[:nx, :nx], E[:nx, nx:]
    try:
        P = solve_discrete_are(Ad, Bd, Q, R)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise SingularConfiguration(f"robust controller: the LQR design has no stabilizing solution ({exc})") \
            from None
    G = np.linalg.solve(R + Bd.T @ P @ Bd, Bd.T @ P @ Ad)
    radius = float(np.abs(np.linalg.eigvals(Ad - Bd @ G)).max())
    if not radius < 1.0:
        raise SingularConfiguration(f"robust controller: the LQR design is not stable (spectral radius {radius:.6g})")
    return G


class RobustTracking:
    """The robust controller (see the module doc): DA-EJNEA feedforward, LQR feedback on the encoders,
    integral action in the closure's tangent space.

    system: the controller's model, its :class:`~daejnea.system.ClosedChainSystem`
    (:meth:`daejnea.robots.DualArm.closed_chain`, possibly off the plant's);
    plan: the :class:`~daejnea.planning.planner.Plan` of the task computed with that model (its ``q``,
    ``theta`` and ``tau`` are the feedforward); dt: the control period [s] (the plan's step);
    gains: :class:`RobustGains`; ``friction_velocity`` [rad/s]: the model's drive friction is compensated
    along the plan, its sign smoothed over this velocity (:mod:`daejnea.control.friction`; None: not
    compensated); ``wrench_sensor``: the internal-force loop's integral reads the hands' wrist force/torque
    sensors (the ``F`` argument of the call; :attr:`wants_wrenches` asks the loop for it) instead of the
    deflections (needs ``force_weight`` and ``force_integral`` > 0); ``held_torque`` (nv,) [N m]: the motor
    torque the drives hold before the first call (the robot's last command), which ``gains.bumpless`` makes
    the first command (needed with it, else ignored). Call with the measurements at a plan
    sample time; returns the motor torque (nv,) [N m] to hold until the next sample.
    """

    def __init__(self, system: ClosedChainSystem, plan, dt: float, gains: RobustGains | None = None, *,
                 friction_velocity: float | None = FRICTION_VELOCITY, wrench_sensor: bool = False,
                 held_torque=None):
        from scipy.linalg import null_space

        from daejnea.planning.planner import PlanSamples  # here: a scenario reads RobustGains without the dynamics

        self.gains = gains = RobustGains() if gains is None else gains
        if wrench_sensor and not (gains.force_weight > 0.0 and gains.force_integral > 0.0):
            raise ParameterError("robust controller: the wrist force sensors feed the internal-force loop; set "
                                 "force_weight and force_integral > 0 (e.g. 30 and 40)")
        if gains.bumpless and held_torque is None:
            raise ParameterError("robust controller: bumpless needs the torque the drives hold at the start "
                                 "(held_torque, nv values [N m])")
        #: The controller's :class:`~daejnea.system.ClosedChainSystem`.
        self.system = system = closed_chain(system, "robust controller", elastic=True)
        nv = system.nv
        self._dt = control_period(plan, dt, "robust controller")
        self._samples = PlanSamples(plan, "robust controller")
        q_d, theta_d = np.asarray(plan.q, float), np.asarray(plan.theta, float)  # (T, levels, nv)
        tau = np.asarray(plan.tau, float)
        self._ff = period_average(tau)  # mid-period feedforward
        f_hat = None if friction_velocity is None else planned_friction(system.losses, plan, friction_velocity)
        #: The model's friction fed forward over each held period (T, nv) [N m] (None: not compensated).
        self._friction = None if f_hat is None else period_average(f_hat)
        if self._friction is not None:  # the model's friction on the motor side, along the plan
            self._ff = self._ff + self._friction
        #: The motor-side disturbance observer (None without one).
        bandwidth = gains.disturbance_observer
        if bandwidth is None:  # on against the drive friction of the model, off without it
            bandwidth = DISTURBANCE_OBSERVER if system.losses.has_friction else 0.0
        self.observer = None if bandwidth == 0.0 else MotorDisturbanceObserver(system, bandwidth, self._dt)
        K, B = system.K, system.B
        assert K is not None and B is not None  # an elastic chain (closed_chain above): the checker cannot see it
        q0 = q_d[0, 0]
        Mo = system.carried_inertia(q0)  # M + J_o^T Y J_o: the object carried by hand a
        Jc = system.closure_jacobian(q0)
        N = null_space(Jc)
        if N.shape[1] == 0:
            raise SingularConfiguration("robust controller: the closed chain cannot move (the closure's tangent "
                                        "space is empty at the plan's start)")
        r = N.shape[1]
        Mr = N.T @ Mo @ N
        Mlow = Mr + N.T @ (B[:, None] * N)  # the inertia below the spring modes
        A, Bu = error_dynamics(Mr, N, K, B)
        iy, idy, ith, idth, iz = state_blocks(r, nv)
        regulated = gains.force_weight > 0.0
        if regulated:  # the internal wrench's error e_f = C K (e_theta - N y), and its integral
            from daejnea.control.internal_force import internal_force_map

            CK = internal_force_map(system, q0).C * K
            if gains.force_integral > 0.0:
                A, Bu = _with_force_integral(A, Bu, CK, N, ith, iy)
        nx = A.shape[0]
        izf = slice(nx - 6, nx) if regulated and gains.force_integral > 0.0 else slice(nx, nx)
        Q = np.zeros((nx, nx))
        w = gains.bandwidth
        Q[iy, iy] = w**4 * Mlow @ Mlow
        Q[idy, idy] = gains.velocity_weight * w**2 * Mlow @ Mlow
        Q[iz, iz] = gains.integral**2 * w**4 * Mlow @ Mlow
        Q[ith, ith] = gains.motor_weight * np.diag(K**2)
        Q[idth, idth] = gains.motor_weight * np.diag(K * B)
        if regulated:
            out = np.zeros((6, nx))  # e_f as a function of the state
            out[:, ith], out[:, iy] = CK, -CK @ N
            Q += gains.force_weight * out.T @ out
            Q[izf, izf] = gains.force_weight * gains.force_integral**2 * np.eye(izf.stop - izf.start)
        self.G = G = lqr_gain(A, Bu, Q, np.eye(nv), dt)
        # the gain on the joint-space errors: x = [N^T e_q, N^T e_q', e_theta, e_theta', N^T w], w the
        # integral of e_q, so G x = H [e_q, e_q', e_theta, e_theta'] + H_w w
        self._H = np.hstack([G[:, iy] @ N.T, G[:, idy] @ N.T, G[:, ith], G[:, idth]])
        self._Hw = G[:, iz] @ N.T
        #: The internal wrench's error map ``C K`` (6, nv) (None when not regulated) and its gains: on the
        #: error (through the state, folded into ``_H``) and on its integral.
        self._CK = CK if izf.stop > izf.start else None
        self._Hf = G[:, izf]
        self._zf = np.zeros(izf.stop - izf.start)
        #: Whether the internal wrench's integral reads the hands' wrist force/torque sensors (the loop passes
        #: their wrenches ``F`` to the call) instead of the joint deflections through the model.
        self.wants_wrenches = bool(wrench_sensor) and self._CK is not None
        self._KiJtU: np.ndarray | None = None
        if self.wants_wrenches:  # the planned hand wrenches ON the object (T, 12), base axes, and the bases U
            from daejnea.control.internal_force import internal_bases, internal_force_map

            self._Fd = np.asarray(plan.F, float)[:, 0]
            fmap = internal_force_map(system, q0)
            # null(G) along the plan, in the coordinates of the start's (those of C): the object turns
            self._U = internal_bases(system.grasp, plan.object_pose, fmap.U)
            #: The motor errors that shift the internal wrench alone, ``K^-1 J^T U`` (nv, 6) (``C K K^-1 J^T U = I``):
            #: along them the state's motor error is corrected so that it reads the sensors' internal wrench (None:
            #: not corrected, ``gains.sensed_state`` off).
            self._KiJtU = fmap.JtU / K[:, None] if gains.sensed_state else None
        #: The sensors' internal wrench less the deflections' (6,), low-passed at SENSED_BIAS_RATE from its first
        #: sample's value (None before the first sample): the model's bias that the state's motor error is
        #: corrected by.
        self._bias: np.ndarray | None = None
        self._bias_gain = 1.0 - math.exp(-SENSED_BIAS_RATE * self._dt)
        self._desired = np.concatenate([q_d[:, 0], q_d[:, 1], theta_d[:, 0], theta_d[:, 1]], axis=1)
        #: The bumpless start (``gains.bumpless``): ``pinv(H_w)`` (nv, nv) and the torque held before the first
        #: call (nv,) [N m] (both None without it).
        self._Hw_pinv = self._held = None
        if gains.bumpless:
            held = np.asarray(held_torque, float)
            if held.shape != (nv,) or not np.isfinite(held).all():
                raise ShapeError(f"robust controller: held_torque must be {nv} finite values [N m], got shape "
                                 f"{held.shape}")
            self._Hw_pinv, self._held = np.linalg.pinv(self._Hw), held
        self._w = np.zeros(nv)
        self._last = -1

    def __call__(self, t, q, dq, theta, dtheta, F=None) -> np.ndarray:
        """The motor torque (nv,) [N m] from the encoders at the plan sample time ``t`` [s]; ``F`` (12,) the
        hands' wrenches ON the object (base axes, at each hand's origin) [N, N m] as the wrist sensors
        measure them, when :attr:`wants_wrenches`."""
        k = self._samples.index(t)
        nv = self._w.size
        measured = np.concatenate((q, dq, theta, dtheta)).astype(float, copy=False)
        if measured.shape != (4 * nv,) or not np.isfinite(measured).all():
            raise ShapeError(f"robust controller: the measurements must be {nv} finite values each")
        if self.wants_wrenches:
            F = np.asarray(F if F is not None else np.nan, float)
            if F.shape != (12,) or not np.isfinite(F).all():
                raise ShapeError("robust controller: the wrist force sensors must give the hands' 12 finite wrench "
                                 "components (a loop that passes them: the own plant's)")
        e = self._desired[k] - measured  # e_q, e_q', e_theta, e_theta'
        e_f = None
        if self.wants_wrenches:  # e_f from the sensors, U_k^T (F_d - F)
            e_f = self._U[k].T @ (self._Fd[k] - F)
        if e_f is not None and self._KiJtU is not None:
            # sensed_state: the motor error corrected along K^-1 J^T U so that the deflections' C K (e_theta - e_q)
            # reads it too: the state's internal wrench is the sensors', free of the model's bias
            assert self._CK is not None
            if k != self._last:
                d = e_f - self._CK @ (e[2 * nv:3 * nv] - e[:nv])
                self._bias = d if self._bias is None else self._bias + self._bias_gain * (d - self._bias)
            assert self._bias is not None
            e[2 * nv:3 * nv] += self._KiJtU @ self._bias
        new = k != self._last
        first = self._last < 0
        if new:  # the integrals of the link error and of the internal wrench's, once per sample
            self._w += self._dt * e[:nv]
            if self._CK is not None:
                # e_f: the internal wrench's error against the plan, from the sensors or the deflections
                if e_f is None:
                    e_f = self._CK @ (e[2 * nv:3 * nv] - e[:nv])
                self._zf += self._dt * e_f
            self._last = k
        if new and first and self._Hw_pinv is not None:
            # bumpless: the integral that makes the first command the torque held, in the least-squares sense
            # (H_w = G_z N^T has the rank of the closure's tangent space): H_w w = ff - H e - H_f z_f - tau_held
            rest = self._ff[k] - self._H @ e
            if self._CK is not None:
                rest = rest - self._Hf @ self._zf
            self._w = self._Hw_pinv @ (rest - self._held)
        u = self._ff[k] - self._H @ e - self._Hw @ self._w
        if self._CK is not None:
            u = u - self._Hf @ self._zf
        if self.observer is None:
            return u
        if new:
            self.observer.update(q, dq, theta, dtheta)
        u = u + self.observer.r
        self.applied(u)
        return u

    def applied(self, tau) -> None:
        """The torque (nv,) [N m] applied over the period of the last call, when it differs from the one
        returned (a torque limit clipped it): the disturbance observer's input."""
        if self.observer is not None:
            k = self._last
            self.observer.held(tau if self._friction is None else np.asarray(tau, float) - self._friction[k])

    def compiled(self):
        """The law as the compiled closed loop runs it (``daejnea._kernels.RobustLaw``, loop.hpp; its arrays
        copied, its integrals, its disturbance observer's state and its bumpless start from where this controller
        is now; with the wrist sensors, the loop passes it the hands' wrenches)."""
        from daejnea import _kernels as kn

        c = np.ascontiguousarray
        law = kn.RobustLaw(c(self._ff, float), c(self._desired, float), c(self._H, float), c(self._Hw, float),
                           None if self._CK is None else c(self._CK, float), c(self._Hf, float), c(self._w, float),
                           c(self._zf, float), int(self._last), float(self._dt))
        obs = self.observer
        if obs is not None:
            last = obs._last
            law.set_observer(obs.bandwidth, c(obs._B, float), c(obs._K, float), c(obs._D, float),
                             None if self._friction is None else c(self._friction, float),
                             None if obs._p0 is None else c(obs._p0, float), c(obs._sum, float), c(obs.r, float),
                             None if last is None else c(last[0], float), None if last is None else c(last[1], float))
        if self._Hw_pinv is not None and self._held is not None:
            law.set_bumpless(c(self._Hw_pinv, float), c(self._held, float))
        if self.wants_wrenches:
            law.set_wrenches(c(self._Fd, float), c(self._U, float),
                             None if self._KiJtU is None else c(self._KiJtU, float), float(self._bias_gain),
                              None if self._bias is None else c(self._bias, float))
        return law


def state_blocks(r: int, nv: int) -> tuple[slice, ...]:
    """The slices of the tracking-error state ``x`` of :func:`error_dynamics` (``r`` the closed chain's
    degrees of freedom, ``nv`` the joints): ``y`` (r), ``y'`` (r), ``e_theta`` (nv), ``e_theta'`` (nv)
    and the integral of ``y`` (r)."""
    return (slice(0, r), slice(r, 2 * r), slice(2 * r, 2 * r + nv), slice(2 * r + nv, 2 * r + 2 * nv),
            slice(2 * r + 2 * nv, 3 * r + 2 * nv))


def error_dynamics(Mr, N, K, B) -> tuple[np.ndarray, np.ndarray]:
    """``(A, B_u)`` of the linearized tracking errors ``x' = A x + B_u du`` (``du`` [N m] the torque added
    to the feedforward; ``x`` as :func:`state_blocks` lays it out), for the reduced link inertia ``Mr``
    (r, r), the closure's null-space basis ``N`` (nv, r) and the joints' stiffness ``K`` [N m/rad] and
    motor inertia ``B`` [kg m^2] (nv,)."""
    r, nv = N.shape[1], N.shape[0]
    iy, idy, ith, idth, iz = state_blocks(r, nv)
    nx = 3 * r + 2 * nv
    A, Bu = np.zeros((nx, nx)), np.zeros((nx, nv))
    KN = K[:, None] * N
    Mri_NtK = np.linalg.solve(Mr, N.T * K)  # Mr^-1 N^T K
    A[iy, idy] = np.eye(r)
    A[idy, ith] = Mri_NtK
    A[idy, iy] = -Mri_NtK @ N
    A[ith, idth] = np.eye(nv)
    A[idth, ith] = -np.diag(K / B)
    A[idth, iy] = KN / B[:, None]
    A[iz, iy] = np.eye(r)
    Bu[idth] = -np.diag(1.0 / B)  # B e_theta'' = -du - K (e_theta - N y)
    return A, Bu


def _with_force_integral(A, Bu, CK, N, ith, iy) -> tuple[np.ndarray, np.ndarray]:
    """The error dynamics extended with the integral of the internal wrench's error
    ``z_f' = C K (e_theta - N y)`` (6 states, last)."""
    nx = A.shape[0]
    Ae = np.zeros((nx + 6, nx + 6))
    Ae[:nx, :nx] = A
    Ae[nx:, ith], Ae[nx:, iy] = CK, -CK @ N
    return Ae, np.vstack([Bu, np.zeros((6, Bu.shape[1]))])
