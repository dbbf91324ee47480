"""The closed-chain system object: what it answers against an independent computation (the plant's
model, where the object is a body of Pinocchio's own, and finite differences), one armature policy,
and the packed models it owns (no cache)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest
from oracles import closure_error, closure_jacobian, object_velocity

from daejnea import _kernels as kn
from daejnea.control.ct import ComputedTorque
from daejnea.control.fl import FeedbackLinearization, FLEstimator
from daejnea.control.gains import FLGains, PDGains
from daejnea.control.robust import RobustTracking
from daejnea.core.errors import ModelError, ParameterError, ShapeError
from daejnea.dynamics.recursion import frame_motion, kernel_model, rnea_derivatives
from daejnea.planning.planner import Planner
from daejnea.sim.plant import ElasticPlant
from daejnea.system import ClosedChainSystem, Grasp

LOCAL = pin.ReferenceFrame.LOCAL


@pytest.fixture(scope="module", params=["paper", "baxter"])
def case(request, paper_arm, baxter_arm):
    arm = paper_arm if request.param == "paper" else baxter_arm
    system = arm.closed_chain()
    plant = ElasticPlant(system)  # its model carries the object as a body appended to hand a's
    rng = np.random.default_rng(3)
    q = arm.q0 + rng.uniform(-0.05, 0.05, arm.nv)
    return arm, system, plant, q, rng


def test_object_pose_and_closure_match_the_appended_body(case):
    arm, system, plant, q, _ = case
    om = system.object_model()
    data = om.model.createData()
    pin.framesForwardKinematics(om.model, data, q)
    np.testing.assert_allclose(system.object_pose(q), data.oMf[om.object_id].homogeneous, rtol=0, atol=1e-14)
    np.testing.assert_allclose(system.object_pose(arm.q0), arm.object_pose(), rtol=0, atol=1e-14)
    # the closure error: zero where the robot file's grasp holds; elsewhere hand b against its target
    # frame on the appended object body
    assert np.abs(system.closure_error(arm.q0)).max() < 1e-12
    e = system.closure_error(q)
    assert np.abs(e).max() > 1e-4  # the perturbation opens the chain
    oMb, oMt = data.oMf[system.frame_ids[1]], data.oMf[om.target_id]
    np.testing.assert_allclose(e[:3], oMb.translation - oMt.translation, rtol=0, atol=1e-14)
    np.testing.assert_allclose(e[3:], oMt.rotation @ pin.log3(oMt.rotation.T @ oMb.rotation), rtol=0, atol=1e-14)
    oMa, oMb = system.hand_poses(system.object_pose(arm.q0))
    np.testing.assert_allclose(oMb, arm.ee_placements(arm.q0)[1].homogeneous, rtol=0, atol=1e-12)


def test_closure_jacobian_and_carried_inertia_against_the_object_model(case):
    arm, system, _, q, rng = case
    om = system.object_model()
    data = om.model.createData()
    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    for x in (arm.q0, q):  # closed, and opened by the perturbation
        pin.computeJointJacobians(om.model, data, x)
        pin.updateFramePlacements(om.model, data)
        ref = (pin.getFrameJacobian(om.model, data, system.frame_ids[1], lwa)
               - pin.getFrameJacobian(om.model, data, om.target_id, lwa))
        np.testing.assert_allclose(system.closure_jacobian(x), ref, rtol=0, atol=1e-12)
    # J_c q' is the closure error's rate (central differences along q'), at the closed chain
    q0, v, h = arm.q0, rng.normal(0, 1.0, arm.nv), 1e-6
    rate = (system.closure_error(q0 + h * v) - system.closure_error(q0 - h * v)) / (2 * h)
    np.testing.assert_allclose(system.closure_jacobian(q0) @ v, rate, rtol=0, atol=1e-8)
    q0 = arm.q0
    M = pin.crba(om.model, om.model.createData(), q0)
    M = np.triu(M) + np.triu(M, 1).T
    np.testing.assert_allclose(system.carried_inertia(q0), M, rtol=1e-12, atol=1e-12)


def test_object_velocity_and_motion_against_pinocchio_and_differences(case):
    arm, system, _, q, rng = case
    dq, ddq = rng.normal(0, 0.3, arm.nv), rng.normal(0, 0.5, arm.nv)
    om = system.object_model()
    data = om.model.createData()
    pin.forwardKinematics(om.model, data, q, dq, ddq)
    oMc, v, a = system.object_motion(q, dq, ddq)
    np.testing.assert_allclose(oMc.homogeneous, pin.updateFramePlacement(om.model, data, om.object_id).homogeneous,
                               rtol=0, atol=1e-14)
    np.testing.assert_allclose(v.vector, pin.getFrameVelocity(om.model, data, om.object_id, LOCAL).vector,
                               rtol=0, atol=1e-12)
    np.testing.assert_allclose(a.vector, pin.getFrameAcceleration(om.model, data, om.object_id, LOCAL).vector,
                               rtol=0, atol=1e-12)
    # V_c = [p_c'; omega_c] in base axes, against central differences of the object's pose
    _, Vc = system.object_velocity(q, dq)
    h = 1e-6
    Mp, Mm = system.object_pose(q + h * dq), system.object_pose(q - h * dq)
    np.testing.assert_allclose(Vc[:3], (Mp[:3, 3] - Mm[:3, 3]) / (2 * h), rtol=0, atol=1e-8)
    Rdot = (Mp[:3, :3] - Mm[:3, :3]) / (2 * h)
    W = Rdot @ oMc.rotation.T
    np.testing.assert_allclose(Vc[3:], [W[2, 1], W[0, 2], W[1, 0]], rtol=0, atol=1e-8)
    J = system.hand_jacobians(q)
    for k, f in enumerate(system.frame_ids):
        pin.computeJointJacobians(om.model, data, q)
        pin.updateFramePlacements(om.model, data)
        np.testing.assert_allclose(J[6 * k:6 * k + 6], pin.getFrameJacobian(om.model, data, f,
                                   pin.ReferenceFrame.LOCAL_WORLD_ALIGNED), rtol=0, atol=1e-14)


def test_one_armature_policy_everywhere(paper_arm):
    """The link side carries no armature: the system, the planner, both controllers and the plant refuse
    a model with one by the same error, naming the joints."""
    model = paper_arm.model.copy()
    model.armature[3] = 0.5
    armed = replace(paper_arm, model=model)
    joint = model.names[next(j for j in range(1, model.njoints) if model.joints[j].idx_v == 3)]
    for build in (armed.closed_chain, lambda: ClosedChainSystem(model, armed.ee_frames, Grasp.of(armed),
                                                                armed.payload, 1000.0, 3.0)):
        with pytest.raises(ModelError, match=f"joint\\(s\\) {joint} carry armature"):
            build()
    # the rigid model is the only one with B as armature
    system = paper_arm.closed_chain()
    np.testing.assert_array_equal(system.rigid_model.armature, system.B)
    assert not np.any(system.model.armature) and not np.any(system.object_model().model.armature)
    np.testing.assert_array_equal(system.object_model(rigid=True).model.armature, system.B)


def test_every_consumer_shares_the_one_system(paper_arm):
    """One way in: every consumer takes the system and reads it (the plant's K and B are the system's
    arrays), and refuses anything else by one error naming what it takes."""
    system = paper_arm.closed_chain()
    planner = Planner(system)
    assert planner.system is system and planner.ik.system is system
    plant = ElasticPlant(system)
    assert FLEstimator(system).system is system and plant.system is system
    assert plant.K is system.K and plant.B is system.B
    plan = planner.plan(_still(planner), [0.0, 1e-3, 2e-3], progress=False)
    assert RobustTracking(system, plan, 1e-3).system is system
    assert FeedbackLinearization(system, plan, FLGains.from_poles([-20] * 4, system.nv)).estimator.system is system
    assert ComputedTorque(system, plan, PDGains.from_poles([-20] * 2, system.nv)).system is system
    for build in (lambda: Planner(paper_arm), lambda: FLEstimator(paper_arm),
                  lambda: RobustTracking(paper_arm, plan, 1e-3),
                  lambda: ComputedTorque(paper_arm, plan, PDGains.from_poles([-20] * 2, system.nv))):
        with pytest.raises(ParameterError, match="expected a ClosedChainSystem"):
            build()
    with pytest.raises(ParameterError, match="carries its stiffness"):
        ElasticPlant(system, 1000.0)
    # DualArm.closed_chain's grasp and gravity
    other = Grasp(paper_arm.a_M_obj, paper_arm.b_M_obj @ pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.01])).homogeneous)
    moved = paper_arm.closed_chain(other, gravity=[0.0, 0.0, -1.0])
    assert moved.grasp is other
    np.testing.assert_array_equal(moved.gravity, [0.0, 0.0, -1.0])
    np.testing.assert_array_equal(system.gravity, paper_arm.gravity)


def test_the_compiled_closure_and_object_velocity_match_the_python_oracles(case):
    """The closure error, its Jacobian and the object's velocity come from the kernel (plant.hpp); the
    Python versions (Pinocchio on the link model, tests/oracles.py) agree at random states, closed and
    opened."""
    arm, system, _, q, rng = case
    for x in (arm.q0, q, arm.q0 + rng.uniform(-0.3, 0.3, arm.nv)):
        np.testing.assert_allclose(system.closure_error(x), closure_error(system, x), rtol=0, atol=1e-13)
        np.testing.assert_allclose(system.closure_jacobian(x), closure_jacobian(system, x), rtol=0, atol=1e-12)
        dq = rng.normal(0, 0.5, arm.nv)
        oMc, Vc = system.object_velocity(x, dq)
        ref_M, ref_V = object_velocity(system, x, dq)
        np.testing.assert_allclose(oMc, ref_M, rtol=0, atol=1e-13)
        np.testing.assert_allclose(Vc, ref_V, rtol=0, atol=1e-12)
    with pytest.raises(ShapeError):
        system.closure_error(np.full(arm.nv, np.nan))


def _still(planner):
    from daejnea.planning.trajectory import PolynomialTrajectory

    return PolynomialTrajectory(planner.initial_object_pose(), displacement=[0.0, 0.0, 0.01], duration=1.0)


def test_packed_models_are_snapshots_without_a_cache(paper_arm):
    """A packed model is owned by whoever packed it: editing the Pinocchio model afterwards leaves it as
    it was, a pinocchio.Model passed to the recursion is read as it is now, and nothing is cached."""
    assert not hasattr(kn, "_CACHE") and not hasattr(kn, "clear_cache")
    model = paper_arm.model.copy()
    packed = kernel_model(model)
    assert kernel_model(packed) is packed
    rng = np.random.default_rng(0)
    qs = rng.normal(0, 0.5, (3, model.nv))
    before = rnea_derivatives(packed, qs)
    model.inertias[2] = pin.Inertia(7.0, np.array([0.01, 0.02, 0.03]), np.diag([0.1, 0.2, 0.3]))
    np.testing.assert_array_equal(rnea_derivatives(packed, qs), before)
    ref = pin.rnea(model, model.createData(), *qs)
    np.testing.assert_allclose(rnea_derivatives(model, qs)[0], ref, rtol=0, atol=1e-10)
    assert np.abs(ref - before[0]).max() > 1e-3
    # frame lookups use the packed snapshot too
    np.testing.assert_array_equal(frame_motion(packed, qs[:2], paper_arm.ee_frames[0]),
                                  frame_motion(model, qs[:2], paper_arm.ee_frames[0]))


def test_elastic_parameters_are_checked_and_the_arrays_read_only(paper_arm):
    """K > 0 and B > 0 at every joint of an elastic chain (else one error naming both); the arrays the
    compiled controllers and plans keep references to cannot be written."""
    arm = paper_arm
    K = arm.elastic.stiffness_vector(arm.nv).copy()
    K[5] = 0.0
    for stiffness, inertia in ((K, 3.0), (1000.0, 0.0)):
        with pytest.raises(ParameterError, match="K > 0 .* and B > 0"):
            ClosedChainSystem(arm.model, arm.ee_frames, Grasp.of(arm), arm.payload, stiffness, inertia)
    rigid = ClosedChainSystem(arm.model, arm.ee_frames, Grasp.of(arm), arm.payload, None, 0.0)
    assert rigid.K is None and not np.any(rigid.B)
    system = arm.closed_chain()
    for a in (system.K, system.B, system.gravity, system.q0, system.lever_arms, system.hand_heads,
              *system.hand_rows, system.payload_com, system.payload_rotational_inertia):
        with pytest.raises(ValueError, match="read-only"):
            a[...] = 0.0
    planner = Planner(system)
    assert not planner.plan(_still(planner), [0.0, 1e-3], progress=False).stiffness.flags.writeable
