"""A passivity-based impedance controller for elastic dual arms on the closed chain
(``--controller passivity``), after Ott and Albu-Schaeffer's controllers of flexible-joint arms, with the
object-level impedance and the internal-force loop of cooperative impedance control.

The feedback acts on the motor side only, on ``theta`` and its rate, where the actuators are collocated
with their sensors:

    tau = tau_d(t_k + T/2) + tau_c + K_theta (theta_d + K^-1 tau_c - theta) + D_theta (theta_d' - theta')

* ``tau_d``, ``q_d``, ``theta_d``: the DA-EJNEA plan of the task computed with the controller's own model
  (eqs 52-55): the link-side compensation the elastic model allows (the springs' deflection and the
  motors' inertia along the plan), ``tau_d`` at mid-period;
* ``K_theta``: the motor stiffness that gives the commanded impedance of the object at the link side. At
  rest the motor's virtual spring ``K_theta`` and the joint spring ``K`` act in series, so
  ``K_theta = (S^-1 - K^-1)^-1`` for the link-side stiffness ``S = N K_y N^T + N_n s_n N_n^T``: in the
  closure's tangent space (basis ``N``), ``K_y = A^T K_x A + k_0 (I - A^+ A)`` with ``A = J_o N`` the
  object's twist per tangent velocity and ``K_x`` the object's stiffness (translation and rotation, in
  the object's frame), ``k_0`` the stiffness of the arms' self-motion; in the closure's normal directions
  ``N_n`` (where the springs carry the internal wrench) ``s_n`` half the springs' stiffness. Gravity's
  own stiffness on the closure (the Hessian of the potential energy along the tangent space, the
  springs' load held: :func:`gravity_stiffness`) is taken off ``K_y`` so that the object shows the
  commanded stiffness (where gravity alone is stiffer, a floor of a tenth of ``K_y``'s least stiffness
  is kept, and logged). ``S`` must be softer than the springs (the link side cannot be stiffer than its
  joints);
* the default ``K_x`` (``stiffness`` and ``rotational_stiffness`` not given): the springs' own stiffness
  at the object along each of its axes, the motors held, ``1 / diag(R^T A (N^T K N)^-1 A^T R)`` (``R`` the
  object's orientation), scaled by the one factor that makes the largest eigenvalue of
  ``K^-1/2 N S_y N^T K^-1/2`` (the tangent space's link-side stiffness against the springs) equal to
  ``spring_share`` (0.75). The object is then about as stiff as the springs let it be along every axis,
  not only along the one where they are softest: the motors' virtual springs ``K_theta`` reach about
  ``spring_share / (1 - spring_share)`` times ``K`` and hold the motors against the feedforward's errors
  (its model's motor inertia and gravity), and
  the share left keeps ``S`` softer than the springs under a model error of ``K``. The values are those
  of the controller's model (its ``K``, at the plan's start) and logged;
* ``D_theta``: damping of the object's impedance at the ratio ``damping_ratio`` on the low-frequency
  inertia ``N^T (M_o + B) N`` (modal damping of ``K_y``), and of the normal modes at the same ratio;
* ``tau_c``: the slow corrections, both measured without force sensors: an integral of the link-side
  tracking error in the tangent space (``integral`` [rad/s], through ``K_y``) and the internal-force loop,
  an integral of the internal wrench's error against the plan measured from ``K (theta - q)``
  (``force_integral`` [rad/s], :mod:`~daejnea.control.internal_force`), applied as the elastic torques
  ``J^T U f`` that exert it. The reference shifts by ``K^-1 tau_c`` so that the springs, not the motors'
  virtual springs, carry them.

Passivity. With the desired motion at rest the integrals hold (they run while the plan moves), so
``tau_d + tau_c`` is a constant torque and the controller a spring ``K_theta`` and a damper ``D_theta`` on
the motors: the stored energy

    E = 1/2 q'^T M q' + 1/2 theta'^T B theta' + 1/2 (theta - q)^T K (theta - q) + U_g(q)
        + 1/2 (theta - theta_r)^T K_theta (theta - theta_r) - (tau_d + tau_c)^T theta

(``theta_r`` the shifted reference) obeys ``E' = -theta'^T D_theta theta' <= 0`` whatever the model's
error, since nothing in the argument uses the model. Held over a period ``T`` (zero-order hold) the
spring's torque lags; the energy still falls when ``D_theta - T K_theta / 2`` is positive definite, which
the design checks. The argument uses only that ``K_theta`` and ``D_theta`` are constant, symmetric and
positive definite, not their values: the default impedance (the springs' share, above), computed from the
model, leaves it as it was.

Torque feedback (``torque_feedback`` K_T, default 0: off). After Ott and Albu-Schaeffer, the elastic torques
measured as ``tau_e = K (theta - q)`` are fed back around the law above, ``u`` its feedback part:

    tau = tau_d + K_T (tau_e_d - tau_e) + (1 + K_T) u

so that the motors obey ``B_theta theta'' + tau_e = u_theta`` with the apparent inertia
``B_theta = B / (1 + K_T)`` and ``u_theta = (tau_d + K_T tau_e_d) / (1 + K_T) + u`` (same statics). Lighter
motors follow the links' modes, and the motor-side damping (designed on ``B_theta``) reaches them. The
storage is the one above with ``1/2 theta'^T B_theta theta'`` for the motors' kinetic energy and the
constant torque of ``u_theta``; the argument holds when the ``K`` of the measurement is the joints' own
(joint torque sensors, or an identified ``K``): with ``K`` off, the motors see a spring other than the
links' and the loop is not passive (measured: K 30% low, the energy rises by 5e-3 J at a step). With the
measurement's ``K_m`` and the joints' ``K`` the motors' equations divided by ``s = (1 + K_T) K / (K + K_T K_m)``
(per joint) give the storage back only if ``s K_theta`` is symmetric: for every error of ``K`` only with a
diagonal ``K_theta``, which cannot give the object an impedance in its own frame. So it stays off by
default.

Limit. Feedback on the motor side alone cannot damp the link modes of a heavy motor: the paper's motors
(``B = 3 kg m^2``) hardly move at the links' frequencies (80-95 rad/s), which keep a damping ratio of about
1e-3 under this controller, and ring after any jolt (the paper's plan starts with a step of acceleration).
Damping them needs the link side (the springs' deflection rate, or torque feedback), which is not passive
for a wrong ``K``: :class:`~daejnea.control.robust.RobustTracking` does it with its LQR. The default
impedance, as stiff as the springs allow along every axis, keeps what rings and what the feedforward's
model error lets through small (docs/passivity.md: the late error's 90th percentile 0.04-0.57 mm at +-10%
model spreads on four robots, 9.1 mm on the paper's robot with an isotropic 1000 N/m).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, replace

import numpy as np

from daejnea.config.schema import describe, param
from daejnea.control.checks import closed_chain, control_period
from daejnea.control.friction import period_average
from daejnea.core.errors import ParameterError, ShapeError, SingularConfiguration
from daejnea.core.geometry import skew

__all__ = ["PassivityGains", "PassivityControl", "gravity_stiffness"]

log = logging.getLogger(__name__)


def _read_vector(table, key):
    return tuple(table.vector(key, 3).tolist())


#: The plan's joint speed [rad/s] below which it is at rest (the integrals hold).
REST_SPEED = 1e-9
#: The default impedance: the share of the joint springs' stiffness it asks of the link side in the closure's
#: tangent space.
SPRING_SHARE = 0.75
#: The stiffness [N/m] and rotational stiffness [N m/rad] per axis when only the other one is given.
ONE_GIVEN = ((1000.0, 1000.0, 1000.0), (100.0, 100.0, 100.0))


@dataclass(frozen=True)
class PassivityGains:
    """The passivity controller's impedance and loops.

    stiffness (3,) [N/m] and rotational_stiffness (3,) [N m/rad]: the object's commanded stiffness along
    and about its own axes; both None (the default): the springs' own stiffness at the object along each
    axis, scaled to their share ``spring_share`` (see the module doc; the controller's ``gains`` hold the
    values); only one given: the other 1000 N/m or 100 N m/rad per axis; damping_ratio: of the object's
    impedance (and of the normal modes);
    null_stiffness [N m/rad]: of the arms' self-motion (the tangent directions that do not move the object);
    integral [rad/s]: rate of the integral action on the link-side tracking error (0: none);
    force_integral [rad/s]: rate of the internal-force loop (0: none);
    torque_feedback: the gain K_T of the elastic torques' feedback (0: none; see the module doc);
    spring_share (below 1): the share of the joint springs' stiffness that the default impedance asks of
    the link side.
    """

    stiffness: tuple[float, float, float] | None = param(None, unit="N/m", read=_read_vector,
                                                         help="the object's stiffness along its axes (default: "
                                                              "the springs' own, their share spring_share)")
    rotational_stiffness: tuple[float, float, float] | None = param(None, unit="N m/rad", read=_read_vector,
                                                                    help="the object's stiffness about its axes "
                                                                         "(default: as stiffness)")
    damping_ratio: float = param(1.0, kind="number", minimum="> 0", help="damping ratio of the impedance")
    null_stiffness: float = param(50.0, kind="number", unit="N m/rad", minimum="> 0",
                                  help="stiffness of the arms' self-motion")
    integral: float = param(3.0, kind="number", unit="rad/s", minimum=">= 0",
                            help="integral action on the link-side tracking error")
    force_integral: float = param(20.0, kind="number", unit="rad/s", minimum=">= 0",
                                  help="rate of the internal-force loop")
    torque_feedback: float = param(0.0, kind="number", minimum=">= 0",
                                   help="gain K_T of the elastic torques' feedback (the motors' apparent "
                                        "inertia B / (1 + K_T))")
    spring_share: float = param(SPRING_SHARE, kind="number", minimum="> 0",
                                help="the share of the joint springs' stiffness that the default impedance asks "
                                     "of the link side (below 1)")

    def __post_init__(self):
        if (self.stiffness is None) != (self.rotational_stiffness is None):  # one given: the other's former default
            if self.stiffness is None:
                object.__setattr__(self, "stiffness", ONE_GIVEN[0])
            else:
                object.__setattr__(self, "rotational_stiffness", ONE_GIVEN[1])
        for name in ("stiffness", "rotational_stiffness"):
            if getattr(self, name) is None:
                continue
            v = tuple(float(x) for x in getattr(self, name))
            if len(v) != 3 or not all(math.isfinite(x) and x > 0 for x in v):
                raise ParameterError(f"passivity controller: {name} must be 3 positive numbers, got "
                                     f"{getattr(self, name)!r}")
            object.__setattr__(self, name, v)
        for name in ("damping_ratio", "null_stiffness", "integral", "force_integral", "torque_feedback",
                     "spring_share"):
            v = getattr(self, name)
            positive = name in ("damping_ratio", "null_stiffness", "spring_share")
            if (isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v)
                    or (v <= 0 if positive else v < 0)):
                kind = "positive" if positive else "non-negative"
                raise ParameterError(f"passivity controller: {name} must be a {kind} number, got {v!r}")
            object.__setattr__(self, name, float(v))
        if not self.spring_share < 1.0:
            raise ParameterError(f"passivity controller: spring_share must be below 1 (the link side cannot be "
                                 f"stiffer than its joints), got {self.spring_share!r}")

    def describe(self) -> dict:
        return describe(self)


def _three_digits(v: np.ndarray) -> tuple[float, float, float]:
    x, y, z = (float(f"{a:.3g}") for a in v)
    return x, y, z


def _sym_sqrt(A: np.ndarray) -> np.ndarray:
    w, V = np.linalg.eigh(0.5 * (A + A.T))
    return (V * np.sqrt(np.clip(w, 0.0, None))) @ V.T


def _modal_damping(M: np.ndarray, Kmat: np.ndarray, ratio: float) -> np.ndarray:
    """``2 ratio M^1/2 (M^-1/2 K M^-1/2)^1/2 M^1/2``: every mode of ``M x'' + D x' + K x`` at ``ratio``."""
    Ms = _sym_sqrt(M)
    Msi = np.linalg.inv(Ms)
    return 2.0 * ratio * Ms @ _sym_sqrt(Msi @ Kmat @ Msi) @ Ms


class PassivityControl:
    """The passivity-based impedance controller (see the module doc).

    robot: the controller's model, its :class:`~daejnea.system.ClosedChainSystem`
    (``DualArm.closed_chain()``, possibly off the plant); plan: its
    :class:`~daejnea.planning.planner.Plan` of the task (the feedforward); dt: the control period [s] (the
    plan's step); gains: :class:`PassivityGains`. Call with the measurements at a plan sample time; returns
    the motor torque (nv,) [N m] to hold until the next sample. ``stiffness`` (``K_theta``) and ``damping``
    (``D_theta``) (nv, nv) are the motor-side gains; ``object_stiffness`` (6, 6) the commanded ``K_x``
    (base axes at the plan's start).
    """

    def __init__(self, robot, plan, dt: float, gains: PassivityGains | None = None):
        from scipy.linalg import null_space, orth

        from daejnea.control.internal_force import internal_force_map
        from daejnea.planning.planner import PlanSamples

        self.gains = gains = PassivityGains() if gains is None else gains
        self.system = system = closed_chain(robot, "passivity controller", elastic=True)
        nv = system.nv
        self._dt = control_period(plan, dt, "passivity controller")
        self._samples = PlanSamples(plan, "passivity controller")
        q_d, theta_d = np.asarray(plan.q, float), np.asarray(plan.theta, float)
        tau = np.asarray(plan.tau, float)
        self._ff = period_average(tau)  # mid-period feedforward
        self._qd, self._thd = q_d[:, :2], theta_d[:, :2]
        self._moving = np.abs(q_d[:, 1]).max(axis=1) > REST_SPEED
        K, B = np.asarray(system.K, float), np.asarray(system.B, float)
        self._Kinv = 1.0 / K
        self._K = K
        self._KT = kT = gains.torque_feedback
        self._tau_e = period_average(np.asarray(plan.tau_e, float)[:, 0])  # mid-period, like tau_d
        B = B / (1.0 + kT)  # the motors' apparent inertia under the torque feedback
        q0 = q_d[0, 0]
        Mo = system.carried_inertia(q0)
        Jc = system.closure_jacobian(q0)
        N, Nn = null_space(Jc), orth(Jc.T)
        if N.shape[1] == 0:
            raise SingularConfiguration("passivity controller: the closed chain cannot move at the plan's start")
        # the object's twist per tangent velocity: its origin carried by hand a
        J = system.hand_jacobians(q0)
        oMa = system.data.oMf[system.frame_ids[0]]
        oMc = system.object_pose(q0)
        Jo = J[:6].copy()
        Jo[:3] -= skew(oMc[:3, 3] - oMa.translation) @ J[3:6]
        A = Jo @ N
        R = oMc[:3, :3]
        r = N.shape[1]
        P_null = gains.null_stiffness * (np.eye(r) - np.linalg.pinv(A) @ A)
        # gravity's own stiffness on the closure (the Hessian of the potential energy along the tangent
        # space) adds to the springs' and the motors': the links are asked for the rest
        G = gravity_stiffness(system, q0, N, K * (theta_d[0, 0] - q0))
        Ks = 1.0 / np.sqrt(K)

        def object_stiffness(translation, rotation):
            Kx = np.zeros((6, 6))
            Kx[:3, :3] = R @ np.diag(translation) @ R.T
            Kx[3:, 3:] = R @ np.diag(rotation) @ R.T
            return Kx

        def link_side(translation, rotation):
            """(K_y, S_y, the gravity floor's directions): the tangent-space stiffness asked of the object
            and of the links."""
            Ky = A.T @ object_stiffness(translation, rotation) @ A + P_null
            w, V = np.linalg.eigh(0.5 * (Ky - G + (Ky - G).T))
            floor = 0.1 * np.linalg.eigvalsh(Ky).min()
            return Ky, (V * np.maximum(w, floor)) @ V.T, int(np.sum(w < floor))

        if gains.stiffness is None:
            # the default impedance: the springs' own stiffness at the object along each of its axes (the
            # motors held), ``1 / diag(R^T A (N^T K N)^-1 A^T R)``, scaled by a common factor as far as the
            # springs' share spring_share allows in the tangent space (the largest eigenvalue of
            # K^-1/2 N S_y N^T K^-1/2; bisection)
            Co = A @ np.linalg.solve(N.T @ (K[:, None] * N), A.T)
            shape_t = 1.0 / np.diag(R.T @ Co[:3, :3] @ R)
            shape_r = 1.0 / np.diag(R.T @ Co[3:, 3:] @ R)

            def share(c):
                Sy = link_side(c * shape_t, c * shape_r)[1]
                NS = Ks[:, None] * N
                return np.linalg.eigvalsh(NS @ Sy @ NS.T).max()

            lo, hi = 1e-6, 1.0
            if share(lo) >= gains.spring_share:
                raise ParameterError("passivity controller: gravity's stiffness leaves the springs no share "
                                     f"spring_share = {gains.spring_share:g} for the default impedance: give "
                                     "the stiffness")
            for _ in range(8):  # the tangent space's share grows with the scale
                if share(hi) >= gains.spring_share:
                    break
                hi *= 10.0
            for _ in range(60):
                mid = math.sqrt(lo * hi)
                lo, hi = (mid, hi) if share(mid) < gains.spring_share else (lo, mid)
            gains = replace(gains, stiffness=_three_digits(lo * shape_t),
                            rotational_stiffness=_three_digits(lo * shape_r))
            self.gains = gains
            log.info("passivity controller: the default impedance %s N/m, %s N m/rad (the springs' share %g)",
                     gains.stiffness, gains.rotational_stiffness, gains.spring_share)
        Kx = object_stiffness(gains.stiffness, gains.rotational_stiffness)
        self.object_stiffness = Kx
        Ky, Sy, floored = link_side(gains.stiffness, gains.rotational_stiffness)
        if floored:  # gravity alone is stiffer than commanded there: the links keep a little of their own
            log.warning("passivity controller: gravity's own stiffness exceeds the commanded impedance along %d "
                        "direction(s) of the closure; the object is stiffer than commanded there", floored)
        S = N @ Sy @ N.T + Nn @ (0.5 * K.min() * np.eye(Nn.shape[1])) @ Nn.T
        ratio = np.linalg.eigvalsh(Ks[:, None] * S * Ks[None, :]).max()
        if not ratio < 1.0:
            raise ParameterError(f"passivity controller: the object's stiffness asks the link side for {ratio:.3g} "
                                 "times the joint springs' stiffness; it can only be softer (lower stiffness "
                                 "or rotational_stiffness)")
        Kt = np.linalg.inv(np.linalg.inv(S) - np.diag(1.0 / K))
        self.stiffness = Kt = 0.5 * (Kt + Kt.T)
        Mlow = N.T @ Mo @ N + N.T @ (B[:, None] * N)
        Dy = _modal_damping(Mlow, Ky, gains.damping_ratio)
        Kn = Nn.T @ Kt @ Nn + Nn.T @ (K[:, None] * Nn)  # the normal modes: motors against both springs
        Dn = _modal_damping(Nn.T @ (B[:, None] * Nn), Kn, gains.damping_ratio)
        D = N @ Dy @ N.T + Nn @ Dn @ Nn.T
        self.damping = D = 0.5 * (D + D.T)
        margin = np.linalg.eigvalsh(D - 0.5 * dt * Kt).min()
        if not margin > 0.0:
            raise ParameterError(f"passivity controller: the damping falls short of the hold's lag (D - T K_theta/2 "
                                 f"has eigenvalue {margin:.3g}): a shorter period dt, a higher damping_ratio or "
                                 "a lower stiffness")
        # the slow corrections: tracking integral (tangent space) and the internal-force loop
        self._NKy = gains.integral * N @ Ky  # tau_c += N (integral K_y) z, z' = N^T e_q
        self._Nt = N.T
        fmap = internal_force_map(system, q0)
        self._CK = fmap.C * K  # e_f = C K (e_theta - e_q)
        self._JtU = gains.force_integral * fmap.JtU
        self._z = np.zeros(r)
        self._zf = np.zeros(6)
        self._tau_c = np.zeros(nv)
        self._last = -1
        self.nv = nv

    @property
    def correction(self) -> np.ndarray:
        """``tau_c`` (nv,) [N m]: the integrals' torque at the last call."""
        return self._tau_c.copy()

    def reference(self, k: int) -> np.ndarray:
        """``theta_r = theta_d + K^-1 tau_c`` (nv,) at plan sample ``k`` (with the current ``tau_c``)."""
        return self._thd[k, 0] + self._Kinv * self._tau_c

    def __call__(self, t, q, dq, theta, dtheta) -> np.ndarray:
        k = self._samples.index(t)
        nv = self.nv
        measured = np.concatenate((q, dq, theta, dtheta)).astype(float, copy=False)
        if measured.shape != (4 * nv,) or not np.isfinite(measured).all():
            raise ShapeError(f"passivity controller: the measurements must be {nv} finite values each")
        q, dq, theta, dtheta = measured[:nv], measured[nv:2 * nv], measured[2 * nv:3 * nv], measured[3 * nv:]
        qd, thd = self._qd[k], self._thd[k]
        if k != self._last:  # the integrals, once per sample, while the plan moves
            if self._moving[k]:
                e_q = qd[0] - q
                self._z += self._dt * (self._Nt @ e_q)
                self._zf += self._dt * (self._CK @ ((thd[0] - theta) - e_q))
                self._tau_c = self._NKy @ self._z + self._JtU @ self._zf
            self._last = k
        tc = self._tau_c
        u = tc + self.stiffness @ (thd[0] + self._Kinv * tc - theta) + self.damping @ (thd[1] - dtheta)
        if self._KT == 0.0:
            return self._ff[k] + u
        # torque feedback: tau = (1 + K_T) u_theta - K_T tau_e with u_theta = B_theta theta_d'' + tau_e_d + u
        return self._ff[k] + self._KT * (self._tau_e[k] - self._K * (theta - q)) + (1.0 + self._KT) * u

    def compiled(self):
        """The law as the compiled closed loop runs it (``daejnea._kernels.PassivityLaw``, loop.hpp): the design
        as this controller holds it (its gains and maps, the plan's arrays copied) and its integrals from where
        this controller is now; None for a plan that does not start at t = 0, whose sample k the loop's t_k = k dt
        is not: the Python loop says so)."""
        from daejnea import _kernels as kn

        try:
            self._samples.index(0.0)
        except ParameterError:
            return None

        def c(a):
            return np.ascontiguousarray(a, dtype=float)

        return kn.PassivityLaw(c(self._ff), c(self._qd), c(self._thd), c(self._moving), c(self._tau_e), c(self._K),
                               c(self._Kinv), c(self.stiffness), c(self.damping), c(self._NKy), c(self._Nt),
                               c(self._CK), c(self._JtU), c(self._z), c(self._zf), c(self._tau_c), int(self._last),
                               float(self._dt), float(self._KT))



def gravity_stiffness(system, q, N, tau_e, h: float = 1e-3) -> np.ndarray:
    """(r, r) [N m/rad]: the static stiffness that gravity adds along the closure's tangent space (``N``
    (nv, r), at ``q``) when the springs hold the chain with the elastic torques ``tau_e`` (nv,): the Hessian
    of ``U_g(q) - tau_e . q`` (the arms' and the object's potential energy, the springs' load held) on the
    closed chain, by central differences of step ``h`` [rad] (each point brought back onto the closure; the
    load's term is the closure's curvature under the springs' share of the constraint force)."""
    import pinocchio as pin

    m, d = system.model, system.data
    com = system.payload.lever
    g = system.gravity

    def potential(y):
        x = q + N @ y
        for _ in range(20):  # Gauss-Newton back onto the closure
            e = system.closure_error(x)
            if np.abs(e).max() < 1e-13:
                break
            x = x - np.linalg.pinv(system.closure_jacobian(x)) @ e
        oMc = system.object_pose(x)
        return (pin.computePotentialEnergy(m, d, x) - system.mass * g @ (oMc[:3, :3] @ com + oMc[:3, 3])
                - tau_e @ (x - q))

    r = N.shape[1]
    H = np.empty((r, r))
    U0 = potential(np.zeros(r))
    E = h * np.eye(r)
    for i in range(r):
        H[i, i] = (potential(E[i]) - 2.0 * U0 + potential(-E[i])) / h**2
        for j in range(i):
            H[i, j] = H[j, i] = (potential(E[i] + E[j]) - potential(E[i] - E[j]) - potential(E[j] - E[i])
                                 + potential(-E[i] - E[j])) / (4.0 * h**2)
    return H
