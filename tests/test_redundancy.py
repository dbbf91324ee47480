"""The joint-limit redundancy resolution of the closed-chain IK (``redundancy="limits"``): its levels are the
exact derivatives of q(t), q(t) is the integral of the law with its null-space term, a joint that the
minimum-norm law drives past a limit stays inside, and ``min-norm`` is the paper's law to the bit."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest
from oracles import level_difference_error
from scipy.integrate import solve_ivp

from daejnea.core.errors import ParameterError
from daejnea.planning.ik import ClosedChainIK
from daejnea.planning.trajectory import SinusoidalTrajectory
from daejnea.robots import load_robot
from daejnea.study.experiment import plan_scenario
from daejnea.study.scenario import Scenario
from daejnea.study.task import Task, Waypoint, WaypointMotion
from daejnea.system import Grasp

DT = 1e-3
TIMES = np.arange(0.0, 0.3 + DT / 2, DT)
#: Gain [1/s], middle band and limits (q0 +- WIDTH [rad]) of the derivative tests: every joint leaves the flat
#: band (q0 alone, the middle of its limits) as soon as it moves, and meets a strong push
GAIN, MARGIN, WIDTH = 20.0, 0.0, 0.2


@pytest.fixture(scope="module")
def baxter():
    return load_robot("baxter", visuals=False)


@pytest.fixture(scope="module")
def narrow(baxter):
    return replace(baxter, limits=replace(baxter.limits, lower=baxter.q0 - WIDTH, upper=baxter.q0 + WIDTH))


def _rotating(robot):
    grasp = Grasp.of(robot)
    M0 = robot.closed_chain(grasp).object_pose(robot.q0)
    return grasp, SinusoidalTrajectory(M0, amplitude=[0.02, 0.03, 0.04], frequency=[0.5, 0.7, 1.0],
                                       rotation_axis=[0.3, -0.5, 1.0], rotation_amplitude=0.3,
                                       rotation_frequency=0.8)


@pytest.fixture(scope="module")
def solutions(narrow):
    grasp, traj = _rotating(narrow)
    out = {}
    for red in ("min-norm", "limits"):
        ik = ClosedChainIK(narrow.closed_chain(grasp), redundancy=red, limit_gain=GAIN, limit_margin=MARGIN,
                           joint_limits=narrow.limits)
        out[red] = ik.solve(traj, TIMES, progress=False)
    return out


def test_the_null_space_term_moves_the_arms(solutions):
    """The term is active (q differs from the minimum norm's by a visible angle) and both close the chain."""
    diff = np.abs(solutions["limits"].q[:, 0] - solutions["min-norm"].q[:, 0]).max()
    assert diff > 0.05, diff
    for sol in solutions.values():
        assert sol.closure_residual.max() <= 1e-9


def test_levels_with_the_null_space_term_are_derivatives_of_each_other(solutions):
    """Orders 1-4: central differences of q^(k) across samples match q^(k+1) to the differences' own error
    (tests/oracles.level_difference_error), the term's derivatives (Faa di Bruno) included."""
    q = solutions["limits"].q
    for k in range(4):
        err, tol = level_difference_error(q, DT, k)
        assert err <= tol, (k, err, tol)


def test_the_null_space_term_is_the_gradient_projection(narrow, solutions):
    """q(t) against an independent integration of q' = J^+ b + (I - J^+ J) z(q), z_k = -k (g(q_k) - g(q0_k)),
    g = h sign(x) u^5 (Pinocchio's Jacobians, scipy's DOP853)."""
    grasp, traj = _rotating(narrow)
    model, data = narrow.model, narrow.model.createData()
    fids = narrow.ee_frame_ids
    lo, hi = narrow.limits.lower, narrow.limits.upper
    h, mid = 0.5 * (hi - lo), 0.5 * (hi + lo)

    def g(q):
        x = (q - mid) / h
        return h * np.sign(x) * (np.maximum(np.abs(x) - MARGIN, 0.0) / (1.0 - MARGIN))**5

    def z(q):
        return -GAIN * (g(q) - g(narrow.q0))

    def rhs(t, q):
        oMc, Vs = traj.sample(t, 0)
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        J = np.vstack([pin.getFrameJacobian(model, data, f, pin.LOCAL_WORLD_ALIGNED) for f in fids])
        b = np.concatenate([np.concatenate([Vs[0, :3] + np.cross(oMc[:3, 3] - data.oMf[f].translation, Vs[0, 3:]),
                                            Vs[0, 3:]]) for f in fids])
        Jp = np.linalg.pinv(J)
        return Jp @ b + (np.eye(model.nv) - Jp @ J) @ z(q)

    ref = solve_ivp(rhs, (0.0, TIMES[-1]), np.array(narrow.q0), method="DOP853", rtol=1e-12, atol=1e-13,
                    t_eval=TIMES[::50])
    np.testing.assert_allclose(solutions["limits"].q[::50, 0], ref.y.T, atol=1e-8)


def _task(redundancy: str) -> Task:
    """The box moved 4 cm and turned 0.35 rad one way, then the other, then back, over 3 s."""
    w = WaypointMotion((Waypoint(1.0, (0.04, 0.0, 0.02), (0.0, 0.0, 0.35)),
                        Waypoint(2.0, (-0.04, 0.0, -0.02), (0.0, 0.0, -0.35)), Waypoint(3.0)))
    return Task(duration=3.0, dt=DT, squeeze=2.0, motion=w, redundancy=redundancy, timing="as-given")


def test_a_limit_that_min_norm_crosses_is_kept_under_limits(baxter):
    """The joint whose self-motion share is largest among those the task moves gets a limit 0.7 along
    its minimum-norm excursion: min-norm crosses it, limits keeps inside every position limit, with the
    closure at 1e-9 and a plan cost of the same order."""
    free = plan_scenario(Scenario(baxter, _task("min-norm")), allow_violations=True)
    q = free.plan.q[:, 0]
    J = baxter.closed_chain().hand_jacobians(baxter.q0)
    share = np.sqrt(np.clip(np.diag(np.eye(baxter.nv) - np.linalg.pinv(J) @ J), 0.0, None))
    up, down = q.max(0) - baxter.q0, baxter.q0 - q.min(0)
    moved = np.maximum(up, down) > 0.1
    k = int(np.argmax(np.where(moved, share, -1.0)))
    lower, upper = baxter.limits.lower.copy(), baxter.limits.upper.copy()
    if up[k] >= down[k]:
        upper[k] = baxter.q0[k] + 0.7 * up[k]
    else:
        lower[k] = baxter.q0[k] - 0.7 * down[k]
    narrowed = replace(baxter, limits=replace(baxter.limits, lower=lower, upper=upper))
    crossed = plan_scenario(Scenario(narrowed, _task("min-norm")), allow_violations=True)
    assert any(v.kind == "position" and v.joint == baxter.joint_names[k] for v in crossed.violations)
    kept = plan_scenario(Scenario(narrowed, _task("limits")), allow_violations=True)
    qk = kept.plan.q[:, 0]
    assert np.all(qk >= lower) and np.all(qk <= upper), baxter.joint_names[k]
    assert not [v for v in kept.violations if v.kind == "position"]
    assert kept.plan.closure_residual.max() <= 1e-9
    for n in range(4):  # the plan's levels are still derivatives of each other
        err, tol = level_difference_error(kept.plan.q, DT, n)
        assert err <= tol, (n, err, tol)


def test_min_norm_is_the_papers_law_to_the_bit():
    """Under min-norm the plan of the paper's experiment is bit for bit the minimum-norm IK's (no term), and so
    is the default redundancy's on it (the paper's arms stay in the middle band of their limits)."""
    robot = load_robot("paper", visuals=False)
    plans = {red: plan_scenario(Scenario(robot, Task(redundancy=red, timing="as-given"))).plan
             for red in ("min-norm", None)}
    from daejnea.planning.planner import Planner
    from daejnea.planning.trajectory import PaperTrajectory

    system = Planner(robot.closed_chain())  # the library's default: the minimum-norm law
    ref = system.plan(PaperTrajectory(system.initial_object_pose()), Task().times, progress=False)
    for plan in plans.values():
        for key in ("q", "F", "tau", "tau_e", "theta"):
            np.testing.assert_array_equal(getattr(plan, key), getattr(ref, key))


def test_redundancy_choices_are_checked(baxter):
    with pytest.raises(ParameterError, match="redundancy"):
        ClosedChainIK(baxter.closed_chain(), redundancy="nullspace")
    with pytest.raises(ParameterError, match="needs method 'exact'"):
        ClosedChainIK(baxter.closed_chain(), redundancy="limits", method="paper")
    with pytest.raises(ParameterError, match="limit_margin"):
        ClosedChainIK(baxter.closed_chain(), redundancy="limits", limit_margin=1.0)
    with pytest.raises(ParameterError, match="needs ik"):
        Task(ik="paper", redundancy="limits")
    assert Task(ik="paper").redundancy_law == "min-norm" and Task().redundancy_law == "limits"
    # without joint_limits, the model's position limits (Baxter's robot file overrides none) and q0
    bounds = ClosedChainIK(baxter.closed_chain(), redundancy="limits").bounds
    np.testing.assert_array_equal(bounds, [baxter.limits.lower, baxter.limits.upper, baxter.q0])
