"""Joint limits of a dual arm, and the check of a motion against them.

Position and velocity limits apply to the link coordinates ``q`` (the joint angles the URDF
describes); effort limits apply to the motor torque ``tau`` (eq. 45, what the actuator delivers), and
torque-rate limits to its time derivative ``tau'`` (what the drive's current loop allows). The limits come
from the URDF and may be overridden per joint by the robot file (the torque rate only from there).
"""

from __future__ import annotations

from dataclasses import dataclass
from types import MappingProxyType

import numpy as np

from daejnea.core.checks import check_array
from daejnea.core.errors import ShapeError

__all__ = ["JointLimits", "LimitViolation", "format_violations"]


@dataclass(frozen=True)
class LimitViolation:
    """The worst excursion of one joint beyond one limit: ``kind`` is "position", "velocity", "effort"
    or "torque_rate"; ``value`` the worst value reached, ``limit`` the bound it crossed (same sign), ``time``
    [s] when; ``first_time`` [s] when the limit was first crossed; ``samples`` how many samples exceed it."""

    joint: str
    kind: str
    value: float
    limit: float
    time: float
    first_time: float
    samples: int

    def __str__(self) -> str:
        unit = {"position": "rad", "velocity": "rad/s", "effort": "N m", "torque_rate": "N m/s"}[self.kind]
        return (f"joint {self.joint}: {self.kind.replace('_', ' ')} {self.value:.4g} {unit} beyond its limit "
                f"{self.limit:.4g} {unit} at t = {self.time:.3f} s (first at {self.first_time:.3f} s, "
                f"{self.samples} samples)")


@dataclass(frozen=True, eq=False)
class JointLimits:
    """Limits of every joint, in velocity order (nv,): ``lower``, ``upper`` position [rad or m],
    ``velocity`` [rad/s or m/s], ``effort`` [N m or N], ``torque_rate`` [N m/s or N/s] (default none);
    ``inf`` where there is none (continuous joints, limits the URDF does not give). ``names`` (nv,);
    ``origin`` joint -> "urdf" or "robot file" per limit kind (for display)."""

    names: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray
    origin: MappingProxyType
    torque_rate: np.ndarray = None  # type: ignore[assignment]  # None: inf for every joint

    def __post_init__(self):
        n = len(self.names)
        if self.torque_rate is None:
            object.__setattr__(self, "torque_rate", np.full(n, np.inf))
        for key in ("lower", "upper", "velocity", "effort", "torque_rate"):
            a = np.array(getattr(self, key), float)
            if a.shape != (n,) or np.any(np.isnan(a)):
                raise ShapeError(f"JointLimits.{key}: expected {n} numbers, got {a!r}")
            a.setflags(write=False)
            object.__setattr__(self, key, a)

    def check(self, t, q=None, dq=None, tau=None, dtau=None) -> list[LimitViolation]:
        """Every limit crossed by a motion sampled at ``t`` (T,): ``q``, ``dq`` (T, nv) link positions and
        velocities, ``tau`` (T, nv) motor torques, ``dtau`` (T, nv) their rates (each optional). One
        :class:`LimitViolation` per joint and kind, the worst sample."""
        t = check_array("t", t, (None,))
        n = len(self.names)
        out = []
        for kind, x, lo, hi in (("position", q, self.lower, self.upper),
                                ("velocity", dq, -self.velocity, self.velocity),
                                ("effort", tau, -self.effort, self.effort),
                                ("torque_rate", dtau, -self.torque_rate, self.torque_rate)):
            if x is None:
                continue
            x = np.asarray(x, float)
            if x.shape != (t.size, n):
                raise ShapeError(f"limit check: {kind} samples must have shape ({t.size}, {n}), got {x.shape}")
            over = np.maximum(x - hi, lo - x)  # > 0 beyond a bound
            for k in np.flatnonzero(np.any(over > 0, axis=0)):
                col = over[:, k]
                i = int(np.nanargmax(col))
                bad = np.flatnonzero(col > 0)
                limit = hi[k] if x[i, k] > hi[k] else lo[k]
                out.append(LimitViolation(self.names[k], kind, float(x[i, k]), float(limit), float(t[i]),
                                          float(t[bad[0]]), int(bad.size)))
        return out


def format_violations(violations, what: str, *, most: int = 4) -> list[str]:
    """Lines that report ``violations`` of ``what`` (e.g. "plan", "fl run") for the command line.

    Up to ``most`` violations are listed one a line; more (a diverging run crosses every limit) are
    summarized: the first one crossed, then how many of each kind on how many joints."""
    if not violations:
        return [f"{what}: within every joint limit"]
    head = [f"{what}: {len(violations)} limit violation(s):"]
    if len(violations) <= most:
        return head + [f"  {v}" for v in violations]
    first = min(violations, key=lambda v: v.first_time)
    kinds = {k: sum(v.kind == k for v in violations) for k in ("position", "velocity", "effort", "torque_rate")}
    joints = len({v.joint for v in violations})
    return head + [f"  the first: {first}",
                   f"  in all: {', '.join(f'{k} {n}' for k, n in kinds.items() if n)} on {joints} joints "
                   "(each with its worst value in the results JSON)"]
