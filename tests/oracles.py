"""Shared oracles for the tests: analytic trajectories, finite differences, Pinocchio references."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pinocchio as pin

ROOT = Path(__file__).resolve().parents[1]
ERD = None


def erd_robot(relpath: str) -> str:
    """Path of an example-robot-data URDF (installed under cmeel.prefix/share)."""
    import sysconfig

    for key in ("purelib", "platlib"):
        p = Path(sysconfig.get_paths()[key]) / "cmeel.prefix/share/example-robot-data/robots" / relpath
        if p.exists():
            return str(p)
    raise FileNotFoundError(relpath)


class SineTrajectory:
    """q(t) = c + sum_j A_j sin(w_j t + phi_j) per joint: every derivative in closed form."""

    def __init__(self, nv: int, seed: int, n_terms: int = 2, amplitude: float = 0.6, q0=None):
        rng = np.random.default_rng(seed)
        self.c = rng.uniform(-1, 1, nv) if q0 is None else np.asarray(q0, float)
        self.A = rng.uniform(0.1, amplitude, (n_terms, nv)) / n_terms
        self.w = rng.uniform(0.5, 3.0, (n_terms, nv))
        self.phi = rng.uniform(0, 2 * np.pi, (n_terms, nv))

    def __call__(self, t: float, n: int) -> np.ndarray:
        """(n, nv): q .. q^(n-1) at t."""
        out = np.empty((n, self.c.size))
        for k in range(n):
            out[k] = np.sum(self.A * self.w**k * np.sin(self.w * t + self.phi + k * np.pi / 2), axis=0)
        out[0] += self.c
        return out


def fd_derivatives(f, t0: float, h: float, order: int, half_width: int = 4) -> np.ndarray:
    """Derivatives 0..order of f at t0 by central differences on 2*half_width+1 points.

    With half_width = 4 the stencil is of order 8 for the first derivative (and at
    least 2*half_width + 1 - k for the k-th).
    """
    ts = t0 + h * np.arange(-half_width, half_width + 1)
    vals = np.array([f(t) for t in ts])
    V = np.vander(np.arange(-half_width, half_width + 1, dtype=float), 2 * half_width + 1, increasing=True)
    coef = np.linalg.solve(V, vals.reshape(len(ts), -1))
    return np.array([coef[k] * math.factorial(k) / h**k for k in range(order + 1)]).reshape(
        (order + 1,) + np.shape(vals[0]))


def level_difference_error(x, h: float, k: int, rounding: float = 1e-12) -> tuple[float, float]:
    """``(err, tol)`` for samples ``x`` (T, levels, ...) of a signal and its time derivatives, ``h`` apart:
    ``err`` = max |central difference of level k - level k+1|; ``tol`` = 1.2 x its truncation error
    h^2/6 x^(k+3) (x^(k+3) from the second difference of level k+1) + ``rounding`` |x^(k)| / h."""
    fd = (x[2:, k] - x[:-2, k]) / (2 * h)
    err = np.abs(fd - x[1:-1, k + 1]).max()
    d3 = np.abs(x[2:, k + 1] - 2 * x[1:-1, k + 1] + x[:-2, k + 1]).max() / h**2
    return err, 1.2 * h**2 / 6 * d3 + rounding * np.abs(x[:, k]).max() / h


def lwa_wrench_to_fext(model, data, q, wrenches: dict) -> list:
    """Pinocchio fext (joint-local forces) from base-axes wrenches at frame origins."""
    pin.forwardKinematics(model, data, q)
    pin.updateFramePlacements(model, data)
    fext = [pin.Force.Zero() for _ in range(model.njoints)]
    for name, w in wrenches.items():
        fid = model.getFrameId(name)
        fr = model.frames[fid]
        f_world = pin.SE3(np.eye(3), data.oMf[fid].translation).act(pin.Force(np.asarray(w, float)))
        fext[fr.parentJoint] += data.oMi[fr.parentJoint].actInv(f_world)
    return fext


def random_urdf(seed: int, n: int, tree: bool = False, prismatic_every: int = 3) -> str:
    """A URDF chain (or tree) with arbitrary axes, placements, inertias, some prismatic joints."""
    rng = np.random.default_rng(seed)
    links = ['<link name="base"/>']
    joints = []
    for i in range(1, n + 1):
        parent = "base" if i == 1 else (f"l{rng.integers(1, i)}" if tree else f"l{i - 1}")
        m = rng.uniform(0.2, 3.0)
        # a valid inertia: principal moments from random box dimensions, random rotation
        a, b, c = rng.uniform(0.05, 0.4, 3)
        Ip = m / 12 * np.array([b * b + c * c, a * a + c * c, a * a + b * b])
        Rr = pin.rpy.rpyToMatrix(*rng.uniform(-np.pi, np.pi, 3))
        Ii = Rr @ np.diag(Ip) @ Rr.T
        com = rng.uniform(-0.2, 0.2, 3)
        links.append(
            f'<link name="l{i}"><inertial><origin xyz="{com[0]} {com[1]} {com[2]}" rpy="0 0 0"/>'
            f'<mass value="{m}"/><inertia ixx="{Ii[0, 0]}" ixy="{Ii[0, 1]}" ixz="{Ii[0, 2]}" '
            f'iyy="{Ii[1, 1]}" iyz="{Ii[1, 2]}" izz="{Ii[2, 2]}"/></inertial></link>')
        kind = "prismatic" if i % prismatic_every == 0 else "revolute"
        ax = rng.standard_normal(3)
        ax /= np.linalg.norm(ax)
        xyz = rng.uniform(-0.3, 0.3, 3)
        rpy = rng.uniform(-np.pi, np.pi, 3)
        joints.append(
            f'<joint name="j{i}" type="{kind}"><parent link="{parent}"/><child link="l{i}"/>'
            f'<origin xyz="{xyz[0]} {xyz[1]} {xyz[2]}" rpy="{rpy[0]} {rpy[1]} {rpy[2]}"/>'
            f'<axis xyz="{ax[0]} {ax[1]} {ax[2]}"/>'
            f'<limit lower="-10" upper="10" effort="100" velocity="100"/></joint>')
    return '<robot name="random">' + "".join(links + joints) + "</robot>"


def dual_arm_urdf(*, torso: bool = True, head: bool = True, continuous=(1, 3, 5, 7), wheels: bool = False,
                  camera: bool = False) -> str:
    """A URDF of two 7-DoF arms (axes z y z y z y z) on a fixed base, mirrored about the x-z plane.

    Optional: a prismatic torso lift that carries both arms (it moves both hands: it must be locked),
    a head pan joint (it moves neither hand), two ``continuous`` wheels on the base (``wheels``) and a
    head tilt joint carrying a camera link and its optical frame (``camera``, with ``head``). Arm
    joints numbered in ``continuous`` are URDF ``continuous`` joints. Hand frames: ``left_tool``,
    ``right_tool`` (links on fixed joints).
    """
    links, joints = ['<link name="base"/>'], []

    def link(name, m, com, box):
        a, b, c = box
        ixx, iyy, izz = m / 12 * (b * b + c * c), m / 12 * (a * a + c * c), m / 12 * (a * a + b * b)
        links.append(f'<link name="{name}"><inertial><origin xyz="{com[0]} {com[1]} {com[2]}"/>'
                     f'<mass value="{m}"/><inertia ixx="{ixx}" ixy="0" ixz="0" iyy="{iyy}" iyz="0" izz="{izz}"/>'
                     f'</inertial></link>')

    def joint(name, kind, parent, child, xyz, rpy=(0, 0, 0), axis=(0, 0, 1), lim=(-2.9, 2.9)):
        limit = ('<limit effort="80" velocity="3"/>' if kind == "continuous" else
                 f'<limit lower="{lim[0]}" upper="{lim[1]}" effort="80" velocity="3"/>')
        joints.append(f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
                      f'<origin xyz="{xyz[0]} {xyz[1]} {xyz[2]}" rpy="{rpy[0]} {rpy[1]} {rpy[2]}"/>'
                      f'<axis xyz="{axis[0]} {axis[1]} {axis[2]}"/>{limit}</joint>')

    root = "base"
    if torso:
        link("torso", 8.0, (0, 0, 0.2), (0.3, 0.3, 0.4))
        joint("torso_lift", "prismatic", "base", "torso", (0, 0, 0.3), lim=(0.0, 0.3))
        root = "torso"
    if wheels:
        for side, sy in (("left", 1), ("right", -1)):
            link(f"{side}_wheel", 1.0, (0, 0, 0), (0.2, 0.05, 0.2))
            joint(f"{side}_wheel_joint", "continuous", "base", f"{side}_wheel", (0, sy * 0.2, 0.1), axis=(0, 1, 0))
    if head:
        link("head", 1.5, (0, 0, 0.05), (0.15, 0.15, 0.15))
        joint("head_pan", "revolute", root, "head", (0, 0, 0.5))
        if camera:
            link("head_tilt_link", 0.5, (0, 0, 0.02), (0.1, 0.1, 0.05))
            joint("head_tilt", "revolute", "head", "head_tilt_link", (0, 0, 0.1), axis=(0, 1, 0))
            for name, parent in (("head_camera_link", "head_tilt_link"), ("head_camera_optical_frame",
                                                                          "head_camera_link")):
                link(name, 0.05, (0, 0, 0), (0.02, 0.02, 0.02))
                joints.append(f'<joint name="{name}_joint" type="fixed"><parent link="{parent}"/>'
                              f'<child link="{name}"/><origin xyz="0.05 0 0" rpy="0 0 0"/></joint>')
    lengths = (0.12, 0.25, 0.0, 0.22, 0.0, 0.08, 0.06)
    for side, sy in (("left", 1), ("right", -1)):
        parent = root
        for i in range(1, 8):
            name = f"{side}_l{i}"
            link(name, 2.5 - 0.25 * i, (0, 0, 0.5 * lengths[i - 1] + 0.01), (0.08, 0.08, lengths[i - 1] + 0.05))
            axis = (0, 0, 1) if i % 2 else (0, 1, 0)
            xyz = (0, sy * 0.25, 0.3) if i == 1 else (0, 0, lengths[i - 2])
            rpy = (-sy * np.pi / 2, 0, 0) if i == 1 else (0, 0, 0)  # shoulders point sideways, outwards
            kind = "continuous" if i in continuous else "revolute"
            joint(f"{side}_j{i}", kind, parent, name, xyz, rpy, axis)
            parent = name
        link(f"{side}_tool", 0.3, (0, 0, 0.03), (0.06, 0.06, 0.06))
        joints.append(f'<joint name="{side}_tool_joint" type="fixed"><parent link="{parent}"/>'
                      f'<child link="{side}_tool"/><origin xyz="0 0 0.1" rpy="0 0 0"/></joint>')
    return '<robot name="test_dual_arm">' + "".join(links + joints) + "</robot>"


# --------------------------------------------------------------------------- a held object in free motion
# The object tests' scene (no robot): a payload moved by a sinusoidal trajectory, held by two hands 0.16 m
# apart along the object's y axis, approach axes facing each other.


def free_object_scene():
    """``(payload, grasp, trajectory)`` of the object tests (eqs 48-51)."""
    from daejnea.planning.trajectory import SinusoidalTrajectory
    from daejnea.robots import Payload
    from daejnea.system import Grasp

    payload = Payload(3.2, 1e-3 * np.array([[8.53, 3.2, 3.2], [3.2, 8.53, -3.2], [3.2, -3.2, 8.53]]),
                      np.array([0.2, 0.2, 0.2]))
    M0 = pin.SE3(pin.rpy.rpyToMatrix(0.2, 0.4, -0.3), np.array([0.5, 0.0, 0.5])).homogeneous
    aMc = pin.SE3(pin.rpy.rpyToMatrix(np.pi / 2, 0, 0), np.array([0.0, 0.0, 0.08])).homogeneous
    bMc = pin.SE3(pin.rpy.rpyToMatrix(-np.pi / 2, 0, 0), np.array([0.0, 0.0, 0.08])).homogeneous
    trajectory = SinusoidalTrajectory(M0, amplitude=[0.05, 0.03, 0.08], frequency=[0.7, 1.1, 1.0],
                                      rotation_axis=[0.4, 1.0, -0.3], rotation_amplitude=0.6,
                                      rotation_frequency=0.9)
    return payload, Grasp(aMc, bMc), trajectory


# --------------------------------------------------------------------------- closed-chain kinematics (eqs 8-13)
# Python references of what the IK kernel (ik.hpp) computes.


def _array(name, value, shape):
    a = np.asarray(value, float)
    assert a.ndim == len(shape) and all(s is None or s == n for s, n in zip(shape, a.shape, strict=True)), (
        name, a.shape)
    return a


def _skew(v):
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def object_jacobian(r) -> np.ndarray:
    """``J_o,k = [[I, S(r_k)], [0, I]]`` (6, 6), eq. (8): maps ``V_c`` to ``V_k``."""
    r = _array("r", r, (3,))
    Jo = np.eye(6)
    Jo[:3, 3:] = _skew(r)  # eq. (8)
    return Jo


def object_jacobian_derivatives(r_series) -> np.ndarray:
    """``J_o,k^(j)``, j = 0..K, (K+1, 6, 6) from ``r_k^(j)`` (K+1, 3)."""
    r_series = _array("r_series", r_series, (None, 3))
    out = np.zeros((r_series.shape[0], 6, 6))
    out[0] = object_jacobian(r_series[0])
    for j in range(1, r_series.shape[0]):
        out[j, :3, 3:] = _skew(r_series[j])
    return out


def hand_velocity_derivatives(r_series, Vs) -> np.ndarray:
    """``V_k^(n) = sum_j C(n, j) J_o,k^(j) V_c^(n-j)`` (eqs 9-13), (K+1, 6), base axes.

    ``r_series`` (>= K+1, 3) holds ``r_k .. r_k^(K)``, ``Vs`` (K+1, 6) ``V_c .. V_c^(K)``.
    """
    Vs = _array("Vs", Vs, (None, 6))
    K = Vs.shape[0] - 1
    r_series = _array("r_series", r_series, (None, 3))
    assert r_series.shape[0] >= K + 1, r_series.shape
    C = np.array([[math.comb(n, j) for j in range(K + 1)] for n in range(K + 1)], float)
    cross = np.cross(r_series[:K + 1, None, :], Vs[None, :, 3:])  # [j, i] = r^(j) x omega^(i)
    out = Vs.copy()  # the identity blocks of J_o,k
    for n in range(K + 1):
        for j in range(n + 1):
            out[n, :3] += C[n, j] * cross[j, n - j]  # S(r^(j)) omega^(n-j)
    return out


# Python references of what the object and closure kernels (payload.hpp, plant.hpp) compute.


def grasp_matrix(r_a, r_b) -> np.ndarray:
    """``G = J_o^T = [J_o,a^T  J_o,b^T]`` (6, 12): ``G F`` is the wrench on the object at its origin.

    ``J_o,k^T = [[I, 0], [S(r_k)^T, I]]``: force ``f_k`` at the hand origin adds the moment ``-r_k x f_k``
    about the object origin (eq. (8) transposed).
    """
    return np.hstack([object_jacobian(r).T for r in (r_a, r_b)])


def squeeze_force(F, r_a, r_b) -> float:
    """The squeeze carried by ``F`` (12,): ``(f_a - f_b) . u / 2`` [N] (> 0 presses the hands together),
    ``u = (r_a - r_b) / |r_a - r_b|``. For ``F = G^+ w + F_I`` with the Moore-Penrose inverse this is ``s``."""
    F = _array("F", F, (12,))
    d = _array("r_a", r_a, (3,)) - _array("r_b", r_b, (3,))
    return float(0.5 * (F[:3] - F[6:9]) @ (d / np.linalg.norm(d)))


def closure_error(system, q) -> np.ndarray:
    """(6,) hand b's pose error against its target on the object carried by hand a, base axes:
    ``[p_b - p_*; R_* log3(R_*^T R_b)]``, ``* = oMa aMc bMc^-1`` (Pinocchio on the link model)."""
    m, d = system.model, system.data
    pin.framesForwardKinematics(m, d, np.asarray(q, float))
    oMa, oMb = d.oMf[system.frame_ids[0]], d.oMf[system.frame_ids[1]]
    target = oMa.homogeneous @ system.grasp.a_M_obj @ np.linalg.inv(system.grasp.b_M_obj)
    e = np.empty(6)
    e[:3] = oMb.translation - target[:3, 3]
    e[3:] = target[:3, :3] @ pin.log3(target[:3, :3].T @ oMb.rotation)
    return e


def closure_jacobian(system, q) -> np.ndarray:
    """(6, nv) ``J_c = J_b - J_*`` (base axes): hand b's Jacobian at its origin minus hand a's transported to
    the target point ``p_*`` (Pinocchio on the link model)."""
    J = system.hand_jacobians(np.asarray(q, float))
    oMa = system.data.oMf[system.frame_ids[0]]
    target = oMa.homogeneous @ system.grasp.a_M_obj @ np.linalg.inv(system.grasp.b_M_obj)
    transport = np.eye(6)  # the target's velocity: v_a + omega_a x (p_* - p_a), omega_a
    transport[:3, 3:] = -_skew(target[:3, 3] - oMa.translation)
    return J[6:] - transport @ J[:6]


def object_velocity(system, q, dq) -> tuple[np.ndarray, np.ndarray]:
    """``(oMc, V_c)``: the object's pose and ``[p_c'; omega_c]`` (base axes), from hand a's frame velocity
    (Pinocchio on the link model)."""
    m, d = system.model, system.data
    q, dq = np.asarray(q, float), np.asarray(dq, float)
    pin.forwardKinematics(m, d, q, dq)
    fa = system.frame_ids[0]
    oMa = pin.updateFramePlacement(m, d, fa)
    Va = pin.getFrameVelocity(m, d, fa, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED).vector
    oMc = oMa.homogeneous @ system.grasp.a_M_obj
    return oMc, np.concatenate((Va[:3] + np.cross(Va[3:], oMc[:3, 3] - oMa.translation), Va[3:]))


def one_joint_model(mass: float = 1.0, lever: float = 0.2) -> pin.Model:
    """One revolute joint about z carrying a point-like mass ``mass`` at ``lever`` on x, no gravity."""
    m = pin.Model()
    j = m.addJoint(0, pin.JointModelRZ(), pin.SE3.Identity(), "joint")
    m.appendBodyToJoint(j, pin.Inertia(mass, np.array([lever, 0.0, 0.0]), 1e-4 * np.eye(3)), pin.SE3.Identity())
    m.gravity = pin.Motion.Zero()
    return m


def stick_slip_reference(I: float, K: float, B: float, losses, tau_of_k, dt: float, n_steps: int,
                         rtol: float = 1e-11):
    """An event-driven reference for one elastic joint with stick-slip motor friction, ``(q, theta, stuck)``
    sampled at ``k dt`` (k = 0..n_steps) from rest, the motor torque ``tau_of_k(k)`` held over each period.

    Link ``I q'' = tau_e``, motor ``B theta'' = tau - tau_e - b theta' - f``, ``tau_e = K (theta - q) +
    D (theta' - q')`` (scalars). Sliding with sign s: ``f = s L(theta')`` (daejnea.robots.losses' law),
    integrated by scipy's DOP853 up to the event ``theta' = 0``; there the motor sticks if the torque that
    holds it, ``tau - tau_e``, is within the breakaway ``s + mu |tau_e|``, else it slides on in the direction
    of that torque. Sticking: ``theta' = 0``, theta fixed, up to the event ``|tau - tau_e| = breakaway``
    (and checked at the start of each period, where tau jumps)."""
    from scipy.integrate import solve_ivp

    v = losses.vectors(1)
    D, b, c, s, vs, mu = (float(getattr(v, n)[0]) for n in ("spring_damping", "viscous", "coulomb",
                                                             "static_friction", "stribeck_velocity", "load_friction"))

    def tau_e(x):
        return K * (x[2] - x[0]) + D * (x[3] - x[1])

    def rhs(sign, tau):
        def f(_t, x):
            te = tau_e(x)
            dry = sign * (c + (s - c) * math.exp(-(x[3] / vs) ** 2) + mu * abs(te)) if sign else 0.0
            dw = 0.0 if sign == 0 else (tau - te - b * x[3] - dry) / B
            return [x[1], te / I, 0.0 if sign == 0 else x[3], dw]
        return f

    def holding(x, tau):
        te = tau_e(x)
        return tau - te, s + mu * abs(te)

    x = np.zeros(4)
    mode = 0  # 0 stuck, +-1 sliding
    Q, TH, ST = [0.0], [0.0], [True]
    for k in range(n_steps):
        tau = float(tau_of_k(k))
        t, t1 = k * dt, (k + 1) * dt
        while t < t1 - 1e-15:
            if mode == 0:
                h, brk = holding(x, tau)
                if abs(h) > brk:
                    mode = int(np.sign(h))
                    continue
                ev = lambda _t, y, tau=tau: abs(holding(y, tau)[0]) - holding(y, tau)[1]  # noqa: E731
                ev.terminal, ev.direction = True, 1
            else:
                ev = lambda _t, y: y[3]  # noqa: E731
                ev.terminal, ev.direction = True, -mode
            sol = solve_ivp(rhs(mode, tau), (t, t1), x, method="DOP853", rtol=rtol, atol=1e-13, events=ev)
            x = sol.y[:, -1].copy()
            t = float(sol.t[-1])
            if sol.status == 1:  # an event
                if mode == 0:
                    mode = int(np.sign(holding(x, tau)[0]))
                else:
                    x[3] = 0.0
                    h, brk = holding(x, tau)
                    mode = 0 if abs(h) <= brk else int(np.sign(h))
        Q.append(x[0])
        TH.append(x[2])
        ST.append(mode == 0)
    return np.array(Q), np.array(TH), np.array(ST)
