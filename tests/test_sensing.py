"""The sensing and actuation chain, the plant's losses and the controllers under them."""

from __future__ import annotations

import math

import numpy as np
import pytest

from daejnea.core.errors import ParameterError, ScenarioFileError, ShapeError
from daejnea.robots import load_robot
from daejnea.sim.plant import Dissipation, ElasticPlant
from daejnea.sim.sensing import ModelObserver, SensedController, Sensing
from daejnea.study import ControlSettings, Scenario, Task, load_scenario, run_experiment

NV = 3


def _echo():
    """A controller that returns what it measured last (q) and remembers every measurement."""
    seen = []

    def controller(t, q, dq, theta, dtheta):
        seen.append((q.copy(), dq.copy(), theta.copy(), dtheta.copy()))
        return 100.0 * q

    return controller, seen


def _truth(k, dt=1e-3):
    t = k * dt
    q = np.array([0.3, -0.2, 1.1]) + np.array([0.5, -1.0, 2.0]) * t
    return q, np.array([0.5, -1.0, 2.0]), q + 0.01, np.array([0.5, -1.0, 2.0])


def test_perfect_sensing_changes_nothing_to_the_bit():
    ctrl, seen = _echo()
    loop = SensedController(ctrl, Sensing(), nv=NV, dt=1e-3)
    for k in range(5):
        x = _truth(k)
        tau = loop(k * 1e-3, *x)
        for a, b in zip(seen[-1], x, strict=True):
            assert np.array_equal(a, b)
        assert np.array_equal(tau, 100.0 * x[0])
    assert not Sensing().active and Sensing(seed=7).active is False and Sensing(delay=1).active


def test_quantization_rounds_to_the_encoder_step_on_each_side():
    ctrl, seen = _echo()
    loop = SensedController(ctrl, Sensing(link_counts=4096, motor_counts=1 << 20), nv=NV, dt=1e-3)
    x = _truth(3)
    loop(0.003, *x)
    q, dq, th, dth = seen[-1]
    for meas, true, counts in ((q, x[0], 4096), (th, x[2], 1 << 20)):
        step = 2 * math.pi / counts
        np.testing.assert_allclose(meas / step, np.round(meas / step), atol=1e-9)  # on the grid
        assert np.abs(meas - true).max() <= step / 2 + 1e-15
    assert np.array_equal(dq, x[1]) and np.array_equal(dth, x[3])  # measured velocities: exact here


def test_noise_is_gaussian_with_the_given_sigma_and_reproducible_from_its_seed():
    def run(seed):
        ctrl, seen = _echo()
        loop = SensedController(ctrl, Sensing(sigma_q=1e-3, sigma_theta=2e-3, sigma_dq=0.1, sigma_dtheta=0.2,
                                              seed=seed), nv=NV, dt=1e-3)
        x = _truth(0)
        for k in range(4000):
            loop(k * 1e-3, *x)
        return np.array([[m - t for m, t in zip(s, x, strict=True)] for s in seen])  # (samples, 4, nv)

    e = run(11)
    for i, sigma in enumerate((1e-3, 0.1, 2e-3, 0.2)):  # q, dq, theta, dtheta
        assert abs(e[:, i].std() / sigma - 1.0) < 0.05 and abs(e[:, i].mean()) < 0.1 * sigma
    assert np.array_equal(e, run(11)) and not np.array_equal(e, run(12))


def test_differenced_velocities_delay_and_filter():
    dt = 1e-3
    ctrl, seen = _echo()  # backward differences of exact positions: the ramp's slope (0 at the start)
    loop = SensedController(ctrl, Sensing(velocity="difference"), nv=NV, dt=dt)
    for k in range(4):
        loop(k * dt, *_truth(k))
    assert np.array_equal(seen[0][1], np.zeros(NV))
    np.testing.assert_allclose(seen[3][1], _truth(0)[1], rtol=1e-9)
    ctrl, seen = _echo()  # a delay of 2 samples: sample k sees sample k - 2 (the first until then)
    loop = SensedController(ctrl, Sensing(delay=2), nv=NV, dt=dt)
    for k in range(6):
        loop(k * dt, *_truth(k))
    assert [s[0][0] for s in seen] == [_truth(max(0, k - 2))[0][0] for k in range(6)]
    ctrl, seen = _echo()  # a first-order low-pass on a velocity step: 1 - (1 - a)^k
    f = 50.0
    loop = SensedController(ctrl, Sensing(velocity_filter=f), nv=NV, dt=dt)
    zero = np.zeros(NV)
    loop(0.0, zero, zero, zero, zero)
    for k in range(1, 30):
        loop(k * dt, zero, np.ones(NV), zero, np.ones(NV))
    a = 1 - math.exp(-2 * math.pi * f * dt)
    np.testing.assert_allclose([s[1][0] for s in seen[1:]], [1 - (1 - a) ** k for k in range(1, 30)], rtol=1e-12)


def test_torque_saturation_clips_and_counts():
    ctrl, _ = _echo()
    loop = SensedController(ctrl, Sensing(torque_limit=(10.0, 50.0, 500.0)), nv=NV, dt=1e-3)
    tau = loop(0.0, np.array([0.3, -0.2, 1.1]), *(np.zeros(NV),) * 3)  # wants 30, -20, 110
    np.testing.assert_allclose(tau, [10.0, -20.0, 110.0], rtol=1e-15)
    assert tau[0] == 10.0 and loop.saturated == 1
    effort = SensedController(ctrl, Sensing(torque_limit="effort"), nv=NV, dt=1e-3, effort=[1.0, 1.0, np.inf])
    np.testing.assert_allclose(effort(0.0, np.array([0.3, -0.2, 1.1]), *(np.zeros(NV),) * 3), [1.0, -1.0, 110.0],
                               rtol=1e-15)


def test_torque_rate_limits_each_command_from_the_previous_one():
    """Each command moves at most rate dt from the previous one, after the saturation; the first from the
    initial torque when one is given, else unlimited; "robot": the robot's torque_rate limits."""
    def controller(t, q, dq, theta, dtheta):
        return q.copy()

    rate = Sensing(torque_limit=(5.0, 5.0, 5.0), torque_rate=(1000.0, 2000.0, np.inf))
    loop = SensedController(controller, rate, nv=NV, dt=1e-3, initial_torque=[0.0, 0.0, 0.0])
    z = np.zeros(NV)
    wanted = [np.array([3.0, -3.0, 3.0]), np.array([3.0, -3.0, 9.0]), np.array([-1.0, 1.0, -9.0])]
    got = [loop(1e-3 * k, w, z, z, z) for k, w in enumerate(wanted)]
    np.testing.assert_array_equal(got[0], [1.0, -2.0, 3.0])  # from the initial torque, 1 and 2 N m per ms
    np.testing.assert_array_equal(got[1], [2.0, -3.0, 5.0])  # saturated at 5, then rate limited
    np.testing.assert_array_equal(got[2], [1.0, -1.0, -5.0])
    assert loop.saturated == 2 and loop.rate_limited == 5
    first = SensedController(controller, Sensing(torque_rate=1000.0), nv=NV, dt=1e-3)
    np.testing.assert_array_equal(first(0.0, wanted[0], z, z, z), wanted[0])  # no initial torque: unlimited
    np.testing.assert_array_equal(first(1e-3, wanted[1], z, z, z), [3.0, -3.0, 4.0])
    robot = SensedController(controller, Sensing(torque_rate="robot"), nv=NV, dt=1e-3, torque_rate=[1.0, 2.0, 3.0],
                             initial_torque=z)
    np.testing.assert_allclose(robot(0.0, wanted[0], z, z, z), [1e-3, -2e-3, 3e-3], rtol=1e-15)
    assert Sensing(torque_rate=100.0).active and Sensing().torque_rate is None
    with pytest.raises(ParameterError, match="torque_rate = \"robot\" needs the robot's torque_rate limits"):
        SensedController(controller, Sensing(torque_rate="robot"), nv=NV, dt=1e-3)
    with pytest.raises(ShapeError, match="torque_rate: expected 1 or 3 values, got 2"):
        SensedController(controller, Sensing(torque_rate=(1.0, 2.0)), nv=NV, dt=1e-3)


@pytest.mark.parametrize("kw, message", [
    (dict(link_counts=1), "link_counts: encoder counts per revolution must be an integer in 2 .. 2^40, got 1"),
    (dict(motor_counts=2.5), "motor_counts: encoder counts per revolution must be an integer"),
    (dict(sigma_q=-1e-3), "sigma_q: a noise level must be finite and >= 0 [rad], got -0.001"),
    (dict(sigma_dq=float("nan")), "sigma_dq: a noise level must be finite and >= 0 [rad/s]"),
    (dict(velocity="estimated"), "velocity: 'estimated' is not one of measured, difference"),
    (dict(delay=-1), "delay: a whole number of samples in 0 .. 10000, got -1"),
    (dict(velocity_filter=0.0), "velocity_filter: the cut-off must be > 0 Hz"),
    (dict(torque_limit=-5.0), "torque_limit: None, \"effort\", or positive torques [N m], got -5.0"),
    (dict(torque_limit="peak"), "torque_limit: None, \"effort\", or positive torques"),
])
def test_bad_sensing_parameters_name_the_value_and_what_is_valid(kw, message):
    with pytest.raises(ParameterError) as err:
        Sensing(**kw)
    assert message in str(err.value)


def test_bad_loop_parameters():
    with pytest.raises(ParameterError, match="velocity_filter: 600.0 Hz is not below the Nyquist frequency 500 Hz"):
        SensedController(_echo()[0], Sensing(velocity_filter=600.0), nv=NV, dt=1e-3)
    with pytest.raises(ParameterError, match=r"plant spring_damping = -1.0 N m s/rad: must be finite and >= 0"):
        Dissipation(spring_damping=-1.0)
    with pytest.raises(ParameterError, match="coulomb_velocity: must be > 0"):
        Dissipation(coulomb=1.0, coulomb_velocity=0.0)


@pytest.fixture(scope="module")
def paper():
    return load_robot("paper", visuals=False)


def test_observer_with_the_exact_model_reproduces_the_plant_state(paper):
    """Exact measurements and the plant's own model: the prediction is the plant's period, the innovation
    stays at round-off and the estimate is the true state."""
    from daejnea.planning.planner import Planner

    grasp = Planner(paper.closed_chain()).system.grasp
    plant = ElasticPlant(paper.closed_chain(grasp))
    observer = ModelObserver(ElasticPlant(paper.closed_chain(grasp)), dt=1e-3, bandwidth=300.0)
    tau0, theta0 = plant.static_torque(paper.q0)
    rng = np.random.default_rng(2)
    amp = rng.uniform(-10, 10, paper.nv)
    estimates = []

    def controller(t, q, dq, th, dth):
        estimates.append(observer.update(q, dq, th, dth, tau0 + amp * np.sin(8 * (t - 1e-3))))
        return tau0 + amp * np.sin(8 * t)

    run = plant.simulate(paper.q0, theta0=theta0, duration=0.2, controller=controller, diagnostics=False)
    for k in (50, 199):
        for est, true in zip(estimates[k], (run.q[k], run.dq[k], run.theta[k], run.dtheta[k]), strict=True):
            np.testing.assert_allclose(est, true, rtol=0, atol=1e-10)


def test_behind_a_delay_the_exact_model_observer_gives_the_state_of_now(paper):
    """Measurements 3 samples late, the plant's own model: the controller gets the true state of its own
    sample (the measured one predicted through the three torques held since), not the delayed one."""
    from daejnea.planning.planner import Planner

    grasp = Planner(paper.closed_chain()).system.grasp
    plant = ElasticPlant(paper.closed_chain(grasp))
    observer = ModelObserver(ElasticPlant(paper.closed_chain(grasp)), dt=1e-3, bandwidth=300.0)
    tau0, theta0 = plant.static_torque(paper.q0)
    amp = np.random.default_rng(5).uniform(-10, 10, paper.nv)
    seen = []

    def controller(t, q, dq, th, dth):
        seen.append((q, dq, th, dth))
        return tau0 + amp * np.sin(8 * t)

    sensed = SensedController(controller, Sensing(delay=3), nv=paper.nv, dt=1e-3, observer=observer)
    run = plant.simulate(paper.q0, theta0=theta0, duration=0.1, controller=sensed, diagnostics=False)
    for k in (1, 2, 3, 4, 50, 99):
        for est, true in zip(seen[k], (run.q[k], run.dq[k], run.theta[k], run.dtheta[k]), strict=True):
            np.testing.assert_allclose(est, true, rtol=0, atol=1e-10)
    plain = SensedController(controller, Sensing(delay=3), nv=paper.nv, dt=1e-3)
    delayed = [plain.measure(*x)[0] for x in zip(run.q, run.dq, run.theta, run.dtheta, strict=True)]
    np.testing.assert_array_equal(delayed[50], run.q[47])  # what the controller would get without it
    assert np.abs(delayed[50] - run.q[50]).max() > 1e-6


def test_an_observer_that_blows_up_is_a_divergence_of_the_loop(paper):
    """A prediction that is no longer finite ends the loop as a diverging plant does: the controller
    gets no estimate, the loop a non-finite torque, and the run its divergence time. Here the observer's
    model is a million times stiffer than the plant and stepped once a period: its RK4 is unstable."""
    from dataclasses import replace

    from daejnea.planning.planner import Planner

    grasp = Planner(paper.closed_chain()).system.grasp
    plant = ElasticPlant(paper.closed_chain(grasp))
    tau0, theta0 = plant.static_torque(paper.q0)
    stiff = replace(paper, elastic=paper.elastic.scaled(stiffness_factor=1e6))
    observer = ModelObserver(ElasticPlant(stiff.closed_chain(grasp)), dt=1e-3, bandwidth=300.0, substeps=1)
    calls = []

    def controller(t, q, dq, th, dth):
        calls.append(t)
        return tau0  # holds the true plant at rest

    sensed = SensedController(controller, Sensing(), nv=paper.nv, dt=1e-3, observer=observer)
    run = plant.simulate(paper.q0, theta0=theta0, duration=0.2, controller=sensed, diagnostics=False,
                         stop_on_divergence=True)
    assert run.diverged_at is not None and 0.0 < run.diverged_at < 0.2
    assert len(calls) == round(run.diverged_at / 1e-3)  # every period until the observer's blew up
    np.testing.assert_allclose(run.q[-1], paper.q0, atol=1e-9)  # while the plant stayed at rest


def _fl(paper, **kw):
    control = ControlSettings(controllers=("fl",), **{k: v for k, v in kw.items() if k in ("observer",)})
    scenario = Scenario(paper, Task(), control, sensing=kw.get("sensing", Sensing()),
                        dissipation=kw.get("dissipation", Dissipation()))
    return run_experiment(scenario, progress=False).runs["fl"].metrics


def test_fl_under_encoders_of_2_to_the_20_counts_stays_within_10x_of_the_exact_floor(paper):
    """The noiseless floor (1.35e-6 m after the transient) and 2^20-count encoders on both sides: with
    measured velocities within 10x of it (measured 2.8e-6 m); with velocities from the positions'
    differences through the model observer (300 rad/s) too (measured 3.8e-6 m); fed to the law directly
    the differenced velocities give 1.4e-4 m."""
    exact = _fl(paper)["object_position_error_late_max_m"]
    quantized = _fl(paper, sensing=Sensing(link_counts=1 << 20, motor_counts=1 << 20))
    enc = Sensing(link_counts=1 << 20, motor_counts=1 << 20, velocity="difference")
    observed = _fl(paper, sensing=enc, observer=300.0)["object_position_error_late_max_m"]
    assert 1e-6 < exact < 2e-6
    assert exact < quantized["object_position_error_late_max_m"] < 10 * exact, (quantized, exact)
    assert observed < 10 * exact, (observed, exact)


def test_the_observer_compensates_a_measurement_delay(paper):
    """A delay of 2 samples costs FL about the distance the object moves in 2 ms (measured 8.9e-4 m); the
    observer, predicting through the torques held since the measured sample, brings it back to the
    noiseless floor (measured 1.35e-6 m, as without delay)."""
    exact = _fl(paper)["object_position_error_late_max_m"]
    delayed = _fl(paper, sensing=Sensing(delay=2))["object_position_error_late_max_m"]
    observed = _fl(paper, sensing=Sensing(delay=2), observer=300.0)["object_position_error_late_max_m"]
    assert delayed > 100 * exact
    assert observed < 2 * exact, (observed, exact)


def test_fl_stays_stable_with_spring_damping_it_does_not_model(paper):
    m = _fl(paper, dissipation=Dissipation(spring_damping=2.0))
    assert m["diverged_at_s"] is None and m["object_position_error_late_max_m"] < 1e-3  # measured 1.4e-4 m


def test_scenario_file_sensing_and_plant_tables(tmp_path, paper):
    path = tmp_path / "s.toml"
    path.write_text('[task]\nduration = 0.1\n[sensing]\nlink_counts = 4096\nsigma_dq = 1e-3\n'
                    'velocity = "difference"\ntorque_limit = "effort"\nseed = 4\n'
                    '[plant]\nspring_damping = 0.5\ncoulomb = 0.2\n[control]\nmodel_spread = 0.1\nobserver = 200.0\n')
    s = load_scenario(path, robot=paper)
    assert s.sensing == Sensing(link_counts=4096, sigma_dq=1e-3, velocity="difference", torque_limit="effort", seed=4)
    assert s.dissipation == Dissipation(spring_damping=0.5, coulomb=0.2)
    assert s.control.model_spread == 0.1 and s.control.observer == 200.0
    assert s.describe()["sensing"]["link_counts"] == 4096
    path.write_text("[sensing]\nnoise = 1e-3\n")
    with pytest.raises(ScenarioFileError, match=r"unknown key 'noise'.*sigma_q"):
        load_scenario(path, robot=paper)
    path.write_text("[sensing]\nlink_counts = 1\n")
    with pytest.raises(ScenarioFileError, match="link_counts: encoder counts per revolution must be an integer"):
        load_scenario(path, robot=paper)
    path.write_text("[plant]\nviscous = -1.0\n")
    with pytest.raises(ScenarioFileError, match="viscous.*must be >= 0"):
        load_scenario(path, robot=paper)


def test_random_model_errors_differ_per_parameter_and_follow_the_seed(paper):
    from daejnea.control.model_error import randomly_perturbed_robot

    a = randomly_perturbed_robot(paper, 0.2, np.random.default_rng(1))
    b = randomly_perturbed_robot(paper, 0.2, np.random.default_rng(1))
    c = randomly_perturbed_robot(paper, 0.2, np.random.default_rng(2))
    ka, k0 = a.elastic.stiffness_vector(paper.nv), paper.elastic.stiffness_vector(paper.nv)
    ratios = ka / k0
    assert np.all(np.abs(ratios - 1) <= 0.2) and np.unique(np.round(ratios, 12)).size == paper.nv
    masses = np.array([a.model.inertias[i].mass / paper.model.inertias[i].mass for i in range(1, paper.model.njoints)])
    assert np.all(np.abs(masses - 1) <= 0.2) and masses.std() > 0.01
    assert np.array_equal(ka, b.elastic.stiffness_vector(paper.nv))
    assert not np.array_equal(ka, c.elastic.stiffness_vector(paper.nv))
    with pytest.raises(ParameterError, match=r"model spread -0.1 must be a fraction in \[0, 0.9\)"):
        randomly_perturbed_robot(paper, -0.1, np.random.default_rng(0))


def test_the_simulate_options_set_the_loop(paper):
    """`daejnea simulate`'s loop options land in the scenario's sensing, plant losses and control."""
    from daejnea.cli import build_parser
    from daejnea.cli.options import scenario_from_args

    args = build_parser().parse_args([
        "simulate", "--encoder-counts", "65536", "--noise", "1e-5,1e-3", "--velocity", "difference",
        "--velocity-filter", "150", "--delay", "2", "--torque-limit", "effort", "--observer", "250",
        "--model-spread", "0.05", "--seed", "4", "--hold", "plain", "--spring-damping", "0.5",
        "--friction", "0.1,0.3", "--stiffness-scale", "2"])
    s = scenario_from_args(args)
    assert s.sensing == Sensing(link_counts=65536, motor_counts=65536, sigma_q=1e-5, sigma_theta=1e-5,
                                sigma_dq=1e-3, sigma_dtheta=1e-3, velocity="difference", velocity_filter=150.0,
                                delay=2, torque_limit="effort", seed=4)
    assert s.dissipation == Dissipation(spring_damping=0.5, viscous=0.1, coulomb=0.3)
    c = s.control
    assert (c.observer, c.model_spread, c.model_seed, c.hold_compensation) == (250.0, 0.05, 4, False)
    np.testing.assert_array_equal(s.robot.elastic.stiffness, 2 * paper.elastic.stiffness)
    defaults = build_parser().parse_args(["simulate"])
    plain = scenario_from_args(defaults)
    assert (plain.sensing, plain.dissipation, plain.control, plain.engine) == (
        Sensing(), Dissipation(), ControlSettings(), "own")
