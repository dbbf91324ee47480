"""The payload's mass, centre of mass and inertia from the link side of a log, with K identified.

Once K is known, the deflection measures the joint torque, ``tau_e = K (theta - q)``. The arms' own
dynamics (their links, from the robot's model) take ``RNEA(q, q', q'')`` of it; the rest is what the
hands apply, ``J^T F`` (``J`` the two hands' stacked Jacobians, 12 x nv). Its least-squares ``F``
summed at the object's origin is the object's Newton-Euler wrench (eq. 48), linear in the object's
ten inertial parameters ``pi = (m, m c, I_origin)``:

    G F = Y(v_o, a_o - g) pi        (Pinocchio's body regressor, object axes)

with the object's motion from hand a's (the rigid grasp). One least-squares fit over every sample.
The link parameters are the model's: an error in them goes into the payload's.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from daejnea.core.errors import ParameterError
from daejnea.identification.log import RobotLog
from daejnea.identification.motor import DerivativeFilter, resample_uniform, segments
from daejnea.system import ClosedChainSystem

__all__ = ["PayloadFit", "fit_payload"]


@dataclass(frozen=True)
class PayloadFit:
    """The payload's ``mass`` [kg], ``com`` (3,) [m] (object frame), ``inertia`` (3, 3) [kg m^2] about the
    com, their standard errors (``mass_se``, ``com_se``), ``excited``: mass, com and inertia each, and the
    regression's ``condition`` and ``samples``."""

    mass: float
    com: np.ndarray
    inertia: np.ndarray
    mass_se: float
    com_se: np.ndarray
    excited: dict
    condition: float
    samples: int


def fit_payload(log: RobotLog, system: ClosedChainSystem, stiffness, flt: DerivativeFilter | None = None, *,
                stride: int = 5, damping=None) -> PayloadFit:
    """The payload held by ``system`` (a :class:`~daejnea.system.ClosedChainSystem`, whose link model is
    trusted) from ``log`` with the joint stiffness ``stiffness`` (nv,) [N m/rad] and the spring damping
    ``damping`` (nv,) [N m s/rad] (None: 0): ``tau_e = K (theta - q) + D (theta' - q')`` (every ``stride``-th
    sample fitted)."""
    if not isinstance(system, ClosedChainSystem):
        raise ParameterError(f"system: expected a ClosedChainSystem (DualArm.closed_chain()), got "
                             f"{type(system).__name__}")
    flt = DerivativeFilter() if flt is None else flt
    model, data = system.model, system.data
    K = np.asarray(stiffness, float)
    rows_A, rows_y = [], []
    for seg in segments(log.t, flt.gap):
        step, (q, th) = resample_uniform(log, seg, (log.q, log.theta))
        edge = flt.edge(step)
        if q.shape[0] < 4 * edge:
            continue
        qf = flt.smooth(q, step)
        dq, ddq = flt.derivatives(qf, step)
        thf = flt.smooth(th, step)
        tau_e = K * (thf - qf)
        if damping is not None:
            tau_e += np.asarray(damping, float) * (flt.derivatives(thf, step)[0] - dq)
        for k in range(edge, q.shape[0] - edge, stride):
            tau_arms = pin.rnea(model, data, qf[k], dq[k], ddq[k])
            J = system.hand_jacobians(qf[k])
            hands = [data.oMf[f].translation.copy() for f in system.frame_ids]  # at qf[k]
            # the arms feel -F at their hands: M q'' + h = tau_e - J^T F
            F = np.linalg.lstsq(J.T, tau_e[k] - tau_arms, rcond=None)[0]
            oMo, v, a = system.object_motion(qf[k], dq[k], ddq[k])
            # the total wrench on the object, at its origin, in object axes
            w_obj = np.zeros(6)
            for i, p_hand in enumerate(hands):
                fk, mk = F[6 * i:6 * i + 3], F[6 * i + 3:6 * i + 6]
                r = p_hand - oMo.translation
                w_obj[:3] += oMo.rotation.T @ fk
                w_obj[3:] += oMo.rotation.T @ (mk + np.cross(r, fk))
            g = pin.Motion(oMo.rotation.T @ model.gravity.linear, np.zeros(3))
            rows_A.append(pin.bodyRegressor(v, a - g))
            rows_y.append(w_obj)
    A, y = np.concatenate(rows_A), np.concatenate(rows_y)
    norms = np.linalg.norm(A, axis=0)
    norms[norms == 0] = 1.0
    p_s, *_ = np.linalg.lstsq(A / norms, y, rcond=None)
    r = y - (A / norms) @ p_s
    # the filter correlates the residuals over 1 / (2 cutoff) (rows stride samples apart)
    correlated = max(1.0, 0.5 / (flt.cutoff * float(np.median(np.diff(log.t)))) / stride)
    sigma2 = float(r @ r) / max(1, A.shape[0] - A.shape[1]) * correlated
    cov = sigma2 * np.linalg.pinv((A / norms).T @ (A / norms)) / np.outer(norms, norms)
    pi = p_s / norms
    se = np.sqrt(np.maximum(np.diag(cov), 0.0))
    s = np.linalg.svd(A / norms, compute_uv=False)
    inertia = pin.Inertia.FromDynamicParameters(pi) if pi[0] > 0 else None
    m = float(pi[0])
    com = pi[1:4] / m if m > 0 else np.zeros(3)
    com_se = se[1:4] / abs(m) if m else np.full(3, np.inf)
    excited = {"mass": bool(m > 0 and se[0] <= 0.02 * m),
               "com": bool(m > 0 and np.all(com_se <= 0.005)),
               "inertia": bool(inertia is not None and np.all(np.linalg.eigvalsh(inertia.inertia) > 0)
                               and np.all(se[4:] <= 0.1 * np.abs(pi[4:]).max()))}
    I_com = np.array(inertia.inertia) if inertia is not None else np.full((3, 3), np.nan)
    return PayloadFit(m, com, I_com, float(se[0]), com_se, excited, float(s[0] / s[-1]) if s[-1] else np.inf,
                      A.shape[0] // 6)
