"""Small rigid-body geometry helpers: skew matrices, homogeneous poses, URDF origins, rotations (their
time derivatives, their quaternions).

Poses are 4x4 homogeneous matrices ``aMb`` (the pose of frame b in frame a, Pinocchio's naming);
a URDF origin ``xyz`` [m], ``rpy`` [rad] is ``R = Rz(yaw) Ry(pitch) Rx(roll)`` (fixed axes x, y, z).
"""

from __future__ import annotations

import numpy as np

from daejnea.core.checks import check_array
from daejnea.core.errors import ParameterError

__all__ = ["as_homogeneous", "inverse_pose", "pose_from_xyz_rpy", "rotation_derivatives", "rotation_quaternions",
           "rpy_matrix", "skew"]


def skew(v) -> np.ndarray:
    """S(v): the 3x3 skew-symmetric matrix with S(v) x = v x x."""
    x, y, z = v
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def as_homogeneous(name: str, pose, *, tol: float = 1e-9) -> np.ndarray:
    """Return ``pose`` (4x4 array or ``pinocchio.SE3``) as a validated 4x4 homogeneous matrix.

    Raises :class:`~daejnea.core.errors.ShapeError` on a wrong shape or non-finite entry and
    :class:`~daejnea.core.errors.ParameterError` if the rotation block is not orthonormal with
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


def rotation_quaternions(R, *, scalar_first: bool = True, continuous: bool = False) -> np.ndarray:
    """Unit quaternions of rotation matrices: ``R`` (3, 3) -> (4,), or (n, 3, 3) -> (n, 4).

    Order ``(w, x, y, z)`` with ``scalar_first`` (MuJoCo's), else ``(x, y, z, w)`` (Eigen's
    ``coeffs()``, three.js's). The conversion is Pinocchio's (Eigen's ``Quaternion(R)``, Shepperd's
    method), with its sign: ``w > 0`` when ``trace(R) > 0``, else the largest of ``x, y, z`` is
    positive. ``continuous``: along the n matrices, ``q_k`` is replaced by ``-q_k`` wherever it
    would point away from the (replaced) ``q_(k-1)``, so the quaternions of a smooth motion vary
    smoothly. (scipy's ``Rotation.from_matrix`` is vectorised but costs ``scipy.spatial``'s import,
    0.3 to 0.7 s, where the caller has not paid it; Pinocchio's takes 5 us a matrix.)
    """
    import pinocchio as pin

    R = check_array("R", R, (3, 3) if np.ndim(R) == 2 else (None, 3, 3))
    if R.ndim == 2:
        q = pin.Quaternion(R).coeffs().copy()  # (x, y, z, w)
    else:
        q = np.array([pin.Quaternion(Rk).coeffs() for Rk in R]).reshape(-1, 4)
        if continuous and q.shape[0] > 1:
            turned = np.einsum("ti,ti->t", q[1:], q[:-1]) < 0.0
            q[1:] *= np.where(np.cumsum(turned) % 2 == 1, -1.0, 1.0)[:, None]
    return np.roll(q, 1, axis=-1) if scalar_first else q


def rotation_derivatives(R, omegas) -> np.ndarray:
    """Derivatives of a rotation matrix moved by the angular velocity ``omega`` (base axes).

    ``R`` (3, 3) is R(t), ``omegas`` (K, 3) the stack omega..omega^(K-1). With
    ``R' = S(omega) R`` the Leibniz rule gives

        R^(n+1) = sum_j C(n, j) S(omega^(j)) R^(n-j),

    returned as ``Rs`` (K+1, 3, 3), ``Rs[n] = R^(n)``. A vector fixed in the
    body, ``v(t) = R(t) v_b``, has ``v^(n) = Rs[n] @ v_b``.
    """
    return _rotation_derivatives(check_array("R", R, (3, 3)), check_array("omegas", omegas, (None, 3)))


def _rotation_derivatives(R: np.ndarray, omegas: np.ndarray) -> np.ndarray:
    """:func:`rotation_derivatives` without input validation (hot path, compiled: payload.hpp)."""
    from daejnea import _kernels as kn

    Rs = np.empty((omegas.shape[0] + 1, 3, 3))
    kn.rotation_series(np.ascontiguousarray(R, dtype=float), np.ascontiguousarray(omegas, dtype=float), Rs)
    return Rs
