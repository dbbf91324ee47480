"""The measurements of docs/robustness.md: why feedback linearization degrades under model error.

    python scripts/fl_diagnosis.py

Exact sensing throughout, one candidate at a time, on the PR2 example and the TALOS light-wrist
example (about a minute).
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pinocchio as pin

from daejnea.control.fl import FLEstimator
from daejnea.sim.plant import ElasticPlant
from daejnea.study.experiment import plan_scenario, run_experiment
from daejnea.study.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = {"pr2 example": ROOT / "examples" / "pr2" / "lift_and_turn.toml",
             "talos light wrists": ROOT / "examples" / "talos" / "lift_and_turn.toml"}


def with_stiffness(robot, factor):
    return replace(robot, elastic=robot.elastic.scaled(stiffness_factor=factor))


def late(scenario, controller="fl", model=None):
    """Late max object error [m] and joint error [rad] of one run (``model``: the controllers' robot)."""
    run = run_experiment(scenario.with_options(controllers=(controller,)), progress=False, model=model)
    m = run.runs[controller].metrics
    if m["diverged_at_s"] is not None:
        return f"diverges at {m['diverged_at_s']:.2f} s"
    return f"{m['object_position_error_late_max_m']:.2g} m, joints {m['joint_error_max_rad']:.2g} rad"


def self_motion_share(scenario, factor):
    """Of FL's joint error under K times ``factor``, the share (norm) in each arm's self-motion (the null
    space of its hand's Jacobian), at the sample of the largest joint error."""
    robot = scenario.robot
    result = run_experiment(scenario.with_options(controllers=("fl",)), progress=False,
                            model=with_stiffness(robot, factor))
    run = result.runs["fl"]
    e = run.q - result.plan.q[:len(run.q), 0]
    k = int(np.argmax(np.abs(e).max(axis=1)))
    model, data = robot.model, robot.model.createData()
    pin.computeJointJacobians(model, data, run.q[k])
    pin.updateFramePlacements(model, data)
    share = []
    for frame, idx in zip(robot.ee_frames, robot.arm_v_idx, strict=True):
        J = pin.getFrameJacobian(model, data, model.getFrameId(frame), pin.ReferenceFrame.LOCAL)[:, idx]
        Z = np.linalg.svd(J)[2][J.shape[0]:]  # the self-motion directions of this arm
        share.append(np.linalg.norm(Z @ e[k, idx]) / max(np.linalg.norm(e[k, idx]), 1e-300))
    return f"{share[0]:.0%} (arm a), {share[1]:.0%} (arm b) of {np.abs(e[k]).max():.2g} rad"


def estimator_bias(scenario, factor):
    """The q'' the estimator reads at rest at q0 (eq. 57) with K times ``factor`` in its model [rad/s^2],
    and the static joint error it implies through the gains, K2/K0 |bias| [rad]."""
    robot = scenario.robot
    planned = plan_scenario(scenario)
    grasp = planned.system.system.grasp
    plant = ElasticPlant(robot.closed_chain(grasp))
    _, theta0 = plant.static_torque(robot.q0, hand_wrenches=planned.plan.F[0, 0])
    zero = np.zeros(robot.nv)
    est = FLEstimator(with_stiffness(robot, factor).closed_chain(grasp)).estimate(robot.q0, zero, theta0, zero)
    bias = est.qs[2]
    k = int(np.argmax(np.abs(bias)))
    return bias, robot.joint_names[k]


def main():
    print("| candidate | pr2 example | talos light wrists |\n|---|---|---|")
    base = {k: load_scenario(p) for k, p in SCENARIOS.items()}
    rows = []
    rows.append(("exact model", {k: late(s) for k, s in base.items()}))
    for f in (1.01, 1.05):
        rows.append((f"K x{f} in the model", {k: late(s, model=with_stiffness(s.robot, f)) for k, s in base.items()}))
    gains = 2400.0 / 160000.0  # K2 / K0 of (s + 20)^4
    bias = {}
    for k, s in base.items():
        b, joint = estimator_bias(s, 1.01)
        bias[k] = (f"|q''| up to {np.abs(b).max():.2g} rad/s^2 ({joint}); "
                   f"K2/K0 x that = {gains * np.abs(b).max():.2g} rad")
    rows.append(("estimator at rest, K x1.01: q'' read from K (theta - q) (eq. 57)", bias))
    rows.append(("K x1.01: the joint error's share in the arms' self-motion",
                 {k: self_motion_share(s, 1.01) for k, s in base.items()}))
    rows.append(("K x1.05, plain hold (--hold plain)",
                 {k: late(s.with_options(hold_compensation=False), model=with_stiffness(s.robot, 1.05))
                  for k, s in base.items()}))
    rows.append(("K x1.05, no squeeze planned (the internal-force loop tracks 0)",
                 {k: late(s.with_options(squeeze=0.0), model=with_stiffness(s.robot, 1.05)) for k, s in base.items()}))
    heavy = {}
    for k, s in base.items():
        robot = replace(s.robot, elastic=s.robot.elastic.scaled(motor_inertia_factor=3.0 / float(
            np.max(s.robot.elastic.motor_inertia))))
        heavy[k] = late(replace(s, robot=robot), model=with_stiffness(robot, 1.05))
    rows.append(("K x1.05 with 3 kg m^2 motors (the paper's), plant and model", heavy))
    rows.append(("K x1.05, robust controller", {k: late(s, "robust", model=with_stiffness(s.robot, 1.05))
                                                 for k, s in base.items()}))
    for label, cells in rows:
        print(f"| {label} | " + " | ".join(cells[k] for k in SCENARIOS) + " |")
    # the spring modes against the poles and the rate
    for k, s in base.items():
        r = s.robot
        M = pin.crba(r.model, r.model.createData(), r.q0)
        w = np.sqrt(r.elastic.stiffness / r.elastic.motor_inertia)
        wl = np.sqrt(r.elastic.stiffness / np.diag(M))
        print(f"{k}: sqrt(K/B) {w.min():.0f}..{w.max():.0f} rad/s, sqrt(K/M_ii) {wl.min():.0f}..{wl.max():.0f} rad/s, "
              f"poles 20 rad/s, rate 6283 rad/s")


if __name__ == "__main__":
    main()
