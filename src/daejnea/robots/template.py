"""``daejnea robot-template URDF``: a commented robot file to fill in for a URDF.

The template lists every movable joint with its type and limits, the frames that could serve as
hands (by the kinematic structure: frames at the end of a chain of enough revolute joints from the
base, which leaves out wheels and the cameras of a pan-tilt head), and proposes a pair of hands
with the joints to lock. It invents no physical number: the stiffness ``K``, the motor inertia ``B`` and the payload
are left commented out and marked FILL IN, so the file does not load until they are given; the
proposed hands, locked joints and q0 are marked as guesses to check.
"""

from __future__ import annotations

import itertools
import math
import os
from pathlib import Path

import numpy as np
import pinocchio as pin

from daejnea.robots.reduction import arm_chains
from daejnea.robots.urdf import package_dirs, read_urdf

__all__ = ["MIN_ARM_REVOLUTE", "hand_candidates", "robot_template"]


#: Words that name a hand frame, in order of preference.
_HAND_WORDS = (("tool", "tcp", "ee", "flange"), ("hand", "gripper", "effector"), ("wrist", "tip"))
#: Words that name a sensor's frame, never a hand (a camera on a wrist is as deep as the hand).
_SENSOR_WORDS = frozenset(("camera", "optical", "rgb", "depth", "kinect", "laser", "lidar", "imu", "accelerometer",
                           "range", "sonar", "sensor"))
#: A hand ends a chain of at least this many revolute joints from the base, and at least half as many as
#: the longest chain of the tree has.
MIN_ARM_REVOLUTE = 3


def _words(name: str) -> set[str]:
    return set(name.lower().replace("-", "_").split("_"))


def _revolute_depth(model: pin.Model) -> list[int]:
    """Per joint id, the number of revolute joints from the base to it, itself included."""
    depth = [0] * model.njoints
    for j in range(1, model.njoints):
        revolute = model.joints[j].shortname().startswith(("JointModelR", "JointModelRevolute"))
        depth[j] = depth[model.parents[j]] + int(revolute)
    return depth


def hand_candidates(model: pin.Model) -> list[str]:
    """Frames that could serve as hands, decided by the kinematic structure: body frames at the end of a
    chain of at least :data:`MIN_ARM_REVOLUTE` revolute joints from the base, and at least half as many
    as the longest chain has (so not a wheel, nor a pan-tilt head's camera), that do not name a sensor
    (on a tree without two such chains, every chain's end); those named like a hand first (tool, tcp,
    ee, flange, hand, gripper, ...), then those at the tips of the tree (on a joint no other joint
    descends from)."""
    depth = _revolute_depth(model)
    parents = set(model.parents[1:])
    tips = {j for j in range(1, model.njoints) if j not in parents}
    bodies = [f for f in model.frames if f.parentJoint > 0 and f.type == pin.FrameType.BODY
              and not _words(f.name) & _SENSOR_WORDS]
    enough = max(MIN_ARM_REVOLUTE, math.ceil(max(depth) / 2))
    frames = [f for f in bodies if depth[f.parentJoint] >= enough]
    if len({f.parentJoint for f in frames}) < 2:  # arms shorter than that: every chain's end is a candidate
        frames = bodies
    named = [f.name for group in _HAND_WORDS for f in frames if _words(f.name) & set(group)]
    at_tips = [f.name for f in frames if f.parentJoint in tips]
    return list(dict.fromkeys(named + at_tips))


def _guess_hands(model: pin.Model, candidates: list[str]) -> tuple[str, str] | None:
    """A pair of frames moved by separate chains of about equal length, longest first, from the most
    hand-like names (a guess)."""
    groups = [[c for c in candidates if _words(c) & set(g)] for g in _HAND_WORDS] + [candidates]
    for group in groups:
        best = None
        for fa, fb in itertools.combinations(group, 2):
            only_a, only_b, _, _ = arm_chains(model, (fa, fb))
            score = (min(len(only_a), len(only_b)), -abs(len(only_a) - len(only_b)))
            if only_a and only_b and (best is None or score > best[0]):
                best = (score, (fa, fb))
        if best is not None:
            return best[1]
    return None


def _num(x: float) -> str:
    if not np.isfinite(x):
        return "inf" if x > 0 else "-inf"
    text = f"{x:.6g}"
    return text if any(c in text for c in ".e") else text + ".0"


def _urdf_reference(path: Path, out) -> str:
    """``package://PKG/...`` when the URDF lies in a package folder, else a path relative to ``out``."""
    best = None
    for d in package_dirs():
        try:
            rest = path.relative_to(Path(d).resolve())
        except ValueError:
            continue
        if len(rest.parts) > 1 and (best is None or len(rest.parts) < len(best.parts)):
            best = rest
    if best is not None:
        return "package://" + best.as_posix()
    return os.path.relpath(path, Path(out).resolve().parent) if out is not None else str(path)


def _wrapped(prefix: str, words: list[str], width: int = 100) -> list[str]:
    lines, line = [], prefix
    for w in words:
        if len(line) + len(w) + 2 > width:
            lines.append(line.rstrip())
            line = "#   "
        line += w + ", "
    return lines + [line.rstrip(", ")]


def robot_template(urdf, *, out=None) -> str:
    """The text of a robot file for ``urdf``; the ``urdf`` key is written relative to ``out`` (if given)."""
    urdf = Path(urdf)
    model, _, source = read_urdf(urdf, visuals=False)
    candidates = hand_candidates(model)
    hands = _guess_hands(model, candidates)
    rel = _urdf_reference(source.path, out)
    lines = [
        f"# Robot file for {source.path.name}, written by `daejnea robot-template`.",
        "# Check every line marked GUESS and give every value marked FILL IN: the file does not load before",
        "# the stiffness, the motor inertia and the payload are given. Units: rad, m, kg, N m.",
        f'name = "{model.name or urdf.stem}"',
        f'urdf = "{rel}"',
    ]
    lines += [""] + _wrapped(f"# Frames that could serve as hands (ends of {MIN_ARM_REVOLUTE}+ revolute joints from "
                             "the base): ", candidates)
    if hands is None:
        lines += ["# FILL IN: the hand frames of arm a and arm b (no pair of tips with separate chains was found)",
                  '# ee_frames = ["", ""]']
        only_a: list[int] = []
        only_b: list[int] = []
        locked = [model.names[j] for j in range(1, model.njoints)]
    else:
        only_a, only_b, shared, neither = arm_chains(model, hands)
        lines += [f'ee_frames = ["{hands[0]}", "{hands[1]}"]  # GUESS: arm a, arm b']
        locked = [model.names[j] for j in shared + neither]
    lines += ["", "# gravity = [0.0, 0.0, -9.81]  # [m/s^2], base axes (this is the default)", ""]
    lines += ["# Every joint of the URDF: type, position limits [rad or m], velocity [rad/s or m/s], effort [N m or N]",
              "# (continuous joints are angles without position limits; 'none': the URDF gives no limit)"]
    for name, j in source.joints.items():
        arm = "a" if model.getJointId(name) in only_a else "b" if model.getJointId(name) in only_b else "-"
        pos = "none" if j.lower is None else f"[{_num(j.lower)}, {_num(j.upper)}]"
        vel = "none" if j.velocity is None else _num(j.velocity)
        eff = "none" if j.effort is None else _num(j.effort)
        lines.append(f"#   {name:<32} {j.type:<10} arm {arm}  position {pos:<22} velocity {vel:<8} effort {eff}")
    lines += ["", "# Joints in neither arm, or in both (a torso), held at these values. GUESS: 0, or the middle of",
              "# the range when 0 is outside it.", "[locked_joints]"]
    for name in locked:
        lines.append(f"{name} = {_num(_rest_value(source.joints[name]))}")
    lines += ["", "# The initial configuration of every arm joint [rad or m]. GUESS: 0, or the middle of the range",
              "# when 0 is outside it; set your robot's. (Or give [initial_object], [grasp] and [grasp_b] instead",
              "# and let the loader solve q0 by inverse kinematics: see the robot-file documentation.)", "[q0]"]
    for j in only_a + only_b:
        name = model.names[j]
        lines.append(f"{name} = {_num(_rest_value(source.joints[name]))}")
    lines += ["", "# FILL IN: the elastic joints. K is the joint stiffness [N m/rad], B the motor inertia reflected",
              "# to the joint [kg m^2]. Give a default for all arm joints, and per joint where they differ.",
              "[elastic.default]", "# stiffness = FILL IN", "# motor_inertia = FILL IN"]
    lines += _loss_lines()
    for j in only_a + only_b:
        lines += [f"# [elastic.joints.{model.names[j]}]", "# stiffness = FILL IN", "# motor_inertia = FILL IN"]
    lines += ["", "# FILL IN: the grasped object: mass [kg], centre of mass in the object frame [m], inertia about",
              "# the centre of mass [kg m^2] and the box drawn in the viewer [m].",
              "# [payload]", "# mass = FILL IN", "# com = [0.0, 0.0, 0.0]",
              "# inertia = { ixx = FILL IN, ixy = 0.0, ixz = 0.0, iyy = FILL IN, iyz = 0.0, izz = FILL IN }",
              "# size = [FILL IN, FILL IN, FILL IN]",
              "", "# Optional: the object frame in hand a's frame; without it, the object frame is midway between",
              "# the hands at q0, with hand a's axes (the payload's com, inertia and size then in those axes;",
              "# loading warns with the [grasp] that aligns it with the base).", "# [grasp]",
              "# xyz = [0.0, 0.0, 0.0]",
              "# rpy = [0.0, 0.0, 0.0]",
              "", "# Optional: override a joint's URDF limits, e.g.", "# [limits.joints.NAME]",
              "# position = [-1.0, 1.0]", "# velocity = 2.0", "# effort = 20.0", ""]
    return "\n".join(lines)


def _loss_lines() -> list[str]:
    """The optional drive-loss keys of ``[elastic.default]`` (and of a joint's table), from their declaration
    (:class:`~daejnea.robots.losses.JointLosses`), commented out at their defaults (lossless)."""
    from daejnea.config.schema import params
    from daejnea.robots.losses import JointLosses

    out = ["# Optional, here or per joint: the drive's losses (default: none). What `daejnea identify` fits;",
           "# the plant simulates them and the controllers compensate the friction."]
    for key, p in params(JointLosses).items():
        default = getattr(JointLosses, key, None)  # static_friction's None: the Coulomb level, 0
        out.append(f"# {key} = {_num(0.0 if default is None else default)}  # {p.help}{p.unit_text}")
    return out


def _rest_value(j) -> float:
    if j.lower is None or j.lower <= 0.0 <= j.upper:
        return 0.0
    return 0.5 * (j.lower + j.upper)
