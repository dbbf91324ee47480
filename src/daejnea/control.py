"""Feedback linearization on the DA-EJNEA (eqs 56-58) and the rigid computed-torque baseline.

Both controllers see only what a real robot measures: link positions and
velocities ``q, q'`` and motor positions and velocities ``theta, theta'`` (so
the elastic torque ``tau_e = K (theta - q)`` and its rate). Everything else
comes from their own model of the closed chain, which may differ from the
plant (``--model-error``).

Feedback linearization (eq. 56), made exact for the closed chain:

1. Estimate ``q''``, ``q'''`` (eqs 57-58) and with them the hand wrenches
   ``F, F'`` and the object's motion, from the constrained dynamics of the
   closed chain (:meth:`ClosedChainModel.estimate`): the arms' link-side
   dynamics, both hands rigidly holding the object, the object's Newton-Euler
   equations (48). One linear system per level, the same matrix for both.
2. Commanded snap ``v = q_d'''' + K3 e''' + K2 e'' + K1 e' + K0 e``,
   ``e = q_d - q`` (eq. 56), projected (least change) onto the snaps the
   closed chain can have: both hands on one rigid object at the snap level.
3. The object's wrench to the second derivative from its motion (eq. 48),
   and ``F''`` from the object dynamics differentiated twice; its internal
   (null-space) part tracks the plan's internal force with a second-order law.
4. The DA-EJNEA at the measured state with that snap and ``F, F', F''``
   gives ``tau_e''``, hence ``theta'' = q'' + tau_e''/K`` (44) and
   ``tau = B theta'' + tau_e`` (45).

With an exact model every joint's error then obeys
``e'''' + K3 e''' + K2 e'' + K1 e' + K0 e = 0`` along the directions the
chain can move in.

Computed torque (the baseline): the same robot modelled with rigid joints
(``theta = q``, the motor inertia B as armature):
``tau = RNEA_B(q, q', q_d'' + Kd e' + Kp e, -F_d)``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import NamedTuple

import numpy as np
import pinocchio as pin
from numba import njit

from .closed_chain import Grasp
from .errors import GainError, NumericalError, ParameterError, ShapeError, SingularConfiguration, check_array
from .payload import _grasp_series, _lever_arm_series, _packed_wrenches, _wrench_kernel
from .recursion import _arrays, _frame, _frame_motion_kernel, _rnea_kernel, frame_motion, rnea_derivatives
from .trajectory import binomial_table

__all__ = [
    "hurwitz_coefficients",
    "check_hurwitz",
    "FLGains",
    "PDGains",
    "ClosedChainModel",
    "Estimate",
    "FeedbackLinearization",
    "ComputedTorque",
    "perturbed_robot",
]


# --------------------------------------------------------------------------- gains


def hurwitz_coefficients(poles) -> np.ndarray:
    """Coefficients ``[c_0, .., c_{n-1}]`` of ``prod (s - p_i) = s^n + c_{n-1} s^{n-1} + .. + c_0``.

    ``poles``: n values, complex ones in conjugate pairs, all with negative real part
    [1/s]. Raises :class:`GainError` otherwise.
    """
    p = np.atleast_1d(np.asarray(poles, complex))
    if p.ndim != 1 or p.size == 0 or not np.all(np.isfinite(p)):
        raise GainError(f"poles: expected a non-empty list of finite numbers, got {poles!r}")
    if np.any(p.real >= 0):
        bad = p[p.real >= 0]
        raise GainError(f"poles {bad.tolist()} are not in the open left half-plane: the error dynamics "
                        f"would not be stable (every pole needs a negative real part)")
    c = np.poly(p)  # leading 1
    if np.abs(c.imag).max() > 1e-9 * np.abs(c).max():
        raise GainError(f"poles {p.tolist()}: complex poles must come in conjugate pairs")
    return c.real[::-1][:-1].copy()


def check_hurwitz(coefficients, what: str = "gains") -> None:
    """Raise :class:`GainError` unless ``s^n + c_{n-1} s^{n-1} + .. + c_0`` is Hurwitz.

    ``coefficients``: ``(n,)`` or ``(n, nv)`` (one polynomial per joint), ``[c_0 .. c_{n-1}]``.
    """
    c = np.asarray(coefficients, float)
    if c.ndim == 1:
        c = c[:, None]
    if not np.all(np.isfinite(c)):
        raise GainError(f"{what}: non-finite gain")
    for j in range(c.shape[1]):
        roots = np.roots(np.concatenate(([1.0], c[::-1, j])))
        if np.any(roots.real >= 0):
            raise GainError(
                f"{what} of joint {j}: s^{c.shape[0]} + " + " + ".join(
                    f"{c[k, j]:g} s^{k}" for k in range(c.shape[0] - 1, -1, -1))
                + f" is not Hurwitz (roots {np.round(roots, 4).tolist()}); every root needs a negative "
                  f"real part")


@dataclass(frozen=True)
class FLGains:
    """Gains of eq. (56): ``K0 .. K3`` (nv,) [1/s^4 .. 1/s], every quartic Hurwitz.

    ``force`` (k0, k1) [1/s^2, 1/s]: the internal-force tracking law of step 3.
    """

    K0: np.ndarray
    K1: np.ndarray
    K2: np.ndarray
    K3: np.ndarray
    force: tuple[float, float]

    def __post_init__(self):
        check_hurwitz(np.array([self.K0, self.K1, self.K2, self.K3]), "feedback-linearization gains")
        check_hurwitz(np.array(self.force), "internal-force gains")

    @classmethod
    def from_poles(cls, poles, nv: int, force_poles=None) -> FLGains:
        """The same quartic ``prod (s - p_i)`` for every joint (``poles``: 4 values [1/s])."""
        c = hurwitz_coefficients(poles)
        if c.size != 4:
            raise GainError(f"feedback linearization needs 4 poles per joint, got {c.size}")
        fp = [np.real(poles[0])] * 2 if force_poles is None else force_poles
        f = hurwitz_coefficients(fp)
        if f.size != 2:
            raise GainError(f"the internal-force law needs 2 poles, got {f.size}")
        return cls(*(np.full(nv, ck) for ck in c), force=(float(f[0]), float(f[1])))


@dataclass(frozen=True)
class PDGains:
    """Computed-torque gains: ``Kp`` [1/s^2], ``Kd`` [1/s] (nv,), every ``s^2 + Kd s + Kp`` Hurwitz."""

    Kp: np.ndarray
    Kd: np.ndarray

    def __post_init__(self):
        check_hurwitz(np.array([self.Kp, self.Kd]), "computed-torque gains")

    @classmethod
    def from_poles(cls, poles, nv: int) -> PDGains:
        c = hurwitz_coefficients(poles)
        if c.size != 2:
            raise GainError(f"computed torque needs 2 poles per joint, got {c.size}")
        return cls(np.full(nv, c[0]), np.full(nv, c[1]))


# --------------------------------------------------------------------------- the controller's model


def perturbed_robot(robot, fraction: float):
    """A copy of ``robot`` whose dynamic parameters are off by ``fraction`` (model error).

    Link masses and inertias, the payload's mass and inertia and the motor
    inertias are scaled by ``1 + fraction``; the joint stiffnesses by
    ``1 - fraction`` (the errors do not cancel). Kinematics are unchanged.
    """
    f = float(fraction)
    if not np.isfinite(f) or not -0.9 < f < 0.9:
        raise ParameterError(f"model error fraction {fraction!r} must be finite and within (-0.9, 0.9)")
    model = robot.model.copy()
    for i in range(1, model.njoints):
        I = model.inertias[i]
        model.inertias[i] = pin.Inertia(I.mass * (1 + f), I.lever, I.inertia * (1 + f))
    return replace(robot, model=model, payload=robot.payload.scaled(1 + f),
                   elastic=robot.elastic.scaled(stiffness_factor=1 - f, motor_inertia_factor=1 + f))


class Estimate(NamedTuple):
    """The closed chain's state as the controller reconstructs it from measurements.

    qs (4, nv): q, q', q'' (eq. 57), q''' (eq. 58); F (2, 12): the hand wrenches
    ON the object and their rate; Vc (3, 6): V_c, V_c', V_c''; oMc (4, 4);
    tau_e (2, nv): elastic torque and rate.
    """

    qs: np.ndarray
    F: np.ndarray
    Vc: np.ndarray
    oMc: np.ndarray
    tau_e: np.ndarray


# --------------------------------------------------------------------------- compiled estimator and law
# The two steps of the control law (eqs 56-58) as compiled kernels on the recursion's packed model
# (``daejnea.recursion._arrays``): Pinocchio gives the hand Jacobians J (12, nv, LOCAL_WORLD_ALIGNED),
# the object pose and the mass matrix; the kernels do the rest, calling the recursion's kernels for
# the RNEA terms and the drifts d^n(J q')/dt^n - J q^(n+1).


@njit(cache=True)
def _cross(a, b):
    return np.array((a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]))


@njit(cache=True)
def _drifts(ip, fp, chain_a, ff_a, chain_b, ff_b, qs, out):
    """out (12,): [drift_a; drift_b] at level n = qs.shape[0] - 2 (the top row of qs must be zero).

    False if qs holds NaN/inf.
    """
    n = qs.shape[0] - 2
    fm = np.empty((n + 1, 6))
    if not _frame_motion_kernel(ip, fp, chain_a, ff_a, qs, fm):
        return False
    out[:6] = fm[n]
    if not _frame_motion_kernel(ip, fp, chain_b, ff_b, qs, fm):
        return False
    out[6:] = fm[n]
    return True


@njit(cache=True)
def _estimate_kernel(ip, fp, chain_a, ff_a, chain_b, ff_b, heads, Mu, J, q, dq, theta, dtheta, Kst, oMc, p_a,
                     r_obj, mass, Ic, com, g, C, qs, Fs, Vc, tau_e):
    """Eqs (57)-(58) on the closed chain into qs (4, nv), Fs (2, 12): F, F'; Vc (3, 6); tau_e (2, nv).

    Unknowns per level (0: q'', V_c', F; 1: q^(3), V_c'', F'), one matrix for both levels:
    ``M x_q + J^T x_F = tau_e^(n) - rest``, ``J x_q - J_o x_V = kin``, ``M_o x_V - G x_F = -rest of (48)``.
    ``Mu``: the mass matrix (its upper triangle is read). False if a step meets NaN/inf.
    """
    nv = q.shape[0]
    R = np.ascontiguousarray(oMc[:3, :3])
    for k in range(nv):
        tau_e[0, k] = Kst[k] * (theta[k] - q[k])
        tau_e[1, k] = Kst[k] * (dtheta[k] - dq[k])
    Va = J[:6] @ dq  # hand a's velocity, then the object's (rigid grasp)
    omega = Va[3:].copy()
    Vc[0, :3] = Va[:3] + _cross(omega, oMc[:3, 3] - p_a)
    Vc[0, 3:] = omega
    r = _lever_arm_series(R, r_obj, Vc[:1, 3:].copy(), C)  # r_k, r_k'
    n = nv + 18
    A = np.zeros((n, n))
    for i in range(nv):
        for j in range(nv):
            A[i, j] = Mu[min(i, j), max(i, j)]
    for i in range(12):
        for j in range(nv):
            A[j, nv + 6 + i] = J[i, j]
            A[nv + i, j] = J[i, j]
    Gs = _grasp_series(r)  # G, G' with G = J_o^T = [J_o,a^T  J_o,b^T] (eq. 8), so J_o^(j) V = V G^(j)
    G = Gs[0]
    A[nv:nv + 12, nv:nv + 6] = -G.T
    A[nv + 12:, nv + 6:] = -G
    IB = R @ Ic @ R.T
    rho = R @ com  # the centre of mass from the object frame's origin, base axes
    S = np.array(((0.0, -rho[2], rho[1]), (rho[2], 0.0, -rho[0]), (-rho[1], rho[0], 0.0)))
    SS = S @ S
    for i in range(3):  # M_o = [[m I, -m S(rho)], [m S(rho), I_B - m S(rho)^2]] (eq. 48 about p_o)
        A[nv + 12 + i, nv + i] = mass
        for j in range(3):
            A[nv + 12 + i, nv + 3 + j] = -mass * S[i, j]
            A[nv + 15 + i, nv + j] = mass * S[i, j]
            A[nv + 15 + i, nv + 3 + j] = IB[i, j] - mass * SS[i, j]
    rhs = np.empty(n)
    drift = np.empty(12)
    # level 0 (eq. 57)
    q3 = np.zeros((3, nv))
    q3[0], q3[1] = q, dq
    h = np.empty((1, nv))
    if not (_rnea_kernel(ip, fp, q3, np.zeros((0, 2, 6)), h)  # M q'' + h + J^T F = tau_e
            and _drifts(ip, fp, chain_a, ff_a, chain_b, ff_b, q3, drift)):
        return False
    rest = _wrench_kernel(mass, Ic, com, R, np.vstack((Vc[:1], np.zeros((1, 6)))), g, 0, C)[0]
    rhs[:nv] = tau_e[0] - h[0]
    rhs[nv:nv + 12] = Vc[0] @ Gs[1] - drift  # J q'' - J_o V_c' = J_o' V_c - J' q'
    rhs[nv + 12:] = -rest
    if not np.all(np.isfinite(rhs)):
        return False
    x = np.linalg.solve(A, rhs)
    qs[0], qs[1], qs[2] = q, dq, x[:nv]
    Vc[1] = x[nv:nv + 6]
    Fs[0] = x[nv + 6:]
    # level 1 (eq. 58)
    q4 = np.zeros((4, nv))
    q4[:3] = qs[:3]
    t1 = np.empty((2, nv))
    if not (_rnea_kernel(ip, fp, q4, _packed_wrenches(heads, np.vstack((Fs[:1], np.zeros((1, 12))))), t1)
            and _drifts(ip, fp, chain_a, ff_a, chain_b, ff_b, q4, drift)):
        return False
    r = _lever_arm_series(R, r_obj, Vc[:2, 3:].copy(), C)  # r_k, r_k', r_k''
    Vz = Vc.copy()
    Vz[2] = 0.0
    rest = _wrench_kernel(mass, Ic, com, R, Vz, g, 1, C)[1]
    Gs = _grasp_series(r)  # G, G', G''
    rhs[:nv] = tau_e[1] - t1[1]
    rhs[nv:nv + 12] = 2.0 * (Vc[1] @ Gs[1]) + Vc[0] @ Gs[2] - drift  # 2 J_o' V_c' + J_o'' V_c - drift
    rhs[nv + 12:] = Gs[1] @ Fs[0] - rest  # G' F - rest
    if not np.all(np.isfinite(rhs)):
        return False
    x = np.linalg.solve(A, rhs)
    qs[3] = x[:nv]
    Vc[2] = x[nv:nv + 6]
    Fs[1] = x[nv + 6:]
    return True


@njit(cache=True)
def _law_kernel(ip, fp, chain_a, ff_a, chain_b, ff_b, heads, J, qs, Fs, Vc, oMc, r_obj, mass, Ic, com, g, C, qd,
                Fd, gains, kforce, Kst, B, tau_e0, tau, d4q, theta_dd):
    """Eq. (56) projected on the closed chain, F'' (eq. 48 twice differentiated), eqs (44)-(45).

    False if a step meets NaN/inf.
    """
    nv = qs.shape[1]
    R = np.ascontiguousarray(oMc[:3, :3])
    v = qd[4].copy()  # eq. (56)
    for d in range(4):
        v += gains[d] * (qd[d] - qs[d])
    r = _lever_arm_series(R, r_obj, Vc[:, 3:].copy(), C)  # r_k .. r_k^(3)
    q5 = np.zeros((5, nv))
    q5[:4] = qs
    c3 = np.empty(12)
    if not _drifts(ip, fp, chain_a, ff_a, chain_b, ff_b, q5, c3):
        return False
    Gs = _grasp_series(r)  # G .. G^(3), G = J_o^T
    # J q'''' - J_o V_c^(3) = 3 J_o' V_c'' + 3 J_o'' V_c' + J_o^(3) V_c - drift_3 (eq. 13)
    c3 = 3.0 * (Vc[2] @ Gs[1]) + 3.0 * (Vc[1] @ Gs[2]) + Vc[0] @ Gs[3] - c3
    # the nearest snap the chain can have: min |x_q - v|^2 s.t. J x_q - J_o x_V = c3 (x_V free)
    n = nv + 18
    A = np.zeros((n, n))
    rhs = np.zeros(n)
    for k in range(nv):
        A[k, k] = 1.0
        rhs[k] = v[k]
    for i in range(12):
        for j in range(nv):
            A[nv + 6 + i, j] = J[i, j]
            A[j, nv + 6 + i] = J[i, j]
        rhs[nv + 6 + i] = c3[i]
    if not np.all(np.isfinite(rhs)):
        return False
    G = Gs[0]
    A[nv + 6:, nv:nv + 6] = -G.T
    A[nv:nv + 6, nv + 6:] = -G
    sol = np.linalg.solve(A, rhs)
    d4q[:] = sol[:nv]
    w = _wrench_kernel(mass, Ic, com, R, np.vstack((Vc, sol[nv:nv + 6].copy().reshape((1, 6)))), g, 2, C)
    # F'' = G^+ (w'' - 2 G' F' - G'' F) + (z - G^+ G z), Moore-Penrose
    Gp = G.T @ np.linalg.inv(G @ G.T)
    F, dF = Fs[0], Fs[1]
    zf = Fd[2] + kforce[1] * (Fd[1] - dF) + kforce[0] * (Fd[0] - F)  # internal force: second-order tracking
    ddF = Gp @ (w[2] - 2.0 * (Gs[1] @ dF) - Gs[2] @ F) + zf - Gp @ (G @ zf)
    q6 = np.empty((5, nv))  # the DA-EJNEA at the measured state (eqs 44-45, 52-55)
    q6[:4] = qs
    q6[4] = d4q
    te = np.empty((3, nv))
    if not _rnea_kernel(ip, fp, q6, _packed_wrenches(heads, np.vstack((Fs, ddF.reshape((1, 12))))), te):
        return False
    for k in range(nv):
        theta_dd[k] = qs[2, k] + te[2, k] / Kst[k]  # eq. (44)
        tau[k] = B[k] * theta_dd[k] + tau_e0[k]  # eq. (45)
    return True


class ClosedChainModel:
    """What a controller knows: the dual arm (link side, zero armature), joints, object, grasp.

    ``robot``: :class:`daejnea.model.DualArm`; ``grasp``: :class:`Grasp`;
    ``gravity`` (3,) [m/s^2] for the object (the arms use the model's).
    """

    def __init__(self, robot, grasp: Grasp, gravity=None):
        self.robot = robot
        self.model = robot.model
        if np.any(np.asarray(self.model.armature) != 0):
            raise ParameterError("the link-side model of an elastic robot must have zero armature "
                                 "(the motor inertia enters through the motor side)")
        self.data = self.model.createData()
        self.nv = self.model.nv
        self.frames = tuple(robot.ee_frames)
        self.fids = tuple(self.model.getFrameId(f) for f in self.frames)
        self.K = robot.elastic.stiffness_vector(self.nv)
        self.B = robot.elastic.motor_inertia_vector(self.nv)
        self.payload = robot.payload
        self.grasp = grasp
        self.gravity = np.array(self.model.gravity.linear if gravity is None else gravity, float)
        self.rigid_model = self.model.copy()
        self.rigid_model.armature[:] = self.B
        self._mass = float(self.payload.mass)
        self._Ic = np.array(self.payload.inertia, float)
        self._com = np.array(self.payload.com, float)
        # r_k in object axes: from hand k's origin to the object origin (fixed in the object)
        self._r_obj = np.array([M[:3, :3].T @ M[:3, 3] for M in grasp.placements])
        arr = _arrays(self.model)  # the recursion's packed model, for the compiled steps
        fa, fb = (_frame(arr, f) for f in self.frames)
        self._packed = (arr.ip, arr.fp, fa.chain, fa.ff, fb.chain, fb.ff, np.array([fa.head, fb.head]))
        self._C = binomial_table(4)

    # -- kinematics of the chain
    def _jacobians(self, q) -> np.ndarray:
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        return np.vstack([pin.getFrameJacobian(self.model, self.data, f, pin.LOCAL_WORLD_ALIGNED)
                          for f in self.fids])  # (12, nv)

    def object_pose(self) -> np.ndarray:
        """Object pose from hand a (after :meth:`_jacobians` updated the placements)."""
        return self.data.oMf[self.fids[0]].homogeneous @ self.grasp.a_M_obj

    def object_velocity(self, q, dq) -> tuple[np.ndarray, np.ndarray]:
        """``(oMc, V_c)``: the object's pose and velocity ``[p_c'; omega_c]`` (base axes) from hand a.

        Updates ``self.data``'s frame placements at ``q``.
        """
        Va = frame_motion(self.model, np.array([q, dq]), self.frames[0])[0]
        pin.framesForwardKinematics(self.model, self.data, q)
        oMc = self.object_pose()
        p_a = self.data.oMf[self.fids[0]].translation
        return oMc, np.concatenate((Va[:3] + np.cross(Va[3:], oMc[:3, 3] - p_a), Va[3:]))

    def estimate(self, q, dq, theta, dtheta) -> Estimate:
        """``q''``, ``q'''``, ``F``, ``F'`` and the object's motion from measurements (eqs 57-58).

        Unknowns per level n (n = 0: q'', V_c', F; n = 1: q''', V_c'', F'):
        ``M x_q + J^T x_F = tau_e^(n) - (rest)``  (link side, eq. 26 and its derivative),
        ``J x_q - J_o x_V = (hand kinematics of the rigid grasp)``  (eqs 9, 11),
        ``M_o x_V - G x_F = -(rest of eq. 48)``. Compiled: :func:`_estimate_kernel`.
        """
        q, dq, theta, dtheta = _checked_state(self.nv, q, dq, theta, dtheta)
        J = self._jacobians(q)
        oMc = self.object_pose()
        p_a = self.data.oMf[self.fids[0]].translation
        M = pin.crba(self.model, self.data, q)
        nv = self.nv
        qs, F, Vc, tau_e = np.empty((4, nv)), np.empty((2, 12)), np.empty((3, 6)), np.empty((2, nv))
        try:
            ok = _estimate_kernel(*self._packed, M, J, q, dq, theta, dtheta, self.K, oMc, p_a, self._r_obj,
                                  self._mass, self._Ic, self._com, self.gravity, self._C, qs, F, Vc, tau_e)
        except np.linalg.LinAlgError as exc:  # the inputs are finite: a singular matrix
            raise SingularConfiguration(f"the closed-chain estimator's matrix is singular ({exc}): the hands' "
                                        f"Jacobians or the object's inertia are degenerate") from None
        if not ok:
            raise NumericalError("the closed-chain estimator met a non-finite value (the state is far outside "
                                 "the model's range)")
        return Estimate(qs, F, Vc, oMc, tau_e)


# --------------------------------------------------------------------------- controllers


def _plan_index(plan, t: float) -> int:
    k = int(round((t - plan.t[0]) / (plan.t[1] - plan.t[0])))
    if not 0 <= k < plan.t.size or abs(plan.t[k] - t) > 1e-9:
        raise ParameterError(f"controller called at t = {t} s, which is not a sample of the plan "
                             f"(t = {plan.t[0]} .. {plan.t[-1]} s, step {plan.t[1] - plan.t[0]} s)")
    return k


def _checked_state(nv, *arrays) -> list:
    """The measurements as contiguous float arrays of nv finite values (else :class:`ShapeError`)."""
    out = []
    for name, a in zip(("q", "dq", "theta", "dtheta"), arrays):
        a = np.ascontiguousarray(a, dtype=float)
        if a.shape != (nv,) or not np.all(np.isfinite(a)):
            raise ShapeError(f"{name}: expected {nv} finite values, got {a!r}")
        out.append(a)
    return out


class FeedbackLinearization:
    """Feedback linearization on the DA-EJNEA (eq. 56) with the closed-chain estimator (57-58).

    ``chain``: the controller's :class:`ClosedChainModel`; ``plan``: the
    :class:`daejnea.planner.Plan` to track (``q_d .. q_d''''``, ``F_d .. F_d''``);
    ``gains``: :class:`FLGains`. Call with the measurements at a plan sample time;
    returns the motor torque (nv,) [N m] to hold until the next sample. ``last``
    keeps the latest estimate.

    ``hold_compensation`` (default on): the law is continuous in time but its
    torque is held over the period ``T``; holding ``tau(t_k)`` perturbs the
    linearized dynamics by O(T). Holding ``1.5 tau(t_k) - 0.5 tau(t_{k-1})``,
    the law extrapolated to the middle of the period, makes the held torque the
    period's average to O(T^2) at no extra cost.
    """

    def __init__(self, chain: ClosedChainModel, plan, gains: FLGains, *, hold_compensation: bool = True):
        self.chain, self.plan, self.gains = chain, plan, gains
        self._gains = np.array([gains.K0, gains.K1, gains.K2, gains.K3], float)  # (4, nv)
        self._kforce = np.array(gains.force, float)
        self.hold_compensation = bool(hold_compensation)
        self.last: Estimate | None = None
        self._previous: tuple[int, np.ndarray] | None = None  # (sample, law output) of the last call

    def __call__(self, t, q, dq, theta, dtheta) -> np.ndarray:
        k = _plan_index(self.plan, t)
        tau, est, _, _ = self.law(q, dq, theta, dtheta, self.plan.q[k], self.plan.F[k])
        self.last = est
        held = tau
        if self.hold_compensation and self._previous is not None and self._previous[0] == k - 1:
            held = 1.5 * tau - 0.5 * self._previous[1]  # the law extrapolated to mid-period
        self._previous = (k, tau)
        return held

    def law(self, q, dq, theta, dtheta, qd, Fd):
        """The continuous law at one state: ``(tau, estimate, commanded snap, theta'')``.

        ``qd`` (5, nv): desired ``q_d .. q_d''''``; ``Fd`` (3, 12): desired ``F .. F''``.
        Compiled: :func:`_law_kernel`.
        """
        c, nv = self.chain, self.chain.nv
        qd = check_array("qd", qd, (5, nv))
        Fd = check_array("Fd", Fd, (3, 12))
        est = c.estimate(q, dq, theta, dtheta)
        J = np.vstack([pin.getFrameJacobian(c.model, c.data, f, pin.LOCAL_WORLD_ALIGNED) for f in c.fids])
        tau, d4q, theta_dd = np.empty(nv), np.empty(nv), np.empty(nv)
        try:
            ok = _law_kernel(*c._packed, J, est.qs, est.F, est.Vc, est.oMc, c._r_obj, c._mass, c._Ic, c._com,
                             c.gravity, c._C, qd, Fd, self._gains, self._kforce, c.K, c.B, est.tau_e[0], tau, d4q,
                             theta_dd)
        except np.linalg.LinAlgError as exc:  # the inputs are finite: a singular matrix
            raise SingularConfiguration(f"the closed chain's snap projection is singular ({exc}): the hands' "
                                        f"Jacobians are degenerate") from None
        if not ok:
            raise NumericalError("the feedback-linearization law met a non-finite value")
        return tau, est, d4q, theta_dd


class ComputedTorque:
    """Computed torque on the rigid model (theta = q, motor inertia as armature), the baseline.

    ``tau = RNEA_B(q, q', q_d'' + Kd (q_d' - q') + Kp (q_d - q), fext = -F_d)``.
    """

    def __init__(self, chain: ClosedChainModel, plan, gains: PDGains):
        self.chain, self.plan, self.gains = chain, plan, gains

    def __call__(self, t, q, dq, theta, dtheta) -> np.ndarray:
        c, g = self.chain, self.gains
        q, dq, theta, dtheta = _checked_state(c.nv, q, dq, theta, dtheta)
        k = _plan_index(self.plan, t)
        qd = self.plan.q[k]
        a = qd[2] + g.Kd * (qd[1] - dq) + g.Kp * (qd[0] - q)
        Fd = self.plan.F[k, 0]
        wr = {c.frames[0]: -Fd[None, :6], c.frames[1]: -Fd[None, 6:]}
        return rnea_derivatives(c.rigid_model, np.array([q, dq, a]), wr)[0]
