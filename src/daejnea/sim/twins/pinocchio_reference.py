"""The Pinocchio reference engine of a closed-chain plant, :class:`PinocchioConstraintReference`: the object
as a free-floating body (a free-flyer joint) held by two 6-D rigid constraints,
one per hand, solved by Pinocchio's own constrained dynamics (``pinocchio.constraintDynamics``), integrated by
RK4 on the configuration manifold. This shares the rigid-body algorithms with the plant but not its
formulation: the plant attaches the object to hand a and closes one loop with its own KKT system and its own
multiplier-to-wrench recovery.

It runs through the plant's control loop, :func:`daejnea.sim.loop.zero_order_hold`.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np
import pinocchio as pin

from daejnea.core.checks import check_array
from daejnea.core.errors import ParameterError
from daejnea.sim.loop import rk4_step, zero_order_hold
from daejnea.sim.plant import ElasticPlant
from daejnea.sim.twins import EngineRun

__all__ = ["PinocchioConstraintReference"]


class PinocchioConstraintReference:
    """Independent closed-chain engine: a free-floating object held by two 6-D constraints.

    The model is the plant's link model plus a free-flyer joint carrying the
    payload; constraint k makes the object's grasp frame of hand k (``obj_M_k =
    k_M_obj^-1``) coincide with the hand frame. ``pinocchio.constraintDynamics``
    (exact Cholesky of the KKT matrix, ``mu = 0``) gives the accelerations and the
    constraint wrenches, with Pinocchio's Baumgarte corrector (same ``omega`` as
    the plant). A separate RK4 integrates ``(q, v)`` on the configuration manifold
    (``pinocchio.integrate``; the free flyer is a Lie group) plus the rotors.
    ``F`` is read from the constraint wrenches. Rigid plants: ``B`` as the arm
    joints' armature, the torque applied to the links directly.
    """

    def __init__(self, plant: ElasticPlant):
        if not plant.closed:
            raise ParameterError("PinocchioConstraintReference needs a closed-chain plant")
        self.plant = plant
        base = plant.base_model
        m = base.copy()
        if plant.rigid:
            m.armature = plant.B.copy()
        jo = m.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "object_freeflyer")
        system = plant.system
        assert system is not None  # closed
        m.appendBodyToJoint(jo, system.payload, pin.SE3.Identity())
        self.model = m
        self.data = m.createData()
        self.jo = jo
        self._vo = m.joints[jo].idx_v  # the free flyer's 6 velocities
        self._qo = m.joints[jo].idx_q
        self._nvr = base.nv  # arm joints come first (same indices as in the plant)
        self.constraints = pin.StdVec_RigidConstraintModel()
        for name, k_M_obj in zip(system.frames, map(pin.SE3, system.grasp.placements), strict=True):
            f = m.frames[m.getFrameId(name)]
            cm = pin.RigidConstraintModel(pin.ContactType.CONTACT_6D, m, jo, k_M_obj.inverse(), f.parentJoint,
                                          f.placement, pin.ReferenceFrame.LOCAL)
            w = plant.baumgarte_omega
            cm.setBaumgarteCorrectorParameters(pin.BaumgarteCorrectorParameters(w * w, 2.0 * w))
            self.constraints.append(cm)
        self.cdatas = pin.StdVec_RigidConstraintData()
        for cm in self.constraints:
            self.cdatas.append(cm.createData())
        pin.initConstraintDynamics(m, self.data, self.constraints, self.cdatas)
        self.prox = pin.ProximalSettings(1e-14, 0.0, 1)

    def full_state(self, q, dq):
        """The reference's ``(q, v)`` (object pose and body velocity appended) from the plant's."""
        p = self.plant
        oMo = pin.SE3(p.object_pose(q))
        pin.forwardKinematics(p.model, p.data, q, dq)
        vo = pin.getFrameVelocity(p.model, p.data, p.model.getFrameId("object"), pin.ReferenceFrame.LOCAL)
        qf = np.empty(self.model.nq)
        vf = np.empty(self.model.nv)
        qf[:self._nvr], vf[:self._nvr] = q, dq
        qf[self._qo:self._qo + 7] = pin.SE3ToXYZQUAT(oMo)
        vf[self._vo:self._vo + 6] = vo.vector
        return qf, vf

    def accelerations(self, q, v, tau_link) -> np.ndarray:
        """The reference's accelerations (its ``model.nv``: the arm joints', then the object's body
        acceleration) at its state ``(q, v)`` (:meth:`full_state`) under ``tau_link`` (nv,) on the arm
        joints, by ``pinocchio.constraintDynamics``."""
        tau_e = tau_link
        tau = np.zeros(self.model.nv)
        tau[:self._nvr] = tau_e
        return pin.constraintDynamics(self.model, self.data, q, v, tau, self.constraints, self.cdatas,
                                      self.prox)

    def wrenches(self, q, v, tau_link) -> np.ndarray:
        """``[F_a; F_b]`` (12,): each hand's wrench ON the object, base axes, at the hand's origin.

        ``(q, v)`` the reference's state (:meth:`full_state`); ``tau_link`` (nv,) the
        torque on the arm joints (``K (theta - q)`` elastic, ``tau`` rigid).
        """
        self.accelerations(q, v, tau_link)
        out = np.empty(12)
        for k, cd in enumerate(self.cdatas):
            # constraint k: joint1 = object (frame c1 = the grasp frame of hand k, which
            # coincides with hand k's frame); the force is expressed in c1, at its origin,
            # as the wrench joint 2 (the hand) exerts on joint 1 (the object) -- checked in
            # tests/test_validation.py against statics (the hands carry the object's weight)
            f = cd.contact_force
            R = cd.oMc1.rotation
            out[6 * k:6 * k + 3] = R @ f.linear
            out[6 * k + 3:6 * k + 6] = R @ f.angular
        return out

    def simulate(self, q0, dq0=None, theta0=None, dtheta0=None, *, duration: float, dt: float = 1e-3,
                 substeps: int = 4, controller: Callable, progress: bool | str = False) -> EngineRun:
        """Integrate with RK4 (``substeps`` per period, torque held); arguments as the plant's."""
        from tqdm import tqdm

        p, nv, m = self.plant, self.plant.nv, self.model
        q0 = check_array("q0", q0, (nv,))
        dq0 = np.zeros(nv) if dq0 is None else check_array("dq0", dq0, (nv,))
        theta0 = q0.copy() if theta0 is None else check_array("theta0", theta0, (nv,)).copy()
        dtheta0 = dq0.copy() if dtheta0 is None else check_array("dtheta0", dtheta0, (nv,)).copy()
        K, B, nr, nf = p.K, p.B, self._nvr, m.nv
        n_steps = int(round(duration / dt))
        h = dt / substeps
        T = n_steps + 1
        t = dt * np.arange(T)
        Q, DQ, TH, DTH = (np.empty((T, nv)) for _ in range(4))
        POSE, CL, F = np.empty((T, 4, 4)), np.empty(T), np.empty((T, 12))
        # the state: (q on the configuration manifold, v, theta, theta'); a tangent: one flat vector
        x = [*self.full_state(q0, dq0), theta0, dtheta0]

        def add(y, d):
            return [pin.integrate(m, y[0], d[:nf]), y[1] + d[nf:2 * nf], y[2] + d[2 * nf:2 * nf + nv],
                    y[3] + d[2 * nf + nv:]]

        def deriv(tau):
            def f(_t, y):
                q, v, th, dth = y
                if p.rigid:
                    return np.concatenate((v, self.accelerations(q, v, tau), dth, dth))  # theta unused
                tau_e = K * (th - q[:nr])  # eq. (14)
                return np.concatenate((v, self.accelerations(q, v, tau_e), dth, (tau - tau_e) / B))  # eq. (26)
            return f

        def state():
            q, v = x[0][:nr], x[1][:nr]
            return (q, v, q, v) if p.rigid else (q, v, x[2], x[3])

        def record(k, tk, xs, tau):
            Q[k], DQ[k], TH[k], DTH[k] = xs
            POSE[k] = pin.XYZQUATToSE3(x[0][self._qo:self._qo + 7]).homogeneous
            CL[k] = np.abs(p.closure_error(xs[0], np.zeros(nv))[0]).max()
            F[k] = self.wrenches(x[0], x[1], tau if p.rigid else K * (xs[2] - xs[0]))

        def advance(tau, tk):
            for i in range(substeps):  # RK4, configuration through pin.integrate
                x[:] = rk4_step(deriv(tau), tk + i * h, x, h, add=add)
            return bool(np.all(np.isfinite(x[1])))

        start = time.perf_counter()
        label = progress if isinstance(progress, str) else "pinocchio reference"
        with tqdm(total=n_steps, desc=label, disable=True if progress is False else None, leave=False) as bar:
            zero_order_hold(n_steps, dt, state=state, controller=controller, advance=advance, record=record, nv=nv,
                            bar=bar)
        return EngineRun(t=t, q=Q, dq=DQ, theta=TH, dtheta=DTH, object_pose=POSE, closure=CL, F=F,
                         wall_time=time.perf_counter() - start)
