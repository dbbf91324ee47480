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

The pass is built phase by phase, section by section (a section runs from one rest to the next: a sweep's
way to its start, the sweep; a shake's way to its first point, the shake; each starts and ends at rest,
so its plan, from where the last one ends, is that stretch of the whole pass's plan). Each section is
planned with the DA-EJNEA and timed by the planner's time scaling
(:func:`~daejnea.planning.time_scaling.retime`, timing ``"scaled"`` with the task's default headroom
:data:`~daejnea.study.task.LIMIT_MARGIN`): its own timing if it is within the drives' limits, else the
shortest uniform stretch of it that is (velocity, motor torque, motor torque rate); its path and
amplitude are kept. Only what no timing changes is met by its amplitude: a phase whose path crosses a
position limit, leaves the arms' reach or comes near a singular configuration (:func:`singular_margin`)
is scaled by 0.7 and planned again. The pass keeps its duration: a stretched phase that would not leave
the return to the initial pose its :data:`RETURN_TIME` is scaled by 0.7 too (a smaller motion needs less
stretch), the pass is full when the next phase does not fit at its own timing (the segments of it that do
end the pass), and the return takes what is left (a return that crosses a limit takes the last phase's
time as well). Several draws are planned; the one kept is the draw whose worst joint is best determined
(:func:`excitation_score`: the standard errors that each joint's regression, the one
:func:`~daejnea.identification.motor.fit_motor_side` solves, would have on the planned motion, relative
to the identification's targets).
"""

from __future__ import annotations

import logging
import math
import os
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from daejnea.config.schema import param
from daejnea.core.errors import DaejneaError, ParameterError
from daejnea.planning.time_scaling import MAX_STRETCH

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
#: The least time [s] a pass keeps for its return to the initial pose (at rest at its end).
RETURN_TIME = 0.6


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


def _phase_segments(rng, aims: np.ndarray, phase: int) -> list[tuple[float, np.ndarray, bool]]:
    """Phase ``phase`` of a pass (module doc) in relative units (|xyz|, |rpy| <= 1): its segments ``(duration
    [s], pose (6,), stop)`` at its own timing, the last one at rest; its direction the next of ``aims``
    (directions, (n, 6)) mixed with a random one."""
    d = aims[phase % len(aims)] * rng.choice([-1.0, 1.0]) + 0.3 * rng.uniform(-1.0, 1.0, 6)
    d = d / np.max(np.abs(d))
    if phase % 4 == 2:  # a shake: fast reversals about the initial pose
        n = int(rng.integers(4, 7))
        return [(float(rng.uniform(0.16, 0.3)), 0.6 * (-1) ** i * d * rng.uniform(0.5, 1.0), i in (0, n - 1))
                for i in range(n)]
    # a sweep: to one end, then constant speed to the other, a rest at each end
    period = SWEEP_TIMES[phase % len(SWEEP_TIMES)] * float(rng.uniform(0.85, 1.15))
    steps = max(3, int(round(period / 0.2)))
    return [(0.7, -d, True)] + [(period / steps, -d + 2.0 * d * i / steps, i == steps) for i in range(1, steps + 1)]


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


def singular_margin(plan, robot, *, every: float = 0.02, reference=None) -> tuple[float, float]:
    """The smallest, over the planned motion (every ``every`` [s]) and the two hands, of the hand
    Jacobian's smallest singular value relative to its value at ``reference`` (a configuration (nv,); by
    default the motion's start): below 1 the motion brings an arm nearer a singular configuration than it
    starts (where its joints' speeds and accelerations peak, beyond what a log's derivatives follow); and
    the time [s] of that smallest."""
    system = robot.closed_chain()
    stride = max(1, int(round(every / float(plan.t[1] - plan.t[0]))))

    def smallest(q):
        J = system.hand_jacobians(q)
        return [np.linalg.svd(J[6 * k:6 * k + 6, robot.arm_v_idx[k]], compute_uv=False)[-1] for k in range(2)]

    start = smallest(plan.q[0, 0] if reference is None else np.asarray(reference, float))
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


@dataclass
class _Pass:
    """A pass being built (:func:`excitation_scenario`): its waypoints so far (absolute times [s], the
    object's pose in metres and radians), the periods its phases take (``ends[i]``: phase i ends at
    ``ends[i] dt``), the configuration there (``q_end``), each phase's amplitude factor and stretch."""

    points: list
    ends: list
    q_end: list
    amplitudes: list
    stretches: list


def _sections(segments) -> list[list]:
    """A phase's segments cut at its rests: the sections from one rest to the next (each ends at rest)."""
    out, cur = [], []
    for seg in segments:
        cur.append(seg)
        if seg[2]:
            out.append(cur)
            cur = []
    return out + ([cur] if cur else [])


def _section_points(section, t0: float, seconds: float, amplitude: float, reach: float, turn: float,
                    phase: int) -> list[dict]:
    """A section's waypoints from ``t0`` [s], its own timing (``section``, segments of :func:`_phase_segments`)
    stretched uniformly to ``seconds``: dicts ``t`` [s], ``xyz`` [m], ``rpy`` [rad], ``stop``, ``phase``,
    ``amplitude`` and ``stretch`` (1 here; the caller sets it)."""
    own = float(sum(d for d, _, _ in section))
    out, t = [], 0.0
    for d, x, stop in section:
        t += d
        out.append({"t": round(t0 + seconds * t / own, 9), "stop": bool(stop), "phase": phase,
                    "stretch": 1.0, "amplitude": amplitude, "xyz": [float(reach * amplitude * v) for v in x[:3]],
                    "rpy": [float(turn * amplitude * v) for v in x[3:]]})
    out[-1]["t"] = round(t0 + seconds, 9)
    return out


def _motion(points):
    from daejnea.study.task import Waypoint, WaypointMotion

    return WaypointMotion(tuple(Waypoint(p["t"], tuple(p["xyz"]), tuple(p["rpy"]), p["stop"]) for p in points))


def _build_pass(robot, planner, at_rest: frozenset, rng, aims: np.ndarray, *, duration: float, dt: float,
                reach: float, turn: float, attempts: int, max_stretch: float,
                start_sigma_at) -> tuple[_Pass, str | None]:
    """One pass: phase after phase (:func:`_phase_segments`), each section of it (from one rest to the next)
    planned from where the last ends and timed by :func:`~daejnea.planning.time_scaling.retime`
    (``"scaled"``, the task's headroom): stretched where a velocity, effort or torque-rate limit needs it,
    up to ``max_stretch``. A phase whose path crosses a position limit, leaves the reach, comes near a
    singular configuration, needs a longer stretch or, stretched, would not leave the return its time, has
    its amplitude scaled by 0.7 and is planned again (``attempts`` times at most); the pass is full when the
    next phase does not fit at its own timing (that phase cut to the segments that do, the last one at rest).
    Then the return to the initial pose, at rest at ``duration``.
    Returns the pass and the last failure's description (or None)."""
    from daejnea.core.errors import SingularConfiguration, UnreachableTrajectory
    from daejnea.planning.time_scaling import retime
    from daejnea.study.task import LIMIT_MARGIN

    total = round(duration / dt)
    reserve = math.ceil(RETURN_TIME / dt - 1e-9)
    built = _Pass([], [0], [np.asarray(robot.q0, float)], [], [])
    last: str | None = None
    initial = planner.initial_object_pose()

    def own_periods(segments) -> int:
        return max(1, round(float(sum(d for d, _, _ in segments)) / dt))

    back = [(1.0, np.zeros(6), True)]  # the way back to the initial pose

    def place(segments, phase: int, room: int, scaled: bool, given: int | None = None):
        """Phase ``phase`` placed after the pass, its way back to the initial pose after it within ``room``
        periods: ``(periods, points, q at its end, amplitude)``, or None (``scaled``: its amplitude tried
        smaller). ``given``: the way back itself over ``given`` periods."""
        nonlocal last
        amplitude = 1.0
        for _ in range(attempts):
            points: list[dict] = []
            n0, q = built.ends[-1], built.q_end[-1]
            failed = None
            sections: list[tuple[list, int | None]] = [(back, given)] if given is not None else [
                (s, None) for s in _sections(segments)] + [(back, reserve)]  # the way back: checked, not kept
            for k, (section, fixed) in enumerate(sections):
                def plan_of(n: int, a: float = amplitude, start: int = n0, q_init=q, sec=section,
                            before=built.points + points):
                    motion = _motion(before + _section_points(sec, start * dt, n * dt, a, reach, turn, phase))
                    return planner.plan(motion.trajectory(initial), dt * (start + np.arange(n + 1)),
                                        q_init=q_init, progress=False)

                own = own_periods(section) if fixed is None else fixed
                # the longest stretch that leaves the way back its least time (the search stops there)
                free = room - (n0 - built.ends[-1]) - (reserve if k < len(sections) - 1 else 0)
                longest = min(max_stretch, free / own)
                try:
                    timed = retime(plan_of, robot.limits, own, "scaled" if longest > 1.0 + 1e-9 else "as-given",
                                   ignore=at_rest, margin=LIMIT_MARGIN, max_stretch=max(longest, 1.0 + 1e-9))
                except (UnreachableTrajectory, SingularConfiguration) as exc:
                    failed = str(exc)
                    break
                ratio, at = singular_margin(timed.plan, robot, reference=start_sigma_at)
                if timed.violations:
                    failed = str(timed.violations[0])
                elif ratio < MIN_SINGULAR_MARGIN:
                    failed = (f"an arm comes near a singular configuration at t = {at:.3f} s (its hand Jacobian's "
                              f"smallest singular value at {ratio:.2g} of its start)")
                elif n0 + timed.periods - built.ends[-1] > room:
                    failed = f"stretched, it does not fit in the {room * dt:.3g} s left"
                if failed:
                    break
                if given is None and k == len(sections) - 1:
                    break  # the way back fits after the phase
                points += [{**p, "stretch": timed.periods / own if given is None else 1.0}
                           for p in _section_points(section, n0 * dt, timed.periods * dt, amplitude, reach, turn,
                                                    phase)]
                n0, q = n0 + timed.periods, np.array(timed.plan.q[-1, 0])
            if failed is None:
                return n0 - built.ends[-1], points, q, amplitude
            last = f"phase {phase}: {failed}"
            if not scaled:
                return None
            log.info("excite: %s; its amplitude x0.7", last)
            amplitude *= 0.7
        return None

    phase = 0
    while True:
        segments = _phase_segments(rng, aims, phase)
        room = total - built.ends[-1]
        full = own_periods(segments) + reserve > room
        if full:  # the last phase: cut to the segments that fit at its own timing, the last one at rest
            fit = np.cumsum([d for d, _, _ in segments]) <= (room - reserve) * dt
            if fit.sum() < 2:
                break
            segments = segments[:int(fit.sum())]
            segments[-1] = (segments[-1][0], segments[-1][1], True)
        own = own_periods(segments)
        placed = place(segments, phase, room, True)
        if placed is None:
            break
        n, points, q, amplitude = placed
        built.points += points
        built.ends.append(built.ends[-1] + n)
        built.q_end.append(q)
        built.amplitudes.append(amplitude)
        built.stretches.append(n / own)
        phase += 1
        if full:
            break
    # the return: from the last phase's end to the initial pose over what is left; a return that crosses a
    # limit gives the time of the last phase to it
    while True:
        left = total - built.ends[-1]
        placed = place(back, phase, left, False, given=left) if left >= reserve else None
        if placed is not None and placed[0] == left:
            built.points += placed[1]
            built.points[-1]["stop"] = False  # the last waypoint: the object rests there whatever
            built.ends.append(total)
            return built, last
        if not built.amplitudes:
            return built, last or "the return to the initial pose crosses a limit"
        phase = built.points[-1]["phase"]
        built.points = [p for p in built.points if p["phase"] != phase]
        for stack in (built.ends, built.q_end, built.amplitudes, built.stretches):
            stack.pop()


def excitation_scenario(robot, *, duration: float = Excitation.duration, dt: float = Excitation.dt,
                        squeeze: float = Excitation.squeeze, seed: int = Excitation.seed, reach: float = 0.05,
                        turn: float = 0.3, attempts: int = 8, draws: int = 3,
                        max_stretch: float = MAX_STRETCH, focus=None):
    """``(waypoints, scenario, scale)``: an exciting waypoint motion of ``robot`` (a :class:`~daejnea.robots.DualArm`)
    over ``duration`` [s] (see the module doc), the :class:`~daejnea.study.scenario.Scenario` that runs it (the
    ``robust`` controller, its timing as given: the pass is timed already) and the smallest factor a phase's
    amplitudes were scaled by to stay within the position limits, the reach and the singular margin (each phase
    on its own, by 0.7 at a time; the drives' limits are met by stretching the phase's timing, and the pass
    keeps ``duration``). ``waypoints``: dicts ``t`` [s], ``xyz`` [m], ``rpy`` [rad], ``stop``, ``phase``, its
    phase's ``amplitude`` factor and ``stretch``, the duration of its section (from one rest to the next) over
    the section's own. ``reach`` [m], ``turn`` [rad]: the largest displacement and rotation from the initial
    pose tried first; ``attempts``: the amplitudes tried per phase; ``max_stretch``: the longest stretch of a
    section's own timing (a phase that needs more has its amplitude scaled); ``draws``: the number of random
    motions planned (from ``seed`` on), the one of the best worst-joint :func:`excitation_score` kept;
    ``focus``: joint names (e.g. :func:`undetermined_joints` of an identified robot file) that every phase aims
    at, and whose worst score chooses the draw (a second pass, aimed at what the first left undetermined)."""
    from daejnea.planning.planner import Planner
    from daejnea.study.control import ControlSettings
    from daejnea.study.experiment import plan_scenario
    from daejnea.study.scenario import Scenario
    from daejnea.study.task import Task, Waypoint, WaypointMotion

    if not (math.isfinite(duration) and duration >= 2.0):
        raise ParameterError(f"excite: the duration must be at least 2 s, got {duration!r}")
    if isinstance(draws, bool) or not isinstance(draws, int) or draws < 1:
        raise ParameterError(f"excite: draws must be a positive integer, got {draws!r}")
    if isinstance(attempts, bool) or not isinstance(attempts, int) or attempts < 1:
        raise ParameterError(f"excite: attempts must be a positive integer, got {attempts!r}")
    if not (math.isfinite(max_stretch) and max_stretch >= 1.0):
        raise ParameterError(f"excite: max_stretch must be a finite number >= 1 (1: no stretch), got {max_stretch!r}")
    # a limit the robot crosses holding the object at rest (e.g. a URDF without its counterbalance) is
    # not the motion's doing: it is reported, not scaled away
    rest = Scenario(robot, Task(duration=1.0, dt=dt, squeeze=squeeze,
                                motion=WaypointMotion((Waypoint(1.0),))), ControlSettings(controllers=("robust",)))
    at_rest = frozenset((v.joint, v.kind) for v in plan_scenario(rest, allow_violations=True).violations)
    for joint, kind in sorted(at_rest):
        log.warning("excite: joint %s crosses its %s limit at rest already (the check ignores it)", joint, kind)
    names = list(robot.joint_names)
    if focus is not None:
        unknown = [j for j in focus if j not in names]
        if unknown or not focus:
            raise ParameterError(f"excite: focus joints {list(focus)}: expected some of {', '.join(names)}")
    # the phases are planned on the pass's own task (its duration sets the joint-limit law's gain)
    task = Task(duration=duration, dt=dt, squeeze=squeeze, timing="as-given")
    planner = Planner(robot.closed_chain(), squeeze=squeeze, ik_method=task.ik, joint_limits=robot.limits,
                      **task.ik_options)
    directions = joint_directions(robot, reach, turn)
    aimed = np.arange(robot.nv) if focus is None else np.array([names.index(j) for j in focus])
    order = aimed  # the joints the phases aim at, in turn: first every joint (or every focus joint)
    best = None
    last = None
    for draw in range(draws):
        built, why = _build_pass(robot, planner, at_rest, np.random.default_rng(seed + draw), directions[order],
                                 duration=duration, dt=dt, reach=reach, turn=turn, attempts=attempts,
                                 max_stretch=max_stretch, start_sigma_at=robot.q0)
        last = why or last
        if not built.amplitudes:
            log.info("excite: draw %d: no phase within the limits (%s)", seed + draw, why)
            continue
        points = built.points
        scenario = Scenario(robot, replace(task, motion=_motion(points)), ControlSettings(controllers=("robust",)))
        # the pass planned whole: its phases' plans joined (they start and end at rest), checked again
        planned = plan_scenario(scenario, allow_violations=True, ignore=at_rest)
        crossed = [v for v in planned.violations if (v.joint, v.kind) not in at_rest]
        if crossed:
            last = str(crossed[0])
            log.warning("excite: draw %d: the whole pass crosses a limit its phases did not (%s); draw dropped",
                        seed + draw, last)
            continue
        score = np.full(robot.nv, -np.inf)
        score[aimed] = excitation_score(planned.plan, robot)[aimed]
        worst = float(np.max(score))
        log.info("excite: draw %d: %d phases (amplitudes x%.3g to x%.3g, stretched x%.3g to x%.3g): worst joint %s, "
                 "score %.3g", seed + draw, len(built.amplitudes), min(built.amplitudes), max(built.amplitudes),
                 min(built.stretches), max(built.stretches), robot.joint_names[int(np.argmax(score))], worst)
        if best is None or worst < best[0]:
            best = (worst, points, scenario, float(min(built.amplitudes)))
        # the next draw aims twice as often at the joints this one determines worst
        weak = np.argsort(-score)[:max(1, aimed.size // 3)]
        order = np.r_[aimed, weak, weak]
    if best is None:
        raise DaejneaError(f"excite: no motion within the limits of robot {robot.name!r} (the last failure: {last}); "
                           f"check q0's distance to the joint limits")
    return best[1], best[2], best[3]


def scenario_text(robot, points: list[dict], *, duration: float, dt: float, squeeze: float, out: Path,
                  seed: int, scale: float) -> str:
    """The scenario file (TOML) of an excitation motion, its robot named relative to ``out`` (its timing as
    given: the phases are timed already; the largest stretch read from the points' ``stretch``)."""
    stretch = max((float(p.get("stretch", 1.0)) for p in points), default=1.0)
    from daejnea.robots.builtin import BUILTIN_ROBOTS, builtin_robot_file

    builtin = [n for n in BUILTIN_ROBOTS if robot.robot_file is not None
               and Path(robot.robot_file).resolve() == builtin_robot_file(n).resolve()]
    spec = builtin[0] if builtin else robot.name
    if robot.robot_file is not None and not builtin:
        rel = os.path.relpath(robot.robot_file, Path(out).resolve().parent)
        spec = rel if not rel.startswith("..") else str(robot.robot_file)
    lines = [f"# an excitation motion for identification, written by daejnea excite (seed {seed}; phase by phase, "
             f"timings stretched by x{stretch:.3g} at the most to stay within the drives' limits, amplitudes "
             f"scaled by x{scale:.3g} at the least to stay within the position limits and the reach)",
             "# run it on the robot (or `daejnea simulate --scenario THIS`), then `daejnea identify` its log",
             f'robot = "{spec}"', "", "[task]", f"duration = {duration!r}", f"dt = {dt!r}", f"squeeze = {squeeze!r}",
             'timing = "as-given"']
    for p in points:
        lines += ["", "[[task.waypoints]]", f"t = {p['t']!r}", f"xyz = {[round(x, 6) for x in p['xyz']]}",
                  f"rpy = {[round(r, 6) for r in p['rpy']]}"]
        if p["stop"]:
            lines.append("stop = true")
    lines += ["", "[control]", 'controllers = ["robust"]', ""]
    return "\n".join(lines)
