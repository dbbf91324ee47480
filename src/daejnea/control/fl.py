"""Feedback linearization on the DA-EJNEA (eqs 56-58), with its closed-chain estimator (57-58).

Both controllers see only what a real robot measures: link positions and
velocities ``q, q'`` and motor positions and velocities ``theta, theta'`` (so
the elastic torque ``tau_e = K (theta - q)`` and its rate). Everything else
comes from their own model of the closed chain, which may differ from the
plant (``--model-error``).

Feedback linearization (eq. 56), made exact for the closed chain:

1. Estimate ``q''``, ``q'''`` (eqs 57-58) and with them the hand wrenches
   ``F, F'`` and the object's motion, from the constrained dynamics of the
   closed chain (:meth:`FLEstimator.estimate`): the arms' link-side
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
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from daejnea import _kernels as kn
from daejnea.control.checks import closed_chain
from daejnea.control.friction import FRICTION_VELOCITY, period_average, planned_friction
from daejnea.control.gains import FLGains
from daejnea.core.checks import check_array, check_measurements
from daejnea.planning.planner import PlanSamples
from daejnea.system import ClosedChainSystem

__all__ = ["FLEstimator", "Estimate", "FeedbackLinearization"]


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


class FLEstimator:
    """What a controller knows: its :class:`~daejnea.system.ClosedChainSystem` (possibly off the plant's),
    and the closed-chain estimator compiled on it (eqs 57-58).

    ``system``: the controller's :class:`~daejnea.system.ClosedChainSystem`
    (:meth:`daejnea.robots.DualArm.closed_chain`).
    """

    def __init__(self, system: ClosedChainSystem):
        self.system = s = closed_chain(system, "feedback linearization", elastic=True)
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
        nv = self.system.nv
        return np.empty((4, nv)), np.empty((2, 12)), np.empty((3, 6)), np.empty((4, 4)), np.empty((2, nv))

    def estimate(self, q, dq, theta, dtheta) -> Estimate:
        """``q''``, ``q'''``, ``F``, ``F'`` and the object's motion from measurements (eqs 57-58).

        Unknowns per level n (n = 0: q'', V_c', F; n = 1: q''', V_c'', F'):
        ``M x_q + J^T x_F = tau_e^(n) - (rest)``  (link side, eq. 26 and its derivative),
        ``J x_q - J_o x_V = (hand kinematics of the rigid grasp)``  (eqs 9, 11),
        ``M_o x_V - G x_F = -(rest of eq. 48)``. Compiled (control.hpp).
        """
        q, dq, theta, dtheta = check_measurements(self.system.nv, q, dq, theta, dtheta)
        est = self.estimate_outputs()
        status = self._kernel.estimate(q, dq, theta, dtheta, *est)  # control.hpp
        if status:
            kn.raise_for_status(status, "the closed-chain estimator")
        qs, F, Vc, oMc, tau_e = est
        return Estimate(qs, F, Vc, oMc, tau_e)


# --------------------------------------------------------------------------- the controller


class FeedbackLinearization:
    """Feedback linearization on the DA-EJNEA (eq. 56) with the closed-chain estimator (57-58).

    ``system``: the controller's :class:`~daejnea.system.ClosedChainSystem` (its estimator,
    :class:`FLEstimator`, is :attr:`estimator`); ``plan``: the
    :class:`daejnea.planning.planner.Plan` to track (``q_d .. q_d''''``, ``F_d .. F_d''``);
    ``gains``: :class:`FLGains`. Call with the measurements at a plan sample time;
    returns the motor torque (nv,) [N m] to hold until the next sample. :attr:`last`
    is the latest estimate.

    ``hold_compensation`` (default on): the law is continuous in time but its
    torque is held over the period ``T``; holding ``tau(t_k)`` perturbs the
    linearized dynamics by O(T). Holding ``1.5 tau(t_k) - 0.5 tau(t_{k-1})``,
    the law extrapolated to the middle of the period, makes the held torque the
    period's average to O(T^2) at no extra cost.

    ``friction_velocity`` [rad/s]: the model's drive friction is compensated along the plan, its sign
    smoothed over this velocity (:mod:`daejnea.control.friction`; None: not compensated).

    A call is one compiled call (``daejnea._kernels.FLLaw.command``, loop.hpp: the estimate, the law, the
    hold and the friction along the plan): the very law the compiled closed loop runs (:meth:`compiled`).
    """

    def __init__(self, system: ClosedChainSystem, plan, gains: FLGains, *, hold_compensation: bool = True,
                 friction_velocity: float | None = FRICTION_VELOCITY):
        #: The closed-chain estimator (eqs 57-58) on the controller's system.
        self.estimator = FLEstimator(system)
        self.plan, self.gains = plan, gains
        f_hat = None if friction_velocity is None else planned_friction(system.losses, plan, friction_velocity)
        #: The model's friction along the plan, averaged over each held period (None: none compensated).
        self._friction = None if f_hat is None else np.ascontiguousarray(period_average(f_hat), dtype=float)
        self._gains = np.array([gains.K0, gains.K1, gains.K2, gains.K3], float)  # (4, nv)
        self._kforce = np.array(gains.force, float)
        self._samples = PlanSamples(plan, "controller")
        self._qd = np.ascontiguousarray(plan.q, dtype=float)  # (T, 5, nv)
        self._Fd = np.ascontiguousarray(plan.F, dtype=float)  # (T, 3, 12)
        self._nv = nv = self.estimator.system.nv
        # the step's compiled law (loop.hpp) with the plan, the gains and the friction copied once; no sample held
        self._law = kn.FLLaw(self.estimator.kernel, self._qd, self._Fd, self._gains, self._kforce, self._friction,
                             bool(hold_compensation), -1, np.zeros(nv))
        self._has_last = False  # whether the law holds the estimate of a successful call

    @property
    def hold_compensation(self) -> bool:
        """Whether the torque held is the law extrapolated to mid-period."""
        return bool(self._law.hold)

    @hold_compensation.setter
    def hold_compensation(self, value: bool) -> None:
        self._law.hold = bool(value)

    @property
    def last(self) -> Estimate | None:
        """The estimate of the latest call (copies; None before the first call and after a call that failed)."""
        if not self._has_last:
            return None
        est = self.estimator.estimate_outputs()
        self._law.last_estimate(*est)
        return Estimate(*est)

    def __call__(self, t, q, dq, theta, dtheta) -> np.ndarray:
        # The hot path of a control loop: one compiled call (loop.hpp's FLLaw: the estimate, the law, the hold
        # and the friction along the plan). The measurements go as they are when they are contiguous float
        # vectors of nv values (the law checks they are finite); anything else is checked and converted, and
        # any failure is named by the detailed checks.
        k = self._samples.index(t)
        held = np.empty(self._nv)
        law = self._law
        try:
            status = law.command(k, q, dq, theta, dtheta, held)  # loop.hpp
        except (TypeError, ValueError):
            q, dq, theta, dtheta = check_measurements(self._nv, q, dq, theta, dtheta)
            status = law.command(k, q, dq, theta, dtheta, held)
        if status:
            self._has_last = False
            check_measurements(self._nv, q, dq, theta, dtheta)
            kn.raise_for_status(status, "the feedback-linearization law")
        self._has_last = True
        return held

    def compiled(self):
        """The law as the compiled closed loop runs it (``daejnea._kernels.FLLaw``, loop.hpp, on this
        controller's compiled estimator; the plan's arrays copied, its hold from where this controller is
        now)."""
        prev = np.empty(self._nv)
        k = self._law.hold_state(prev)
        return kn.FLLaw(self.estimator.kernel, self._qd, self._Fd, self._gains, self._kforce, self._friction,
                        self.hold_compensation, int(k), prev)

    def law(self, q, dq, theta, dtheta, qd, Fd):
        """The continuous law at one state: ``(tau, estimate, commanded snap, theta'')``.

        ``qd`` (5, nv): desired ``q_d .. q_d''''``; ``Fd`` (3, 12): desired ``F .. F''``.
        Compiled (control.hpp), with the estimate in the same call.
        """
        c, nv = self.estimator, self.estimator.system.nv
        qd = check_array("qd", qd, (5, nv))
        Fd = check_array("Fd", Fd, (3, 12))
        q, dq, theta, dtheta = check_measurements(nv, q, dq, theta, dtheta)
        est = c.estimate_outputs()
        tau, d4q, theta_dd = np.empty(nv), np.empty(nv), np.empty(nv)
        status = c._kernel.law(q, dq, theta, dtheta, *est, qd, Fd, self._gains, self._kforce, tau, d4q,
                               theta_dd, tau, 0.0, tau)  # control.hpp
        if status:
            kn.raise_for_status(status, "the feedback-linearization law")
        return tau, Estimate(*est), d4q, theta_dd
