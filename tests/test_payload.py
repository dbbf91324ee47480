"""Object dynamics (eq. 48) and the load distribution (eq. 49) with their exact derivatives."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from oracles import fd_derivatives, free_object_scene, grasp_matrix, squeeze_force

from daejnea.core.errors import ParameterError, ShapeError
from daejnea.dynamics.object import LoadDistribution, grasp_matrix_derivatives, object_wrench
from daejnea.robots import Payload
from daejnea.robots.paper import PAPER_GRAVITY

PAYLOAD, GRASP, TRAJ = free_object_scene()
M0 = TRAJ.initial_pose
RNG = np.random.default_rng(7)
A = RNG.normal(size=(12, 12))
WEIGHT = A @ A.T + 12 * np.eye(12)  # symmetric positive definite


def _direct_wrench(t):
    """Eq. (48) at one instant, written out directly (no derivatives involved)."""
    M, Vs = TRAJ.sample(t, 1)
    R = M[:3, :3]
    IB = R @ PAYLOAD.inertia @ R.T
    w = Vs[0, 3:]
    return np.concatenate([PAYLOAD.mass * (Vs[1, :3] - PAPER_GRAVITY), IB @ Vs[1, 3:] + np.cross(w, IB @ w)])


def _series(t, K=2, law=None):
    M, Vs = TRAJ.sample(t, K + 1)
    r = GRASP.lever_arms(M, Vs[:K, 3:])
    w = object_wrench(PAYLOAD, M, Vs, PAPER_GRAVITY, order=K)
    F = None if law is None else law.forces(r, w)
    return r, w, F


def test_wrench_is_eq_48():
    for t in (0.0, 0.3, 0.77):
        np.testing.assert_allclose(_series(t)[1][0], _direct_wrench(t), atol=1e-12)


def test_wrench_derivatives_against_finite_differences():
    t, h = 0.41, 1e-2
    d = fd_derivatives(_direct_wrench, t, h, 2, half_width=6)
    w = _series(t)[1]
    # 13-point stencils; measured relative errors 5e-15, 7e-13
    np.testing.assert_allclose(w[1], d[1], atol=1e-12 * max(1.0, np.abs(w[1]).max()))
    np.testing.assert_allclose(w[2], d[2], atol=1e-11 * max(1.0, np.abs(w[2]).max()))


OFFSET = Payload(PAYLOAD.mass, PAYLOAD.inertia, PAYLOAD.size, com=(0.03, -0.05, 0.02))


def _pinocchio_wrench(t):
    """The wrench on a body with the centre of mass off the frame origin, by Pinocchio's spatial algebra:
    ``f = Y a + v x* Y v - Y g`` in the object frame (body velocity v, spatial acceleration a), moved to
    base axes at the object frame's origin."""
    M, Vs = TRAJ.sample(t, 1)
    R = M[:3, :3]
    v = pin.Motion(R.T @ Vs[0, :3], R.T @ Vs[0, 3:])  # the frame origin's velocity, object axes
    # spatial acceleration = classical acceleration - omega x v (both in object axes)
    a = pin.Motion(R.T @ Vs[1, :3] - np.cross(R.T @ Vs[0, 3:], R.T @ Vs[0, :3]), R.T @ Vs[1, 3:])
    Y = OFFSET.spatial_inertia
    f = Y * a + v.cross(Y * v) - Y * pin.Motion(R.T @ PAPER_GRAVITY, np.zeros(3))
    return np.concatenate((R @ f.linear, R @ f.angular))


def test_wrench_with_an_offset_centre_of_mass():
    """Eq. (48) about the object frame's origin when the centre of mass is elsewhere, and its derivatives."""
    for t in (0.0, 0.3, 0.77):
        M, Vs = TRAJ.sample(t, 3)
        np.testing.assert_allclose(object_wrench(OFFSET, M, Vs, PAPER_GRAVITY, order=0)[0], _pinocchio_wrench(t),
                                   rtol=0, atol=1e-12)
    t, h = 0.41, 1e-2
    d = fd_derivatives(_pinocchio_wrench, t, h, 2, half_width=6)
    M, Vs = TRAJ.sample(t, 3)
    w = object_wrench(OFFSET, M, Vs, PAPER_GRAVITY, order=2)
    np.testing.assert_allclose(w[1], d[1], rtol=0, atol=1e-11 * max(1.0, np.abs(w[1]).max()))
    np.testing.assert_allclose(w[2], d[2], rtol=0, atol=1e-10 * max(1.0, np.abs(w[2]).max()))
    assert np.abs(w[0] - object_wrench(PAYLOAD, M, Vs, PAPER_GRAVITY, order=0)[0]).max() > 0.1  # it matters


def test_wrench_at_rest_is_weight():
    w = object_wrench(PAYLOAD, M0, np.zeros((4, 6)), PAPER_GRAVITY, order=2)
    np.testing.assert_allclose(w[0], [0, 0, 3.2 * 9.8, 0, 0, 0], atol=1e-14)
    np.testing.assert_allclose(w[1:], 0.0, atol=1e-15)


@pytest.mark.parametrize("weight", [None, np.linspace(1.0, 3.0, 12), WEIGHT], ids=["MP", "diag", "full"])
@pytest.mark.parametrize("squeeze", [0.0, 25.0])
def test_distribution_balances_the_object(weight, squeeze):
    law = LoadDistribution(squeeze, weight)
    for t in (0.1, 0.6):
        r, w, F = _series(t, 2, law)
        G = grasp_matrix_derivatives(r)
        for n in range(3):  # G F^(n) + sum_{j>=1} C(n, j) G^(j) F^(n-j) = w^(n): eq. (48) differentiated
            coeff = [[1], [1, 1], [1, 2, 1]][n]
            lhs = sum(coeff[j] * (G[j] @ F[n - j]) for j in range(n + 1))
            np.testing.assert_allclose(lhs, w[n], atol=1e-10 * max(1.0, np.abs(w[n]).max()))


@pytest.mark.parametrize("weight", [None, WEIGHT], ids=["MP", "full"])
def test_force_derivatives_against_finite_differences(weight):
    law = LoadDistribution(12.0, weight)
    t, h = 0.53, 1e-2
    F = _series(t, 2, law)[2]
    d = fd_derivatives(lambda s: _series(s, 0, law)[2][0], t, h, 2, half_width=6)
    # 13-point stencils; measured relative errors 2e-14, 1.4e-12
    np.testing.assert_allclose(F[1], d[1], atol=1e-12 * max(1.0, np.abs(F[1]).max()))
    np.testing.assert_allclose(F[2], d[2], atol=1e-11 * max(1.0, np.abs(F[2]).max()))


def test_moore_penrose_and_weighted_against_kkt():
    r, w, _ = _series(0.25, 0)
    G = grasp_matrix(r[0, 0], r[1, 0])
    F_mp = LoadDistribution().forces(r[:, :1], w[:1])[0]
    np.testing.assert_allclose(F_mp, np.linalg.pinv(G) @ w[0], atol=1e-12)
    # min F^T W F s.t. G F = w: [[W, G^T], [G, 0]] [F; lambda] = [0; w]
    K = np.block([[WEIGHT, G.T], [G, np.zeros((6, 6))]])
    F_ref = np.linalg.solve(K, np.concatenate([np.zeros(12), w[0]]))[:12]
    F_w = LoadDistribution(weight=WEIGHT).forces(r[:, :1], w[:1])[0]
    np.testing.assert_allclose(F_w, F_ref, atol=1e-10)


def test_internal_force_in_null_space():
    law = LoadDistribution(40.0)
    r, w, F = _series(0.7, 2, law)
    FI = law.internal_force(r)
    G = grasp_matrix_derivatives(r)
    np.testing.assert_allclose(G[0] @ FI[0], 0.0, atol=1e-12)  # no net wrench on the object
    # its derivatives stay in the (moving) null space: d^n/dt^n (G F_I) = 0
    np.testing.assert_allclose(G[0] @ FI[1] + G[1] @ FI[0], 0.0, atol=1e-12)
    np.testing.assert_allclose(G[0] @ FI[2] + 2 * G[1] @ FI[1] + G[2] @ FI[0], 0.0, atol=1e-11)
    # squeeze: the hands press toward each other along u (a -> b) with s newtons
    Fmp = LoadDistribution(0.0).forces(r, w)
    np.testing.assert_allclose(F - Fmp, FI, atol=1e-12)
    assert squeeze_force(F[0], r[0, 0], r[1, 0]) == pytest.approx(40.0, abs=1e-10)
    assert squeeze_force(Fmp[0], r[0, 0], r[1, 0]) == pytest.approx(0.0, abs=1e-10)
    u = (r[0, 0] - r[1, 0]) / np.linalg.norm(r[0, 0] - r[1, 0])
    oMa, oMb = GRASP.hand_poses(TRAJ.pose(0.7))
    np.testing.assert_allclose(u, (oMb[:3, 3] - oMa[:3, 3]) / 0.16, atol=1e-12)  # u points from a to b
    np.testing.assert_allclose(FI[0, :3], 40.0 * u, atol=1e-12)


def test_validation():
    with pytest.raises(ParameterError, match="squeeze"):
        LoadDistribution(float("nan"))
    with pytest.raises(ParameterError, match="positive definite"):
        LoadDistribution(weight=-np.eye(12))
    with pytest.raises(ParameterError, match="symmetric"):
        LoadDistribution(weight=np.triu(np.ones((12, 12))))
    with pytest.raises(ParameterError, match="> 0"):
        LoadDistribution(weight=np.zeros(12))
    with pytest.raises(ShapeError):
        LoadDistribution(weight=np.eye(6))
    with pytest.raises(ShapeError, match="Vs"):
        object_wrench(PAYLOAD, M0, np.zeros((3, 6)), PAPER_GRAVITY, order=2)
    r, w, _ = _series(0.1, 2)
    with pytest.raises(ShapeError, match="r_series"):
        LoadDistribution().forces(r[:, :2], w)
    with pytest.raises(ParameterError, match="coincide"):
        LoadDistribution(1.0).forces(np.zeros((2, 1, 3)), w[:1])


def test_planner_fast_path_equals_composition():
    """The compiled path from the object motion to F equals lever_arms + object_wrench + forces."""
    law = LoadDistribution(15.0, WEIGHT)
    M, Vs = TRAJ.sample(0.44, 3)
    F = law.forces_from_motion(PAYLOAD.mass, np.array(PAYLOAD.inertia), np.zeros(3), M, Vs, GRASP.lever_arms_in_object,
                                PAPER_GRAVITY)
    np.testing.assert_allclose(F, _series(0.44, 2, law)[2], atol=1e-12)
