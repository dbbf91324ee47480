"""Whether a joint that a plan drives past its position limit could have stayed inside (docs/limits.md,
"Study"): the self-motion of its arm at the worst sample.

    python scripts/limits_self_motion.py [ROBOT] [--size 1] [--joint NAME]

ROBOT: a robot file (default: scripts/limits_robots/tiago_dual.toml); the task of scripts/limits_study.py of
``--size``, planned under the joint-limit law with its own timing. At the sample where ``--joint`` (default:
the joint the plan drives furthest past a limit) is furthest out, its arm's hand is held at its pose there
and the arm moves along its self-motion (the hand Jacobian's null space, a curve for a 7-DoF arm) both ways
until another of its joints reaches a limit or the curve closes. Prints the range of the joint on that
curve: if no point of it has the joint inside its limits, no configuration holds the object there within
them, and the refusal is the task's (out of reach within the limits), not the redundancy law's.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pinocchio as pin

OUTSIDE = Path(__file__).resolve().parent / "limits_robots"


def self_motion(robot, q: np.ndarray, arm: int, *, step: float = 2e-3,
                most: int = 20000) -> tuple[list[np.ndarray], list[str], list[int]]:
    """The configurations along arm ``arm``'s self-motion from ``q`` (its hand held where it is), both ways,
    each way until one of the arm's joints reaches a limit, or the curve returns to ``q``; why each way
    ended, and the index of each way's last configuration."""
    system = robot.closed_chain()
    m, d = system.model, system.model.createData()
    fid, idx = system.frame_ids[arm], robot.arm_v_idx[arm]
    lo, hi = robot.limits.lower[idx], robot.limits.upper[idx]
    pin.framesForwardKinematics(m, d, q)
    target = d.oMf[fid].copy()

    def jac(x):
        return pin.computeFrameJacobian(m, d, x, fid, pin.LOCAL)[:, idx]

    out, ends, last = [], [], []
    for sign in (1.0, -1.0):
        x, prev = q.copy(), None
        for i in range(most):
            J = jac(x)
            n = np.linalg.svd(J)[2][-1]  # the null direction (7-DoF arm: one)
            if prev is not None and n @ prev < 0:
                n = -n
            elif prev is None:
                n = sign * n
            prev = n
            x[idx] += step * n
            for _ in range(20):  # back onto the hand's pose
                pin.framesForwardKinematics(m, d, x)
                err = pin.log6(d.oMf[fid].actInv(target)).vector
                if np.linalg.norm(err) < 1e-12:
                    break
                x[idx] += np.linalg.lstsq(jac(x), err, rcond=None)[0]
            inside = (x[idx] >= lo - 1e-9) & (x[idx] <= hi + 1e-9)
            out.append(x.copy())
            if i > 10 and np.linalg.norm(x[idx] - q[idx]) < 2 * step:
                return out, ends + ["the curve closed"], last + [len(out) - 1]
            stop = ~inside & ~((q[idx] < lo) | (q[idx] > hi))
            if np.any(stop):  # another joint at its limit
                ends.append(f"{robot.joint_names[idx[int(np.argmax(stop))]]} at its limit after {i * step:.3g} rad")
                break
        else:
            ends.append(f"{most} steps")
        last.append(len(out) - 1)
    return out, ends, last


def main() -> None:
    from limits_study import task

    from daejnea.robots import load_robot
    from daejnea.study.control import ControlSettings
    from daejnea.study.experiment import plan_scenario
    from daejnea.study.scenario import Scenario

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("robot", nargs="?", default=str(OUTSIDE / "tiago_dual.toml"))
    ap.add_argument("--size", type=float, default=1.0)
    ap.add_argument("--joint", default=None)
    args = ap.parse_args()
    robot = load_robot(args.robot)
    planned = plan_scenario(Scenario(robot, task(args.size, "limits", "as-given"),
                                     ControlSettings(controllers=("robust",))), allow_violations=True)
    q = planned.plan.q[:, 0]
    lo, hi = robot.limits.lower, robot.limits.upper
    beyond = np.maximum(q - hi, lo - q)
    j = int(np.argmax(beyond.max(axis=0))) if args.joint is None else list(robot.joint_names).index(args.joint)
    i = int(np.argmax(beyond[:, j]))
    arm = 0 if j in robot.arm_v_idx[0] else 1
    print(f"{robot.joint_names[j]}: {beyond[i, j]:.4g} rad beyond its limit at t = {planned.plan.t[i]:.3f} s "
          f"(limits [{lo[j]:.4g}, {hi[j]:.4g}] rad, plan {q[i, j]:.4g} rad)")
    points, ends, last = self_motion(robot, q[i].copy(), arm)
    curve = np.array(points)
    print("each way along the self-motion ends with " + "; ".join(ends))
    k = list(robot.arm_v_idx[arm]).index(j)
    values = curve[:, robot.arm_v_idx[arm]][:, k]
    others = np.delete(curve[:, robot.arm_v_idx[arm]], k, axis=1)
    olo, ohi = np.delete(lo[robot.arm_v_idx[arm]], k), np.delete(hi[robot.arm_v_idx[arm]], k)
    ok = np.all((others >= olo - 1e-9) & (others <= ohi + 1e-9), axis=1)
    print(f"self-motion of arm {arm} at that sample: {len(curve)} points, the joint between {values.min():.4g} and "
          f"{values.max():.4g} rad; with the arm's other joints inside their limits: "
          f"{values[ok].min():.4g} .. {values[ok].max():.4g} rad" if ok.any() else "none inside")
    gap = np.abs(values - np.clip(values, lo[j], hi[j]))
    m = int(np.argmin(np.where(ok, gap, np.inf)))
    print(f"the joint nearest its range at point {m} of {len(curve)} ({'an end' if m in last else 'inside'} of the "
          f"curve): {gap[m]:.3g} rad beyond its limit (the plan: {beyond[i, j]:.3g} rad)")
    inside = ok & (values >= lo[j]) & (values <= hi[j])
    print("a configuration within every limit of the arm holds the hand there" if inside.any() else
          "no configuration on that self-motion has the joint inside while the others are: the refusal is right")


if __name__ == "__main__":
    main()
