"""The compiled kernels' interface: factorizations that fail become the library's errors, never numbers."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from daejnea import _kernels as kn
from daejnea.closed_chain import Grasp
from daejnea.errors import NumericalError
from daejnea.payload import LoadDistribution, object_wrench
from daejnea.planner import DualArmSystem
from daejnea.robots import Payload, load_robot
from daejnea.robots.paper import PAPER_GRAVITY
from daejnea.trajectory import SinusoidalTrajectory

PAYLOAD = Payload(3.2, 1e-3 * np.array([[8.53, 3.2, 3.2], [3.2, 8.53, -3.2], [3.2, -3.2, 8.53]]),
                  (0.2, 0.2, 0.2))
M0 = pin.SE3(pin.rpy.rpyToMatrix(0.2, 0.4, -0.3), np.array([0.5, 0.0, 0.5])).homogeneous
aMc = pin.SE3(pin.rpy.rpyToMatrix(np.pi / 2, 0, 0), np.array([0.0, 0.0, 0.08])).homogeneous
bMc = pin.SE3(pin.rpy.rpyToMatrix(-np.pi / 2, 0, 0), np.array([0.0, 0.0, 0.08])).homogeneous
GRASP = Grasp(aMc, bMc)
TRAJ = SinusoidalTrajectory(M0, amplitude=[0.05, 0.03, 0.08], frequency=[0.7, 1.1, 1.0],
                            rotation_axis=[0.4, 1.0, -0.3], rotation_amplitude=0.6, rotation_frequency=0.9)
# Positive weights whose inverse overflows (1 / 1e-320 = inf): G W^-1 G^T is then not a positive-definite
# matrix (inf * 0 = NaN entries) and its Cholesky factorization fails.
DEGENERATE_WEIGHT = np.full(12, 1e-320)


def _series(t, K=2):
    M, Vs = TRAJ.sample(t, K + 1)
    return M, Vs, GRASP.lever_arms(M, Vs[:K, 3:]), object_wrench(PAYLOAD, M, Vs, PAPER_GRAVITY, order=K)


def test_degenerate_weight_is_accepted_and_its_inverse_is_not_finite():
    """The premise of the tests below: the weight passes the law's checks, its inverse does not exist."""
    law = LoadDistribution(5.0, DEGENERATE_WEIGHT)
    assert not np.all(np.isfinite(law._Winv))


def test_load_distribution_with_a_failed_factorization_raises():
    _, _, r, w = _series(0.3)
    F = LoadDistribution(5.0, np.linspace(1.0, 2.0, 12)).forces(r, w)  # a sound weight: numbers
    assert np.all(np.isfinite(F))
    with pytest.raises(NumericalError, match="G W\\^-1 G\\^T that is not positive definite"):
        LoadDistribution(5.0, DEGENERATE_WEIGHT).forces(r, w)


def test_load_distribution_from_motion_with_a_failed_factorization_raises():
    M, Vs, _, _ = _series(0.7, K=3)
    law = LoadDistribution(5.0, DEGENERATE_WEIGHT)
    with pytest.raises(NumericalError, match="not positive definite"):
        law._forces_from_motion(PAYLOAD.mass, np.array(PAYLOAD.inertia), np.zeros(3), M, Vs, GRASP._r_obj,
                                PAPER_GRAVITY)


def test_kernel_leaves_the_forces_unwritten_and_reports_false():
    _, _, r, w = _series(0.3)
    F = np.full((3, 12), 7.0)
    Winv = LoadDistribution(0.0, DEGENERATE_WEIGHT)._Winv
    assert kn.forces(np.ascontiguousarray(r), np.ascontiguousarray(w), Winv, 0.0, F) is False
    np.testing.assert_array_equal(F, 7.0)
    assert kn.forces(np.ascontiguousarray(r), np.ascontiguousarray(w), None, 0.0, F) is True
    assert np.all(np.isfinite(F))


def test_planner_with_a_failed_load_distribution_raises():
    """Through the public planner: the compiled samples stop, the checked path raises the error."""
    dual_arm = load_robot("paper", visuals=False)
    system = DualArmSystem(dual_arm, squeeze=5.0, weight=DEGENERATE_WEIGHT)
    traj = SinusoidalTrajectory(system.initial_object_pose(), amplitude=[0.02, 0.03, 0.04],
                                frequency=[0.5, 0.7, 1.0], rotation_axis=[0.3, -0.5, 1.0],
                                rotation_amplitude=0.3, rotation_frequency=0.8)
    with pytest.raises(NumericalError, match="load distribution"):
        system.plan(traj, np.arange(0.0, 0.005, 1e-3), progress=False)
