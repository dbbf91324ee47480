"""The robust controller (daejnea.control.robust): its error model against the plant, its exact-model tracking
against feedback linearization, and its survival of a model spread where feedback linearization is lost."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy.linalg import null_space

from daejnea.control.robust import RobustGains, RobustTracking, error_dynamics, state_blocks
from daejnea.core.errors import ParameterError, ScenarioFileError
from daejnea.sim.plant import ElasticPlant
from daejnea.sim.sensing import Sensing
from daejnea.study.experiment import run_experiment
from daejnea.study.scenario import Scenario, load_scenario

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
#: 20-bit encoders on both sides, differenced velocities, noise, torques saturated at the effort limits
REALISTIC = Sensing(link_counts=2**20, motor_counts=2**20, velocity="difference", sigma_q=1e-5, sigma_theta=1e-5,
                    sigma_dq=1e-3, sigma_dtheta=1e-3, torque_limit="effort", seed=3)


def test_the_error_model_is_the_plants_linearization(paper_arm):
    """The LQR's model ``x' = A x + B_u du`` against the plant's accelerations at a perturbed state
    (no gravity: the model leaves out the gravity stiffness, small against K)."""
    import pinocchio as pin

    model = paper_arm.model.copy()
    model.gravity = pin.Motion.Zero()
    robot = replace(paper_arm, model=model)
    plant = ElasticPlant(robot.closed_chain(gravity=np.zeros(3)))
    q0 = robot.q0
    nv = robot.nv
    N = null_space(robot.closed_chain().closure_jacobian(q0))
    # the plant's closure Jacobian spans the same constraints
    assert np.abs(plant.constraint_jacobian(q0) @ N).max() < 1e-12
    M = pin.crba(plant.model, plant.model.createData(), q0)
    M = np.triu(M) + np.triu(M, 1).T
    K, B = robot.elastic.stiffness, robot.elastic.motor_inertia
    A, Bu = error_dynamics(N.T @ M @ N, N, K, B)
    iy, idy, ith, idth, iz = state_blocks(N.shape[1], nv)
    rng = np.random.default_rng(0)
    eps = 1e-6
    y, e_th, du = rng.normal(size=N.shape[1]), rng.normal(size=nv), K * rng.normal(size=nv)  # du ~ K e_theta
    x = np.zeros(A.shape[0])
    x[iy], x[ith] = eps * y, eps * e_th
    # the error is desired - actual, the desired state at rest: q = q0 - N y, theta = q0 - e_theta
    q = plant.project_configuration(q0 - eps * N @ y)
    theta = q0 - eps * e_th
    ddq, ddth = plant.accelerations(q, np.zeros(nv), theta, np.zeros(nv), eps * du)  # du: the torque added
    predicted = A @ x + Bu @ (eps * du)
    # measured: 4e-7 (link side: the second-order terms of the perturbation) and 4e-11 (motor side) relative
    np.testing.assert_allclose(-N.T @ ddq, predicted[idy], rtol=0, atol=1e-5 * np.abs(predicted[idy]).max())
    np.testing.assert_allclose(-ddth, predicted[idth], rtol=0, atol=1e-9 * np.abs(predicted[idth]).max())


def test_with_the_exact_model_it_tracks_within_twice_feedback_linearization(paper_arm):
    result = run_experiment(Scenario(paper_arm).with_options(controllers=("robust", "fl")), progress=False)
    robust, fl = (result.runs[n].metrics for n in ("robust", "fl"))
    # measured: robust 2.2e-7 m, fl 1.35e-6 m over the second second; peaks 9.4e-4 and 4.5e-3 m
    assert robust["object_position_error_late_max_m"] < 2 * fl["object_position_error_late_max_m"]
    assert robust["object_position_error_max_m"] < 2 * fl["object_position_error_max_m"]
    assert robust["diverged_at_s"] is None


@pytest.fixture(scope="module")
def talos_spread():
    """The light-wrist example with every dynamic parameter of the controllers' model off by up to 10%,
    at realistic sensing (seed 3)."""
    scenario = load_scenario(EXAMPLES / "talos" / "lift_and_turn.toml")
    scenario = replace(scenario, sensing=REALISTIC).with_options(controllers=("robust", "fl"), model_spread=0.1,
                                                                  model_seed=3)
    return run_experiment(scenario, progress=False)


def test_it_holds_a_10_percent_model_on_the_light_wrist_example_where_fl_is_lost(talos_spread):
    robust, fl = (talos_spread.runs[n].metrics for n in ("robust", "fl"))
    # measured: robust 1.9e-5 m over the second half, no saturated torque; fl 0.60 m, 43% saturated
    assert robust["diverged_at_s"] is None and robust["saturated_fraction"] == 0.0
    assert robust["object_position_error_late_max_m"] < 1e-3
    assert fl["object_position_error_late_max_m"] > 5e-2 or fl["diverged_at_s"] is not None


def test_gains_and_scenario_table(tmp_path):
    with pytest.raises(ParameterError, match="bandwidth must be a positive number, got -1"):
        RobustGains(bandwidth=-1)
    (tmp_path / "s.toml").write_text('robot = "paper"\n[task]\nduration = 0.1\n[control]\ncontrollers = ["robust"]\n'
                                     '[control.robust]\nbandwidth = 15.0\nintegral = 5\n')
    scenario = load_scenario(tmp_path / "s.toml")
    assert scenario.control.robust == RobustGains(bandwidth=15.0, integral=5.0)
    assert scenario.describe()["control"]["robust"]["bandwidth"] == 15.0
    (tmp_path / "bad.toml").write_text('robot = "paper"\n[control.robust]\nbandwith = 15.0\n')
    with pytest.raises(ScenarioFileError, match="bandwith"):
        load_scenario(tmp_path / "bad.toml")


def test_called_off_the_plan_grid(paper_arm):
    from daejnea.planning.planner import Planner
    from daejnea.planning.trajectory import PaperTrajectory

    system = Planner(paper_arm.closed_chain())
    plan = system.plan(PaperTrajectory(initial_pose=system.initial_object_pose()), np.arange(0, 0.0105, 1e-3))
    ctrl = RobustTracking(system.system, plan, 1e-3)
    nv = paper_arm.nv
    tau = ctrl(0.0, paper_arm.q0, np.zeros(nv), plan.theta[0, 0], np.zeros(nv))
    assert tau.shape == (nv,) and np.all(np.isfinite(tau))
    with pytest.raises(ParameterError, match="not a sample of its plan"):
        ctrl(0.0005, paper_arm.q0, np.zeros(nv), plan.theta[0, 0], np.zeros(nv))
    with pytest.raises(ParameterError, match="is not the control period"):
        RobustTracking(system.system, plan, 2e-3)


def test_on_the_mujoco_plant_it_tracks_as_on_its_own(paper_arm):
    """The controllers close the loop on MuJoCo's twin of the plant (soft weld at the grasp)."""
    scenario = Scenario(paper_arm).with_options(controllers=("robust", "fl"), duration=1.0)
    own = run_experiment(scenario, progress=False)
    mujoco = run_experiment(scenario.with_options(engine="mujoco"), progress=False)
    for name in ("robust", "fl"):
        a, b = (r.runs[name].metrics for r in (own, mujoco))
        assert b["diverged_at_s"] is None
        # measured robust 3.07e-5 / 3.07e-5 m, fl 1.56e-4 / 1.56e-4 m over 0.5-1 s (own / MuJoCo)
        late = "object_position_error_late_max_m"
        assert b[late] < max(10 * a[late], 1e-4), (name, a[late], b[late])
    # the engines differ: MuJoCo's weld is soft
    assert not np.array_equal(own.runs["robust"].q, mujoco.runs["robust"].q)
    np.testing.assert_allclose(mujoco.runs["robust"].q, own.runs["robust"].q, atol=1.5e-7)  # measured 1.5e-9 rad


def test_the_engine_in_a_scenario_file(tmp_path):
    (tmp_path / "s.toml").write_text('robot = "paper"\n[plant]\nengine = "mujoco"\n')
    assert load_scenario(tmp_path / "s.toml").engine == "mujoco"
    (tmp_path / "bad.toml").write_text('robot = "paper"\n[plant]\nengine = "bullet"\n')
    with pytest.raises(ScenarioFileError, match="engine"):
        load_scenario(tmp_path / "bad.toml")
    with pytest.raises(ParameterError, match="engine: 'bullet' is not one of own, mujoco"):
        Scenario(load_scenario(tmp_path / "s.toml").robot, engine="bullet")


def test_a_sweep_grid_of_controllers_and_plants(tmp_path):
    from daejnea.study.sweep import load_sweep, scenario_of, sweep_runs

    (tmp_path / "s.toml").write_text('draws = 1\nduration = 0.05\n[grid]\ncontroller = ["robust", "fl"]\n'
                                     'plant = ["own", "mujoco"]\n')
    spec = load_sweep(tmp_path / "s.toml")
    runs = sweep_runs(spec)
    pairs = [(r["controller"], r["plant"]) for r in runs]
    assert pairs == [("robust", "own"), ("robust", "mujoco"), ("fl", "own"), ("fl", "mujoco")]
    scenario = scenario_of(runs[1], spec.scenario, spec.robot, spec.duration)
    assert scenario.control.controllers == ("robust",) and scenario.engine == "mujoco"


def test_the_loop_passes_the_plants_hand_wrenches_to_a_controller_that_asks(paper_arm):
    """A controller with ``wants_wrenches`` gets, at each sample, the plant's hand wrenches of that sample: those
    the run logs (``F``), to the last bit; behind the sensing, with the wrist sensors' noise."""
    plant = ElasticPlant(paper_arm.closed_chain())
    q0 = paper_arm.q0
    _, theta0 = plant.static_torque(q0)
    tau0 = plant.K * (theta0 - q0)
    seen = []

    class Reader:
        wants_wrenches = True

        def __call__(self, t, q, dq, theta, dtheta, F=None):
            seen.append(F.copy())
            return tau0 + 0.5 * np.sin(20 * t)

    sim = plant.simulate(q0, theta0=theta0, duration=0.02, controller=Reader())
    np.testing.assert_array_equal(np.array(seen), sim.F[:-1])
    from daejnea.sim.sensing import SensedController

    seen.clear()
    noisy = SensedController(Reader(), Sensing(wrist_sensor=0.1, seed=4), nv=plant.nv, dt=1e-3)
    sim = plant.simulate(q0, theta0=theta0, duration=0.02, controller=noisy)
    noise = np.array(seen) - sim.F[:-1]
    np.testing.assert_allclose(noise, 0.1 * np.random.default_rng([4, 1]).standard_normal(noise.shape), atol=1e-9)
    with pytest.raises(ParameterError, match="wrist_sensor"):
        SensedController(Reader(), Sensing(), nv=plant.nv, dt=1e-3)
    with pytest.raises(ParameterError, match="wrist_sensor: a noise level must be finite and >= 0"):
        Sensing(wrist_sensor=-1.0)


def test_the_internal_bases_follow_the_object(paper_arm):
    from daejnea.control.internal_force import internal_bases, internal_force_map
    from daejnea.planning.planner import Planner

    system = paper_arm.closed_chain()
    plan = Planner(system, squeeze=4.0).plan(Scenario(paper_arm).task.motion.trajectory(
        system.object_pose(paper_arm.q0)), np.arange(0, 0.31, 0.01))
    U0 = internal_force_map(system, plan.q[0, 0]).U
    U = internal_bases(system.grasp, plan.object_pose, U0)
    np.testing.assert_allclose(U[0], U0, atol=1e-12)
    for k in (0, 10, 30):  # an orthonormal basis of null(G) where the plan holds the object
        internal = internal_force_map(system, plan.q[k, 0]).U
        np.testing.assert_allclose(U[k].T @ U[k], np.eye(6), atol=1e-12)
        np.testing.assert_allclose(internal @ internal.T @ U[k], U[k], atol=1e-10)


def test_with_wrist_sensors_the_internal_force_holds_under_model_error(paper_arm):
    """The paper's robot, a 4 N squeeze, the controllers' model 10% off: the internal-force loop on the
    deflections is biased by the model's K; on wrist force sensors (noise 0.1 N) it is not (``WRIST_SENSED``)."""
    from daejnea.control.robust import WRIST_SENSED

    scenario = Scenario(paper_arm).with_options(controllers=("robust",), squeeze=4.0, model_error=0.1, duration=1.0)
    scenario = replace(scenario, control=replace(scenario.control, robust=WRIST_SENSED))
    err = {}
    for sigma in (None, 0.1):
        run = replace(scenario, sensing=Sensing(wrist_sensor=sigma, seed=2))
        m = run_experiment(run, progress=False).runs["robust"].metrics
        assert m["diverged_at_s"] is None
        err[sigma] = m["internal_force_error_late_max_N"]
    # measured: over the second half 2.76 N on the deflections, 0.10 N on the sensors (0.65 N over the run)
    assert err[0.1] < 0.3 and err[0.1] < 0.1 * err[None], err
    with pytest.raises(ParameterError, match="force_weight and force_integral"):
        RobustTracking(paper_arm.closed_chain(), None, 1e-3, wrench_sensor=True)


def test_the_sensed_correction_moves_the_internal_wrench_alone(paper_arm, baxter_arm):
    """The motor errors ``K^-1 J^T U`` that the wrist sensors' correction moves along shift the deflections'
    internal wrench by exactly the correction (``C K K^-1 J^T U = C J^T U = I``) and do no work on the closure's
    motions (``N^T J^T U = 0``: the link side of the LQR's model does not see them), on two robots."""
    from daejnea.control.internal_force import internal_force_map

    for robot in (paper_arm, baxter_arm):
        system = robot.closed_chain()
        m = internal_force_map(system, robot.q0)
        N = null_space(system.closure_jacobian(robot.q0))
        np.testing.assert_allclose(m.C @ m.JtU, np.eye(6), rtol=0, atol=1e-12)
        np.testing.assert_allclose(N.T @ m.JtU, 0.0, rtol=0, atol=1e-12)


def test_wrist_sensed_holds_the_squeeze_and_the_tracking(paper_arm):
    """``WRIST_SENSED`` on the paper's experiment with a 4 N squeeze, sensing as a robot has it (20-bit
    differenced encoders, noise 1e-5 rad / 1e-3 rad/s, wrist sensors of noise 0.1 N): the internal force
    within 0.5 N of the plan on the exact model and within 1 N with the model 10% off either way, the tracking
    (late and largest object error) within 1.5x of ``robust`` without the loop."""
    from daejnea.control.robust import WRIST_SENSED

    base = Scenario(paper_arm).with_options(controllers=("robust",), squeeze=4.0)
    for error, bound in ((0.0, 0.5), (0.1, 1.0), (-0.1, 1.0)):
        m = {}
        for gains, wrist in ((RobustGains(), None), (WRIST_SENSED, 0.1)):
            sensing = Sensing(link_counts=2**20, motor_counts=2**20, velocity="difference", sigma_q=1e-5,
                              sigma_theta=1e-5, sigma_dq=1e-3, sigma_dtheta=1e-3, seed=0, wrist_sensor=wrist)
            run = replace(base, sensing=sensing, control=replace(base.control, robust=gains)).with_options(
                model_error=error)
            m[wrist] = run_experiment(run, progress=False).runs["robust"].metrics
        # measured: 0.32 / 0.52 / 0.45 N (8.6-10 N without the loop); the errors 0.50-0.84x / 0.73-1.13x
        assert m[0.1]["internal_force_error_max_N"] < bound, (error, m[0.1]["internal_force_error_max_N"])
        for key in ("object_position_error_late_max_m", "object_position_error_max_m"):
            assert m[0.1][key] < 1.5 * m[None][key], (error, key, m[0.1][key], m[None][key])


def test_the_sensed_state_removes_the_models_bias_at_the_start(paper_arm):
    """``sensed_state``: with the state's internal wrench read from the wrist sensors, a random +-10% model of the
    paper's robot (seed 0) keeps the squeeze far closer to the plan than the sensors' integral alone."""
    from daejnea.control.robust import WRIST_SENSED

    base = Scenario(paper_arm).with_options(controllers=("robust",), squeeze=4.0, model_spread=0.1, model_seed=0,
                                            duration=1.0)
    base = replace(base, sensing=Sensing(wrist_sensor=0.1, seed=0))
    err = {}
    for on in (False, True):
        gains = replace(WRIST_SENSED, sensed_state=on)
        m = run_experiment(replace(base, control=replace(base.control, robust=gains)), progress=False)
        err[on] = m.runs["robust"].metrics["internal_force_error_max_N"]
    # measured: 2.8 N with the integral alone, 0.5 N with the sensed state
    assert err[True] < 0.3 * err[False] and err[True] < 1.0, err


def test_on_wrist_sensors_the_default_gains_are_wrist_sensed(paper_arm):
    """``robust`` at its default gains on wrist sensors runs ``WRIST_SENSED`` (the same run to the bit as with it
    given), ``WRIST_SENSED_FRICTION`` for a model with drive friction; gains given stay as given."""
    from daejnea.control.robust import WRIST_SENSED, WRIST_SENSED_FRICTION, sensed_gains
    from daejnea.robots import JointLosses

    system = paper_arm.closed_chain()
    assert sensed_gains(RobustGains(), system) == WRIST_SENSED
    mine = RobustGains(integral=20.0)
    assert sensed_gains(mine, system) is mine
    rubbing = replace(paper_arm, elastic=replace(paper_arm.elastic, losses=JointLosses(viscous=0.5, coulomb=1.0)))
    assert sensed_gains(RobustGains(), rubbing.closed_chain()) == WRIST_SENSED_FRICTION
    base = Scenario(paper_arm).with_options(controllers=("robust",), squeeze=4.0, duration=0.3)
    base = replace(base, sensing=Sensing(wrist_sensor=0.1, seed=1))
    runs = [run_experiment(replace(base, control=replace(base.control, robust=g)), progress=False).runs["robust"]
            for g in (RobustGains(), WRIST_SENSED)]
    np.testing.assert_array_equal(runs[0].tau, runs[1].tau)


def test_the_motor_observer_gets_the_torque_the_limit_leaves(paper_arm):
    """Behind a torque limit the observer integrates the clipped torque, not the command (no wind-up)."""
    from daejnea.planning.planner import Planner
    from daejnea.sim.sensing import SensedController

    system = paper_arm.closed_chain()
    plan = Planner(system).plan(Scenario(paper_arm).task.motion.trajectory(system.object_pose(paper_arm.q0)),
                                np.arange(0, 0.0101, 1e-3))
    ctrl = RobustTracking(system, plan, 1e-3, RobustGains(disturbance_observer=200.0))
    sensed = SensedController(ctrl, Sensing(torque_limit=1.0), nv=system.nv, dt=1e-3)
    q, th = plan.q[0, 0], plan.theta[0, 0]
    tau = sensed(0.0, q, np.zeros_like(q), th, np.zeros_like(q))
    assert np.abs(tau).max() == 1.0  # the paper's gravity torques are far above 1 N m: clipped
    np.testing.assert_array_equal(ctrl.observer._last[1], tau - ctrl._friction[0] if ctrl._friction is not None
                                  else tau)


def test_bumpless_the_first_command_is_the_torque_held_in_the_tangent_space(paper_arm):
    """``bumpless``: the first command differs from the torque held only by what the integral cannot reach
    (the least-squares residual, orthogonal to the range of ``H_w``), against numpy's lstsq; the integral then
    runs as without it. Off (the default), the integral starts at 0."""
    from daejnea.planning.planner import Planner

    system = paper_arm.closed_chain()
    plan = Planner(system).plan(Scenario(paper_arm).task.motion.trajectory(system.object_pose(paper_arm.q0)),
                                np.arange(0, 0.0101, 1e-3))
    nv = system.nv
    rng = np.random.default_rng(11)
    held = ElasticPlant(system).static_torque(paper_arm.q0)[0] + rng.normal(0.0, 2.0, nv)
    q, th = plan.q[0, 0] + rng.normal(0.0, 1e-4, nv), plan.theta[0, 0] + rng.normal(0.0, 1e-4, nv)
    dq, dth = rng.normal(0.0, 1e-3, nv), rng.normal(0.0, 1e-3, nv)
    plain = RobustTracking(system, plan, 1e-3)
    ctrl = RobustTracking(system, plan, 1e-3, RobustGains(bumpless=True), held_torque=held)
    u_plain, u = plain(0.0, q, dq, th, dth), ctrl(0.0, q, dq, th, dth)
    # the reference: the least-squares w of H_w w = (u_plain + H_w w_plain) - held
    Hw = plain._Hw
    w_ref = np.linalg.lstsq(Hw, u_plain + Hw @ plain._w - held, rcond=None)[0]
    np.testing.assert_allclose(u, u_plain + Hw @ plain._w - Hw @ w_ref, rtol=0, atol=1e-9)
    assert np.abs(Hw.T @ (u - held)).max() < 1e-9 * np.abs(Hw).max() * np.abs(held).max()
    assert np.linalg.norm(u - held) < np.linalg.norm(u_plain - held)
    # later samples integrate as usual from the preloaded integral
    w1 = ctrl._w.copy()
    ctrl(1e-3, q, dq, th, dth)
    np.testing.assert_allclose(ctrl._w, w1 + 1e-3 * (plan.q[1, 0] - q), rtol=0, atol=1e-15)
    assert RobustGains().bumpless is False


def test_bumpless_needs_the_torque_held_and_a_boolean(paper_arm):
    with pytest.raises(ParameterError, match="bumpless must be true or false, got 1"):
        RobustGains(bumpless=1)
    with pytest.raises(ParameterError, match="bumpless needs the torque the drives hold"):
        RobustTracking(paper_arm.closed_chain(), None, 1e-3, RobustGains(bumpless=True))


def test_bumpless_in_a_scenario_starts_at_the_holding_torque(tmp_path):
    """``[control.robust] bumpless = true``: the study passes the plant's holding torque; under a 10% model
    error the first command's step from it shrinks to the least-squares residual."""
    text = ('robot = "paper"\n[task]\nduration = 0.05\n[control]\ncontrollers = ["robust"]\nmodel_error = 0.1\n'
            '[sensing]\ntorque_rate = "none"\n[control.robust]\nbumpless = {}\n')
    steps = {}
    for on in ("false", "true"):
        (tmp_path / "s.toml").write_text(text.format(on))
        scenario = load_scenario(tmp_path / "s.toml")
        assert scenario.control.robust.bumpless is (on == "true")
        result = run_experiment(scenario, progress=False)
        system = result.planned.system.system
        tau0 = ElasticPlant(system).static_torque(scenario.robot.q0, hand_wrenches=result.plan.F[0, 0])[0]
        steps[on] = np.abs(result.runs["robust"].tau[0] - tau0).max()
    assert steps["true"] < 0.2 * steps["false"], steps
