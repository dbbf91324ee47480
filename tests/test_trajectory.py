"""Object trajectories: closed forms, and every derivative against finite differences in time."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
from oracles import fd_derivatives

from daejnea.core.errors import ParameterError, ShapeError
from daejnea.core.geometry import rotation_derivatives, rotation_quaternions, skew
from daejnea.planning.trajectory import PaperTrajectory, PolynomialTrajectory, SinusoidalTrajectory
from daejnea.planning.waypoints import WaypointTrajectory

M0 = pin.SE3(pin.rpy.rpyToMatrix(0.3, -0.2, 0.9), np.array([0.4, -0.1, 0.5])).homogeneous
# through waypoint 1, at rest at waypoint 2 (stop), at rest after waypoint 3
WAYPOINTS = WaypointTrajectory(M0, times=[0.9, 1.8, 2.6],
                               xyz=[[0.05, -0.02, 0.04], [0.1, 0.03, -0.02], [0.0, 0.0, 0.06]],
                               rpy=[[0.2, -0.1, 0.3], [-0.3, 0.4, 0.8], [0.0, 0.0, -0.5]], stops=[False, True, False])


def _trajectories():
    return [
        PaperTrajectory(M0),
        SinusoidalTrajectory(M0, amplitude=[0.03, -0.02, 0.05], frequency=[0.5, 0.9, 1.3],
                             rotation_axis=[0.2, -1.0, 0.4], rotation_amplitude=0.4, rotation_frequency=0.7),
        PolynomialTrajectory(M0, displacement=[0.1, -0.05, 0.2], rotation_axis=[1.0, 1.0, 0.0],
                             rotation_angle=0.8, duration=1.5, start_time=0.1),
        WAYPOINTS,
    ]


@pytest.mark.parametrize("traj", _trajectories(), ids=lambda tr: type(tr).__name__)
@pytest.mark.parametrize("t", [0.0, 0.37, 1.05])
def test_velocity_is_derivative_of_pose(traj, t):
    # p_c' and omega_c from finite differences of the pose (omega via log3 of R(t)^T R(t+h), base axes)
    h = 1e-3
    M = traj.pose(t)

    def local(s):  # position and the rotation vector of R(t)^T R(s) (body axes at t)
        Ms = traj.pose(s)
        return np.concatenate([Ms[:3, 3], pin.log3(M[:3, :3].T @ Ms[:3, :3])])

    d = fd_derivatives(local, t, h, 1)  # 8th-order stencil: error ~ h^8 |.^(9)|
    _, Vs = traj.sample(t, 0)
    np.testing.assert_allclose(d[1, :3], Vs[0, :3], atol=1e-9)
    np.testing.assert_allclose(M[:3, :3] @ d[1, 3:], Vs[0, 3:], atol=1e-9)


@pytest.mark.parametrize("traj", _trajectories(), ids=lambda tr: type(tr).__name__)
def test_velocity_derivatives_against_finite_differences(traj):
    t, h = 0.61, 1e-2
    d = fd_derivatives(lambda s: traj.sample(s, 0)[1][0], t, h, 3, half_width=6)
    _, Vs = traj.sample(t, 3)
    scale = np.abs(Vs).max(axis=1)
    # 13-point stencils (orders 12, 11, 10); measured relative errors <= 4e-14, 9e-13, 2e-11
    for k, tol in ((1, 1e-11), (2, 1e-10), (3, 1e-9)):
        np.testing.assert_allclose(d[k], Vs[k], atol=tol * max(1.0, scale[k]))


def test_paper_trajectory_closed_form():
    traj = PaperTrajectory(M0)
    for t in (0.0, 0.125, 0.5, 0.9):
        M, Vs = traj.sample(t, 3)
        w = 2 * math.pi
        np.testing.assert_allclose(M[:3, :3], M0[:3, :3], atol=1e-15)
        np.testing.assert_allclose(M[:2, 3], M0[:2, 3], atol=1e-15)
        assert M[2, 3] == pytest.approx(M0[2, 3] + 0.3 / w * (math.cos(w * t) - 1.0), abs=1e-15)
        expected_vz = [-0.3 * math.sin(w * t), -0.3 * w * math.cos(w * t),
                       0.3 * w * w * math.sin(w * t), 0.3 * w**3 * math.cos(w * t)]
        np.testing.assert_allclose(Vs[:, 2], expected_vz, atol=1e-12)
        assert np.all(Vs[:, [0, 1, 3, 4, 5]] == 0.0)


def test_polynomial_rest_to_rest():
    traj = _trajectories()[2]
    for t in (0.0, 0.1, 1.6, 2.5):
        _, Vs = traj.sample(t, 2)
        np.testing.assert_allclose(Vs, 0.0, atol=1e-12)
    M_end = traj.pose(1.6)
    np.testing.assert_allclose(M_end[:3, 3], M0[:3, 3] + [0.1, -0.05, 0.2], atol=1e-14)
    axis = np.array([1.0, 1.0, 0.0]) / math.sqrt(2.0)
    np.testing.assert_allclose(M_end[:3, :3], pin.exp3(0.8 * axis) @ M0[:3, :3], atol=1e-14)
    # the angular velocity stays on the fixed axis
    _, Vs = traj.sample(0.7, 3)
    np.testing.assert_allclose(np.cross(Vs[:, 3:], axis), 0.0, atol=1e-14)


def test_rotation_derivatives_against_finite_differences():
    traj = _trajectories()[1]
    t, h = 0.4, 1e-2
    M, Vs = traj.sample(t, 3)
    Rs = rotation_derivatives(M[:3, :3], Vs[:3, 3:])
    d = fd_derivatives(lambda s: traj.pose(s)[:3, :3], t, h, 3, half_width=6)
    # measured: 2e-14, 6e-12, 6e-10
    for k, tol in ((0, 1e-14), (1, 1e-12), (2, 1e-10), (3, 1e-8)):
        np.testing.assert_allclose(Rs[k], d[k], atol=tol)
    np.testing.assert_allclose(Rs[1], skew(Vs[0, 3:]) @ M[:3, :3], atol=1e-15)


def test_rotation_quaternions_against_the_axis_angle_formula():
    """q = (cos(theta/2), sin(theta/2) a) of R = Exp(theta a) (Rodrigues' formula, written out), up to one
    sign per matrix, in both orders; half turns about each axis exercise every Shepperd pivot."""
    rng = np.random.default_rng(3)
    axes = rng.standard_normal((300, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    theta = np.concatenate((rng.uniform(0.0, np.pi, 297), [np.pi, np.pi, np.pi]))
    axes[-3:] = np.eye(3)
    R = np.array([np.eye(3) + math.sin(th) * skew(a) + (1.0 - math.cos(th)) * skew(a) @ skew(a)
                  for a, th in zip(axes, theta, strict=True)])
    ref = np.hstack((np.cos(theta / 2)[:, None], np.sin(theta / 2)[:, None] * axes))  # (w, x, y, z)
    q = rotation_quaternions(R)
    sign = np.sign(np.einsum("ti,ti->t", q, ref))
    np.testing.assert_allclose(q, sign[:, None] * ref, atol=1e-14)
    trace = np.trace(R, axis1=1, axis2=2)  # the sign: w > 0 where trace(R) > 0, else the largest of x, y, z
    big = np.abs(q[:, 1:]).argmax(axis=1)
    assert np.all(np.where(trace > 1e-9, q[:, 0], q[np.arange(300), 1 + big]) > 0.0)
    np.testing.assert_allclose(rotation_quaternions(R, scalar_first=False), q[:, [1, 2, 3, 0]], atol=0)
    np.testing.assert_allclose(rotation_quaternions(R[5]), q[5], atol=0)  # one matrix: shape (4,)
    # along a sampled motion, continuous=True takes one sign for the whole path
    path = np.array([pin.exp3(th * axes[0]) for th in np.linspace(0.0, 4 * np.pi, 200)])
    qc = rotation_quaternions(path, continuous=True)
    assert np.einsum("ti,ti->t", qc[1:], qc[:-1]).min() > 0.99
    assert np.einsum("ti,ti->t", rotation_quaternions(path)[1:], rotation_quaternions(path)[:-1]).min() < -0.9
    with pytest.raises(ShapeError, match=r"R: expected shape \(any, 3, 3\)"):
        rotation_quaternions(np.zeros((2, 4, 4)))


def test_sample_many_matches_sample():
    traj = _trajectories()[1]
    times = np.array([0.0, 0.2, 0.5])
    poses, Vs = traj.sample_many(times, 2)
    assert poses.shape == (3, 4, 4) and Vs.shape == (3, 3, 6)
    for i, t in enumerate(times):
        M, V = traj.sample(t, 2)
        np.testing.assert_array_equal(poses[i], M)
        np.testing.assert_array_equal(Vs[i], V)


def test_pinocchio_se3_accepted():
    traj = PaperTrajectory(pin.SE3(M0))
    np.testing.assert_array_equal(traj.initial_pose, M0)


@pytest.mark.parametrize("bad, exc", [
    (dict(initial_pose=np.eye(3)), ShapeError),
    (dict(initial_pose=np.diag([1.0, 1.0, 2.0, 1.0])), ParameterError),
    (dict(initial_pose=np.diag([1.0, 1.0, -1.0, 1.0])), ParameterError),
    (dict(initial_pose=np.full((4, 4), np.nan)), ShapeError),
    (dict(frequency=0.0), ParameterError),
    (dict(frequency=-1.0), ParameterError),
    (dict(amplitude=float("inf")), ParameterError),
    (dict(direction=[0.0, 0.0, 0.0]), ParameterError),
])
def test_paper_trajectory_validation(bad, exc):
    kwargs = dict(initial_pose=M0) | bad
    with pytest.raises(exc):
        PaperTrajectory(**kwargs)


def test_other_validation():
    with pytest.raises(ParameterError, match="frequency"):
        SinusoidalTrajectory(M0, frequency=[1.0, 0.0, 1.0])
    with pytest.raises(ShapeError):
        SinusoidalTrajectory(M0, amplitude=[1.0, 2.0])
    with pytest.raises(ParameterError, match="duration"):
        PolynomialTrajectory(M0, duration=0.0)
    with pytest.raises(ParameterError, match="rotation_axis"):
        PolynomialTrajectory(M0, rotation_axis=[0, 0, 0])
    traj = PaperTrajectory(M0)
    with pytest.raises(ParameterError, match="order"):
        traj.sample(0.0, -1)
    with pytest.raises(ParameterError, match="order"):
        traj.sample(0.0, 99)
    with pytest.raises(ParameterError, match="order"):
        traj.sample(0.0, 1.5)
    with pytest.raises(ShapeError, match="finite"):
        traj.sample(float("nan"))
    with pytest.raises(ShapeError):
        traj.sample("soon")


def test_waypoints_are_reached_exactly():
    tr = WAYPOINTS
    for t, xyz, rpy in zip(tr.times, tr.xyz, tr.rpy, strict=True):
        M = tr.pose(t)
        np.testing.assert_allclose(M[:3, 3], M0[:3, 3] + xyz, rtol=0, atol=1e-15)
        np.testing.assert_allclose(M[:3, :3], pin.rpy.rpyToMatrix(*rpy) @ M0[:3, :3], rtol=0, atol=1e-14)
    np.testing.assert_allclose(tr.pose(-1.0), M0, atol=0)  # at rest at the start before t = 0
    np.testing.assert_allclose(tr.pose(5.0), tr.pose(2.6), atol=0)  # and at the last waypoint after it


def test_waypoints_start_stop_and_end_at_rest_to_the_snap():
    """Velocity, acceleration, jerk and snap (V to V^(3)) vanish at t = 0, at a stop and at the end."""
    tr = WAYPOINTS
    for t in (0.0, 1.8, 2.6, 3.0):
        _, Vs = tr.sample(t, 3)
        np.testing.assert_allclose(Vs, 0.0, rtol=0, atol=1e-9)
    _, Vs = tr.sample(0.9, 3)  # passed through, not stopped at
    assert np.abs(Vs[0]).max() > 0.05


def test_waypoint_motion_is_snap_continuous():
    """V to V^(3) on both sides of every knot agree (C4; C8 where the spline passes through)."""
    tr = WAYPOINTS
    knots = (0.0, 0.9, 1.8, 2.6)
    _, at = tr.sample_many(np.array(knots), 3)
    scale = np.abs(tr.sample_many(np.linspace(0, 2.6, 261), 3)[1]).max(axis=(0, 2))
    for k, t in enumerate(knots):
        left, right = tr.sample(t - 1e-9, 3)[1], tr.sample(t + 1e-9, 3)[1]
        for n in range(4):  # a jump would show as O(1) relative to the derivative's range
            assert np.abs(left[n] - right[n]).max() < 1e-6 * scale[n], (t, n)
            assert np.abs(at[k, n] - right[n]).max() < 1e-6 * scale[n], (t, n)


def test_waypoint_sampling_in_one_call_equals_one_at_a_time():
    ts = np.linspace(-0.5, 3.0, 71)
    P, V = WAYPOINTS.sample_many(ts, 3)
    for i in (0, 10, 35, 70):
        M, Vs = WAYPOINTS.sample(ts[i], 3)
        np.testing.assert_array_equal(P[i], M)
        np.testing.assert_array_equal(V[i], Vs)


def test_waypoint_validation():
    with pytest.raises(ParameterError, match=r"waypoint 2: time 0.5 s is not after waypoint 1's 1 s; waypoint "
                                             r"times must increase"):
        WaypointTrajectory(M0, times=[1.0, 0.5], xyz=np.zeros((2, 3)), rpy=np.zeros((2, 3)))
    with pytest.raises(ParameterError, match=r"waypoint 1: time 0 s must be > 0"):
        WaypointTrajectory(M0, times=[0.0], xyz=np.zeros((1, 3)), rpy=np.zeros((1, 3)))
    with pytest.raises(ShapeError, match=r"xyz: expected shape \(2, 3\)"):
        WaypointTrajectory(M0, times=[1.0, 2.0], xyz=np.zeros((1, 3)), rpy=np.zeros((2, 3)))
