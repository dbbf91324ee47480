"""The DA-EJNEA planner (eq. 55) against Pinocchio's RNEA, finite differences, and the rigid limit."""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest
from oracles import lwa_wrench_to_fext, squeeze_force

from daejnea.core.errors import DaejneaError, ParameterError, ShapeError
from daejnea.planning.planner import PLAN_KEYS, Plan, Planner
from daejnea.planning.trajectory import PaperTrajectory, SinusoidalTrajectory
from daejnea.robots import ElasticJoints, load_robot

DT = 1e-3
TIMES = np.arange(0.0, 0.1 + DT / 2, DT)
SQUEEZE = 20.0


@pytest.fixture(scope="module")
def dual_arm():
    return load_robot("paper", visuals=False)


def _rotating(system):
    return SinusoidalTrajectory(system.initial_object_pose(), amplitude=[0.02, 0.03, 0.04],
                                frequency=[0.5, 0.7, 1.0], rotation_axis=[0.3, -0.5, 1.0],
                                rotation_amplitude=0.3, rotation_frequency=0.8)


@pytest.fixture(scope="module")
def system(dual_arm):
    return Planner(dual_arm.closed_chain(), squeeze=SQUEEZE)


@pytest.fixture(scope="module")
def plan(system):
    return system.plan(_rotating(system), TIMES)


def _fext(model, data, q, F, frames):
    return lwa_wrench_to_fext(model, data, q, {frames[0]: -F[:6], frames[1]: -F[6:]})


def test_plan_shapes_and_contents(plan, system, dual_arm):
    T, nv = TIMES.size, dual_arm.nv
    assert plan.q.shape == (T, 5, nv) and plan.F.shape == (T, 3, 12)
    assert plan.tau.shape == (T, nv) and plan.tau_e.shape == (T, 3, nv) and plan.theta.shape == (T, 3, nv)
    assert plan.object_pose.shape == (T, 4, 4) and plan.object_V.shape == (T, 4, 6)
    assert list(plan.joint_names) == [n for arm in dual_arm.arm_joints for n in arm]
    np.testing.assert_array_equal(plan.stiffness, dual_arm.elastic.stiffness_vector(nv))
    np.testing.assert_array_equal(plan.motor_inertia, dual_arm.elastic.motor_inertia_vector(nv))
    assert np.max(plan.closure_residual) < 1e-10
    for i in (0, T // 2, T - 1):
        r = system.system.grasp.lever_arms(plan.object_pose[i], np.zeros((0, 3)))[:, 0]
        assert squeeze_force(plan.F[i, 0], r[0], r[1]) == pytest.approx(SQUEEZE, abs=1e-9)


def test_elastic_torque_is_pinocchio_rnea(plan, dual_arm):
    """tau_e = RNEA(q, q', q'', fext = -F) (eq. 26) at every sample, with fext built independently."""
    model = dual_arm.model.copy()
    model.armature = np.zeros(model.nv)
    data = model.createData()
    for i in range(TIMES.size):
        q = plan.q[i]
        fext = _fext(model, data, q[0], plan.F[i, 0], dual_arm.ee_frames)
        tau_e = pin.rnea(model, data, q[0], q[1], q[2], fext)
        np.testing.assert_allclose(plan.tau_e[i, 0], tau_e, atol=1e-9)


def test_motor_torque_against_finite_differences(plan, dual_arm):
    """tau = B (tau_e''/K + q'') + tau_e (eqs 44-45) with tau_e'' from central differences of pin.rnea.

    Second central difference: error h^2/12 |tau_e''''|; tau_e'''' is estimated by the second
    difference of the planned tau_e''. Tolerance 1.5 x that bound (+ rounding 4e-16 |tau_e| / h^2),
    scaled by B/K.
    """
    model = dual_arm.model.copy()
    model.armature = np.zeros(model.nv)
    data = model.createData()
    tau_e = np.array([pin.rnea(model, data, q[0], q[1], q[2],
                               _fext(model, data, q[0], F[0], dual_arm.ee_frames))
                      for q, F in zip(plan.q, plan.F, strict=True)])
    h = DT
    d1 = (tau_e[2:] - tau_e[:-2]) / (2 * h)
    d2 = (tau_e[2:] - 2 * tau_e[1:-1] + tau_e[:-2]) / h**2
    e3 = np.abs(plan.tau_e[2:, 2] - plan.tau_e[:-2, 2]).max() / (2 * h)  # ~ |tau_e'''|
    e4 = np.abs(plan.tau_e[2:, 2] - 2 * plan.tau_e[1:-1, 2] + plan.tau_e[:-2, 2]).max() / h**2  # ~|tau_e^(4)|
    tol1 = 1.5 * h**2 / 6 * e3 + 1e-15 * np.abs(tau_e).max() / h
    tol2 = 1.5 * h**2 / 12 * e4 + 4e-16 * np.abs(tau_e).max() / h**2
    assert np.abs(d1 - plan.tau_e[1:-1, 1]).max() <= tol1
    assert np.abs(d2 - plan.tau_e[1:-1, 2]).max() <= tol2
    K, B = plan.stiffness, plan.motor_inertia
    tau_fd = B * (d2 / K + plan.q[1:-1, 2]) + tau_e[1:-1]  # eqs (44)-(45)
    assert np.abs(tau_fd - plan.tau[1:-1]).max() <= B.max() / K.min() * tol2 + 1e-9
    # motor side: theta = q + tau_e / K and its derivatives (eqs 14, 27, 44)
    np.testing.assert_allclose(plan.theta, plan.q[:, :3] + plan.tau_e / K, atol=1e-12)


def test_rigid_limit(dual_arm, plan):
    """As K grows the motor torque tends to the rigid computed torque RNEA(armature = B): error ~ 1/K."""
    samples = [10, 50, 90]
    B = dual_arm.elastic.motor_inertia_vector(dual_arm.nv)
    rigid = dual_arm.model.copy()
    rigid.armature = np.array(B)
    data = rigid.createData()
    errors = []
    for K in (1e3, 1e5, 1e7):
        arm = dataclasses.replace(dual_arm, elastic=ElasticJoints(K, B))
        system = Planner(arm.closed_chain(), squeeze=SQUEEZE)
        err = 0.0
        for i in samples:
            res, F = system.step(plan.q[i], plan.object_pose[i], plan.object_V[i])
            np.testing.assert_allclose(F, plan.F[i], atol=1e-12)
            q = plan.q[i]
            fext = _fext(rigid, data, q[0], F[0], dual_arm.ee_frames)
            tau_rigid = pin.rnea(rigid, data, q[0], q[1], q[2], fext)
            err = max(err, np.abs(res.tau - tau_rigid).max())
        errors.append(err)
    errors = np.array(errors)
    assert errors[0] > 1e-3  # the elasticity matters at the paper's K = 1000 N m/rad
    rates = errors[:-1] / errors[1:]
    np.testing.assert_allclose(rates, 100.0, rtol=1e-3)  # first-order convergence in 1/K
    assert errors[-1] < 1e-4 * errors[0] * 1.01


def test_ik_method_paper_runs_and_differs(dual_arm, plan):
    system = Planner(dual_arm.closed_chain(), squeeze=SQUEEZE, ik_method="paper")
    other = system.plan(_rotating(system), TIMES[:30])
    np.testing.assert_array_equal(other.q[:, :2], plan.q[:30, :2])
    assert np.abs(other.q[:, 2:] - plan.q[:30, 2:]).max() > 1e-2
    assert np.abs(other.tau - plan.tau[:30]).max() > 1e-3


def test_save_and_load(plan, tmp_path):
    path = plan.save(tmp_path / "plan.npz")
    with np.load(path) as z:
        assert sorted(z.files) == sorted(PLAN_KEYS)
    back = Plan.load(path)
    for key in PLAN_KEYS:
        np.testing.assert_array_equal(getattr(back, key), getattr(plan, key))
    assert back.closure_residual is None
    with pytest.raises(DaejneaError, match="not found"):
        Plan.load(tmp_path / "missing.npz")
    np.savez(tmp_path / "bad.npz", t=plan.t)
    with pytest.raises(DaejneaError, match="lacks"):
        Plan.load(tmp_path / "bad.npz")


def test_plan_validation(plan):
    with pytest.raises(ShapeError):
        dataclasses.replace(plan, q=plan.q[:, :4])
    with pytest.raises(ParameterError, match="ik_method"):
        Planner(load_robot("paper", visuals=False).closed_chain(), ik_method="newton")


def test_baxter_plan(tmp_path):
    baxter = load_robot("baxter", visuals=False)
    system = Planner(baxter.closed_chain(), squeeze=10.0)
    times = np.arange(0.0, 0.03 + DT / 2, DT)
    plan = system.plan(PaperTrajectory(system.initial_object_pose()), times)
    assert np.max(plan.closure_residual) < 1e-10
    data = baxter.model.createData()
    q = plan.q[-1]
    fext = _fext(baxter.model, data, q[0], plan.F[-1, 0], baxter.ee_frames)
    tau_e = pin.rnea(baxter.model, data, q[0], q[1], q[2], fext)
    np.testing.assert_allclose(plan.tau_e[-1, 0], tau_e, atol=1e-9)
    assert plan.joint_names[0].startswith("left_") and plan.joint_names[-1].startswith("right_")


@pytest.mark.parametrize("weight", [None, np.linspace(1.0, 2.0, 12)], ids=["MP", "weighted"])
def test_compiled_samples_equal_the_checked_step(dual_arm, weight):
    """plan() runs a compiled DA-EJNEA per sample; step() the validated Python path: the same numbers."""
    system = Planner(dual_arm.closed_chain(), squeeze=SQUEEZE, weight=weight)
    plan = system.plan(_rotating(system), TIMES[:30])
    for i in (1, 13, 29):
        res, F = system.step(plan.q[i], plan.object_pose[i], plan.object_V[i])
        scale = np.abs(res.tau).max()
        np.testing.assert_allclose(plan.F[i], F, rtol=0, atol=1e-12 * np.abs(F).max())
        np.testing.assert_allclose(plan.tau[i], res.tau, rtol=0, atol=1e-12 * scale)
        np.testing.assert_allclose(plan.tau_e[i], res.tau_e, rtol=0, atol=1e-12 * np.abs(res.tau_e).max())
        np.testing.assert_allclose(plan.theta[i], res.theta, rtol=0, atol=1e-12)
