"""A motion that excites every joint's motor side and the payload, within the robot's limits
(``daejnea excite``).

The object moves through waypoints drawn at random (seeded) around its initial pose: displacements
along every base axis and rotations about every base axis, each waypoint reversing the previous one's
direction, at intervals that vary from 0.4 to 1.1 s (so do the speeds and accelerations), some of
them at rest (a reversal through zero velocity, which the motor friction's Coulomb part needs). The
motion is planned with the DA-EJNEA and checked against the joint limits (position, velocity and the
motor torque's effort): while it is out of reach or crosses a limit, every amplitude is scaled by
0.7 and the motion planned again.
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

__all__ = ["Excitation", "excitation_scenario"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Excitation:
    """The settings of an excitation motion (the flags of ``daejnea excite``, the defaults of
    :func:`excitation_scenario`): ``duration`` [s] (at least 2), ``dt`` [s], ``squeeze`` [N], ``seed``."""

    duration: float = param(10.0, kind="number", unit="s", minimum="> 0", help="the motion's duration (>= 2 s)")
    dt: float = param(1e-3, kind="number", unit="s", minimum="> 0", help="sampling and control period")
    squeeze: float = param(5.0, kind="number", unit="N", help="planned internal squeeze force")
    seed: int = param(0, kind="integer", minimum=0, help="the waypoints' random draw")


def _waypoints(duration: float, reach: float, turn: float, rng) -> list[dict]:
    out, t, sign = [], 0.0, 1.0
    axes = rng.choice([-1.0, 1.0], 6)  # each axis's first direction; every waypoint reverses them all
    while True:
        t += float(rng.uniform(0.4, 1.1))
        if t > duration - 0.6:
            break
        sign = -sign
        xyz = sign * reach * rng.uniform(0.3, 1.0, 3) * axes[:3]
        rpy = sign * turn * rng.uniform(0.3, 1.0, 3) * axes[3:]
        out.append({"t": round(t, 3), "xyz": [round(float(x), 5) for x in xyz],
                    "rpy": [round(float(r), 5) for r in rpy], "stop": bool(rng.uniform() < 0.3)})
    out.append({"t": duration, "xyz": [0.0, 0.0, 0.0], "rpy": [0.0, 0.0, 0.0], "stop": False})
    return out


def excitation_scenario(robot, *, duration: float = Excitation.duration, dt: float = Excitation.dt,
                        squeeze: float = Excitation.squeeze, seed: int = Excitation.seed,
                        reach: float = 0.05, turn: float = 0.3, attempts: int = 10):
    """``(waypoints, scenario, scale)``: an exciting waypoint motion of ``robot`` (a
    :class:`~daejnea.robots.DualArm`) for ``duration`` [s] (see the module doc), the
    :class:`~daejnea.study.scenario.Scenario` that runs it (the ``robust`` controller), and the
    factor its amplitudes were scaled by to stay within the limits. ``reach`` [m], ``turn`` [rad]:
    the largest displacement and rotation from the initial pose tried first."""
    from daejnea.study.control import ControlSettings
    from daejnea.study.experiment import plan_scenario
    from daejnea.study.scenario import Scenario
    from daejnea.study.task import Task, Waypoint, WaypointMotion

    if not (math.isfinite(duration) and duration >= 2.0):
        raise ParameterError(f"excite: the duration must be at least 2 s, got {duration!r}")
    rng = np.random.default_rng(seed)
    base = _waypoints(duration, 1.0, 1.0, rng)
    # a limit the robot crosses holding the object at rest (e.g. a URDF without its counterbalance) is
    # not the motion's doing: it is reported, not scaled away
    rest = Scenario(robot, Task(duration=1.0, dt=dt, squeeze=squeeze,
                                motion=WaypointMotion((Waypoint(1.0),))), ControlSettings(controllers=("robust",)))
    at_rest = {(v.joint, v.kind) for v in plan_scenario(rest).violations}
    for joint, kind in sorted(at_rest):
        log.warning("excite: joint %s crosses its %s limit at rest already (the check ignores it)", joint, kind)
    scale, last = 1.0, None
    for _ in range(attempts):
        points = [dict(p, xyz=[reach * scale * x for x in p["xyz"]], rpy=[turn * scale * r for r in p["rpy"]])
                  for p in base]
        motion = WaypointMotion(tuple(Waypoint(p["t"], tuple(p["xyz"]), tuple(p["rpy"]), p["stop"]) for p in points))
        scenario = Scenario(robot, Task(duration=duration, dt=dt, squeeze=squeeze, motion=motion),
                            ControlSettings(controllers=("robust",)))
        try:
            planned = plan_scenario(scenario)
        except DaejneaError as exc:
            last = str(exc)
        else:
            crossed = [v for v in planned.violations if (v.joint, v.kind) not in at_rest]
            if not crossed:
                return points, scenario, scale
            last = str(crossed[0])
        log.info("excite: %s; amplitudes x0.7", last)
        scale *= 0.7
    raise DaejneaError(f"excite: no motion within the limits of robot {robot.name!r} after {attempts} tries (the "
                       f"last: {last}); check q0's distance to the joint limits")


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
             f"scaled by {scale:.3g} to stay within the limits)",
             "# run it on the robot (or `daejnea simulate --scenario THIS`), then `daejnea identify` its log",
             f'robot = "{spec}"', "", "[task]", f"duration = {duration!r}", f"dt = {dt!r}", f"squeeze = {squeeze!r}"]
    for p in points:
        lines += ["", "[[task.waypoints]]", f"t = {p['t']!r}", f"xyz = {[round(x, 6) for x in p['xyz']]}",
                  f"rpy = {[round(r, 6) for r in p['rpy']]}"]
        if p["stop"]:
            lines.append("stop = true")
    lines += ["", "[control]", 'controllers = ["robust"]', ""]
    return "\n".join(lines)
