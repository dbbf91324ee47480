"""Closed-chain kinematics of two arms holding one object and the high-order inverse kinematics.

The object is rigidly grasped by both end-effectors (Fig. 2), so each hand
frame ``k`` (``a``, ``b``) keeps a fixed placement in the object frame:
``oMk = oMc * cMk`` with ``cMk = kMc^-1`` (:class:`~daejnea.system.Grasp`). With ``r_k`` the
vector from the hand origin to the object origin in base axes (it rotates
with the object), the hand velocity is (eq. 8)

    V_k = [p_k'; omega_k] = J_o,k V_c,   J_o,k = [[I, S(r_k)], [0, I]],

and its derivatives follow from the Leibniz rule,
``V_k^(n) = sum_j C(n, j) J_o,k^(j) V_c^(n-j)`` (eqs 9-13), with
``J_o,k^(j) = [[0, S(r_k^(j))], [0, 0]]`` for ``j >= 1``.

High-order inverse kinematics (:class:`ClosedChainIK`). Each arm has more
joints than the 6-D task, so the redundancy resolution must be fixed before
derivatives mean anything (docs/paper-notes.md, "consistent derivatives"). The joint
motion is the solution ``q_d(t)`` of the minimum-norm velocity law (eq. 10)

    q' = J^T y,   (J J^T) y = b,   J = [J_a; J_b] (12 x nv, LOCAL_WORLD_ALIGNED),  b = [V_a; V_b],

and ``q'' .. q''''`` are its exact time derivatives: at level ``n`` (0..3)

    drift_n  = d^n (J q')/dt^n - J q^(n+1)        (frame_motion with q^(n+1) = 0)
    tdrift_n = d^n (J^T y)/dt^n - J^T y^(n)        (derivatives of J^T y with y^(n) = 0)
    (J J^T) y^(n) = b^(n) - drift_n - J tdrift_n,   q^(n+1) = J^T y^(n) + tdrift_n,

(the time derivatives of the hand Jacobians are built level by level in one compiled
kernel, see "compiled IK step" below; ``tdrift_n`` equals ``jacobian_transpose_derivatives``
summed over the hands), so that ``J q^(n+1) + drift_n = b^(n)`` (each constraint level, eqs 10-13)
and ``q^(n+1) = d/dt q^(n)`` along ``q_d(t)``. Between samples ``q`` advances
by the 4th-order Taylor step built from these derivatives, then a few Newton
steps (minimum-norm correction on ``log6`` of the hand pose errors) put both
hands back on ``oMc(t) cMk`` to ``closure_tol`` at every sample.

Redundancy resolution (``redundancy="limits"``): the velocity law gains a null-space term,

    q' = J^T y + z(q),   (J J^T) y = b - J z(q),   i.e.  q' = J^+ b + (I - J^+ J) z,

the gradient projection (Liegeois) of a separable joint-limit potential, ``z = -k grad phi``:
per joint with both limits finite, ``h`` its half range, ``x = (q - mid) / h``,
``u = (|x| - m)_+ / (1 - m)`` and ``g(q) = h sign(x) u^5`` (zero in the middle band ``|x| <= m``,
``h`` at a limit; ``phi`` is C^5, one more than ``q''''`` needs), ``z_k = -k (g(q_k) - g(q0_k))``:
less its value at the initial configuration, so that a task that starts at rest starts at rest
(a joint that starts off the middle band is held from moving further out). ``z`` depends on ``q``
only, so its time derivatives along ``q(t)`` follow from Faa di
Bruno's formula, ``z' = f' q'``, ``z'' = f'' q'^2 + f' q''``, ``z''' = f''' q'^3 + 3 f'' q' q'' + f' q'''``,
and enter level ``n`` as ``tdrift_n`` does: ``(J J^T) y^(n) = b^(n) - drift_n - J (tdrift_n + z^(n))``,
``q^(n+1) = J^T y^(n) + tdrift_n + z^(n)``; the levels stay the exact derivatives of ``q(t)``.
``redundancy="min-norm"`` (``z = 0``) is the paper's law (eq. 10). The gain ``k`` [1/s] is per second
of the task: a motion retimed uniformly by ``c`` (:mod:`daejnea.planning.time_scaling`) takes ``c k``, so that its
joint path is the same.

``method="paper"`` reports instead the paper's level-by-level form
``q^(n+1) = J^+ (b^(n) - drift_n)``, ``J^+ = J^T (J J^T)^-1`` (eqs 10-13). Its
first level is the same law, so ``q(t)`` is the same; its higher levels drop the
null-space term of the derivative of ``J^+`` and are NOT the derivatives of ``q'``
(kept for comparison only). In the paper's own scene (Section V.B: symmetric arms,
object moving along base z, orientation fixed) only the parallel joints 2, 4, 6 move,
that term vanishes and both forms agree; any other motion (a rotation, a sideways
translation, Baxter) separates them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NoReturn

import numpy as np
import pinocchio as pin

from daejnea import _kernels as kn
from daejnea.core.checks import check_array
from daejnea.core.errors import (
    ParameterError,
    ShapeError,
    SingularConfiguration,
    UnreachableTrajectory,
)
from daejnea.planning.trajectory import ObjectTrajectory
from daejnea.system import ClosedChainSystem

__all__ = [
    "ClosedChainIK",
    "ClosedChainSolution",
    "IK_METHODS",
    "REDUNDANCY",
    "LIMIT_GAIN",
    "LIMIT_MARGIN",
]

IK_METHODS = ("exact", "paper")
#: The redundancy resolutions: the minimum-norm law (eq. 10) or the joint-limit null-space term.
REDUNDANCY = ("min-norm", "limits")
#: The joint-limit law's default gain [1/s] and flat middle band (a fraction of each joint's half range).
LIMIT_GAIN, LIMIT_MARGIN = 4.0, 0.5
IK_ORDER = 4
"""The IK returns q .. q^(4) (what the DA-EJNEA, eq. 55, needs)."""


# --------------------------------------------------------------------------- compiled IK step
# One kernel call per sample (``daejnea._kernels``, ik.hpp): Taylor step, Newton projection onto the
# closure, hand Jacobians, sigma_min and all IK levels for both arms, on the recursion's packed model.
# Instead of one forward recursion per level, the time derivatives of the hand Jacobians are built
# incrementally, level by level, from the spatial joint axes in world coordinates:
#
#     S_i = [o_i x z_i; z_i] (revolute) or [z_i; 0] (prismatic),   fixed in the parent body p, so
#     S_i^(m+1) = sum_k C(m, k) v_p^(k) x S_i^(m-k),   v_i = v_p + S_i q_i'  (spatial velocities),
#     p_e' = v_j,lin + omega_j x p_e  (hand origin, fixed in body j),
#     J_e column i = [S_i,lin + S_i,ang x p_e; S_i,ang]  (LOCAL_WORLD_ALIGNED, eq. 10),
#
# and J^(n) needs q .. q^(n) only, so level n (which gives q^(n+1)) has what it needs. Then
# drift_n = sum_{j=1..n} C(n, j) J^(j) q^(n+1-j) and tdrift_n = sum_{j=1..n} C(n, j) J^(j)T y^(n-j)
# are plain matrix products (the same terms frame_motion and the massless RNEA give).

_NO_PREV = np.zeros((5, 1))
_NO_VS = np.zeros((4, 6))


# --------------------------------------------------------------------------- the high-order IK


@dataclass(frozen=True, eq=False)
class ClosedChainSolution:
    """Joint trajectory of the closed chain on a time grid (all arrays, SI units).

    ``q`` (T, 5, nv): ``q_d .. q_d''''`` per sample; ``object_pose`` (T, 4, 4) ``oMc``;
    ``object_V`` (T, 4, 6) ``V_c .. V_c'''`` (base axes); ``closure_residual`` (T,)
    the worst hand pose error after projection, ``max(|log6| linear [m], angular
    [rad])`` over both hands; ``sigma_min`` (T, 2) the smallest singular value of
    each hand's Jacobian; ``method`` the IK form of levels 2..4.
    """

    t: np.ndarray
    q: np.ndarray
    object_pose: np.ndarray
    object_V: np.ndarray
    closure_residual: np.ndarray
    sigma_min: np.ndarray
    method: str


class ClosedChainIK:
    """High-order inverse kinematics of the dual-arm closed chain (eqs 8-13).

    Parameters
    ----------
    system:
        The :class:`~daejnea.system.ClosedChainSystem` (:meth:`daejnea.robots.DualArm.closed_chain`).
    method:
        ``"exact"`` (default): levels 2..4 are the exact derivatives of the
        minimum-norm velocity law. ``"paper"``: the level-by-level form (10)-(13).
    sigma_min_threshold:
        A hand Jacobian whose smallest singular value falls below this raises
        :class:`SingularConfiguration` [m/rad mixed units, as J].
    closure_tol:
        Required hand pose accuracy at every sample [m, rad].
    max_newton:
        Newton iterations allowed per sample before :class:`UnreachableTrajectory`.
    max_step:
        Longest Taylor step [s]; longer sample intervals are split in equal sub-steps.
    redundancy:
        ``"min-norm"`` (default, eq. 10) or ``"limits"``: the joint-limit null-space term (module
        docstring), with ``limit_gain`` ``k`` [1/s] and ``limit_margin`` ``m`` (the flat middle band,
        a fraction of each joint's half range, in [0, 1); the term vanishes at the system's ``q0``). Its
        limits are ``joint_limits`` (a :class:`~daejnea.robots.JointLimits`, e.g. the dual arm's
        ``limits``), else the model's position limits; a joint without two finite limits has no term.
    """

    def __init__(self, system: ClosedChainSystem, *, method: str = "exact",
                 sigma_min_threshold: float = 1e-3, closure_tol: float = 1e-10, max_newton: int = 12,
                 max_step: float = 2.5e-3, redundancy: str = "min-norm", limit_gain: float = LIMIT_GAIN,
                 limit_margin: float = LIMIT_MARGIN, joint_limits=None):
        if method not in IK_METHODS:
            raise ParameterError(f"method: {method!r} is not one of {', '.join(IK_METHODS)}")
        if redundancy not in REDUNDANCY:
            raise ParameterError(f"redundancy: {redundancy!r} is not one of {', '.join(REDUNDANCY)}")
        if redundancy == "limits" and method == "paper":
            raise ParameterError("redundancy 'limits' needs method 'exact': the paper's levels (eqs 10-13) are "
                                 "those of the minimum-norm law")
        if not (isinstance(limit_gain, (int, float)) and math.isfinite(limit_gain) and limit_gain >= 0):
            raise ParameterError(f"limit_gain: must be a finite number >= 0 [1/s], got {limit_gain!r}")
        if not (isinstance(limit_margin, (int, float)) and 0.0 <= limit_margin < 1.0):
            raise ParameterError(f"limit_margin: must be a number in [0, 1), got {limit_margin!r}")
        for name, val in (("sigma_min_threshold", sigma_min_threshold), ("closure_tol", closure_tol),
                          ("max_step", max_step)):
            if not (isinstance(val, (int, float)) and math.isfinite(val) and val > 0):
                raise ParameterError(f"{name}: must be a finite number > 0, got {val!r}")
        if not (isinstance(max_newton, int) and max_newton >= 1):
            raise ParameterError(f"max_newton: must be an integer >= 1, got {max_newton!r}")
        #: The :class:`~daejnea.system.ClosedChainSystem` it solves for.
        if not isinstance(system, ClosedChainSystem):
            raise ParameterError(f"system: expected a ClosedChainSystem (DualArm.closed_chain()), got "
                                 f"{type(system).__name__}")
        self.system = system
        self.method = method
        self.sigma_min_threshold = float(sigma_min_threshold)
        self.closure_tol = float(closure_tol)
        self.max_newton = max_newton
        self.max_step = float(max_step)
        self.redundancy = redundancy
        self.limit_gain = float(limit_gain) if redundancy == "limits" else 0.0
        self.limit_margin = float(limit_margin)
        #: The null-space term's rows (3, nv): the lower limits, the upper limits (inf: none) and ``q0`` (where
        #: the term vanishes); or None.
        self.bounds = self._joint_bounds(joint_limits) if redundancy == "limits" else None

    def _joint_bounds(self, limits) -> np.ndarray:
        if limits is not None:
            lo, hi = np.array(limits.lower, float), np.array(limits.upper, float)
        elif (model := self.system.model).nq == model.nv:
            lo, hi = np.array(model.lowerPositionLimit, float), np.array(model.upperPositionLimit, float)
        else:
            raise ParameterError(f"{self.system.name}: redundancy 'limits' needs one position per joint "
                                 f"(nq = {model.nq}, nv = {model.nv}) or joint_limits")
        none = ~(np.isfinite(lo) & np.isfinite(hi) & (np.abs(lo) < 1e10) & (np.abs(hi) < 1e10) & (hi > lo))
        lo[none], hi[none] = -np.inf, np.inf
        bounds = np.ascontiguousarray(np.stack([lo, hi, np.array(self.system.q0, float)]))
        bounds.setflags(write=False)
        return bounds

    def ik_params(self, *, h: float = 0.0, project: bool = True, levels: bool = True, paper: bool = False,
                  sigma: bool = True) -> kn.IkParams:
        """The kernel's :data:`~daejnea._kernels.IkParams` of this solver (one sample, ik.hpp)."""
        return kn.IkParams(h=h, project=project, levels=levels, target=0.1 * self.closure_tol,
                           tol=self.closure_tol, max_newton=self.max_newton, threshold=self.sigma_min_threshold,
                           paper=paper, want_sigma=sigma, limit_gain=self.limit_gain,
                           limit_margin=self.limit_margin)

    # ---------------------------------------------------------------- pieces

    def hand_velocities(self, oMc, Vs) -> np.ndarray:
        """``b^(n) = [V_a^(n); V_b^(n)]``, (K+1, 12), from the object pose and ``Vs`` (K+1, 6), K <= 4."""
        Vs = check_array("Vs", Vs, (None, 6))
        if not 1 <= Vs.shape[0] <= 5:
            raise ShapeError(f"Vs: 1 to 5 rows (V_c .. V_c^(4)), got {Vs.shape[0]}")
        b = np.empty((Vs.shape[0], 12))
        hands = self.system.hand_rows[0]
        kn.hand_velocities(check_array("oMc", oMc, (4, 4)), hands, Vs, b)  # ik.hpp
        return b

    def project(self, q, oMc, t: float = float("nan")) -> tuple[np.ndarray, float]:
        """Newton projection of ``q`` onto the closure ``oMk(q) = oMc kMc^-1`` (minimum-norm steps).

        Returns ``(q, residual)``; raises :class:`UnreachableTrajectory` if the residual
        stays above ``closure_tol`` after ``max_newton`` iterations.
        """
        q = check_array("q", q, (self.system.nv,))
        oMc = check_array("oMc", oMc, (4, 4))
        q, _qs, _qp, _sig, res = self._step(q, oMc, None, t, levels=False)
        return q, res

    def _step(self, q, oMc, Vs, t, taylor=None, *, project: bool = True, levels: bool = True,
              paper: bool = False, sigma: bool = True):
        """One compiled IK sample: ``(q, qs (5, nv) exact, qs paper or None, sigma_min (2,), residual)``.

        ``taylor = (qs_prev, h)`` first replaces ``q`` by the 4th-order Taylor step over ``h`` [s];
        ``project`` runs the Newton projection onto the closure; ``levels`` computes the
        derivative levels (else ``qs`` is None); ``sigma = False`` only tests the threshold
        (sigma_min is then NaN unless it raises).
        """
        arr, (hands, ii) = self.system.kernel, self.system.hand_rows
        nv = self.system.nv
        q = np.array(q, float)
        if taylor is None:
            qs_prev, h = _NO_PREV, 0.0
        else:
            qs_prev, h = taylor
        qs = np.empty((IK_ORDER + 1, nv))
        qp = np.empty((IK_ORDER + 1, nv)) if paper else qs
        out = np.empty(17)
        prm = self.ik_params(h=h, project=project, levels=levels, paper=paper, sigma=sigma)
        Vs = _NO_VS if Vs is None else np.ascontiguousarray(Vs, dtype=float)
        oMc = np.ascontiguousarray(oMc, dtype=float)
        kn.ik_step(arr.core, hands, ii, oMc, Vs, q, np.ascontiguousarray(qs_prev, dtype=float), prm, qs, qp,
                   out, self.bounds)  # ik.hpp
        sig, err, res, status = out[:2], out[2:14].reshape(2, 6), float(out[14]), kn.Status(int(out[15]))
        if status == kn.Status.FALLBACK:  # the projection met a hand error angle near pi, or a singular step
            self._raise_fallback(q, t)
        if status == kn.Status.UNCONVERGED:
            self._raise_unreachable(q, err, res, t)
        if status == kn.Status.SINGULAR:
            k = int(np.argmin(sig))
            if sig[k] < self.sigma_min_threshold:
                msg = (f"t = {t:.6g} s: hand {self.system.frames[k]!r} Jacobian is near singular: smallest singular "
                       f"value {sig[k]:.3g} < threshold {self.sigma_min_threshold:g}; the object trajectory "
                       f"drives arm {'ab'[k]} to a singular configuration")
            else:
                msg = (f"t = {t:.6g} s: the stacked hand Jacobians are rank deficient although each hand's is "
                       f"not (smallest singular values {sig[0]:.3g} (a), {sig[1]:.3g} (b)): the joints the arms "
                       f"share cannot serve both hands")
            exc = SingularConfiguration(msg)
            exc.time, exc.arm, exc.sigma_min = t, self.system.frames[k], float(sig[k])
            raise exc
        if not levels:
            return q, None, None, sig, res
        return q, qs, (qp if paper else None), sig, res

    def _raise_unreachable(self, q, err, worst, t) -> NoReturn:
        k = int(np.argmax([max(np.linalg.norm(e[:3]), np.linalg.norm(e[3:])) for e in err]))
        sig = self._sigmas(q)
        # err[k] = log6(oMk^-1 oMk_des): its linear part, in the hand's axes, points from the hand to
        # where the grasp wants it; rotated into the base axes
        s = self.system
        pin.framesForwardKinematics(s.model, s.data, q)
        gap = s.data.oMf[s.frame_ids[k]].rotation @ err[k][:3]
        dist, angle = float(np.linalg.norm(gap)), float(np.linalg.norm(err[k][3:]))
        toward = "" if dist == 0 else " towards [" + ", ".join(f"{x:.2f}" for x in gap / dist) + "] (base axes)"
        exc = UnreachableTrajectory(
            f"t = {t:.6g} s: hand {s.frames[k]!r} cannot reach its grasp on the object: it stays {dist:.3g} m "
            f"short of it{toward} and {angle:.3g} rad off in orientation after {self.max_newton} iterations of "
            f"the inverse kinematics (tolerance {self.closure_tol:g} m/rad; smallest Jacobian singular values "
            f"{sig[0]:.3g} (a), {sig[1]:.3g} (b)): the object pose is out of reach")
        exc.time, exc.arm, exc.sigma_min, exc.residual = t, self.system.frames[k], float(sig[k]), worst
        raise exc

    def _raise_fallback(self, q, t) -> NoReturn:
        """The projection cannot go on: a hand's orientation error near pi, or a singular Newton step."""
        sig = self._sigmas(q)
        k = int(np.argmin(sig))
        if sig[k] < self.sigma_min_threshold:
            exc: SingularConfiguration | UnreachableTrajectory = SingularConfiguration(
                f"t = {t:.6g} s: hand {self.system.frames[k]!r} Jacobian is near singular while the inverse "
                f"kinematics projects onto the grasp: smallest singular value {sig[k]:.3g} < threshold "
                f"{self.sigma_min_threshold:g}")
        else:
            exc = UnreachableTrajectory(
                f"t = {t:.6g} s: the inverse kinematics cannot project onto the grasp: a hand's orientation is "
                f"about pi rad from it, or the Newton step is singular (smallest Jacobian singular values "
                f"{sig[0]:.3g} (a), {sig[1]:.3g} (b)); the object trajectory jumps between samples")
            exc.residual = float("nan")
        exc.time, exc.arm, exc.sigma_min = t, self.system.frames[k], float(sig[k])
        raise exc

    def _sigmas(self, q, J=None, A=None) -> np.ndarray:
        """Smallest singular value of each hand's Jacobian: sqrt(lambda_min(J_k J_k^T))."""
        if A is None:
            J = self.system.hand_jacobians(q) if J is None else J
            A = J @ J.T
        lam = np.linalg.eigvalsh(np.stack((A[:6, :6], A[6:, 6:])))[:, 0]
        return np.sqrt(np.maximum(lam, 0.0))

    def derivatives(self, q, oMc, Vs, t: float = float("nan"), method: str | None = None):
        """``q .. q^(4)`` (5, nv) at one sample on the closure, and the hands' sigma_min (2,).

        ``q`` must already satisfy the closure for ``oMc``; ``Vs`` (4, 6) is
        ``V_c .. V_c'''``. ``method`` overrides the solver's (``"exact"``/``"paper"``).
        Raises :class:`SingularConfiguration` if a hand Jacobian's smallest singular
        value is below ``sigma_min_threshold``.
        """
        method = self.method if method is None else method
        if method not in IK_METHODS:
            raise ParameterError(f"method: {method!r} is not one of {', '.join(IK_METHODS)}")
        q = check_array("q", q, (self.system.nv,))
        oMc = check_array("oMc", oMc, (4, 4))
        Vs = check_array("Vs", Vs, (IK_ORDER, 6))
        qs, qs_paper, sig = self._levels(q, oMc, Vs, t, paper=(method == "paper"))
        return (qs if qs_paper is None else qs_paper), sig

    def _levels(self, q, oMc, Vs, t, paper: bool):
        """Exact levels (5, nv), the paper's levels (5, nv) or None, sigma_min (2,) (compiled)."""
        _q, qs, qp, sig, _res = self._step(q, oMc, Vs, t, project=False, paper=paper)
        return qs, qp, sig

    # ---------------------------------------------------------------- the whole grid

    def iterate(self, trajectory: ObjectTrajectory, times, q_init=None):
        """Yield ``(i, t, oMc, Vs, qs, residual, sigma_min)`` for every sample of ``times``.

        ``q_init`` (default the system's ``q0``) is projected onto the closure at the
        first sample. ``qs`` (5, nv) holds the levels of ``self.method``; ``q``
        always advances with the exact derivatives (4th-order Taylor step, then
        Newton projection), which is the integral of eq. (10) for both methods.
        """
        return self._iterate(trajectory, times, q_init, sigma=True)

    def sample_grid(self, trajectory: ObjectTrajectory,
                    times) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(times, subs, grid, poses, Vss)``: the checked sample times; the Taylor sub-steps of the
        interval ending at each sample (``subs[0]`` unused); every time the IK visits (the samples, and
        the sub-steps of intervals longer than ``max_step``) and the object's pose and ``V_c .. V_c'''``
        there, sampled from the trajectory in one call."""
        if not isinstance(trajectory, ObjectTrajectory):
            raise ParameterError(f"trajectory: expected an ObjectTrajectory, got {type(trajectory).__name__}")
        times = check_array("times", times, (None,))
        if times.size == 0:
            raise ShapeError("times: need at least one sample")
        if times.size > 1 and np.any(np.diff(times) <= 0.0):
            i = int(np.argmax(np.diff(times) <= 0.0))
            raise ParameterError(f"times: must be strictly increasing; times[{i}] = {times[i]} >= "
                                 f"times[{i + 1}] = {times[i + 1]}")
        subs = np.ones(times.size, np.int64)
        if times.size > 1:
            subs[1:] = np.maximum(1, np.ceil(np.diff(times) / self.max_step - 1e-9).astype(np.int64))
        # the grid: t_0, then per interval t_{i-1} + s h_i for s = 1 .. subs_i - 1, and t_i exactly
        reps = subs[1:]
        ends = np.cumsum(reps)
        s = np.arange(1, ends[-1] + 1 if reps.size else 1) - np.repeat(ends - reps, reps)
        grid = np.empty(1 + s.size)
        grid[0] = times[0]
        grid[1:] = np.repeat(times[:-1], reps) + s * np.repeat(np.diff(times) / reps, reps)
        grid[ends] = times[1:]
        poses, Vss = trajectory.sample_many(grid, IK_ORDER - 1)
        return times, subs, grid, np.ascontiguousarray(poses), np.ascontiguousarray(Vss)

    def sample(self, i: int, q, qs_prev, times, subs, g: int, grid, poses, Vss, *, sigma: bool = True):
        """Sample ``i`` from the IK state ``(q, qs_prev)`` with grid index ``g`` of the previous sample:
        ``(q, exact levels, the method's levels, residual, sigma_min, g)`` (the Taylor sub-steps first)."""
        taylor = None
        if i > 0:  # Taylor steps from the previous sample (sub-steps if long)
            h = (float(times[i]) - float(times[i - 1])) / subs[i]
            taylor = (qs_prev, h)
            for _ in range(1, subs[i]):
                g += 1
                q, qs_step, _, _, _ = self._step(q, poses[g], Vss[g], float(grid[g]), taylor,
                                                 sigma=False)  # Taylor, Newton, levels
                taylor = (qs_step, h)
            g += 1
        q, qs, qs_paper, sig, res = self._step(q, poses[g], Vss[g], float(times[i]), taylor,
                                               paper=self.method == "paper", sigma=sigma)
        return q, qs, (qs if qs_paper is None else qs_paper), res, sig, g

    def _iterate(self, trajectory, times, q_init=None, *, sigma: bool = True):
        """:meth:`iterate`; ``sigma = False`` yields NaN sigma_min (only the threshold is tested)."""
        times, subs, grid, poses, Vss = self.sample_grid(trajectory, times)
        q = self.system.q0 if q_init is None else q_init
        q = check_array("q_init", q, (self.system.nv,)).copy()
        qs_prev, g = None, 0
        for i, t in enumerate(times):
            q, qs_prev, qs, res, sig, g = self.sample(i, q, qs_prev, times, subs, g, grid, poses, Vss, sigma=sigma)
            yield i, float(t), poses[g], Vss[g], qs, res, sig

    def solve(self, trajectory: ObjectTrajectory, times, q_init=None, progress: bool | None = None
              ) -> ClosedChainSolution:
        """Run :meth:`iterate` over ``times`` and collect a :class:`ClosedChainSolution`."""
        from tqdm import tqdm

        times = check_array("times", times, (None,))
        T = times.size
        qs = np.empty((T, IK_ORDER + 1, self.system.nv))
        poses = np.empty((T, 4, 4))
        Vs = np.empty((T, IK_ORDER, 6))
        res = np.empty(T)
        sig = np.empty((T, 2))
        with tqdm(total=T, desc="closed-chain IK", disable=True if progress is False else None, leave=False) as bar:
            for i, _t, oMc, V, q, r, s in self.iterate(trajectory, times, q_init):
                qs[i], poses[i], Vs[i], res[i], sig[i] = q, oMc, V, r, s
                bar.update(1)
        return ClosedChainSolution(times.copy(), qs, poses, Vs, res, sig, self.method)
