"""Time scaling of a task under the drives' limits: a uniform retiming of the object's path.

The object's path (the waypoints, their order and shape) is kept; its timing is stretched or shrunk by
one factor ``c``: the retimed motion is ``x_c(t) = x(c t)`` over the duration ``T / c``. The IK's
velocity law is time invariant under it (the minimum-norm law, eq. 10, is; the joint-limit null-space
term takes the gain ``c k``, :mod:`daejnea.planning.ik`), so the joint path is the same and the k-th
derivative of ``q`` scales as ``c^k``:

- position limits do not depend on ``c`` (a path that crosses one is refused whatever its timing);
- velocity ``|q'| c <= v_max``: a closed-form bound on ``c``;
- the motor torque ``tau = B theta'' + tau_e`` (eq. 45) with ``theta'' = q'' + tau_e''/K`` depends on
  the link motion up to ``q''''``: its terms scale as ``c^0`` (gravity, the squeeze), ``c^2`` and
  ``c^4`` (the motor inertia times the snap), its rate as ``c^1 .. c^5``.

The torque's terms are not separated: each candidate timing is planned in full (the DA-EJNEA, eq. 55)
and its limits checked on the plan's grid, the motor torque rate as the central difference of the
planned torque (its exact value needs ``q^(5)``, which the plan does not carry). The search is over the
number of periods ``N`` of the retimed task (its duration ``N dt``, so ``c = T / (N dt)``): a first guess
from the closed-form bounds (velocity exactly, ``c^2`` for the torque, ``c^3`` for its rate), steps by
the same rule until a feasible and an infeasible timing bracket the answer, then bisection on ``N`` to
:data:`RESOLUTION` of the duration.

``timing`` (``[task] timing``):

- ``"as-given"``: the task's own timing, checked;
- ``"scaled"``: the task's timing if it is within every limit, else the shortest stretch of it that is
  (at most :data:`MAX_STRETCH` times the duration);
- ``"fastest"``: the shortest duration within every limit (down to 1/:data:`MAX_STRETCH` of the task's).

A task that no timing makes feasible is refused with one line (:class:`~daejnea.core.errors.LimitsExceeded`):
which joint, which limit, where on the path (the time and the fraction of the path), by how much.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from daejnea.core.errors import LimitsExceeded, ParameterError
from daejnea.robots.limits import JointLimits, LimitViolation

if TYPE_CHECKING:
    from daejnea.planning.planner import Plan

__all__ = ["MAX_STRETCH", "RESOLUTION", "TIMINGS", "Retiming", "limit_ratios", "refusal", "retime",
           "torque_rate", "violations", "within_margin"]

log = logging.getLogger(__name__)

#: The timings of a task (``[task] timing``, the module docstring).
TIMINGS = ("as-given", "scaled", "fastest")
#: The longest stretch (and the largest speed-up) of a task's duration that the search tries.
MAX_STRETCH = 16.0
#: The search stops when the feasible and infeasible durations are this close (a fraction of the duration).
RESOLUTION = 0.01
#: The order of each limit kind in the time-scale factor c (a bound ``ratio * c^order <= 1`` guides the search).
_ORDER = {"velocity": 1.0, "effort": 2.0, "torque_rate": 3.0}


def torque_rate(t: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """The motor torque rate (T, nv) [N m/s]: central differences of ``tau`` (T, nv) on the grid ``t``
    (one-sided, second order, at the ends)."""
    if t.size < 3:
        return np.zeros_like(tau)
    return np.gradient(tau, t, axis=0, edge_order=2)


def violations(limits: JointLimits, plan, ignore: frozenset = frozenset()) -> list[LimitViolation]:
    """Every limit the plan crosses: position, velocity, motor torque (effort) and its rate (but the
    ``(joint, kind)`` pairs of ``ignore``)."""
    found = limits.check(plan.t, plan.q[:, 0], plan.q[:, 1], plan.tau, torque_rate(plan.t, plan.tau))
    return [v for v in found if (v.joint, v.kind) not in ignore]


def limit_ratios(limits: JointLimits, plan, ignore: frozenset = frozenset()) -> dict[str, float]:
    """The worst ``|value| / limit`` over the samples and joints, per kind (velocity, effort, torque_rate;
    0 where no joint has that limit; the ``(joint, kind)`` pairs of ``ignore`` left out)."""
    out = {}
    for kind, x, lim in (("velocity", plan.q[:, 1], limits.velocity), ("effort", plan.tau, limits.effort),
                         ("torque_rate", torque_rate(plan.t, plan.tau), limits.torque_rate)):
        finite = np.isfinite(lim) & np.array([(name, kind) not in ignore for name in limits.names])
        out[kind] = float(np.max(np.abs(x[:, finite]) / lim[finite])) if np.any(finite) else 0.0
    return out


@dataclass(frozen=True, eq=False)
class Retiming:
    """The outcome of :func:`retime`: ``periods`` (the retimed task's duration is ``periods * dt``),
    ``factor`` ``c = T / (periods dt)`` (> 1 faster), the retimed ``plan`` and its ``violations`` (empty
    unless no timing is feasible), and ``tried`` the number of plans the search ran."""

    periods: int
    factor: float
    plan: Plan
    violations: list
    tried: int


def within_margin(limits: JointLimits, margin: float, rest: np.ndarray | None = None) -> JointLimits:
    """The limits the time scaling aims at, ``margin`` (``[task] limit_margin``) kept free for the closed loop:
    every velocity and torque-rate limit times ``1 - margin``; the effort limit less ``margin`` times the part
    of it that the motor torque at rest ``rest`` (nv,) [N m] leaves (gravity and the squeeze hold the object
    whatever the timing: ``e - margin (e - |rest|)``, ``(1 - margin) e`` without ``rest``); the position limits
    as they are (the path's, which no timing changes)."""
    if not 0.0 <= margin < 1.0:
        raise ParameterError(f"limit_margin: {margin!r} is not a fraction in [0, 1)")
    if margin == 0.0:
        return limits
    e = limits.effort
    held = np.zeros(e.size) if rest is None else np.minimum(np.abs(rest), e)
    return replace(limits, velocity=(1.0 - margin) * limits.velocity,
                   effort=np.where(np.isfinite(e), e - margin * (np.where(np.isfinite(e), e, 0.0) - held), e),
                   torque_rate=(1.0 - margin) * limits.torque_rate)


def retime(plan_of: Callable[[int], Plan], limits: JointLimits, periods: int, timing: str, *,
           ignore: frozenset = frozenset(), margin: float = 0.0, max_stretch: float = MAX_STRETCH) -> Retiming:
    """The timing of a task under ``limits`` (but the ``(joint, kind)`` pairs of ``ignore``). ``plan_of(N)``
    plans the task retimed to ``N`` periods (the given timing is ``periods``); ``timing`` one of
    :data:`TIMINGS`. ``"scaled"`` and ``"fastest"`` aim at the drive limits less ``margin``
    (:func:`within_margin`, the torque at rest that of the task's own plan's first sample); the outcome's
    ``violations`` are those of the limits themselves (``"as-given"`` is checked against them alone).
    ``max_stretch`` (> 1): the longest stretch and the largest speed-up tried; a task that needs more is
    returned at that stretch, with its violations."""
    if timing not in TIMINGS:
        raise ParameterError(f"timing: {timing!r} is not one of {', '.join(TIMINGS)}")
    if not (math.isfinite(max_stretch) and max_stretch > 1.0):
        raise ParameterError(f"max_stretch: {max_stretch!r} is not a finite number > 1")
    target = limits
    found: dict[int, tuple[list, list, dict]] = {}  # per N tried: its violations, those of target, target ratios
    kept: dict[int, Plan] = {}  # the plans still needed: the latest feasible one and the latest tried

    def check(n: int, plan: Plan) -> None:
        bad = violations(target, plan, ignore)
        real = bad if target is limits else violations(limits, plan, ignore)
        found[n] = (real, bad, limit_ratios(target, plan, ignore))

    def attempt(n: int) -> bool:
        if n not in found:
            plan = plan_of(n)
            check(n, plan)
            for m in [m for m in kept if found[m][1] or not found[n][1]]:
                del kept[m]
            kept[n] = plan
        return not found[n][1]

    def guess(n: int) -> int:  # the closed-form bounds of the plan at n: ratio (T / (n' dt))^k <= ratio (n/n')^k
        need = max((v ** (1.0 / _ORDER[k]) for k, v in found[n][2].items() if v > 0), default=0.0)
        return max(1, math.ceil(n * need * (1.0 + 0.5 * RESOLUTION)))

    def done(n: int) -> Retiming:
        if found[n][1] and not found[n][0]:
            log.warning("time scaling (%s): %d periods cross the limits less the margin %g but none of the "
                        "limits themselves", timing, n, margin)
        return Retiming(n, periods / n, kept[n], found[n][0], len(found))

    feasible = attempt(periods)
    if timing == "as-given":
        return done(periods)
    if margin > 0.0:  # the task's own plan checked again, against the limits less the margin
        target = within_margin(limits, margin, kept[periods].tau[0])
        check(periods, kept[periods])
        feasible = not found[periods][1]
    if timing == "scaled" and feasible:
        return done(periods)
    if any(v.kind == "position" for v in found[periods][1]):  # the path's: no timing helps
        return done(periods)
    longest, shortest = math.ceil(periods * max_stretch), max(1, math.floor(periods / max_stretch))
    # the smallest feasible N (the limits grow as N shrinks): a bracket bad < good, bad infeasible
    good: int | None = periods if feasible else None
    bad: int | None = None if feasible else periods
    factor = 1.0  # every step after the first at least doubles (halves) the duration
    while good is None:  # too fast: longer
        assert bad is not None
        n = min(longest, max(guess(bad), math.ceil(bad * factor), bad + 1))
        if attempt(n):
            good = n
        elif n >= longest:
            return done(n)
        else:
            bad, factor = n, 2.0
    while bad is None:  # within every limit (fastest): shorter
        n = max(shortest, min(guess(good), math.floor(good / factor), good - 1))
        if n >= good:
            return done(good)
        if attempt(n):
            good, factor = n, 2.0
            if n <= shortest:
                return done(n)
        else:
            bad = n
    step = max(1, math.floor(RESOLUTION * periods))
    probe = good - step  # a guess is close from above: try just below it first
    while good - bad > step:
        mid = probe if bad < probe < good else (good + bad) // 2
        probe = -1
        if attempt(mid):
            good = mid
        else:
            bad = mid
    log.info("time scaling (%s): %d -> %d periods (factor %.4g) after %d plans", timing, periods, good,
             periods / good, len(found))
    return done(good)


def refusal(bad: list[LimitViolation], duration: float, given: float, timing: str, allow: str) -> LimitsExceeded:
    """The one-line error of a plan that crosses limits: the worst violation (relative to its limit), where on
    the path, by how much, at which timing; ``allow`` names the way to accept it anyway."""
    v = max(bad, key=lambda v: abs(v.value - v.limit) / max(abs(v.limit), 1e-300) if v.kind != "position"
            else math.inf)
    unit = {"position": "rad", "velocity": "rad/s", "effort": "N m", "torque_rate": "N m/s"}[v.kind]
    where = f"at t = {v.time:.3f} s ({100.0 * v.time / duration:.1f}% of the path)" if duration > 0 else ""
    why = ("a position limit is the path's: no timing avoids it" if v.kind == "position"
           else f"timing {timing!r}, duration {duration:g} s" + (f" ({duration / given:.3g}x the task's)"
                                                                  if duration != given else ""))
    more = f"; {len(bad) - 1} more limit(s) crossed" if len(bad) > 1 else ""
    exc = LimitsExceeded(f"plan refused: joint {v.joint}: {v.kind.replace('_', ' ')} limit {abs(v.limit):.4g} {unit} "
                         f"exceeded by {abs(v.value - v.limit):.4g} {unit} {where} ({why}){more}; {allow}")
    exc.violation, exc.violations = v, list(bad)
    return exc
