"""Closed-chain kinematics and the high-order IK: closure, constraint levels, consistent derivatives."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from oracles import (
    fd_derivatives,
    hand_velocity_derivatives,
    level_difference_error,
    object_jacobian,
    object_jacobian_derivatives,
)
from scipy.integrate import solve_ivp

from daejnea.core.errors import ParameterError, ShapeError, SingularConfiguration, UnreachableTrajectory
from daejnea.dynamics.recursion import frame_motion, jacobian_transpose_derivatives, rnea_derivatives
from daejnea.planning.ik import ClosedChainIK
from daejnea.planning.trajectory import PaperTrajectory, PolynomialTrajectory, SinusoidalTrajectory
from daejnea.robots import load_robot
from daejnea.system import Grasp

DT = 1e-3
TIMES = np.arange(0.0, 0.2 + DT / 2, DT)


@pytest.fixture(scope="module")
def dual_arm():
    return load_robot("paper", visuals=False)


@pytest.fixture(scope="module")
def grasp(dual_arm):
    return Grasp.from_configuration(dual_arm)


def _trajectory(name, grasp, dual_arm):
    M0 = dual_arm.closed_chain(grasp).object_pose(dual_arm.q0)
    if name == "paper":
        return PaperTrajectory(M0)
    # translation on all axes and a rotation about a tilted base axis
    return SinusoidalTrajectory(M0, amplitude=[0.02, 0.03, 0.04], frequency=[0.5, 0.7, 1.0],
                                rotation_axis=[0.3, -0.5, 1.0], rotation_amplitude=0.3,
                                rotation_frequency=0.8)


_SOLUTIONS = {}


def _solve(dual_arm, grasp, name, method="exact"):
    key = (name, method)
    if key not in _SOLUTIONS:
        ik = ClosedChainIK(dual_arm.closed_chain(grasp), method=method)
        _SOLUTIONS[key] = ik.solve(_trajectory(name, grasp, dual_arm), TIMES)
    return _SOLUTIONS[key]


# --------------------------------------------------------------------------- grasp and J_o


def test_grasp_from_configuration(dual_arm, grasp):
    oMa, oMb = (M.homogeneous for M in dual_arm.ee_placements())
    oMc = dual_arm.closed_chain(grasp).object_pose(dual_arm.q0)
    np.testing.assert_allclose(oMc[:3, 3], 0.5 * (oMa[:3, 3] + oMb[:3, 3]), atol=1e-15)
    np.testing.assert_allclose(oMc[:3, :3], np.eye(3), atol=1e-15)
    ha, hb = grasp.hand_poses(oMc)
    np.testing.assert_allclose(ha, oMa, atol=1e-14)
    np.testing.assert_allclose(hb, oMb, atol=1e-14)
    # the paper's scene: hands face each other ~0.156 m apart
    assert np.linalg.norm(oMa[:3, 3] - oMb[:3, 3]) == pytest.approx(0.156, abs=1e-3)


def test_object_jacobian_structure():
    r = np.array([0.1, -0.2, 0.3])
    Jo = object_jacobian(r)
    V = np.array([1.0, 2.0, 3.0, -0.5, 0.4, 0.7])
    np.testing.assert_allclose(Jo @ V, np.concatenate([V[:3] + np.cross(r, V[3:]), V[3:]]), atol=1e-15)
    d = object_jacobian_derivatives(np.array([r, 2 * r]))
    np.testing.assert_array_equal(d[0], Jo)
    np.testing.assert_allclose(d[1][:3, 3:] @ V[3:], np.cross(2 * r, V[3:]), atol=1e-15)
    assert np.all(d[1][:, :3] == 0) and np.all(d[1][3:] == 0)


def test_hand_velocities_against_finite_differences(dual_arm, grasp):
    """V_k^(n) (eqs 8-13) vs finite differences of the desired hand pose oMc(t) kMc^-1."""
    traj = _trajectory("rotating", grasp, dual_arm)
    t, h = 0.33, 1e-2  # 13-point stencils (half_width 6)
    oMc, Vs = traj.sample(t, 3)
    r = grasp.lever_arms(oMc, Vs[:3, 3:])
    hands = grasp.hand_poses(oMc)
    for k in range(2):
        np.testing.assert_allclose(r[k, 0], oMc[:3, 3] - hands[k][:3, 3], atol=1e-15)  # r_k = p_c - p_k
        Vk = hand_velocity_derivatives(r[k], Vs)
        Rk = hands[k][:3, :3]

        def local(s, k=k, Rk=Rk):
            Mk = grasp.hand_poses(traj.pose(s))[k]
            return np.concatenate([Mk[:3, 3], pin.log3(Rk.T @ Mk[:3, :3])])

        d = fd_derivatives(local, t, h, 1, half_width=6)
        np.testing.assert_allclose(Vk[0, :3], d[1, :3], atol=1e-9)
        np.testing.assert_allclose(Vk[0, 3:], Rk @ d[1, 3:], atol=1e-9)

        def vel(s, k=k):
            M, V = traj.sample(s, 0)
            return hand_velocity_derivatives(grasp.lever_arms(M, np.zeros((0, 3)))[k], V)[0]

        dv = fd_derivatives(vel, t, h, 3, half_width=6)
        for n, tol in ((1, 1e-12), (2, 1e-9), (3, 1e-8)):  # measured 2e-14, 2e-11, 1.3e-9 (|V^(3)| = 165)
            np.testing.assert_allclose(Vk[n], dv[n], atol=tol)
        dr = fd_derivatives(lambda s, k=k: grasp.lever_arms(traj.pose(s), np.zeros((0, 3)))[k, 0], t, h, 3,
                            half_width=6)
        np.testing.assert_allclose(r[k, 1:], dr[1:], atol=1e-10)  # measured 1e-11


def test_compiled_hand_velocities_match_the_reference(dual_arm, grasp):
    """The IK kernel's b^(n) = [V_a^(n); V_b^(n)] equals hand_velocity_derivatives per hand."""
    ik = ClosedChainIK(dual_arm.closed_chain(grasp))
    traj = _trajectory("rotating", grasp, dual_arm)
    oMc, Vs = traj.sample(0.41, 3)
    r = grasp.lever_arms(oMc, Vs[:3, 3:])
    ref = np.hstack([hand_velocity_derivatives(r[k], Vs) for k in range(2)])
    np.testing.assert_allclose(ik.hand_velocities(oMc, Vs), ref, atol=1e-13 * np.abs(ref).max())
    for rows in (0, 6):
        with pytest.raises(ShapeError, match="1 to 5 rows"):
            ik.hand_velocities(oMc, np.zeros((rows, 6)))
    with pytest.raises(ShapeError, match="oMc"):
        ik.derivatives(dual_arm.q0, oMc[:3, :3], Vs)


# --------------------------------------------------------------------------- the IK


@pytest.mark.parametrize("name", ["paper", "rotating"])
def test_closure_at_every_sample(dual_arm, grasp, name):
    sol = _solve(dual_arm, grasp, name)
    traj = _trajectory(name, grasp, dual_arm)
    model, data = dual_arm.model, dual_arm.model.createData()
    worst = 0.0
    for i, t in enumerate(TIMES):
        pin.framesForwardKinematics(model, data, sol.q[i, 0])
        for fid, Mk in zip(dual_arm.ee_frame_ids, grasp.hand_poses(traj.pose(t)), strict=True):
            err = pin.log6(data.oMf[fid].actInv(pin.SE3(Mk))).vector
            worst = max(worst, np.linalg.norm(err[:3]), np.linalg.norm(err[3:]))
    assert worst < 1e-10
    assert np.max(sol.closure_residual) < 1e-10


@pytest.mark.parametrize("method", ["exact", "paper"])
@pytest.mark.parametrize("name", ["paper", "rotating"])
def test_constraint_levels(dual_arm, grasp, name, method):
    """J q^(n+1) + drift_n = V_k^(n): level 0 and 1 against Pinocchio, 2 and 3 against the recursion."""
    sol = _solve(dual_arm, grasp, name, method)
    model, data = dual_arm.model, dual_arm.model.createData()
    for i in range(0, TIMES.size, 40):
        qs = sol.q[i]
        Vs = sol.object_V[i]
        r = grasp.lever_arms(sol.object_pose[i], Vs[:3, 3:])
        pin.forwardKinematics(model, data, qs[0], qs[1], qs[2])
        for k, (frame, fid) in enumerate(zip(dual_arm.ee_frames, dual_arm.ee_frame_ids, strict=True)):
            b = hand_velocity_derivatives(r[k], Vs)
            v = pin.getFrameVelocity(model, data, fid, pin.LOCAL_WORLD_ALIGNED).vector
            a = pin.getFrameClassicalAcceleration(model, data, fid, pin.LOCAL_WORLD_ALIGNED).vector
            np.testing.assert_allclose(v, b[0], atol=1e-11)
            np.testing.assert_allclose(a, b[1], atol=1e-10)
            fm = frame_motion(model, qs, frame)  # (4, 6): d^n/dt^n (J q') with the levels as derivatives
            np.testing.assert_allclose(fm, b, atol=1e-8 * max(1.0, np.abs(b).max()))


@pytest.mark.parametrize("name", ["paper", "rotating"])
def test_levels_are_derivatives_of_each_other(dual_arm, grasp, name):
    """Central differences across samples of q^(k) match q^(k+1) to the differences' own error.

    The central difference has truncation error h^2/6 q^(k+3)(xi); q^(k+3) is estimated by the
    second difference of q^(k+1). Tolerance: 1.2 x that bound + rounding (1e-12 |q^(k)| / h).
    """
    q = _solve(dual_arm, grasp, name).q
    h = DT
    for k in range(4):
        err, tol = level_difference_error(q, h, k)
        assert err <= tol, (k, err, tol)


def test_paper_levels_are_not_derivatives(dual_arm, grasp):
    """Eqs (10)-(13) solved level by level: q' is the same, q'' .. q'''' are not its derivatives."""
    exact = _solve(dual_arm, grasp, "rotating", "exact").q
    paper = _solve(dual_arm, grasp, "rotating", "paper").q
    np.testing.assert_array_equal(paper[:, :2], exact[:, :2])  # same q(t), same q' (eq. 10)
    h = DT
    for k in range(1, 4):
        err, tol = level_difference_error(paper, h, k)
        assert err > 100 * tol, (k, err, tol)
        # and the disagreement is the missing null-space term: O(1), not O(h^2)
        assert err > 0.05 * np.abs(exact[:, k + 1]).max()


def test_paper_levels_coincide_for_the_papers_planar_motion(dual_arm, grasp):
    """For the paper's own scene (z motion, symmetric arms) only the parallel joints 2, 4, 6 move and
    the null-space term of d/dt J^+ vanishes: both forms agree (the trap does not show in Section V.B)."""
    exact = _solve(dual_arm, grasp, "paper", "exact").q
    paper = _solve(dual_arm, grasp, "paper", "paper").q
    for k in range(5):
        np.testing.assert_allclose(paper[:, k], exact[:, k], atol=1e-9 * max(1.0, np.abs(exact[:, k]).max()))


def test_position_is_the_integral_of_the_velocity_law(dual_arm, grasp):
    """q(t) against an independent high-accuracy integration of q' = J^T (J J^T)^-1 J_o V_c (eq. 10)."""
    traj = _trajectory("rotating", grasp, dual_arm)
    model, data = dual_arm.model, dual_arm.model.createData()
    fids = dual_arm.ee_frame_ids
    placements = grasp.placements

    def rhs(t, q):
        oMc, Vs = traj.sample(t, 0)
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        J = np.vstack([pin.getFrameJacobian(model, data, f, pin.LOCAL_WORLD_ALIGNED) for f in fids])
        b = []
        for f, _ in zip(fids, placements, strict=True):
            r = oMc[:3, 3] - data.oMf[f].translation
            b.append(np.concatenate([Vs[0, :3] + np.cross(r, Vs[0, 3:]), Vs[0, 3:]]))
        return J.T @ np.linalg.solve(J @ J.T, np.concatenate(b))

    sol = _solve(dual_arm, grasp, "rotating")
    ref = solve_ivp(rhs, (0.0, TIMES[-1]), np.array(dual_arm.q0), method="DOP853", rtol=1e-12, atol=1e-13,
                    t_eval=TIMES[::50])
    np.testing.assert_allclose(sol.q[::50, 0], ref.y.T, atol=1e-9)


def test_substeps_on_a_coarse_grid(dual_arm, grasp):
    """A 10 ms grid is integrated with 2.5 ms sub-steps and still closes and matches the fine grid."""
    traj = _trajectory("rotating", grasp, dual_arm)
    coarse = ClosedChainIK(dual_arm.closed_chain(grasp)).solve(traj, TIMES[::10])
    fine = _solve(dual_arm, grasp, "rotating")
    assert np.max(coarse.closure_residual) < 1e-10
    np.testing.assert_allclose(coarse.q[:, 0], fine.q[::10, 0], atol=1e-9)
    np.testing.assert_allclose(coarse.q[:, 1], fine.q[::10, 1], atol=1e-8)


def test_singular_configuration_is_reported(dual_arm):
    q_straight = np.zeros(dual_arm.nv)  # both arms stretched along their first axis
    grasp = Grasp.from_configuration(dual_arm, q_straight)
    ik = ClosedChainIK(dual_arm.closed_chain(grasp))
    oMc = dual_arm.closed_chain(grasp).object_pose(q_straight)
    with pytest.raises(SingularConfiguration, match="singular value") as info:
        ik.derivatives(q_straight, oMc, np.zeros((4, 6)), t=0.5)
    assert info.value.time == 0.5 and info.value.arm in dual_arm.ee_frames and info.value.sigma_min < 1e-3


def test_unreachable_trajectory_raises(dual_arm, grasp):
    """Lifting the object 1.5 m: the arms (0.98 m long) stretch, become singular, then cannot follow."""
    traj = PolynomialTrajectory(dual_arm.closed_chain(grasp).object_pose(dual_arm.q0),
                                displacement=[0.0, 0.0, 1.5], rotation_angle=0.0, duration=1.0)
    ik = ClosedChainIK(dual_arm.closed_chain(grasp))
    with pytest.raises((SingularConfiguration, UnreachableTrajectory)) as info:
        ik.solve(traj, np.arange(0.0, 1.0, 2e-3))
    err = info.value
    assert 0.0 < err.time < 1.0
    assert err.arm in dual_arm.ee_frames
    assert np.isfinite(err.sigma_min)
    assert f"t = {err.time:.6g} s" in str(err)


def test_validation(dual_arm, grasp):
    with pytest.raises(ParameterError, match="method"):
        ClosedChainIK(dual_arm.closed_chain(grasp), method="pinv")
    with pytest.raises(ParameterError, match="sigma_min_threshold"):
        ClosedChainIK(dual_arm.closed_chain(grasp), sigma_min_threshold=-1.0)
    ik = ClosedChainIK(dual_arm.closed_chain(grasp))
    traj = _trajectory("paper", grasp, dual_arm)
    with pytest.raises(ParameterError, match="strictly increasing"):
        ik.solve(traj, [0.0, 0.1, 0.1])
    with pytest.raises(ShapeError, match="q_init"):
        ik.solve(traj, [0.0, 0.1], q_init=np.zeros(3))
    with pytest.raises(ParameterError, match="ObjectTrajectory"):
        ik.solve(lambda t: None, [0.0])
    with pytest.raises(ShapeError, match="Vs"):
        ik.derivatives(dual_arm.q0, dual_arm.closed_chain(grasp).object_pose(dual_arm.q0), np.zeros((3, 6)))


def test_massless_rnea_is_the_sum_of_jacobian_transpose_derivatives(dual_arm, grasp):
    """tdrift (sum_k d^n/dt^n J_k^T W_k) three ways: a massless RNEA, jacobian_transpose_derivatives, J^T W."""
    massless = dual_arm.model.copy()
    for j in range(massless.njoints):
        massless.inertias[j] = pin.Inertia.Zero()
    massless.gravity = pin.Motion.Zero()
    massless.armature = np.zeros(massless.nv)
    rng = np.random.default_rng(3)
    qs = _solve(dual_arm, grasp, "rotating").q[77, :4]
    W = rng.normal(size=(2, 4, 6))
    both = -rnea_derivatives(massless, np.vstack((qs, np.zeros((2, dual_arm.nv)))),
                             {dual_arm.ee_frames[0]: W[0], dual_arm.ee_frames[1]: W[1]})
    ref = sum(jacobian_transpose_derivatives(dual_arm.model, qs, f, W[k])
              for k, f in enumerate(dual_arm.ee_frames))
    np.testing.assert_allclose(both, ref, atol=1e-10 * np.abs(ref).max())
    data = dual_arm.model.createData()
    pin.computeJointJacobians(dual_arm.model, data, qs[0])
    J = [pin.getFrameJacobian(dual_arm.model, data, f, pin.LOCAL_WORLD_ALIGNED)
         for f in dual_arm.ee_frame_ids]
    np.testing.assert_allclose(both[0], J[0].T @ W[0, 0] + J[1].T @ W[1, 0], atol=1e-12)


def test_a_pose_the_compiled_projection_cannot_take_raises(dual_arm, grasp):
    """A target turned by pi about the base z: the kernel's log6 cannot take a hand error angle at pi,
    and the IK says so (no second, Python projection), naming the hand."""
    system = dual_arm.closed_chain(grasp)
    oMc = system.object_pose(dual_arm.q0)
    turned = oMc.copy()
    turned[:3, :3] = pin.exp3(np.array([0.0, 0.0, np.pi])) @ oMc[:3, :3]
    with pytest.raises(UnreachableTrajectory, match="about pi rad") as info:
        ClosedChainIK(system).project(dual_arm.q0, turned, t=0.25)
    assert info.value.time == 0.25 and info.value.arm in dual_arm.ee_frames
    q, res = ClosedChainIK(system).project(dual_arm.q0 + 1e-3, oMc)  # a pose it can take
    assert res <= 1e-10 and np.abs(system.closure_error(q)).max() < 1e-10
