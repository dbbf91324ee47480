"""A motion that excites every joint's motor side, its friction and the payload, within the robot's limits
(``daejnea excite``).

The object moves through waypoints around its initial pose, in phases drawn at random (seeded), each
along its own direction of the object's six coordinates (displacements along and rotations about the base
axes):

* sweeps: from one end of the range to the other at a constant speed, resting at each end (a velocity
  reversal through zero), at three speeds (slow ones near the Stribeck velocity, the friction's range of
  speeds that separates its viscous from its Coulomb part, and the motor inertia from both);
* shakes: fast reversals 0.16-0.3 s apart, which accelerate the light joints (the motor inertia's
  regressor).

The motion is planned with the DA-EJNEA and checked against the joint limits (position, velocity and the
motor torque's effort) and against the arms' singular configurations (:func:`singular_margin`): while it
is out of reach, crosses a limit or comes near a singularity, the amplitudes of the phases where it does
are scaled by 0.7 and the motion planned again (each phase keeps the largest amplitude it can; its timing
as given: the pass keeps its duration, the time scaling of :mod:`daejnea.planning.time_scaling` does not
stretch it). Several
draws are planned; the one kept is the draw whose worst joint is best determined
(:func:`excitation_score`: the standard errors that each joint's regression, the one
:func:`~daejnea.identification.motor.fit_motor_side` solves, would have on the planned motion, relative to
the identification's targets).
"""

from __future__ import annotations

import logging
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from daejnea.config.schema import param
from daejnea.core.errors import DaejneaError, ParameterError

__all__ = ["Excitation", "excitation_scenario", "excitation_score", "singular_margin", "undetermined_joints"]

log = logging.getLogger(__name__)

#: Sweep durations [s] from one end of the range to the other (three speeds).
SWEEP_TIMES = (3.0, 1.6, 0.8)
#: The relative standard errors the score divides by: the identification's targets (K, B, friction).
SCORE_TARGETS = {"stiffness": 5e-4, "motor_inertia": 1e-2, "viscous": 5e-2, "coulomb": 5e-2}
#: The friction levels the score assumes where the prior has none [N m s/rad, N m].
REFERENCE_FRICTION = {"viscous": 0.5, "coulomb": 1.0}
#: The least a hand Jacobian's smallest singular value may fall to, relative to the start (:func:`singular_margin`).
MIN_SINGULAR_MARGIN = 0.5
#: The encoder noise [rad] the score assumes: the deflection's noise, K times it in torque.
ENCODER_NOISE = 1e-5


@dataclass(frozen=True)
class Excitation:
    """The settings of an excitation motion (the flags of ``daejnea excite``, the defaults of
    :func:`excitation_scenario`): ``duration`` [s] (at least 2), ``dt`` [s], ``squeeze`` [N], ``seed``."""

    duration: float = param(20.0, kind="number", unit="s", minimum="> 0", help="the motion's duration (>= 2 s)")
    dt: float = param(1e-3, kind="number", unit="s", minimum="> 0", help="sampling and control period")
    squeeze: float = param(5.0, kind="number", unit="N", help="planned internal squeeze force")
    seed: int = param(0, kind="integer", minimum=0, help="the waypoints' random draw")


def joint_directions(robot, reach: float, turn: float) -> np.ndarray:
    """(nv, 6): per joint, the direction of the object's six coordinates (relative units: ``reach`` [m],
    ``turn`` [rad] each; max-abs 1) that moves that joint fastest at q0 (the closed chain's least-norm
    joint velocities of an object velocity, ``q'_k = J_k^+ V_k`` per arm, ``V_k`` the hand's twist)."""
    system = robot.closed_chain()
    q0 = np.asarray(robot.q0, float)
    J = system.hand_jacobians(q0)
    p_obj = system.object_pose(q0)[:3, 3]
    G = np.zeros((robot.nv, 6))
    scale = np.r_[np.full(3, reach), np.full(3, turn)]
    for k, fid in enumerate(system.frame_ids):
        r = system.data.oMf[fid].translation - p_obj  # the hand from the object's origin
        # the hand's twist [v + w x r; w] of the object's [v; w]
        T = np.block([[np.eye(3), -_skew(r)], [np.zeros((3, 3)), np.eye(3)]])
        idx = robot.arm_v_idx[k]
        G[idx] = np.linalg.pinv(J[6 * k:6 * k + 6, idx]) @ T
    G = G * scale
    norms = np.max(np.abs(G), axis=1, keepdims=True)
    return G / np.where(norms > 0, norms, 1.0)


def _skew(r: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])


def _waypoints(duration: float, rng, aims: np.ndarray) -> list[dict]:
    """Sweeps and shakes (module doc) in relative units (|xyz|, |rpy| <= 1), until ``duration - 0.6``; each
    phase's direction the next of ``aims`` (directions, (n, 6)) mixed with a random one."""
    out: list[dict] = []
    t = 0.0

    def add(dt: float, x: np.ndarray, stop: bool) -> bool:
        nonlocal t
        if t + dt > duration - 0.6:
            return False
        t += dt
        out.append({"t": round(t, 3), "xyz": [round(float(v), 5) for v in x[:3]],
                    "rpy": [round(float(v), 5) for v in x[3:]], "stop": stop, "phase": phase})
        return True

    phase = 0
    while t < duration - 0.6:
        d = aims[phase % len(aims)] * rng.choice([-1.0, 1.0]) + 0.3 * rng.uniform(-1.0, 1.0, 6)
        d = d / np.max(np.abs(d))
        if phase % 4 == 2:  # a shake: fast reversals about the initial pose
            n = int(rng.integers(4, 7))
            for i in range(n):
                if not add(float(rng.uniform(0.16, 0.3)), 0.6 * (-1) ** i * d * rng.uniform(0.5, 1.0), i == n - 1):
                    break
        else:  # a sweep: to one end, then constant speed to the other, a rest at each end
            period = SWEEP_TIMES[phase % len(SWEEP_TIMES)] * float(rng.uniform(0.85, 1.15))
            if not add(0.7, -d, True):
                break
            steps = max(3, int(round(period / 0.2)))
            for i in range(1, steps + 1):
                if not add(period / steps, -d + 2.0 * d * i / steps, i == steps):
                    break
        phase += 1
    out.append({"t": duration, "xyz": [0.0, 0.0, 0.0], "rpy": [0.0, 0.0, 0.0], "stop": False, "phase": phase})
    return out


def excitation_score(plan, robot, derivatives=None) -> np.ndarray:
    """Per joint, how well a log of the planned motion would determine its motor side: the largest of the
    standard errors of K, B, the viscous and the Coulomb friction that its regression
    (:func:`~daejnea.identification.motor.fit_motor_side`'s columns, on the sliding samples) would have under
    an encoder noise of :data:`ENCODER_NOISE` rad, each relative to its value (the prior's; for friction the
    prior's, else :data:`REFERENCE_FRICTION`) and to its target (:data:`SCORE_TARGETS`). Below 1: every
    parameter within its target. ``plan``: a :class:`~daejnea.planning.planner.Plan` of ``robot``; ``derivatives``: the
    identification's :class:`~daejnea.identification.motor.DerivativeFilter` (its cutoff and sliding velocity)."""
    from daejnea.identification.motor import DerivativeFilter

    flt = DerivativeFilter() if derivatives is None else derivatives
    slide_velocity, cutoff = flt.slide_velocity, flt.cutoff
    K, B = robot.elastic.vectors(robot.nv)
    losses = robot.elastic.losses.vectors(robot.nv)
    step = float(plan.t[1] - plan.t[0])
    correlated = max(1.0, 0.5 / (cutoff * step))
    th, dth, ddth = (plan.theta[:, i] for i in range(3))
    q, dq = plan.q[:, 0], plan.q[:, 1]
    out = np.empty(robot.nv)
    for k in range(robot.nv):
        rows = np.abs(dth[:, k]) >= slide_velocity
        w = dth[rows, k]
        A = np.stack([ddth[rows, k], w - dq[rows, k], th[rows, k] - q[rows, k], w, np.sign(w)], axis=1)
        if A.shape[0] < 2 * A.shape[1]:
            out[k] = math.inf
            continue
        sigma = K[k] * ENCODER_NOISE
        try:
            cov = sigma**2 * correlated * np.linalg.inv(A.T @ A)
        except np.linalg.LinAlgError:
            out[k] = math.inf
            continue
        se = np.sqrt(np.maximum(np.diag(cov), 0.0))
        values = {"motor_inertia": B[k], "stiffness": K[k],
                  "viscous": float(losses.viscous[k]) or REFERENCE_FRICTION["viscous"],
                  "coulomb": float(losses.coulomb[k]) or REFERENCE_FRICTION["coulomb"]}
        column = {"motor_inertia": 0, "stiffness": 2, "viscous": 3, "coulomb": 4}
        out[k] = max(se[column[n]] / values[n] / SCORE_TARGETS[n] for n in SCORE_TARGETS)
    return out


def singular_margin(plan, robot, *, every: float = 0.02) -> tuple[float, float]:
    """The smallest, over the planned motion (every ``every`` [s]) and the two hands, of the hand
    Jacobian's smallest singular value relative to its value at the motion's start: below 1 the motion
    brings an arm nearer a singular configuration than it starts (where its joints' speeds and
    accelerations peak, beyond what a log's derivatives follow); and the time [s] of that smallest."""
    system = robot.closed_chain()
    stride = max(1, int(round(every / float(plan.t[1] - plan.t[0]))))

    def smallest(q):
        J = system.hand_jacobians(q)
        return [np.linalg.svd(J[6 * k:6 * k + 6, robot.arm_v_idx[k]], compute_uv=False)[-1] for k in range(2)]

    start = smallest(plan.q[0, 0])
    ratios = [min(a / b for a, b in zip(smallest(q), start, strict=True)) for q in plan.q[::stride, 0]]
    i = int(np.argmin(ratios))
    return float(ratios[i]), float(plan.t[i * stride])


def undetermined_joints(robot) -> list[str]:
    """The joints whose K, B or friction an identified robot file leaves at the prior's: those its header's
    warnings name (``daejnea identify`` writes one per value the log does not determine), in the robot's
    order. A :class:`~daejnea.core.errors.ParameterError` if the robot was not written by ``identify``."""
    text = robot.robot_file_text or ""
    if "# identified by daejnea identify" not in text:
        raise ParameterError(f"excite --focus: {robot.robot_file} was not written by daejnea identify (its header "
                             f"records which joints the log left undetermined)")
    named = {line.split("warning: joint ", 1)[1].split(":", 1)[0] for line in text.splitlines()
             if line.startswith("#") and "warning: joint " in line}
    return [j for j in robot.joint_names if j in named]


def excitation_scenario(robot, *, duration: float = Excitation.duration, dt: float = Excitation.dt,
                        squeeze: float = Excitation.squeeze, seed: int = Excitation.seed, reach: float = 0.05,
                        turn: float = 0.3, attempts: int = 32, draws: int = 3,
                        focus=None):
    """``(waypoints, scenario, scale)``: an exciting waypoint motion of ``robot`` (a
    :class:`~daejnea.robots.DualArm`) for ``duration`` [s] (see the module doc), the
    :class:`~daejnea.study.scenario.Scenario` that runs it (the ``robust`` controller), and the
    smallest factor a phase's amplitudes were scaled by to stay within the limits (each phase is scaled on
    its own, by 0.7 at a time, where the motion fails). ``reach`` [m], ``turn`` [rad]:
    the largest displacement and rotation from the initial pose tried first; ``draws``: the number of
    random motions planned (from ``seed`` on), the one of the best worst-joint :func:`excitation_score`
    kept; ``focus``: joint names (e.g. :func:`undetermined_joints` of an identified robot file) that every
    phase aims at, and whose worst score chooses the draw (a second pass, aimed at what the first left
    undetermined)."""
    from daejnea.study.control import ControlSettings
    from daejnea.study.experiment import plan_scenario
    from daejnea.study.scenario import Scenario
    from daejnea.study.task import Task, Waypoint, WaypointMotion

    if not (math.isfinite(duration) and duration >= 2.0):
        raise ParameterError(f"excite: the duration must be at least 2 s, got {duration!r}")
    if isinstance(draws, bool) or not isinstance(draws, int) or draws < 1:
        raise ParameterError(f"excite: draws must be a positive integer, got {draws!r}")
    # a limit the robot crosses holding the object at rest (e.g. a URDF without its counterbalance) is
    # not the motion's doing: it is reported, not scaled away
    rest = Scenario(robot, Task(duration=1.0, dt=dt, squeeze=squeeze,
                                motion=WaypointMotion((Waypoint(1.0),))), ControlSettings(controllers=("robust",)))
    at_rest = {(v.joint, v.kind) for v in plan_scenario(rest, allow_violations=True).violations}
    for joint, kind in sorted(at_rest):
        log.warning("excite: joint %s crosses its %s limit at rest already (the check ignores it)", joint, kind)
    best = None
    last = None
    directions = joint_directions(robot, reach, turn)
    names = list(robot.joint_names)
    if focus is not None:
        unknown = [j for j in focus if j not in names]
        if unknown or not focus:
            raise ParameterError(f"excite: focus joints {list(focus)}: expected some of {', '.join(names)}")
    aimed = np.arange(robot.nv) if focus is None else np.array([names.index(j) for j in focus])
    order = aimed  # the joints the phases aim at, in turn: first every joint (or every focus joint)
    for draw in range(draws):
        base = _waypoints(duration, np.random.default_rng(seed + draw), directions[order])
        times = np.array([p["t"] for p in base])
        scales = np.ones(base[-1]["phase"] + 1)  # each phase's amplitude factor
        for _ in range(attempts):
            points = [{"t": p["t"], "stop": p["stop"],
                       "xyz": [float(reach * scales[p["phase"]] * x) for x in p["xyz"]],
                       "rpy": [float(turn * scales[p["phase"]] * r) for r in p["rpy"]]} for p in base]
            motion = WaypointMotion(tuple(Waypoint(p["t"], tuple(p["xyz"]), tuple(p["rpy"]), p["stop"])
                                          for p in points))
            scenario = Scenario(robot, Task(duration=duration, dt=dt, squeeze=squeeze, motion=motion,
                                            timing="as-given"),
                                ControlSettings(controllers=("robust",)))
            when: list[float | None] = []  # when the motion fails (None: somewhere)
            try:
                planned = plan_scenario(scenario, allow_violations=True, ignore=frozenset(at_rest))
            except DaejneaError as exc:
                last = str(exc)
                when.append(getattr(exc, "time", None))
            else:
                crossed = [v for v in planned.violations if (v.joint, v.kind) not in at_rest]
                when += [t for v in crossed for t in (v.first_time, v.time)]
                last = str(crossed[0]) if crossed else last
                if not crossed:
                    margin, at = singular_margin(planned.plan, robot)
                    if margin < MIN_SINGULAR_MARGIN:
                        last = (f"an arm comes near a singular configuration at t = {at:.3f} s (its hand Jacobian's "
                                f"smallest singular value at {margin:.2g} of its start)")
                        when.append(at)
                if not when:
                    score = np.full(robot.nv, -np.inf)
                    score[aimed] = excitation_score(planned.plan, robot)[aimed]
                    worst = float(np.max(score))
                    log.info("excite: draw %d (phase amplitudes x%.3g to x%.3g): worst joint %s, score %.3g",
                             seed + draw, scales.min(), scales.max(), robot.joint_names[int(np.argmax(score))], worst)
                    if best is None or worst < best[0]:
                        best = (worst, points, scenario, float(scales.min()))
                    # the next draw aims twice as often at the joints this one determines worst
                    weak = np.argsort(-score)[:max(1, aimed.size // 3)]
                    order = np.r_[aimed, weak, weak]
                    break
            # the phases around each failure (the one it happens in, the one before: the spline joins
            # them) are scaled by 0.7; a failure at no known time scales every phase
            hit: set[int] = set()
            for t in when:
                if t is None:
                    hit.update(range(scales.size))
                    continue
                i = min(int(np.searchsorted(times, t)), len(base) - 1)
                hit.update({base[i]["phase"], base[max(i - 1, 0)]["phase"]})
            log.info("excite: %s; the amplitudes of phase(s) %s x0.7", last, sorted(hit))
            scales[sorted(hit)] *= 0.7
    if best is None:
        raise DaejneaError(f"excite: no motion within the limits of robot {robot.name!r} after {attempts} tries (the "
                           f"last: {last}); check q0's distance to the joint limits")
    return best[1], best[2], best[3]


def scenario_text(robot, points: list[dict], *, duration: float, dt: float, squeeze: float, out: Path,
                  seed: int, scale: float) -> str:
    """The scenario file (TOML) of an excitation motion, its robot named relative to ``out``."""
    from daejnea.robots.builtin import BUILTIN_ROBOTS, builtin_robot_file

    builtin = [n for n in BUILTIN_ROBOTS if robot.robot_file is not None
               and Path(robot.robot_file).resolve() == builtin_robot_file(n).resolve()]
    spec = builtin[0] if builtin else robot.name
    if robot.robot_file is not None and not builtin:
        rel = os.path.relpath(robot.robot_file, Path(out).resolve().parent)
        spec = rel if not rel.startswith("..") else str(robot.robot_file)
    lines = [f"# an excitation motion for identification, written by daejnea excite (seed {seed}, amplitudes "
             f"scaled phase by phase, by x{scale:.3g} at the least, to stay within the limits)",
             "# run it on the robot (or `daejnea simulate --scenario THIS`), then `daejnea identify` its log",
             f'robot = "{spec}"', "", "[task]", f"duration = {duration!r}", f"dt = {dt!r}", f"squeeze = {squeeze!r}"]
    for p in points:
        lines += ["", "[[task.waypoints]]", f"t = {p['t']!r}", f"xyz = {[round(x, 6) for x in p['xyz']]}",
                  f"rpy = {[round(r, 6) for r in p['rpy']]}"]
        if p["stop"]:
            lines.append("stop = true")
    lines += ["", "[control]", 'controllers = ["robust"]', ""]
    return "\n".join(lines)
