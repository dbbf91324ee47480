"""Small rigid-body geometry helpers: skew matrices, homogeneous poses, URDF origins.

Poses are 4x4 homogeneous matrices ``aMb`` (the pose of frame b in frame a, Pinocchio's naming);
a URDF origin ``xyz`` [m], ``rpy`` [rad] is ``R = Rz(yaw) Ry(pitch) Rx(roll)`` (fixed axes x, y, z).
"""

from __future__ import annotations

import numpy as np

from daejnea.checks import check_array
from daejnea.errors import ParameterError

__all__ = ["as_homogeneous", "inverse_pose", "pose_from_xyz_rpy", "rpy_matrix", "skew"]


def skew(v) -> np.ndarray:
    """S(v): the 3x3 skew-symmetric matrix with S(v) x = v x x."""
    x, y, z = v
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def as_homogeneous(name: str, pose, *, tol: float = 1e-9) -> np.ndarray:
    """Return ``pose`` (4x4 array or ``pinocchio.SE3``) as a validated 4x4 homogeneous matrix.

    Raises :class:`~daejnea.errors.ShapeError` on a wrong shape or non-finite entry and
    :class:`~daejnea.errors.ParameterError` if the rotation block is not orthonormal with
    determinant +1 (within ``tol``) or the last row is not ``[0, 0, 0, 1]``.
    """
    if hasattr(pose, "homogeneous"):
        pose = pose.homogeneous
    M = check_array(name, pose, (4, 4)).copy()
    R = M[:3, :3]
    err = np.max(np.abs(R.T @ R - np.eye(3)))
    if err > tol or np.linalg.det(R) < 0.0:
        raise ParameterError(
            f"{name}: rotation block is not a rotation matrix (|R^T R - I| = {err:.3g}, "
            f"det = {np.linalg.det(R):.6g}); expected orthonormal with det +1 within {tol:g}")
    if np.max(np.abs(M[3] - [0.0, 0.0, 0.0, 1.0])) > tol:
        raise ParameterError(f"{name}: last row must be [0, 0, 0, 1], got {M[3].tolist()}")
    M[3] = [0.0, 0.0, 0.0, 1.0]
    return M


def inverse_pose(M: np.ndarray) -> np.ndarray:
    """``bMa`` from ``aMb`` (4, 4)."""
    R, p = M[:3, :3], M[:3, 3]
    out = np.eye(4)
    out[:3, :3] = R.T
    out[:3, 3] = -R.T @ p
    return out


def rpy_matrix(rpy) -> np.ndarray:
    """``Rz(yaw) Ry(pitch) Rx(roll)`` (3, 3) for ``rpy = (roll, pitch, yaw)`` [rad], as URDF reads it."""
    r, p, y = check_array("rpy", rpy, (3,))
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def pose_from_xyz_rpy(xyz, rpy) -> np.ndarray:
    """The 4x4 pose of a URDF-style origin: translation ``xyz`` [m], rotation ``rpy`` [rad]."""
    M = np.eye(4)
    M[:3, :3] = rpy_matrix(rpy)
    M[:3, 3] = check_array("xyz", xyz, (3,))
    return M
