"""The compiled kernels' interface: factorizations that fail become the library's errors, never numbers; one
status enum and one function that turns it into an exception; the sample loops run without the interpreter
lock, and two threads get the numbers one thread gets."""

from __future__ import annotations

import threading

import numpy as np
import pytest
from oracles import free_object_scene

from daejnea import _kernels as kn
from daejnea.control.fl import FLEstimator
from daejnea.core.errors import NumericalError, SingularConfiguration, UnreachableTrajectory
from daejnea.dynamics.object import LoadDistribution, object_wrench
from daejnea.dynamics.recursion import rnea_derivatives_batch
from daejnea.planning.planner import Planner
from daejnea.planning.trajectory import SinusoidalTrajectory
from daejnea.robots import load_robot
from daejnea.robots.paper import PAPER_GRAVITY
from daejnea.sim.plant import ElasticPlant

PAYLOAD, GRASP, TRAJ = free_object_scene()
# Positive weights whose inverse overflows (1 / 1e-320 = inf): G W^-1 G^T is then not a positive-definite
# matrix (inf * 0 = NaN entries) and its Cholesky factorization fails.
DEGENERATE_WEIGHT = np.full(12, 1e-320)


def _series(t, K=2):
    M, Vs = TRAJ.sample(t, K + 1)
    return M, Vs, GRASP.lever_arms(M, Vs[:K, 3:]), object_wrench(PAYLOAD, M, Vs, PAPER_GRAVITY, order=K)


def test_degenerate_weight_is_accepted_and_its_inverse_is_not_finite():
    """The premise of the tests below: the weight passes the law's checks, its inverse does not exist."""
    law = LoadDistribution(5.0, DEGENERATE_WEIGHT)
    assert not np.all(np.isfinite(law.weight_inverse))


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
        law.forces_from_motion(PAYLOAD.mass, np.array(PAYLOAD.inertia), np.zeros(3), M, Vs,
                               GRASP.lever_arms_in_object, PAPER_GRAVITY)


def test_kernel_leaves_the_forces_unwritten_and_reports_false():
    _, _, r, w = _series(0.3)
    F = np.full((3, 12), 7.0)
    Winv = LoadDistribution(0.0, DEGENERATE_WEIGHT).weight_inverse
    assert kn.forces(np.ascontiguousarray(r), np.ascontiguousarray(w), Winv, 0.0, F) is False
    np.testing.assert_array_equal(F, 7.0)
    assert kn.forces(np.ascontiguousarray(r), np.ascontiguousarray(w), None, 0.0, F) is True
    assert np.all(np.isfinite(F))


def test_planner_with_a_failed_load_distribution_raises():
    """Through the public planner: the compiled samples stop, the checked path raises the error."""
    dual_arm = load_robot("paper", visuals=False)
    system = Planner(dual_arm.closed_chain(), squeeze=5.0, weight=DEGENERATE_WEIGHT)
    traj = SinusoidalTrajectory(system.initial_object_pose(), amplitude=[0.02, 0.03, 0.04],
                                frequency=[0.5, 0.7, 1.0], rotation_axis=[0.3, -0.5, 1.0],
                                rotation_amplitude=0.3, rotation_frequency=0.8)
    with pytest.raises(NumericalError, match="load distribution"):
        system.plan(traj, np.arange(0.0, 0.005, 1e-3), progress=False)


def test_status_is_one_int_enum():
    S = kn.Status
    assert [m.name for m in S] == ["OK", "NON_FINITE", "SINGULAR", "UNCONVERGED", "FALLBACK"]
    assert [int(m) for m in S] == [0, 1, 2, 3, 4]
    assert S(2) is S.SINGULAR and S.OK == 0 and not S.OK and S.NON_FINITE


@pytest.mark.parametrize(("status", "exc", "message"), [
    (kn.Status.NON_FINITE, NumericalError,
     "the closed-chain estimator met a non-finite value (the state is far outside the model's range)"),
    (2, SingularConfiguration,
     "the closed-chain estimator met a singular matrix: the hands' Jacobians or the object's inertia are "
     "degenerate"),
    (kn.Status.UNCONVERGED, UnreachableTrajectory,
     "the closed-chain estimator did not converge onto the closure"),
    (kn.Status.FALLBACK, NumericalError, "the closed-chain estimator could not take the step"),
])
def test_raise_for_status(status, exc, message):
    with pytest.raises(exc) as info:
        kn.raise_for_status(status, "the closed-chain estimator")
    assert str(info.value).startswith(message)
    assert type(info.value) is exc


def test_raise_for_status_ok_and_unknown():
    assert kn.raise_for_status(kn.Status.OK, "anything") is None
    assert kn.raise_for_status(0, "anything") is None
    with pytest.raises(ValueError):
        kn.raise_for_status(17, "anything")


@pytest.fixture(scope="module")
def chain():
    robot = load_robot("paper", visuals=False)
    return FLEstimator(robot.closed_chain()), robot


def test_controller_kernel_returns_the_status(chain):
    """The compiled estimator returns a Status member: OK at the initial state, NON_FINITE on a NaN."""
    c, robot = chain
    q = np.array(robot.q0, float)
    z = np.zeros(c.system.nv)
    status = c.kernel.estimate(q, z, q.copy(), z, *c.estimate_outputs())
    assert status is kn.Status.OK
    bad = q.copy()
    bad[3] = np.nan
    status = c.kernel.estimate(bad, z, q.copy(), z, *c.estimate_outputs())
    assert status is kn.Status.NON_FINITE
    with pytest.raises(NumericalError, match="the closed-chain estimator met a non-finite value"):
        kn.raise_for_status(status, "the closed-chain estimator")


def _in_threads(*calls):
    """Run the calls at once, one thread each (started together); their results in order."""
    out = [None] * len(calls)
    errors = []
    start = threading.Barrier(len(calls))

    def run(i, call):
        try:
            start.wait()
            out[i] = call()
        except BaseException as exc:  # re-raised in the main thread
            errors.append(exc)

    threads = [threading.Thread(target=run, args=(i, c)) for i, c in enumerate(calls)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    if errors:
        raise errors[0]
    return out


def test_rnea_batch_in_two_threads_equals_one_thread():
    model = load_robot("paper", visuals=False).model
    rng = np.random.default_rng(11)
    qs = [rng.standard_normal((400, 5, model.nv)) for _ in range(2)]
    W = {"a_ee": rng.standard_normal((400, 3, 6))}
    alone = [rnea_derivatives_batch(model, q, W) for q in qs]
    for _ in range(3):
        together = _in_threads(*(lambda q=q: rnea_derivatives_batch(model, q, W) for q in qs))
        for a, b in zip(alone, together, strict=True):
            np.testing.assert_array_equal(a, b)
    assert not np.array_equal(alone[0], alone[1])


def test_plans_in_two_threads_equal_one_thread():
    """The plan samples of one robot from two threads (two planners, each with its packed model)."""
    robot = load_robot("paper", visuals=False)
    systems = [Planner(robot.closed_chain(), squeeze=s) for s in (5.0, 20.0)]
    trajs = [SinusoidalTrajectory(s.initial_object_pose(), amplitude=[0.02, 0.03, 0.04],
                                  frequency=[0.5, 0.7, 1.0], rotation_axis=[0.3, -0.5, 1.0],
                                  rotation_amplitude=a, rotation_frequency=0.8)
             for s, a in zip(systems, (0.3, 0.2), strict=True)]
    times = np.arange(0.0, 0.2, 1e-3)
    alone = [s.plan(tr, times, progress=False) for s, tr in zip(systems, trajs, strict=True)]
    together = _in_threads(*(lambda s=s, tr=tr: s.plan(tr, times, progress=False)
                             for s, tr in zip(systems, trajs, strict=True)))
    for a, b in zip(alone, together, strict=True):
        for key in ("q", "F", "tau", "tau_e", "theta", "closure_residual"):
            np.testing.assert_array_equal(getattr(a, key), getattr(b, key))
    assert not np.array_equal(alone[0].tau, alone[1].tau)


def test_plant_periods_in_two_threads_equal_one_thread():
    """Plant.period releases the interpreter lock; one Plant called from two threads at once (its workspace is
    held by one call at a time) gives each state what one thread gives it."""
    robot = load_robot("paper", visuals=False)
    plant = ElasticPlant.from_elastic(robot.model, robot.elastic, gravity=PAPER_GRAVITY)
    nv = robot.model.nv
    rng = np.random.default_rng(5)
    x0 = [np.concatenate([q, 0.1 * rng.standard_normal(nv), q + 1e-3, np.zeros(nv)])
          for q in (np.array(robot.q0, float) + 0.05 * rng.standard_normal(nv) for _ in range(2))]
    tau = [0.5 * rng.standard_normal(nv) for _ in range(2)]

    def periods(x, t, n=40):
        x = x.copy()
        for _ in range(n):
            assert plant.advance(x, t, 1e-3, 4)
        return x

    alone = [periods(x, t) for x, t in zip(x0, tau, strict=True)]
    together = _in_threads(*(lambda x=x, t=t: periods(x, t) for x, t in zip(x0, tau, strict=True)))
    for a, b in zip(alone, together, strict=True):
        np.testing.assert_array_equal(a, b)
    assert not np.array_equal(alone[0], alone[1])


def test_ik_params_are_a_bound_struct_with_named_typed_fields():
    p = kn.IkParams()
    assert (p.h, p.project, p.levels, p.target, p.tol, p.max_newton, p.threshold, p.paper, p.want_sigma) == (
        0.0, True, True, 1e-11, 1e-10, 12, 1e-3, False, True)
    q = kn.IkParams(h=1e-3, project=False, levels=True, target=2e-11, tol=2e-10, max_newton=5, threshold=0.01,
                    paper=True, want_sigma=False)
    assert (q.h, q.project, q.levels, q.target, q.tol, q.max_newton, q.threshold, q.paper, q.want_sigma) == (
        1e-3, False, True, 2e-11, 2e-10, 5, 0.01, True, False)
    q.max_newton = 7
    assert q.max_newton == 7 and isinstance(q.max_newton, int) and isinstance(q.paper, bool)
    with pytest.raises(TypeError):
        q.max_newton = "many"
    with pytest.raises(TypeError):  # every field by name
        kn.IkParams(1e-3, False, True, 2e-11, 2e-10, 5, 0.01, True, False)


def test_ik_step_takes_its_parameters_by_name():
    """The IK kernel with IkParams: levels off gives the projected q only, and max_newton = 1 from a far
    start stops unconverged (the status in the out row)."""
    robot = load_robot("paper", visuals=False)
    system = Planner(robot.closed_chain())
    ik = system.ik
    arr, (hands, ii) = ik.system.kernel, ik.system.hand_rows
    oMc = np.ascontiguousarray(system.initial_object_pose())
    q0 = np.array(robot.q0, float)
    out = np.empty(17)
    qs = np.empty((5, robot.model.nv))
    prm = kn.IkParams(h=0.0, project=True, levels=False, target=1e-11, tol=1e-10, max_newton=12,
                      threshold=1e-3, paper=False, want_sigma=True)
    q = q0 + 1e-3
    kn.ik_step(arr.core, hands, ii, oMc, np.zeros((4, 6)), q, np.zeros((5, 1)), prm, qs, qs, out)
    assert kn.Status(int(out[15])) is kn.Status.OK and out[14] <= 1e-10
    prm.max_newton = 1
    q = q0 + 0.05
    kn.ik_step(arr.core, hands, ii, oMc, np.zeros((4, 6)), q, np.zeros((5, 1)), prm, qs, qs, out)
    assert kn.Status(int(out[15])) is kn.Status.UNCONVERGED and out[14] > 1e-10 and out[16] == 1


def test_packed_model_rows_are_laid_out_in_cpp_and_read_only():
    robot = load_robot("paper", visuals=False)
    model = robot.model
    arr = kn.packed(model)
    assert arr.ip.shape == (model.njoints, 3) and arr.fp.shape == (model.njoints, kn.NF)
    assert not arr.ip.flags.writeable and not arr.fp.flags.writeable
    np.testing.assert_array_equal(arr.ip[1:, 0], list(model.parents)[1:])
    np.testing.assert_array_equal(arr.ip[1:, 1], [model.joints[i].idx_v for i in range(1, model.njoints)])
    with pytest.raises(ValueError, match="Model: expected parents"):  # the gravity is (3,), not (6,)
        ints = np.zeros(3, np.int64)
        kn._core.Model(ints, ints, ints, np.zeros((3, 3)), np.zeros((3, 3, 3)), np.zeros((3, 3)), np.zeros(3),
                       np.zeros((3, 3)), np.zeros((3, 3, 3)), np.zeros(3), np.zeros(3))


def test_hand_and_frame_rows():
    """The hand row holds the frame's placement, cMk = kMo^-1 (its product with kMo is the identity) and the
    lever arm R^T p; the frame row the placement and the wrench head [p, joint, 0, 0]."""
    robot = load_robot("paper", visuals=False)
    system = robot.closed_chain()
    arr = kn.packed(system.model)
    hands, ii = kn.hand_rows(arr, robot.ee_frames, system.grasp.placements)
    for e, name in enumerate(robot.ee_frames):
        fr = kn.frame(arr, name)
        oMf = system.model.frames[system.model.getFrameId(name)].placement
        np.testing.assert_array_equal(fr.ff, np.concatenate([oMf.rotation.reshape(-1), oMf.translation]))
        np.testing.assert_array_equal(fr.head, [*oMf.translation, fr.joint, 0.0, 0.0])
        kMo = np.asarray(system.grasp.placements[e], float)
        row = hands[e]
        np.testing.assert_array_equal(row[:12], fr.ff)
        np.testing.assert_allclose(row[12:28].reshape(4, 4) @ kMo, np.eye(4), atol=1e-15)
        np.testing.assert_allclose(row[28:31], kMo[:3, :3].T @ kMo[:3, 3], rtol=0, atol=1e-16)
        assert ii[e, 0] == fr.joint and ii[e, 1:].sum() == len(fr.chain) - 1
    bare, _ = kn.hand_rows(arr, robot.ee_frames)
    np.testing.assert_array_equal(bare[:, 12:], 0.0)
    np.testing.assert_array_equal(bare[:, :12], hands[:, :12])


def test_type_stubs_sit_beside_the_compiled_modules():
    """The shipped py.typed covers the kernels: a .pyi beside each compiled module, declaring the bindings."""
    import ast
    from pathlib import Path

    here = Path(kn._core.__file__).parent
    for name in ("_core", "_core_avx2") if kn.VARIANT == "avx2" else ("_core",):
        tree = ast.parse((here / f"{name}.pyi").read_text())
        declared = {n.name for n in tree.body if isinstance(n, ast.FunctionDef | ast.ClassDef)}
        assert {"Model", "Status", "IkParams", "PlanProblem", "Controller", "Plant", "rnea", "rnea_batch",
                "ik_step", "forces", "motion_forces", "frame_row", "hand_row"} <= declared, name
    import daejnea

    assert (Path(daejnea.__file__).parent / "py.typed").exists()


def test_ejnea_result_allocates_what_the_out_argument_kernel_fills():
    """``ejnea_result`` (outputs allocated in C++, an EJNEAResult built there) gives the numbers of ``ejnea`` (the
    caller's arrays) bit for bit, with a wrench and without, fresh owned arrays each call, None on NaN."""
    from daejnea.dynamics.elastic import EJNEAResult

    robot = load_robot("paper", visuals=False)
    arr = kn.current(robot.model)
    K, B = robot.elastic.vectors(robot.nv)
    rng = np.random.default_rng(3)
    qs = rng.standard_normal((5, robot.nv))
    for wrenches in (None, {"a_ee": rng.standard_normal((3, 6))}):
        wf = kn.wrench_rows(arr, wrenches, 2)
        tau_e, theta, tau = np.empty((3, robot.nv)), np.empty((3, robot.nv)), np.empty(robot.nv)
        assert kn.ejnea(arr.core, qs, wf, K, B, tau_e, theta, tau)
        out = kn.ejnea_result(arr.core, qs, wf, K, B, EJNEAResult)
        again = kn.ejnea_result(arr.core, qs, wf, K, B, EJNEAResult)
        assert type(out) is EJNEAResult
        for got, want in zip(out, (tau, tau_e, theta), strict=True):
            assert got.shape == want.shape and got.flags.c_contiguous and got.flags.writeable
            np.testing.assert_array_equal(got, want)
        assert all(a.base is None and not np.shares_memory(a, b) for a, b in zip(out, again, strict=True))
    bad = qs.copy()
    bad[2, 0] = np.nan
    assert kn.ejnea_result(arr.core, bad, wf, K, B, EJNEAResult) is None
    with pytest.raises(ValueError):
        kn.ejnea_result(arr.core, qs[:4], wf, K, B, EJNEAResult)
    with pytest.raises(TypeError):
        kn.ejnea_result(arr.core, qs, wf, K, B, list)
