"""The arbitrary-order recursion against Pinocchio and finite differences in time."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from oracles import (
    SineTrajectory,
    erd_robot,
    fd_derivatives,
    level_difference_error,
    lwa_wrench_to_fext,
    random_urdf,
)
from scipy.integrate import solve_ivp

from daejnea.core.errors import FrameNotFound, ParameterError, ShapeError, UnsupportedJoint
from daejnea.dynamics.elastic import ejnea
from daejnea.dynamics.recursion import (
    frame_motion,
    jacobian_transpose_derivatives,
    rnea_derivatives,
    rnea_derivatives_batch,
)
from daejnea.robots import ElasticJoints
from daejnea.robots.paper import PAPER_URDF

DUAL_ARM = str(PAPER_URDF)


def _lock(model, prefixes):
    ids = [model.getJointId(n) for n in model.names[1:] if n.startswith(prefixes)]
    return pin.buildReducedModel(model, ids, pin.neutral(model))


def _models():
    """(name, model, frames with wrenches) for every robot the recursion must handle."""
    dual = pin.buildModelFromUrdf(DUAL_ARM)
    panda = _lock(pin.buildModelFromUrdf(erd_robot("panda_description/urdf/panda.urdf")), ("panda_finger",))
    baxter = pin.buildModelFromUrdf(erd_robot("baxter_description/urdf/baxter.urdf"))
    ur5 = pin.buildModelFromUrdf(erd_robot("ur_description/urdf/ur5_robot.urdf"))
    out = [
        ("dual_arm", dual, ["a_ee", "b_ee"]),
        ("one_arm", _lock(dual, ("b_",)), ["a_ee"]),
        ("panda", panda, ["panda_hand"]),
        ("ur5", ur5, ["tool0"]),
        ("baxter", baxter, ["left_gripper", "right_gripper"]),
    ]
    for seed, tree in [(1, False), (2, True), (3, True)]:
        m = pin.buildModelFromXML(random_urdf(seed, 8, tree=tree))
        out.append((f"random_{'tree' if tree else 'chain'}_{seed}", m, ["l8", "l5"]))
    for name, m, _ in out:
        rng = np.random.default_rng(len(name))
        m.armature[:] = rng.uniform(0.0, 0.5, m.nv)
    return out


MODELS = _models()
IDS = [m[0] for m in MODELS]


class Wrench:
    """A base-axes wrench W(t) = sum of sinusoids, with exact derivatives."""

    def __init__(self, seed):
        rng = np.random.default_rng(seed)
        self.A = rng.uniform(-20, 20, 6)
        self.w = rng.uniform(0.5, 3, 6)
        self.p = rng.uniform(0, 6, 6)

    def __call__(self, t, n):
        return np.array([self.A * self.w**k * np.sin(self.w * t + self.p + k * np.pi / 2) for k in range(n)])


@pytest.mark.parametrize("name,model,frames", MODELS, ids=IDS)
def test_order0_equals_pinocchio_rnea(name, model, frames):
    data = model.createData()
    rng = np.random.default_rng(0)
    for _ in range(3):
        qs = rng.standard_normal((3, model.nv))
        W = {f: rng.standard_normal((1, 6)) * 10 for f in frames}
        tau = rnea_derivatives(model, qs, W)
        fext = lwa_wrench_to_fext(model, data, qs[0], {f: w[0] for f, w in W.items()})
        ref = pin.rnea(model, data, qs[0], qs[1], qs[2], fext)
        assert np.allclose(tau[0], ref, rtol=0, atol=1e-11 * max(1, np.abs(ref).max()))


@pytest.mark.parametrize("name,model,frames", MODELS, ids=IDS)
def test_order1_equals_rnea_derivatives_with_wrenches(name, model, frames):
    data = model.createData()
    rng = np.random.default_rng(1)
    qs = rng.standard_normal((4, model.nv))
    W = {f: rng.standard_normal((2, 6)) * 10 for f in frames}  # base-axis wrenches and their rates
    tau = rnea_derivatives(model, qs, W)
    dtau_dq, dtau_dv, dtau_da = pin.computeRNEADerivatives(model, data, qs[0], qs[1], qs[2])
    ref = dtau_dq @ qs[1] + dtau_dv @ qs[2] + dtau_da @ qs[3]
    # the wrenches enter as -sum_f J_f^T W_f (LOCAL_WORLD_ALIGNED): d/dt = -(J_f'^T W_f + J_f^T W_f')
    pin.computeJointJacobiansTimeVariation(model, data, qs[0], qs[1])
    pin.updateFramePlacements(model, data)
    for f, w in W.items():
        fid = model.getFrameId(f)
        J = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
        dJ = pin.getFrameJacobianTimeVariation(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
        ref -= dJ.T @ w[0] + J.T @ w[1]
    assert np.allclose(tau[1], ref, rtol=0, atol=1e-10 * max(1, np.abs(ref).max()))


@pytest.mark.parametrize("name,model,frames", MODELS, ids=IDS)
def test_orders_up_to_4_equal_finite_differences_in_time(name, model, frames):
    """tau^(k), k <= 4, with time-varying wrenches, against 8th-order central differences of pin.rnea."""
    data = model.createData()
    traj = SineTrajectory(model.nv, seed=7)
    wr = {f: Wrench(i) for i, f in enumerate(frames)}
    K = 4

    def rnea_at(t):
        q = traj(t, 3)
        fext = lwa_wrench_to_fext(model, data, q[0], {f: w(t, 1)[0] for f, w in wr.items()})
        return pin.rnea(model, data, q[0], q[1], q[2], fext)

    t0 = 0.37
    tau = rnea_derivatives(model, traj(t0, K + 3), {f: w(t0, K + 1) for f, w in wr.items()})
    fd = fd_derivatives(rnea_at, t0, h=0.02, order=K, half_width=6)
    for k in range(K + 1):
        scale = np.abs(tau[k]).max()
        err = np.abs(fd[k] - tau[k]).max() / scale
        assert err <= 1e-7, f"order {k}: relative error {err:.2e}"


#: The highest order of the recursion (daejnea.dynamics.recursion._MAX_ORDER): qs has K + 3 rows at most.
MAX_ORDER = 13
#: Sample spacing [s] of the level-difference checks of the high orders: the central difference's
#: truncation error h^2/6 x^(k+3) is then ~1e-6 .. 4e-5 of x^(k+1) (the trajectory's frequencies are
#: <= 3 rad/s) and its rounding ~1e-16 |x^(k)| / h stays below 1e-12 of it, at every order up to 13.
H_LEVELS = 1e-3


def _check_levels(x, what, rel_max):
    """Every level k + 1 of the samples ``x`` (T, levels, ...) is the time derivative of level k: the
    central difference of level k matches it within 1.2 x its own truncation error (plus rounding,
    :func:`oracles.level_difference_error`) and within ``rel_max`` of the level's size. A negative
    control: the same check rejects level k + 1 off by 1e-3 of itself."""
    for k in range(x.shape[1] - 1):
        err, tol = level_difference_error(x, H_LEVELS, k)
        rel = err / np.abs(x[:, k + 1]).max()
        assert err <= tol and rel <= rel_max, (
            f"{what}: order {k + 1}: error {err:.3g} (relative {rel:.2e}), tolerance {tol:.3g}")
        wrong = x.copy()
        wrong[:, k + 1] *= 1 + 1e-3
        assert level_difference_error(wrong, H_LEVELS, k)[0] > 10 * tol, f"{what}: order {k + 1} insensitive"


@pytest.mark.parametrize("name,model,frames", MODELS, ids=IDS)
def test_orders_up_to_13_are_derivatives_of_each_other(name, model, frames):
    """tau^(k + 1) against the central difference in time of the kernel's own tau^(k), k = 0 .. 12, along a
    sum-of-sines trajectory with time-varying wrenches (every derivative of both exact). Orders <= 4 are
    anchored to Pinocchio by the tests above; this carries the check up to the kernel's maximum order 13
    (where a term of the Leibniz expansions missing from order 5 on would otherwise go unnoticed).

    Measured at h = 1e-3 s: error / tolerance = 0.83 at every order of every model (the difference's own
    truncation error, nothing else); relative errors 9e-7 .. 3.9e-5 (largest at the highest orders)."""
    traj = SineTrajectory(model.nv, seed=7)
    wr = {f: Wrench(i) for i, f in enumerate(frames)}
    ts = 0.37 + H_LEVELS * np.arange(41)
    qs = np.array([traj(t, MAX_ORDER + 3) for t in ts])
    W = {f: np.array([w(t, MAX_ORDER + 1) for t in ts]) for f, w in wr.items()}
    tau = rnea_derivatives_batch(model, qs, W)  # (T, 14, nv): tau .. tau^(13)
    assert tau.shape == (ts.size, MAX_ORDER + 1, model.nv)
    with pytest.raises(ShapeError, match=f"derivative order {MAX_ORDER + 1} exceeds the supported maximum"):
        rnea_derivatives(model, np.vstack([qs[0], qs[0, :1]]))  # 13 is the kernel's highest order
    _check_levels(tau, "tau", rel_max=4e-4)


@pytest.mark.parametrize("name,model,frames", MODELS, ids=IDS)
def test_frame_motion_and_jacobian_transpose_orders_up_to_13(name, model, frames):
    """The two halves of the recursion alone, to order 13, by the same level-difference check: a frame's
    velocity V .. V^(13) and (J^T W) .. (J^T W)^(13). Measured at h = 1e-3 s: error / tolerance 0.83
    everywhere; relative errors up to 3.4e-5 (frame motion) and 4.4e-5 (J^T W)."""
    traj = SineTrajectory(model.nv, seed=7)
    W = Wrench(4)
    ts = 0.37 + H_LEVELS * np.arange(41)
    V = np.array([frame_motion(model, traj(t, MAX_ORDER + 2), frames[0]) for t in ts])
    JtW = np.array([jacobian_transpose_derivatives(model, traj(t, MAX_ORDER + 1), frames[0],
                                                   W(t, MAX_ORDER + 1)) for t in ts])
    assert V.shape == (ts.size, MAX_ORDER + 1, 6) and JtW.shape == (ts.size, MAX_ORDER + 1, model.nv)
    _check_levels(V, "frame motion", rel_max=4e-4)
    _check_levels(JtW, "J^T W", rel_max=4e-4)


@pytest.mark.parametrize("name,model,frames", MODELS, ids=IDS)
def test_frame_motion(name, model, frames):
    data = model.createData()
    traj = SineTrajectory(model.nv, seed=3)
    t0 = 0.21
    for frame in frames:
        fid = model.getFrameId(frame)
        qs = traj(t0, 5)
        V = frame_motion(model, qs, frame)
        pin.forwardKinematics(model, data, qs[0], qs[1], qs[2])
        pin.updateFramePlacements(model, data)
        ref_v = pin.getFrameVelocity(model, data, fid, pin.LOCAL_WORLD_ALIGNED).vector
        ref_a = pin.getFrameClassicalAcceleration(model, data, fid, pin.LOCAL_WORLD_ALIGNED).vector
        assert np.allclose(V[0], ref_v, atol=1e-12)
        assert np.allclose(V[1], ref_a, atol=1e-11)

        def acc(t, fid=fid):
            q = traj(t, 3)
            pin.forwardKinematics(model, data, q[0], q[1], q[2])
            return pin.getFrameClassicalAcceleration(model, data, fid, pin.LOCAL_WORLD_ALIGNED).vector

        fd = fd_derivatives(acc, t0, h=0.02, order=2, half_width=6)
        for k in (1, 2):
            err = np.abs(fd[k] - V[k + 1]).max() / max(1.0, np.abs(V[k + 1]).max())
            assert err < 1e-8, f"{frame} order {k + 1}: {err:.2e}"


@pytest.mark.parametrize("name,model,frames", MODELS[:5], ids=IDS[:5])
def test_frame_motion_drift_term(name, model, frames):
    """With the top level zeroed, the last row is d^n(J q')/dt^n - J q^(n+1)."""
    data = model.createData()
    rng = np.random.default_rng(5)
    qs = rng.standard_normal((4, model.nv))
    frame = frames[0]
    fid = model.getFrameId(frame)
    pin.computeJointJacobians(model, data, qs[0])
    J = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
    full = frame_motion(model, qs, frame)
    zeroed = qs.copy()
    zeroed[-1] = 0
    drift = frame_motion(model, zeroed, frame)
    assert np.allclose(full[2] - drift[2], J @ qs[3], atol=1e-11)


@pytest.mark.parametrize("name,model,frames", MODELS, ids=IDS)
def test_jacobian_transpose_derivatives(name, model, frames):
    data = model.createData()
    traj = SineTrajectory(model.nv, seed=11)
    frame = frames[0]
    fid = model.getFrameId(frame)
    W = Wrench(4)

    def jtw(t):
        q = traj(t, 1)[0]
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        return pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED).T @ W(t, 1)[0]

    t0 = 0.5
    out = jacobian_transpose_derivatives(model, traj(t0, 4), frame, W(t0, 4))
    fd = fd_derivatives(jtw, t0, h=0.02, order=3, half_width=6)
    assert np.allclose(out[0], fd[0], atol=1e-12 * max(1, np.abs(fd[0]).max()))
    for k in range(1, 4):
        assert np.abs(out[k] - fd[k]).max() <= 1e-7 * np.abs(out[k]).max()


def test_ejnea_fields_follow_the_spong_model():
    model = pin.buildModelFromUrdf(DUAL_ARM)
    rng = np.random.default_rng(2)
    qs = rng.standard_normal((5, model.nv))
    K = rng.uniform(500, 2000, model.nv)
    B = rng.uniform(1, 4, model.nv)
    res = ejnea(model, qs, ElasticJoints(K, B))
    tau_e = rnea_derivatives(model, qs)
    assert np.allclose(res.tau_e, tau_e)
    assert np.allclose(res.theta, qs[:3] + tau_e / K)  # eqs (14), (27), (44)
    assert np.allclose(res.tau, B * (tau_e[2] / K + qs[2]) + tau_e[0])  # eq (45)


def _one_arm():
    model = _lock(pin.buildModelFromUrdf(DUAL_ARM), ("b_",))
    model.armature[:] = 0.0
    return model


@pytest.mark.parametrize(
    "model", [_one_arm(), pin.buildModelFromXML(random_urdf(9, 5, tree=True))], ids=["one_arm", "random_tree"])
def test_ejnea_torque_drives_an_independent_elastic_plant_along_q_d(model):
    """Strongest physics check: integrate link (pin.aba) and motor sides with the EJNEA torque."""
    model.armature[:] = 0.0
    data = model.createData()
    nv = model.nv
    elastic = ElasticJoints(np.linspace(800, 1500, nv), np.linspace(2, 4, nv))
    K, B = elastic.stiffness_vector(nv), elastic.motor_inertia_vector(nv)
    traj = SineTrajectory(nv, seed=4, amplitude=0.5)

    def rhs(t, x):
        q, v, th, w = np.split(x, 4)
        tau = ejnea(model, traj(t, 5), elastic).tau
        tau_e = K * (th - q)
        ddq = pin.aba(model, data, q, v, tau_e)
        return np.concatenate((v, ddq, w, (tau - tau_e) / B))

    r0 = ejnea(model, traj(0.0, 5), elastic)
    x0 = np.concatenate((traj(0.0, 2)[0], traj(0.0, 2)[1], r0.theta[0], r0.theta[1]))
    ts = np.linspace(0, 1, 51)
    sol = solve_ivp(rhs, (0, 1), x0, method="DOP853", t_eval=ts, rtol=1e-11, atol=1e-12)
    assert sol.success
    err = max(np.abs(sol.y[:nv, i] - traj(t, 1)[0]).max() for i, t in enumerate(ts))
    assert err < 1e-6, err


def test_bad_inputs():
    model = pin.buildModelFromUrdf(DUAL_ARM)
    nv = model.nv
    with pytest.raises(ShapeError, match=r"qs: expected shape \(any, 14\)"):
        rnea_derivatives(model, np.zeros((3, 5)))
    with pytest.raises(ShapeError, match="at least 3 rows"):
        rnea_derivatives(model, np.zeros((2, nv)))
    bad = np.zeros((3, nv))
    bad[1, 4] = np.nan
    with pytest.raises(ShapeError, match=r"non-finite value nan at index \(1, 4\)"):
        rnea_derivatives(model, bad)
    with pytest.raises(FrameNotFound, match="'nope' not found; available frames: .*a_ee"):
        rnea_derivatives(model, np.zeros((3, nv)), {"nope": np.zeros((1, 6))})
    with pytest.raises(ShapeError, match=r"wrenches\['a_ee'\]: expected shape \(2, 6\)"):
        rnea_derivatives(model, np.zeros((4, nv)), {"a_ee": np.zeros((1, 6))})
    with pytest.raises(ShapeError, match="inf"):
        frame_motion(model, np.full((2, nv), np.inf), "a_ee")
    free = pin.buildModelFromUrdf(erd_robot("ur_description/urdf/ur5_robot.urdf"), pin.JointModelFreeFlyer())
    with pytest.raises(UnsupportedJoint, match="'root_joint' has unsupported type JointModelFreeFlyer"):
        rnea_derivatives(free, np.zeros((3, free.nv)))
    with pytest.raises(ParameterError, match=r"stiffness\[3\] = -1.0"):
        K = np.full(nv, 1000.0)
        K[3] = -1.0
        ejnea(model, np.zeros((5, nv)), ElasticJoints(K, 3.0))
    with pytest.raises(ShapeError, match=r"expected shape \(5, 14\)"):
        ejnea(model, np.zeros((4, nv)), ElasticJoints(1000.0, 3.0))


@pytest.mark.parametrize("name,model,frames", MODELS[:3], ids=IDS[:3])
def test_batch_equals_one_call_per_sample(name, model, frames):
    rng = np.random.default_rng(11)
    T, K = 6, 2
    qs = rng.standard_normal((T, K + 3, model.nv))
    W = {f: rng.standard_normal((T, K + 1, 6)) for f in frames}
    batch = rnea_derivatives_batch(model, qs, W)
    assert batch.shape == (T, K + 1, model.nv)
    for t in range(T):
        one = rnea_derivatives(model, qs[t], {f: w[t] for f, w in W.items()})
        np.testing.assert_array_equal(batch[t], one)
    np.testing.assert_array_equal(rnea_derivatives_batch(model, qs[:, :3])[:, 0],
                                  [rnea_derivatives(model, q)[0] for q in qs[:, :3]])
    with pytest.raises(ShapeError, match="qs: expected shape"):
        rnea_derivatives_batch(model, qs[0])
    with pytest.raises(ShapeError, match="at least 3 rows"):
        rnea_derivatives_batch(model, qs[:, :2])
    if frames:
        bad = {frames[0]: np.zeros((T - 1, K + 1, 6))}
        with pytest.raises(ShapeError, match=r"wrenches\["):
            rnea_derivatives_batch(model, qs, bad)


@pytest.mark.parametrize("name,model,frames", MODELS, ids=IDS)
def test_compiled_crba_equals_pinocchio(name, model, frames):
    """The kernels' mass matrix (world-frame composite inertias, used by the controller and the plant)
    against pin.crba, armature included, at random configurations."""
    from daejnea import _kernels as kn

    data = model.createData()
    arr = kn.packed(model)
    rng = np.random.default_rng(11)
    M = np.empty((model.nv, model.nv))
    for _ in range(3):
        q = rng.uniform(-3, 3, model.nv)
        kn.crba(arr.core, q, M)
        ref = pin.crba(model, data, q)
        ref = np.triu(ref) + np.triu(ref, 1).T
        assert np.allclose(M, ref, rtol=0, atol=1e-12 * np.abs(ref).max()), np.abs(M - ref).max()
