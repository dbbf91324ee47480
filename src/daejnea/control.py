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

from . import _kernels as kn
from .checks import check_array
from .closed_chain import Grasp
from .errors import GainError, ParameterError, ShapeError
from .planner import PlanSamples
from .recursion import rnea_derivatives
from .system import as_system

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
    "randomly_perturbed_robot",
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
        K0, K1, K2, K3 = (np.full(nv, ck) for ck in c)
        return cls(K0, K1, K2, K3, force=(float(f[0]), float(f[1])))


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


def randomly_perturbed_robot(robot, spread: float, rng):
    """A copy of ``robot`` with each dynamic parameter off by its own random fraction (model error).

    Every link's mass and rotational inertia (about its centre of mass), the payload's mass and inertia,
    and each joint's stiffness and motor inertia are multiplied by their own ``1 + e``, ``e`` uniform in
    ``[-spread, spread]`` (a scaled inertia stays physically valid). ``rng``: a
    ``numpy.random.Generator`` (the draws are made in that order). Kinematics are unchanged.
    """
    f = float(spread)
    if not np.isfinite(f) or not 0.0 <= f < 0.9:
        raise ParameterError(f"model spread {spread!r} must be a fraction in [0, 0.9)")
    model = robot.model.copy()
    nv = model.nv

    def factor(*shape):
        return 1.0 + rng.uniform(-f, f, shape)

    for i in range(1, model.njoints):
        I = model.inertias[i]
        fm, fi = factor(2)
        model.inertias[i] = pin.Inertia(I.mass * fm, I.lever, I.inertia * fi)
    p = robot.payload
    fm, fi = factor(2)
    payload = type(p)(p.mass * fm, p.inertia * fi, p.size, p.com)
    elastic = robot.elastic.scaled(stiffness_factor=factor(nv), motor_inertia_factor=factor(nv))
    return replace(robot, model=model, payload=payload, elastic=elastic)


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


# The two steps of the control law (eqs 56-58) are compiled (``daejnea._kernels``, control.hpp): the
# hand Jacobians and their time derivatives, the mass matrix (CRBA), the RNEA terms and both linear systems
# run in one call per control step.


class ClosedChainModel:
    """What a controller knows: its :class:`~daejnea.system.ClosedChainSystem` (possibly off the plant's),
    and the closed-chain estimator compiled on it (eqs 57-58).

    ``system``: the :class:`~daejnea.system.ClosedChainSystem`, or a :class:`daejnea.robots.DualArm`
    with ``grasp`` (:class:`Grasp`, default its own) and ``gravity`` (3,) [m/s^2] replacing its model's for
    the arms and the object alike (see :func:`~daejnea.system.as_system`).
    """

    def __init__(self, system, grasp: Grasp | None = None, gravity=None):
        self.system = s = as_system(system, grasp, gravity=gravity)
        if s.K is None:
            raise ParameterError(f"{s.name}: feedback linearization needs the joint stiffness K")
        self.nv, self.frames, self.grasp = s.nv, s.frames, s.grasp
        hands, ii = s.hand_rows
        self._kernel = kn.Controller(s.kernel.core, hands, ii, s.hand_heads, np.ascontiguousarray(s.grasp.a_M_obj),
                                     s.mass, s.payload_rotational_inertia, s.payload_com, s.gravity, s.K, s.B)

    def object_velocity(self, q, dq) -> tuple[np.ndarray, np.ndarray]:
        """``(oMc, V_c)``: the object's pose and velocity ``[p_c'; omega_c]`` (base axes) from hand a."""
        return self.system.object_velocity(q, dq)

    @property
    def kernel(self) -> kn.Controller:
        """The compiled estimator and control law it calls (``kn.Controller``, control.hpp); its
        ``force_lu`` selects the LU fallback of the estimator's linear systems."""
        return self._kernel

    def estimate_outputs(self) -> tuple[np.ndarray, ...]:
        """Fresh output arrays of ``kernel.estimate``: ``qs`` (4, nv), ``F`` (2, 12), ``V_c`` (3, 6),
        ``oMc`` (4, 4), ``tau_e`` (2, nv)."""
        nv = self.nv
        return np.empty((4, nv)), np.empty((2, 12)), np.empty((3, 6)), np.empty((4, 4)), np.empty((2, nv))

    def estimate(self, q, dq, theta, dtheta) -> Estimate:
        """``q''``, ``q'''``, ``F``, ``F'`` and the object's motion from measurements (eqs 57-58).

        Unknowns per level n (n = 0: q'', V_c', F; n = 1: q''', V_c'', F'):
        ``M x_q + J^T x_F = tau_e^(n) - (rest)``  (link side, eq. 26 and its derivative),
        ``J x_q - J_o x_V = (hand kinematics of the rigid grasp)``  (eqs 9, 11),
        ``M_o x_V - G x_F = -(rest of eq. 48)``. Compiled (control.hpp).
        """
        q, dq, theta, dtheta = _checked_state(self.nv, q, dq, theta, dtheta)
        est = self.estimate_outputs()
        status = self._kernel.estimate(q, dq, theta, dtheta, *est)  # control.hpp
        if status:
            kn.raise_for_status(status, "the closed-chain estimator")
        qs, F, Vc, oMc, tau_e = est
        return Estimate(qs, F, Vc, oMc, tau_e)


# --------------------------------------------------------------------------- controllers


_F8 = np.dtype(np.float64)


def _is_vector(a, nv: int) -> bool:
    """True for a C-contiguous float64 ndarray of shape (nv,) (finiteness is the kernels' check)."""
    return type(a) is np.ndarray and a.dtype is _F8 and a.shape == (nv,) and a.flags.c_contiguous


def _checked_state(nv, *arrays) -> list:
    """The measurements as contiguous float arrays of nv finite values (else :class:`ShapeError`)."""
    out = []
    for name, a in zip(("q", "dq", "theta", "dtheta"), arrays, strict=True):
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
        self._samples = PlanSamples(plan, "controller")
        self._qd = np.ascontiguousarray(plan.q, dtype=float)  # (T, 5, nv)
        self._Fd = np.ascontiguousarray(plan.F, dtype=float)  # (T, 3, 12)

    def __call__(self, t, q, dq, theta, dtheta) -> np.ndarray:
        # The hot path of a control loop: the measurements go to the compiled law as they are when they
        # already are contiguous float vectors of nv values (the law checks they are finite); any failure
        # is named by the detailed checks.
        k = self._samples.index(t)
        c, nv = self.chain, self.chain.nv
        if not (_is_vector(q, nv) and _is_vector(dq, nv) and _is_vector(theta, nv) and _is_vector(dtheta, nv)):
            q, dq, theta, dtheta = _checked_state(nv, q, dq, theta, dtheta)
        est = Estimate(np.empty((4, nv)), np.empty((2, 12)), np.empty((3, 6)), np.empty((4, 4)), np.empty((2, nv)))
        tau, d4q, theta_dd, held = np.empty(nv), np.empty(nv), np.empty(nv), np.empty(nv)
        prev = self._previous
        # holding 1.5 tau(t_k) - 0.5 tau(t_{k-1}): the law extrapolated to mid-period
        extrapolate = self.hold_compensation and prev is not None and prev[0] == k - 1
        w, before = (0.5, prev[1]) if extrapolate and prev is not None else (0.0, tau)
        status = c._kernel.law(q, dq, theta, dtheta, *est, self._qd[k], self._Fd[k], self._gains, self._kforce,
                               tau, d4q, theta_dd, before, w, held)  # control.hpp
        if status:
            _checked_state(nv, q, dq, theta, dtheta)
            kn.raise_for_status(status, "the feedback-linearization law")
        self.last = est
        self._previous = (k, tau)
        return held

    def law(self, q, dq, theta, dtheta, qd, Fd):
        """The continuous law at one state: ``(tau, estimate, commanded snap, theta'')``.

        ``qd`` (5, nv): desired ``q_d .. q_d''''``; ``Fd`` (3, 12): desired ``F .. F''``.
        Compiled (control.hpp), with the estimate in the same call.
        """
        c, nv = self.chain, self.chain.nv
        qd = check_array("qd", qd, (5, nv))
        Fd = check_array("Fd", Fd, (3, 12))
        q, dq, theta, dtheta = _checked_state(nv, q, dq, theta, dtheta)
        est = c.estimate_outputs()
        tau, d4q, theta_dd = np.empty(nv), np.empty(nv), np.empty(nv)
        status = c._kernel.law(q, dq, theta, dtheta, *est, qd, Fd, self._gains, self._kforce, tau, d4q,
                               theta_dd, tau, 0.0, tau)  # control.hpp
        if status:
            kn.raise_for_status(status, "the feedback-linearization law")
        return tau, Estimate(*est), d4q, theta_dd


class ComputedTorque:
    """Computed torque on the rigid model (theta = q, motor inertia as armature), the baseline.

    ``tau = RNEA_B(q, q', q_d'' + Kd (q_d' - q') + Kp (q_d - q), fext = -F_d)``.
    """

    def __init__(self, chain: ClosedChainModel, plan, gains: PDGains):
        self.chain, self.plan, self.gains = chain, plan, gains
        self._samples = PlanSamples(plan, "controller")
        self._rigid = chain.system.rigid_kernel  # packed here, not in the first control step

    def __call__(self, t, q, dq, theta, dtheta) -> np.ndarray:
        c, g = self.chain, self.gains
        q, dq, theta, dtheta = _checked_state(c.nv, q, dq, theta, dtheta)
        k = self._samples.index(t)
        qd = self.plan.q[k]
        a = qd[2] + g.Kd * (qd[1] - dq) + g.Kp * (qd[0] - q)
        Fd = self.plan.F[k, 0]
        wr = {c.frames[0]: -Fd[None, :6], c.frames[1]: -Fd[None, 6:]}
        return rnea_derivatives(self._rigid, np.array([q, dq, a]), wr)[0]
