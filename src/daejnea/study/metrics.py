"""The metrics of a plan and of a closed-loop run, and when a run is lost.

* :func:`internal_forces`: the squeeze at each sample, the one definition of the plan summary, the
  runs' metrics and the sweeps;
* :func:`plan_summary`: a plan's peak torques, peak internal force and worst closure residual;
* :func:`tracking_metrics`: how well a run tracked its plan (object pose and velocity, joints,
  torques, internal force);
* :func:`grasp_slip`, :func:`grasp_metrics`: the slip of the hands on the object and whether it was
  dropped (every run; a grasp held by friction on the MuJoCo contact plant can slip);
* :func:`lost_reason` and :func:`is_lost`: the one definition of a lost run (the ``simulate`` table,
  every sweep summary, the studies' scripts);
* :func:`command_rate` and :func:`run_limit_violations`: the joint limits a run crossed, its motor torque
  rate the change of the held command from one control period to the next.
"""

from __future__ import annotations

import numpy as np

__all__ = ["LOST_ERROR_M", "LOST_SATURATED", "command_rate", "frame_positions", "grasp_metrics", "grasp_slip",
           "internal_forces", "is_lost", "lost_reason", "plan_summary", "push_metrics", "run_limit_violations",
           "tracking_metrics"]


def internal_forces(object_pose, F, grasp) -> np.ndarray:
    """The internal force [N] at each sample: the squeeze ``s = (f_a - f_b) . u / 2`` (> 0 presses the
    hands together), with ``u`` the unit vector from hand a's grasp point to hand b's (eq. (49)'s ``s``
    for the Moore-Penrose distribution).

    object_pose: (T, 4, 4); F: (T, 12) hand wrenches ON the object (base axes, at the hands). This is
    the one definition of "internal force" of the plan summary, the runs' metrics and the sweeps.
    """
    r = np.einsum("tij,kj->tki", object_pose[:, :3, :3], grasp.lever_arms_in_object)
    u = r[:, 0] - r[:, 1]
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    return 0.5 * np.einsum("ti,ti->t", F[:, :3] - F[:, 6:9], u)


def plan_summary(plan, grasp) -> dict:
    """Peak motor torque per joint [N m], peak internal force [N] (:func:`internal_forces`), worst
    closure residual [m, rad]."""
    peak_tau = np.max(np.abs(plan.tau), axis=0)
    out = {
        "samples": plan.n_samples,
        "duration": float(plan.t[-1] - plan.t[0]),
        "peak_motor_torque": {str(n): float(v) for n, v in zip(plan.joint_names, peak_tau, strict=True)},
        "peak_internal_force": float(np.max(np.abs(internal_forces(plan.object_pose, plan.F[:, 0], grasp)))),
        "worst_closure_residual": (float(np.max(plan.closure_residual))
                                   if plan.closure_residual is not None else float("nan")),
    }
    if plan.cone_margin is not None:  # a grasp held by friction: the least cone margin, when and where
        i, k = np.unravel_index(int(np.argmin(plan.cone_margin)), plan.cone_margin.shape)
        out.update({"cone_margin_min_N": float(plan.cone_margin[i, k]), "cone_margin_min_time_s": float(plan.t[i]),
                    "cone_margin_min_hand": "ab"[k]})
    return out


#: The axis (0, 1, 2) of each axis-aligned 1-DoF joint kind of Pinocchio; the unaligned kinds carry their own.
_REVOLUTE_AXES = {"JointModelRX": 0, "JointModelRY": 1, "JointModelRZ": 2}
_PRISMATIC_AXES = {"JointModelPX": 0, "JointModelPY": 1, "JointModelPZ": 2}


def _times(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """``A_t B`` at every sample: A (T, 3, 3) or (T, 3), B (3, 3) or (3,), one matrix product of the rows."""
    return (A.reshape(-1, 3) @ B).reshape(A.shape[:-1] + B.shape[1:])


def _rotated(A: np.ndarray, axis: int | np.ndarray, c: np.ndarray, s: np.ndarray) -> np.ndarray:
    """``A_t R(axis, q_t)`` (T, 3, 3), with ``c, s = cos q, sin q`` (T,): about a base axis (0, 1, 2) by its
    two columns that turn, else by Rodrigues' ``R = c I + s [a]x + (1 - c) a a^T``."""
    if isinstance(axis, int):
        i, k = (axis + 1) % 3, (axis + 2) % 3  # R e_i = c e_i + s e_k, R e_k = -s e_i + c e_k
        out = np.empty_like(A)
        out[:, :, axis] = A[:, :, axis]
        out[:, :, i] = c[:, None] * A[:, :, i] + s[:, None] * A[:, :, k]
        out[:, :, k] = c[:, None] * A[:, :, k] - s[:, None] * A[:, :, i]
        return out
    a = axis
    ax = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    Aa = _times(A, a)
    return (c[:, None, None] * A + s[:, None, None] * _times(A, ax)
            + (1.0 - c)[:, None, None] * Aa[:, :, None] * a[None, None, :])


def frame_positions(model, frame_ids, q) -> np.ndarray | None:
    """The origins of frames ``frame_ids`` in the base frame at every sample of ``q`` (T, nq), (T, n, 3) [m]:
    the forward kinematics of the frames' supporting joints, each joint once for all samples
    (``oMi = oMparent jMi(q_i)``, ``oMf = oMi iMf``; Pinocchio's ``framesForwardKinematics`` at each sample,
    to round-off). None if a supporting joint is not a 1-DoF revolute or prismatic joint (its axis aligned
    with its frame's or not)."""
    q = np.asarray(q, float)
    T = q.shape[0]
    joints: set[int] = set()
    for fid in frame_ids:
        joints.update(int(j) for j in model.supports[model.frames[fid].parentJoint])
    oR: dict[int, np.ndarray] = {0: np.broadcast_to(np.eye(3), (T, 3, 3))}
    op: dict[int, np.ndarray] = {0: np.zeros((T, 3))}
    for j in sorted(joints - {0}):  # a parent's index is below its children's
        jm = model.joints[j]
        kind = jm.shortname()
        axis: int | np.ndarray
        if jm.nq != 1 or jm.nv != 1:
            return None
        if kind in _REVOLUTE_AXES or kind in _PRISMATIC_AXES:
            axis = _REVOLUTE_AXES.get(kind, _PRISMATIC_AXES.get(kind, 0))
        elif kind in ("JointModelRevoluteUnaligned", "JointModelPrismaticUnaligned"):
            axis = np.array(jm.extract().axis, float)
        else:
            return None
        M = model.jointPlacements[j]
        parent = model.parents[j]
        R0 = _times(np.ascontiguousarray(oR[parent]), M.rotation)  # the joint's frame at q_j = 0
        op[j] = op[parent] + _times(np.ascontiguousarray(oR[parent]), M.translation)
        qj = q[:, model.idx_qs[j]]
        if kind.startswith("JointModelR"):
            oR[j] = _rotated(R0, axis, np.cos(qj), np.sin(qj))
        else:
            oR[j] = R0
            op[j] = op[j] + (R0[:, :, axis] if isinstance(axis, int) else _times(R0, axis)) * qj[:, None]
    out = np.empty((T, len(frame_ids), 3))
    for k, fid in enumerate(frame_ids):
        fr = model.frames[fid]
        j = int(fr.parentJoint)
        out[:, k] = op[j] + _times(np.ascontiguousarray(oR[j]), fr.placement.translation)
    return out


def grasp_slip(system, q, object_pose) -> np.ndarray:
    """Each hand's displacement on the object since the grasp (T, 2, 3) [m]: its origin in the object frame
    minus where the grasp puts it, in its contact frame ``[t1, t2, n]``
    (:func:`~daejnea.dynamics.friction_grasp.contact_frames`): the first two components are the slip, the
    third the hand's motion along the normal (into the object > 0).

    ``system``: the :class:`~daejnea.system.ClosedChainSystem` (its grasp and hand frames); ``q`` (T, nv);
    ``object_pose`` (T, 4, 4). With a weld this is the closure's error. The hands' positions come from
    :func:`frame_positions` (every sample at once), or from Pinocchio per sample for other joint kinds."""
    from daejnea.dynamics.friction_grasp import contact_frames

    frames = np.array(contact_frames(*system.grasp.placements))  # (2, 3, 3), columns [t1, t2, n]
    p0 = -system.grasp.lever_arms_in_object  # the hand origins on the object, object frame (2, 3)
    object_pose = np.asarray(object_pose, float)
    hands = frame_positions(system.model, system.frame_ids, q)
    if hands is None:
        hands = _frame_positions_per_sample(system.model, system.frame_ids, q)
    # p = R_o^T (p_hand - p_o), in the object frame; then in the hand's contact frame
    d = hands - object_pose[:, None, :3, 3]
    R = object_pose[:, :3, :3]
    p = R[:, None, 0, :] * d[:, :, 0, None] + R[:, None, 1, :] * d[:, :, 1, None] + R[:, None, 2, :] * d[:, :, 2, None]
    out = np.empty_like(p)
    for k in range(2):
        out[:, k] = (p[:, k] - p0[k]) @ frames[k]
    return out


def _frame_positions_per_sample(model, frame_ids, q) -> np.ndarray:
    """:func:`frame_positions` by Pinocchio's ``framesForwardKinematics`` at each sample (any joint kind)."""
    import pinocchio as pin

    data = model.createData()
    out = np.empty((len(q), len(frame_ids), 3))
    for i, qi in enumerate(q):
        pin.framesForwardKinematics(model, data, qi)
        for k, fid in enumerate(frame_ids):
            out[i, k] = data.oMf[fid].translation
    return out


def grasp_metrics(system, q, object_pose) -> dict:
    """``grasp_slip_max_m``: the largest slip of a hand on the object over the run (:func:`grasp_slip`,
    tangential) [m]; ``grasp_dropped``: whether a hand slid off the object or moved away from it (further
    than :data:`~daejnea.sim.twins.mujoco_twin.FACE_OVERHANG_M`)."""
    from daejnea.sim.twins.mujoco_twin import FACE_OVERHANG_M

    d = grasp_slip(system, q, object_pose)
    slip = float(np.linalg.norm(d[:, :, :2], axis=2).max())
    away = float(-d[:, :, 2].min())
    return {"grasp_slip_max_m": slip, "grasp_dropped": bool(max(slip, away) > FACE_OVERHANG_M)}


#: The push's recovery: the object's deviation back within this fraction of its peak deflection.
PUSH_RECOVERED = 0.1


def push_metrics(t, object_pose, plan, push) -> dict:
    """The object's response to a :class:`~daejnea.sim.loop.Push`: its deflection, the change of its
    position error since the push began (the error at ``push.t`` subtracted), at its peak over the push
    (``push_deflection_max_m``) and at the push's end (``push_deflection_end_m``) [m], and the recovery
    time [s] after the push until the deflection stays within :data:`PUSH_RECOVERED` of the peak
    (``push_recovery_s``; None if it does not within the run)."""
    n = t.size
    ep = object_pose[:, :3, 3] - plan.object_pose[:n, :3, 3]
    k0 = int(np.searchsorted(t, push.t - 1e-9))
    k1 = int(np.searchsorted(t, push.t + push.duration - 1e-9))
    if k0 >= n:
        return {"push_deflection_max_m": None, "push_deflection_end_m": None, "push_recovery_s": None}
    d = np.linalg.norm(ep - ep[k0], axis=1)
    peak = float(d[k0:min(k1, n - 1) + 1].max())
    end = float(d[min(k1, n - 1)])
    recovery = None
    if k1 < n:
        out = np.nonzero(d[k1:] > PUSH_RECOVERED * peak)[0]
        if out.size == 0:
            recovery = 0.0
        elif k1 + out[-1] + 1 < n:
            recovery = float(t[k1 + out[-1] + 1] - t[k1])
    return {"push_deflection_max_m": peak, "push_deflection_end_m": end, "push_recovery_s": recovery}


def tracking_metrics(run_q, run_pose, run_V, run_tau, run_F, plan, n, grasp) -> dict:
    """Tracking metrics over the first ``n`` samples (all of them unless the loop diverged)."""
    ep = run_pose[:, :3, 3] - plan.object_pose[:n, :3, 3]
    ev = run_V - plan.object_V[:n, 0]
    # |log3(R_d^T R)| = atan2(sin, cos) of the rotation between them (accurate at small angles)
    E = np.einsum("tji,tjk->tik", plan.object_pose[:n, :3, :3], run_pose[:, :3, :3])
    sin = 0.5 * np.linalg.norm(np.stack([E[:, 2, 1] - E[:, 1, 2], E[:, 0, 2] - E[:, 2, 0],
                                         E[:, 1, 0] - E[:, 0, 1]], axis=1), axis=1)
    eo = np.arctan2(sin, 0.5 * (np.trace(E, axis1=1, axis2=2) - 1.0))
    sq = internal_forces(run_pose, run_F, grasp)
    planned_sq = internal_forces(plan.object_pose[:n], plan.F[:n, 0], grasp)
    planned = planned_sq[0]
    return {
        "object_position_error_max_m": float(np.linalg.norm(ep, axis=1).max()),
        "object_position_error_rms_m": float(np.sqrt(np.mean(np.sum(ep**2, axis=1)))),
        "object_velocity_error_max_m_s": float(np.linalg.norm(ev[:, :3], axis=1).max()),
        "object_orientation_error_max_rad": float(eo.max()),
        "joint_error_max_rad": float(np.abs(run_q - plan.q[:n, 0]).max()),
        "motor_torque_peak_Nm": float(np.abs(run_tau).max()),
        "internal_force_peak_N": float(np.abs(sq).max()),
        # the plant starts holding the plan's F(0) (see run_experiment): what it misses of its squeeze
        "internal_force_error_initial_N": float(abs(sq[0] - planned)),
        # the squeeze against the plan's, over the run and over its second half
        "internal_force_error_max_N": float(np.abs(sq - planned_sq).max()),
        "internal_force_error_late_max_N": float(np.abs(sq - planned_sq)[n // 2:].max()),
        "object_position_error_final_m": float(np.linalg.norm(ep[-1])),
        # the second half of the run: after the transient of starting at rest
        "object_position_error_late_max_m": float(np.linalg.norm(ep[n // 2:], axis=1).max()),
    }


#: A run is lost when its loop diverged, when its object position error over the second half of the run
#: exceeds this [m], or when more than :data:`LOST_SATURATED` of its torque samples are at the limit.
LOST_ERROR_M = 0.05
#: The fraction of a run's torque samples at the limit above which it is lost (see :data:`LOST_ERROR_M`).
LOST_SATURATED = 0.05


def lost_reason(metrics: dict) -> str | None:
    """Why the run of these metrics (a run's, or a sweep's row) is lost, or None if it is not: its run
    failed (a row's ``error``), its loop diverged, its object position error over the second half of the
    run exceeds :data:`LOST_ERROR_M`, more than :data:`LOST_SATURATED` of its torque samples are at the
    limit, or it dropped the object (``grasp_dropped``, a grasp held by friction). Missing or non-numeric
    metrics count as lost."""
    if metrics.get("error"):
        return "failed"
    diverged = metrics.get("diverged_at_s")
    if diverged not in (None, "", "None"):
        try:
            return f"diverged at {float(diverged):.3g} s"
        except (TypeError, ValueError):
            return "diverged"
    try:
        late = float(metrics["object_position_error_late_max_m"])
        saturated = float(metrics.get("saturated_fraction") or 0.0)
    except (KeyError, TypeError, ValueError):
        return "no metrics"
    if not late <= LOST_ERROR_M:
        return f"late error {late:.2g} m > {LOST_ERROR_M:g} m"
    if saturated > LOST_SATURATED:
        return f"{saturated:.0%} of torques at the limit > {LOST_SATURATED:.0%}"
    if metrics.get("grasp_dropped") in (True, 1, "True"):
        return "dropped the object"
    return None


def is_lost(metrics: dict) -> bool:
    """Whether the run of these metrics is lost (see :func:`lost_reason`, the one definition)."""
    return lost_reason(metrics) is not None


def command_rate(t, tau, held=None) -> np.ndarray:
    """The motor torque rate (T, nv) [N m/s] of a run's commands ``tau`` (T, nv), each held over its control
    period from ``t`` (T,) [s]: the change from the previous command, ``(tau_k - tau_{k-1}) / (t_k - t_{k-1})``,
    the slew the drive has to deliver at ``t_k``. The first command's is its change from ``held`` (nv,)
    [N m], the torque the drive holds the robot with before ``t_0`` (the plant's initial holding torque;
    None: the first command's rate is taken as the second's).

    A plan's torque is smooth and its rate is its derivative (central differences,
    :func:`daejnea.planning.time_scaling.torque_rate`); a run's command is a sequence of steps, and a central
    difference would halve a single step (it spreads the step over two periods), which the drive has to
    make in one."""
    t, tau = np.asarray(t, float), np.asarray(tau, float)
    rate = np.zeros_like(tau)
    if t.size > 1:
        rate[1:] = np.diff(tau, axis=0) / np.diff(t)[:, None]
        step = t[1] - t[0]
        rate[0] = rate[1] if held is None else (tau[0] - np.asarray(held, float)) / step
    return rate


def run_limit_violations(limits, t, q, dq, tau, held=None) -> list:
    """The joint limits a run crossed (:meth:`~daejnea.robots.JointLimits.check`): link positions ``q`` and
    velocities ``dq`` (T, nv), motor torques ``tau`` (T, nv) and their rate (:func:`command_rate`, from the
    holding torque ``held`` (nv,) [N m] at the first command)."""
    return limits.check(t, q, dq, tau, command_rate(t, tau, held))
