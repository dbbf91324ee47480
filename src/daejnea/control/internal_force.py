"""The internal wrench as a robot measures it: from the joint deflections ``K (theta - q)``.

The two hands' wrenches ON the object ``F = [F_a; F_b]`` (12, base axes, each at its hand's origin) split
into what moves the object, ``G F`` (the grasp matrix, eq. 48), and the internal wrench, the part in
``null(G)`` (eq. 49's ``F_I``: the squeeze and the other wrenches the hands exert against each other). The
controllers that regulate it (:mod:`~daejnea.control.robust`, :mod:`~daejnea.control.passivity`) measure
it the way a robot with encoders on both sides of each spring can: from the elastic torques
``tau_e = K (theta - q)`` through the hands' Jacobians and the controller's own model of the closed chain.

Linearized about a configuration ``q`` of the closed chain at rest (the object carried by hand a, hand b's
wrench ``F_b`` the closure's multiplier), a change ``d tau_e`` of the elastic torques gives

* hand b's wrench ``d F_b = W d tau_e``, ``W = (J_c M_o^-1 J_c^T)^-1 J_c M_o^-1`` (the closure's
  multiplier of ``M_o q'' + n_o = tau_e - J_c^T F_b``, ``M_o`` the arms' inertia carrying the object);
* the object's acceleration ``d a_o = J_o M_o^-1 (I - J_c^T W) d tau_e`` and with it the total wrench
  of the hands on the object ``d w = Y_o d a_o`` (eq. 48, ``Y_o`` its spatial inertia, base axes);
* hand a's wrench from the object's balance, ``d F_a = T_a^-1 (d w - T_b d F_b)`` (``T_k`` moves a
  wrench from hand k's origin to the object's);

and the internal wrench ``U^T d F`` in an orthonormal basis ``U`` (12, 6) of ``null(G)``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pinocchio as pin

from daejnea.core.errors import SingularConfiguration

__all__ = ["InternalForceMap", "internal_force_map"]


class InternalForceMap(NamedTuple):
    """``C`` (6, nv): the internal wrench (coordinates in ``U``) of a change of the elastic torques [N, N m
    per N m]; ``U`` (12, 6): an orthonormal basis of the internal wrenches ``null(G)`` (base axes, at the
    hands' origins); ``JtU`` (nv, 6): ``J^T U``, the elastic torques that make the hands exert the internal
    wrench ``U f`` at rest (``C JtU = I``)."""

    C: np.ndarray
    U: np.ndarray
    JtU: np.ndarray


def _transport(p_from, p_to) -> np.ndarray:
    """(6, 6): a wrench ``[f; n]`` about ``p_from`` expressed about ``p_to`` (base axes)."""
    T = np.eye(6)
    T[3:, :3] = pin.skew(np.asarray(p_from) - np.asarray(p_to))
    return T


def internal_force_map(system, q) -> InternalForceMap:
    """The internal-force map of the closed chain ``system`` (a :class:`~daejnea.system.ClosedChainSystem`)
    linearized at rest at ``q`` (nv,) (see the module doc)."""
    from scipy.linalg import null_space

    q = np.asarray(q, float)
    Mo = system.carried_inertia(q)
    Jc = system.closure_jacobian(q)
    J = system.hand_jacobians(q)  # leaves the frame placements at q
    oMa = system.data.oMf[system.frame_ids[0]]
    oMb = system.data.oMf[system.frame_ids[1]]
    oMc = system.object_pose(q)
    p_o, R = oMc[:3, 3], oMc[:3, :3]
    Ta, Tb = _transport(oMa.translation, p_o), _transport(oMb.translation, p_o)
    G = np.hstack([Ta, Tb])  # eq. (48): the hands' wrenches about the object's origin
    U = null_space(G)
    if U.shape[1] != 6:
        raise SingularConfiguration(f"{system.name}: the grasp matrix has rank {12 - U.shape[1]}, not 6")
    Minv_Jct = np.linalg.solve(Mo, Jc.T)
    try:
        W = np.linalg.solve(Jc @ Minv_Jct, Minv_Jct.T)  # (J_c M_o^-1 J_c^T)^-1 J_c M_o^-1
    except np.linalg.LinAlgError:
        raise SingularConfiguration(f"{system.name}: the closure Jacobian has lost rank at q = {q}") from None
    nv = q.size
    ddq = np.linalg.solve(Mo, np.eye(nv) - Jc.T @ W)  # d q'' per d tau_e
    Jo = _transport(p_o, oMa.translation).T @ J[:6]  # the object origin's velocity [v_o; omega]
    Rb = np.kron(np.eye(2), R)
    Yo = Rb @ system.payload.matrix() @ Rb.T  # spatial inertia about the object's origin, base axes
    dw = Yo @ Jo @ ddq
    dFb = W
    dFa = np.linalg.solve(Ta, dw - Tb @ dFb)
    C = U.T @ np.vstack([dFa, dFb])
    return InternalForceMap(C, U, J.T @ U)


def internal_bases(grasp, object_poses, U0) -> np.ndarray:
    """Bases (T, 12, 6) of the internal wrenches ``null(G)`` along the object poses ``object_poses`` (T, 4, 4)
    held by ``grasp`` (a :class:`~daejnea.system.Grasp`), each the orthonormal basis nearest to ``U0`` (12, 6)
    (the orthogonal polar factor of ``U0`` projected onto ``null(G_t)``): coordinates that move continuously
    with the object, equal to ``U0``'s where the grasp matrix is the one ``U0`` spans the null space of."""
    poses = np.asarray(object_poses, float)
    r = np.einsum("tij,kj->tki", poses[:, :3, :3], grasp.lever_arms_in_object)  # hand k -> object origin
    T = poses.shape[0]
    G = np.zeros((T, 6, 12))
    for k in range(2):  # eq. (48): each hand's wrench about the object's origin
        G[:, :3, 6 * k:6 * k + 3] = np.eye(3)
        G[:, 3:, 6 * k + 3:6 * k + 6] = np.eye(3)
        x, y, z = (-r[:, k, i] for i in range(3))  # skew(p_k - p_o)
        S = np.zeros((T, 3, 3))
        S[:, 0, 1], S[:, 0, 2], S[:, 1, 0], S[:, 1, 2], S[:, 2, 0], S[:, 2, 1] = -z, y, z, -x, -y, x
        G[:, 3:, 6 * k:6 * k + 3] = S
    # the projection onto null(G): I - G^T (G G^T)^-1 G
    P = np.eye(12) - np.einsum("tji,tjk->tik", G, np.linalg.solve(G @ G.transpose(0, 2, 1), G))
    A = P @ np.asarray(U0, float)
    u, _, vt = np.linalg.svd(A, full_matrices=False)
    return u @ vt
