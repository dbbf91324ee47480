"""``daejnea info``: a robot's joints, limits, masses, payload, elastic parameters and poses at q0."""

from __future__ import annotations

import argparse

import numpy as np

from daejnea.cli.common import Command, add_robot, fmt_vec


def configure(parser: argparse.ArgumentParser) -> None:
    add_robot(parser)


def _limit_text(lo: float, hi: float) -> str:
    return "none" if not np.isfinite(lo) and not np.isfinite(hi) else f"[{lo:.4g}, {hi:.4g}]"


def run(args: argparse.Namespace) -> int:
    import pinocchio as pin

    from daejnea.robots import load_robot

    arm = load_robot(args.robot, visuals=False)
    model = arm.model
    lim = arm.limits
    out = []
    source = f" ({arm.robot_file})" if arm.robot_file else ""
    out.append(f"robot {arm.name!r}{source}")
    out.append(f"  URDF {arm.source.path} (sha256 {arm.source.sha256[:16]}...)")
    fa, fb = arm.ee_frames
    out.append(f"  nq = {arm.nq}, nv = {arm.nv}; end-effector frames: a = {fa!r}, b = {fb!r}")
    if arm.locked_joints:
        out.append("  locked joints: " + ", ".join(f"{k} = {v:g}" for k, v in arm.locked_joints.items()))
    out.append("")
    out.append("joints (axis in the joint frame; limits: position [rad or m], velocity, motor effort):")
    out.append(f"  {'#':>3} {'name':<24} {'type':<10} {'pinocchio':<18} {'axis':<26} arm  "
               f"{'position':<20} {'velocity':>9} {'effort':>9}")
    for js in arm.joint_summaries():
        k = js.v_index
        out.append(
            f"  {k:>3} {js.name:<24} {js.kind:<10} {js.pinocchio_type:<18} "
            f"{fmt_vec(js.axis, 3):<26} {'ab'[js.arm]:<4} {_limit_text(lim.lower[k], lim.upper[k]):<20} "
            f"{lim.velocity[k]:>9.4g} {lim.effort[k]:>9.4g}"
        )
    out.append("")
    out.append("bodies (links merged by fixed joints) [kg]:")
    for j in range(1, model.njoints):
        links = [f.name for f in model.frames if f.parentJoint == j and f.type == pin.FrameType.BODY]
        out.append(f"  {model.names[j]:<24} {model.inertias[j].mass:8.4f}  ({', '.join(links)})")
    fixed_mass = model.inertias[0].mass
    base = f" (fixed base: {fixed_mass:.4f} kg)" if fixed_mass else ""
    out.append(f"  total moving mass: {arm.total_mass:.4f} kg{base}")
    out.append(f"  gravity: {fmt_vec(arm.gravity, 3)} m/s^2")
    out.append("")
    p = arm.payload
    out.append(f"payload: mass {p.mass:g} kg, box {fmt_vec(p.size, 3)} m, centre of mass {fmt_vec(p.com, 3)} m "
               f"(object frame), inertia about the com [kg m^2]:")
    out += [f"  {fmt_vec(row, 6)}" for row in p.inertia]
    out.append("")
    out.append("elastic joints:")
    out.append(f"  stiffness K [N m/rad]:     {fmt_vec(arm.elastic.stiffness, 1)}")
    out.append(f"  motor inertia B [kg m^2]:  {fmt_vec(arm.elastic.motor_inertia, 3)}")
    losses = arm.elastic.losses
    if not losses.active:
        out.append("  losses: none (lossless drives)")
    else:
        from daejnea.config.schema import params

        v = losses.vectors(arm.nv)
        for key, spec in params(losses).items():
            out.append(f"  {key + spec.unit_text + ':':<26} {fmt_vec(getattr(v, key), 4)}")
    out.append("")
    out.append(f"q0 [rad]: {fmt_vec(arm.q0, 4)}")
    poses = arm.ee_placements()
    for label, frame, M in zip("ab", arm.ee_frames, poses, strict=True):
        rpy = pin.rpy.matrixToRpy(M.rotation)
        out.append(f"end-effector {label} ({frame}) at q0, base frame:")
        out.append(f"  position [m]:    {fmt_vec(M.translation, 4)}")
        out.append(f"  rpy [rad]:       {fmt_vec(rpy, 4)}")
        out += [f"  R row {i}:        {fmt_vec(row, 4)}" for i, row in enumerate(M.rotation)]
    d = np.linalg.norm(poses[0].translation - poses[1].translation)
    za, zb = poses[0].rotation[:, 2], poses[1].rotation[:, 2]
    out.append(f"distance between the end-effectors at q0: {d:.4f} m (z_a . z_b = {float(za @ zb):.4f})")
    oMo = arm.object_pose()
    out.append(f"object frame at q0: position {fmt_vec(oMo[:3, 3], 4)} m, rpy "
               f"{fmt_vec(pin.rpy.matrixToRpy(oMo[:3, :3]), 4)} rad (grasp: {fmt_vec(arm.a_M_obj[:3, 3], 4)} m "
               f"in hand a)")
    print("\n".join(out))
    return 0


COMMAND = Command("info", "print the robot's joints, limits, masses, payload, elastic parameters and poses at q0",
                  configure, run)
