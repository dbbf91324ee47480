"""Controllers, the closed-chain estimator and the paper's experiment."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from daejnea.cli import main
from daejnea.control.fl import FeedbackLinearization, FLEstimator
from daejnea.control.gains import FLGains, PDGains, check_hurwitz, hurwitz_coefficients
from daejnea.control.model_error import perturbed_robot
from daejnea.core.errors import GainError, ParameterError, ShapeError
from daejnea.planning.planner import Planner
from daejnea.planning.trajectory import PaperTrajectory
from daejnea.robots import Payload, load_robot
from daejnea.sim.plant import ElasticPlant
from daejnea.study import ControlSettings, Scenario, Task, run_experiment


def test_gains_from_poles_and_hurwitz_checks():
    c = hurwitz_coefficients([-1, -2, -3, -4])
    assert np.allclose(c, [24, 50, 35, 10])  # (s+1)(s+2)(s+3)(s+4)
    g = FLGains.from_poles([-20] * 4, 14)
    assert np.allclose([g.K0[0], g.K1[0], g.K2[0], g.K3[0]], [20**4, 4 * 20**3, 6 * 20**2, 80])
    assert np.allclose(FLGains.from_poles([-3 + 2j, -3 - 2j, -5, -6], 2).K3, 17)
    with pytest.raises(GainError, match=r"poles \[\(1\+0j\)\] are not in the open left half-plane"):
        FLGains.from_poles([1, -2, -3, -4], 14)
    with pytest.raises(GainError, match="conjugate pairs"):
        hurwitz_coefficients([-1 + 1j, -2])
    with pytest.raises(GainError, match="needs 4 poles"):
        FLGains.from_poles([-1, -2], 14)
    # s^4 + s^3 + s^2 + s + 1 has roots in the right half-plane although every gain is positive
    with pytest.raises(GainError, match="joint 0: .* is not Hurwitz"):
        FLGains(*(np.ones(1),) * 4, force=(1.0, 2.0))
    with pytest.raises(GainError, match="computed-torque gains of joint 1"):
        PDGains(np.array([1.0, 1.0]), np.array([1.0, -1.0]))
    check_hurwitz([1.0, 2.0])  # s^2 + 2 s + 1


@pytest.fixture(scope="module")
def paper():
    robot = load_robot("paper", visuals=False)
    planner = Planner(robot.closed_chain())
    return robot, planner


@pytest.mark.parametrize("com", [(0.0, 0.0, 0.0), (0.02, -0.03, 0.01)], ids=["com at origin", "offset com"])
def test_estimator_recovers_the_plants_acceleration_jerk_and_wrenches(paper, com):
    """Eqs (57)-(58) on the closed chain against the plant's own dynamics (another formulation: the
    object as a Pinocchio body of hand a, its centre of mass where the payload says)."""
    robot, planner = paper
    robot = dataclasses.replace(robot, payload=Payload(robot.payload.mass, robot.payload.inertia,
                                                       robot.payload.size, com))
    grasp = planner.system.grasp
    plant = ElasticPlant(robot.closed_chain(grasp))
    chain = FLEstimator(robot.closed_chain(grasp, gravity=planner.system.gravity))
    rng = np.random.default_rng(0)
    tau = plant.static_torque(robot.q0)[0] + rng.uniform(-5, 5, 14)
    sim = plant.simulate(robot.q0, duration=0.05, dt=1e-3, tau_of_t=lambda t: tau, jerk=True,
                         theta0=plant.static_torque(robot.q0)[1] + rng.uniform(-1e-3, 1e-3, 14))
    for k in (10, 30, 50):
        est = chain.estimate(sim.q[k], sim.dq[k], sim.theta[k], sim.dtheta[k])
        assert np.allclose(est.qs[2], sim.ddq[k], atol=1e-8 * np.abs(sim.ddq[k]).max())
        # the plant's closed-chain jerk is a central difference with step 1e-6 s
        assert np.allclose(est.qs[3], sim.d3q[k], atol=1e-5 * np.abs(sim.d3q[k]).max())
        assert np.allclose(est.F[0], sim.F[k], atol=1e-8 * np.abs(sim.F[k]).max())
        assert np.allclose(est.oMc, sim.object_pose[k], atol=1e-12)


@pytest.fixture(scope="module")
def experiment(paper):
    return run_experiment(Scenario(paper[0], Task(duration=1.0)), progress=False)


def _late_error(run, plan, after=0.9):
    """Max object position error after ``after`` [s]: the -20/s transient is below 1e-7 m by 0.9 s."""
    k = int(round(after / (run.t[1] - run.t[0])))
    return np.linalg.norm(run.object_pose[k:, :3, 3] - plan.object_pose[k:run.t.size, :3, 3], axis=1).max()


def test_feedback_linearization_tracks_and_beats_computed_torque(experiment):
    fl, ct = experiment.runs["fl"], experiment.runs["ct"]
    # transient from rest (the plan starts accelerating) decays with the poles at -20/s;
    # measured: 4.5e-3 m peak, 1.14e-6 m after 0.9 s (the O(T^2) residual of the 1 ms hold, see
    # the next test), orientation 2.9e-7 rad
    assert fl.metrics["object_position_error_max_m"] < 1e-2
    assert _late_error(fl, experiment.plan) < 2e-6
    assert fl.metrics["object_orientation_error_max_rad"] < 1e-6
    # computed torque at the same bandwidth loses the object (measured: diverges at 0.58 s)
    assert ct.metrics["object_position_error_max_m"] > 20 * fl.metrics["object_position_error_max_m"]


def test_zero_order_hold_sets_the_residual_error(experiment, paper):
    """The residual after the transient is the hold: O(T^2) with compensation, O(T) without."""
    def run(dt=1e-3, hold_compensation=True):
        return run_experiment(Scenario(paper[0], Task(duration=1.0, dt=dt),
                                       ControlSettings(("fl",), hold_compensation=hold_compensation)),
                              progress=False)

    e1 = _late_error(experiment.runs["fl"], experiment.plan)
    fine = run(dt=5e-4)
    e2 = _late_error(fine.runs["fl"], fine.plan)
    assert 3.0 < e1 / e2 < 6.0, (e1, e2)  # second order in T (measured 1.14e-6 m, 2.6e-7 m)
    plain = run(hold_compensation=False)
    assert _late_error(plain.runs["fl"], plain.plan) > 10 * e1  # measured 4.2e-5 m


def test_perturbed_robot_changes_only_dynamics(paper):
    robot, _ = paper
    bad = perturbed_robot(robot, 0.2)
    assert np.isclose(bad.model.inertias[3].mass, 1.2 * robot.model.inertias[3].mass)
    assert np.allclose(bad.elastic.stiffness_vector(14), 0.8 * robot.elastic.stiffness_vector(14))
    assert np.allclose(bad.elastic.motor_inertia_vector(14), 1.2 * robot.elastic.motor_inertia_vector(14))
    assert np.isclose(bad.payload.mass, 1.2 * robot.payload.mass)
    assert bad.model.jointPlacements[5] == robot.model.jointPlacements[5]
    with pytest.raises(ParameterError, match="within"):
        perturbed_robot(robot, 1.5)


@pytest.mark.parametrize("argv,message", [
    (["simulate", "--duration", "-1", "--no-files"], "--duration: must be a positive number"),
    (["simulate", "--robot", "nope"], "robot file 'nope': not a built-in robot (paper, baxter) and no such robot"),
    (["simulate", "--fl-poles", "1,-2,-3,-4", "--no-files", "--duration", "0.01"], "not in the open left"),
    (["simulate", "--controller", "pid", "--no-files"], "unknown controller"),
    (["simulate", "--amplitude", "20", "--duration", "1", "--no-files"], "is out of reach"),
    (["simulate", "--frequency", "0", "--no-files"], "frequency: must be a finite number > 0 [Hz], got 0.0"),
])
def test_simulate_bad_input_is_one_line_and_nonzero_exit(argv, message, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("daejnea: error: ") and message in err[0], err


def test_plan_applied_open_loop_makes_the_plant_follow_q_d(paper):
    """Issue 5's physics check: the DA-EJNEA torque, continuous in time, drives the plant along q_d."""
    robot, planner = paper
    plant = ElasticPlant(planner.system)
    dt, substeps, duration = 1e-3, 2, 2.0
    h_plan = dt / substeps / 2  # RK4 stages fall on t, t + h/2, t + h
    times = h_plan * np.arange(round(duration / h_plan) + 1)
    plan = planner.plan(PaperTrajectory(planner.initial_object_pose()), times, progress=False)

    def tau_of_t(t):
        k = int(round(t / h_plan))
        assert abs(times[k] - t) < 1e-12
        return plan.tau[k]

    q0, th0 = plan.q[0], plan.theta[0]
    sim = plant.simulate(q0[0], q0[1], th0[0], th0[1], duration=duration, dt=dt, substeps=substeps,
                         tau_of_t=tau_of_t, diagnostics=False)
    err = np.abs(sim.q - plan.q[::2 * substeps, 0]).max()
    assert err < 1e-6, err


def test_estimator_and_law_reject_bad_shapes_before_the_compiled_code(paper):
    robot, planner = paper
    chain = FLEstimator(planner.system)
    plan = planner.plan(PaperTrajectory(planner.initial_object_pose()), 1e-3 * np.arange(3), progress=False)
    fl = FeedbackLinearization(planner.system, plan, FLGains.from_poles([-20] * 4, robot.nv))
    x = [plan.q[0, 0], plan.q[0, 1], plan.theta[0, 0], plan.theta[0, 1]]
    with pytest.raises(ShapeError, match="theta: expected 14 finite values"):
        chain.estimate(x[0], x[1], x[2][:7], x[3])
    with pytest.raises(ShapeError, match="dq: expected 14 finite values"):
        chain.estimate(x[0], np.full(14, np.nan), x[2], x[3])
    with pytest.raises(ShapeError, match=r"qd: expected shape \(5, 14\)"):
        fl.law(*x, plan.q[0, :4], plan.F[0])
    with pytest.raises(ShapeError, match=r"Fd: expected shape \(3, 12\)"):
        fl.law(*x, plan.q[0], plan.F[0, :2])
    tau, est, _, _ = fl.law(*x, plan.q[0], plan.F[0])  # and the valid call works
    assert tau.shape == (14,) and np.all(np.isfinite(tau)) and est.qs.shape == (4, 14)


def _perturbed_states(plan, rng, samples=(5, 40, 120)):
    """Measurements near the plan: each of q, q', theta, theta' off by a little."""
    for k in samples:
        x = [plan.q[k, 0], plan.q[k, 1], plan.theta[k, 0], plan.theta[k, 1]]
        yield k, [a + s * rng.standard_normal(a.size) for a, s in zip(x, (1e-3, 1e-2, 1e-3, 1e-2), strict=True)]


@pytest.fixture(scope="module")
def short_plan(paper):
    robot, planner = paper
    return planner.plan(PaperTrajectory(planner.initial_object_pose()), 1e-3 * np.arange(121), progress=False)


def test_estimator_schur_complement_matches_the_full_lu(paper, short_plan):
    """The estimator's two linear systems by their Schur complement (the fast path) and by LU on the full
    (nv + 18) matrix (its fallback) agree at states off the plan."""
    robot, planner = paper
    fast = FLEstimator(planner.system)
    full = FLEstimator(planner.system)
    full.kernel.force_lu = True
    assert full.kernel.force_lu and not fast.kernel.force_lu
    for _, x in _perturbed_states(short_plan, np.random.default_rng(3)):
        a, b = fast.estimate(*x), full.estimate(*x)
        for u, v in zip(a, b, strict=True):
            assert np.allclose(u, v, rtol=1e-9, atol=1e-9 * np.abs(v).max()), (u, v)


def _snap_projector(robot, chain, grasp, q, oMc):
    """The orthogonal projector P on {x : J x in range(G^T)}: the snaps that keep both hands on one rigid
    object, from Pinocchio's hand Jacobians at ``q`` and the grasp's lever arms about the object pose
    ``oMc`` (the estimate's)."""
    import pinocchio as pin

    model, data = robot.model, robot.model.createData()
    pin.computeJointJacobians(model, data, q)
    pin.framesForwardKinematics(model, data, q)
    J = np.vstack([pin.getFrameJacobian(model, data, model.getFrameId(f), pin.LOCAL_WORLD_ALIGNED)
                   for f in chain.system.frames])
    pc = oMc[:3, 3]
    Gt = np.zeros((12, 6))  # hand twists [p_k'; omega] from the object's [p_c'; omega]
    for e, kMc in enumerate(grasp.placements):  # off the plan the chain is not closed: the
        pk = (oMc @ np.linalg.inv(kMc))[:3, 3]   # rigid grasp puts hand k where the object says
        Gt[6 * e:6 * e + 3, :3] = np.eye(3)
        Gt[6 * e:6 * e + 3, 3:] = -pin.skew(pk - pc)
        Gt[6 * e + 3:6 * e + 6, 3:] = np.eye(3)
    C = (np.eye(12) - Gt @ np.linalg.pinv(Gt)) @ J
    return np.eye(robot.nv) - np.linalg.pinv(C) @ C


def test_law_projects_the_commanded_snap_onto_the_closed_chain(paper, short_plan):
    """d4q = the least change of the commanded snap v that keeps both hands on one rigid object: a change
    dv of v (through the feed-forward snap q_d'''') moves d4q by P dv, with P the orthogonal projector on
    {x : J x in range(G^T)} built here from Pinocchio's hand Jacobians and the grasp's lever arms."""
    robot, planner = paper
    chain = FLEstimator(planner.system)
    fl = FeedbackLinearization(planner.system, short_plan, FLGains.from_poles([-20] * 4, robot.nv))
    rng = np.random.default_rng(4)
    for k, x in _perturbed_states(short_plan, rng):
        qd = short_plan.q[k].copy()
        _, est, d4q_1, _ = fl.law(*x, qd, short_plan.F[k])
        dv = rng.standard_normal(robot.nv)
        qd[4] += dv
        _, _, d4q_2, _ = fl.law(*x, qd, short_plan.F[k])
        P = _snap_projector(robot, chain, planner.system.grasp, x[0], est.oMc)
        assert np.allclose(d4q_2 - d4q_1, P @ dv, rtol=0, atol=1e-9 * np.abs(dv).max())


def _distinct_gains(nv):
    """FLGains with a different Hurwitz quartic per joint (poles -12 - j/2, -15, -18 - j/3, -22 for
    joint j), so that a gain applied to the wrong level or joint shows."""
    c = np.array([hurwitz_coefficients([-12 - 0.5 * j, -15, -18 - j / 3, -22]) for j in range(nv)]).T
    return FLGains(*c, force=(400.0, 40.0))


def test_law_applies_each_gain_to_its_error_level(paper, short_plan):
    """Eq. (56), one gain level at a time: moving the desired q_d^(n) (n = 0 .. 3) by delta moves the
    commanded snap v by K_n delta (the error e^(n) = q_d^(n) - q^(n) grows by delta; the measured state and
    the estimate do not change), hence the projected snap d4q by P K_n delta, P the projector of the test
    above. The same change of v through the feed-forward q_d'''' gives the same d4q.

    Measured over the 3 states and 4 levels: |d4q change - P K_n delta| <= 4.7e-14 of |P K_n delta| (P from
    Pinocchio's Jacobians), the feed-forward route within 3.2e-14 of it; a gain level off by 1% of itself
    is off by ~1e-2."""
    robot, planner = paper
    nv = robot.nv
    chain = FLEstimator(planner.system)
    gains = _distinct_gains(nv)
    fl = FeedbackLinearization(planner.system, short_plan, gains)
    levels = (gains.K0, gains.K1, gains.K2, gains.K3)
    rng = np.random.default_rng(6)
    for k, x in _perturbed_states(short_plan, rng):
        qd = short_plan.q[k].copy()
        Fd = short_plan.F[k]
        _, est, d4q, _ = fl.law(*x, qd, Fd)
        P = _snap_projector(robot, chain, planner.system.grasp, x[0], est.oMc)
        for n, Kn in enumerate(levels):
            delta = rng.standard_normal(nv) * 1e-3 * 10.0**n  # [rad, rad/s, rad/s^2, rad/s^3]
            moved = qd.copy()
            moved[n] += delta
            _, est_n, d4q_n, _ = fl.law(*x, moved, Fd)
            np.testing.assert_array_equal(est_n.qs, est.qs)  # the estimate does not see q_d
            expected = P @ (Kn * delta)
            err = np.abs(d4q_n - d4q - expected).max() / np.abs(expected).max()
            ff = qd.copy()
            ff[4] += Kn * delta
            d4q_ff = fl.law(*x, ff, Fd)[2]
            err_ff = np.abs(d4q_n - d4q_ff).max() / np.abs(expected).max()
            assert err < 1e-12, f"gain K{n}: relative error {err:.2e}"  # measured <= 4.7e-14
            # measured <= 3.2e-14
            assert err_ff < 1e-12, f"gain K{n}: {err_ff:.2e} from the feed-forward route"
