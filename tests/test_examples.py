"""The example of ``examples/pr2``: a robot file with continuous joints and q0 by inverse kinematics, and a
waypoint scenario, planned and tracked from the command line and checked against Pinocchio and finite
differences."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from oracles import level_difference_error

from daejnea.cli import main
from daejnea.dynamics.recursion import rnea_derivatives
from daejnea.robots import load_robot
from daejnea.study.experiment import plan_scenario
from daejnea.study.scenario import load_scenario

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "pr2"
#: FL's late tracking error on the paper's motion (docs/results.md: 1.4e-6 m over 1-2 s).
PAPER_LATE_ERROR = 1.4e-6


@pytest.fixture(scope="module")
def pr2():
    return load_robot(EXAMPLE / "pr2.toml", visuals=False)


@pytest.fixture(scope="module")
def planned():
    return plan_scenario(load_scenario(EXAMPLE / "lift_and_turn.toml"))


def test_the_robot_file_loads_continuous_joints_as_angles(pr2):
    assert pr2.nq == pr2.nv == 14
    kinds = {s.name: s.kind for s in pr2.joint_summaries()}
    continuous = {n for n, k in kinds.items() if k == "continuous"}
    assert continuous == {f"{s}_{j}_roll_joint" for s in "lr" for j in ("forearm", "wrist")}
    k = list(pr2.joint_names).index("l_forearm_roll_joint")
    assert pr2.limits.lower[k] == -np.inf and pr2.limits.upper[k] == np.inf  # no position limit
    assert pr2.limits.velocity[k] == 3.6 and pr2.limits.effort[k] == 30.0  # the URDF's
    # q0 from [initial_object]: both grippers on the box, 0.3 m apart, facing each other
    Ma, Mb = pr2.ee_placements()
    np.testing.assert_allclose(Ma.translation, [0.5, 0.15, 0.8], atol=1e-10)
    np.testing.assert_allclose(Mb.translation, [0.5, -0.15, 0.8], atol=1e-10)
    assert Ma.rotation[:, 0] @ Mb.rotation[:, 0] == pytest.approx(-1.0, abs=1e-10)
    assert np.all((pr2.q0 >= pr2.limits.lower) & (pr2.q0 <= pr2.limits.upper))


def test_recursion_equals_pinocchio_rnea_on_the_original_urdf(pr2):
    """Order 0 of the recursion on the angle model against pin.rnea on the URDF as Pinocchio reads it, with
    its continuous joints as (cos, sin) pairs (JointModelRUBX), the same joints locked."""
    original = pin.buildModelFromUrdf(str(pr2.source.path))
    lock = [original.getJointId(n) for n in pr2.locked_joints]
    ref = pin.neutral(original)
    for name, value in pr2.locked_joints.items():
        ref[original.joints[original.getJointId(name)].idx_q] = value
    reduced = pin.buildReducedModel(original, lock, ref)
    kinds = [reduced.joints[j].shortname() for j in range(1, reduced.njoints)]
    assert kinds.count("JointModelRUBX") == 4 and reduced.nq == 18 and reduced.nv == 14
    assert [reduced.names[j] for j in range(1, reduced.njoints)] == list(pr2.joint_names)
    data = reduced.createData()
    rng = np.random.default_rng(3)
    for _ in range(5):
        q, v, a = rng.uniform(-3.0, 3.0, (3, 14))
        q_rub = np.empty(reduced.nq)
        for j in range(1, reduced.njoints):
            jm = reduced.joints[j]
            k = jm.idx_v
            q_rub[jm.idx_q:jm.idx_q + jm.nq] = (np.cos(q[k]), np.sin(q[k])) if jm.nq == 2 else q[k]
        ref_tau = pin.rnea(reduced, data, q_rub, v, a)
        tau = rnea_derivatives(pr2.model, np.array([q, v, a]))[0]
        np.testing.assert_allclose(tau, ref_tau, rtol=0, atol=1e-11 * max(1.0, np.abs(ref_tau).max()))


def test_waypoint_plan_closes_the_chain_at_every_sample(planned):
    assert np.max(planned.plan.closure_residual) <= 1e-10


def test_waypoint_plan_levels_are_derivatives_of_each_other(planned):
    """Central differences across samples of q^(k) match q^(k+1) within the difference's own error
    (h^2/6 q^(k+3), estimated from the samples, plus rounding)."""
    q, h = planned.plan.q, planned.scenario.task.dt
    for k in range(4):
        err, tol = level_difference_error(q, h, k)
        assert err <= tol, (k, err, tol)
    F = planned.plan.F  # F' and F'' likewise
    for k in range(2):
        err, tol = level_difference_error(F, h, k, rounding=1e-11)
        assert err <= tol, (k, err, tol)


def test_waypoint_plan_forces_balance_the_objects_dynamics(planned, pr2):
    """The hands' wrenches, moved to the object frame's origin, equal Newton-Euler of the payload with its
    centre of mass off that origin, by Pinocchio's spatial inertia at the planned object motion."""
    plan = planned.plan
    Y = pr2.payload.spatial_inertia
    assert np.any(pr2.payload.com != 0)
    g = pin.Motion(pr2.gravity, np.zeros(3))
    for i in range(100, plan.n_samples - 100, 150):
        M = plan.object_pose[i]
        R, p = M[:3, :3], M[:3, 3]
        V, A = plan.object_V[i, 0], plan.object_V[i, 1]
        v = pin.Motion(R.T @ V[:3], R.T @ V[3:])
        a = pin.Motion(R.T @ A[:3] - np.cross(R.T @ V[3:], R.T @ V[:3]), R.T @ A[3:])
        f = Y * a + v.cross(Y * v) - Y * pin.Motion(R.T @ g.linear, np.zeros(3))
        expected = np.concatenate((R @ f.linear, R @ f.angular))
        Fa, Fb = plan.F[i, 0, :6], plan.F[i, 0, 6:]
        hands = pr2.ee_placements(plan.q[i, 0])
        total = np.zeros(6)
        for Fk, Mk in zip((Fa, Fb), hands, strict=True):
            total[:3] += Fk[:3]
            total[3:] += Fk[3:] + np.cross(Mk.translation - p, Fk[:3])
        np.testing.assert_allclose(total, expected, rtol=0, atol=1e-9 * max(1.0, np.abs(expected).max()))


def test_plan_and_simulate_the_example_from_the_command_line(tmp_path, capsys):
    scenario = EXAMPLE / "lift_and_turn.toml"
    assert main(["plan", "--scenario", str(scenario), "--out", str(tmp_path / "plan.npz")]) == 0
    out = capsys.readouterr().out
    assert "robot pr2, 3001 samples" in out
    # the URDF has no counterbalance spring: the robot file's shoulder efforts stand for motor and spring
    assert "plan: within every joint limit" in out
    assert main(["plan", "--scenario", str(scenario), "--out", str(tmp_path / "plan.npz"), "--strict"]) == 0
    capsys.readouterr()
    assert main(["simulate", "--scenario", str(scenario), "--controller", "fl", "--out", str(tmp_path / "sim")]) == 0
    fl = json.loads((tmp_path / "sim" / "results.json").read_text())["controllers"]["fl"]
    assert fl["diverged_at_s"] is None
    # the waypoint motion starts at rest, so there is no transient: the whole run is within 10x of the
    # paper's late error (measured 2.3e-6 m, orientation 1.4e-5 rad)
    assert fl["object_position_error_max_m"] < 10 * PAPER_LATE_ERROR
    assert fl["object_orientation_error_max_rad"] < 1e-4
