"""The compiled closed loop (loop.hpp) against the Python loop, its reference: the same numbers to 1e-12 on
each compiled controller, each sensing option, the plant's losses and a push (the paper's robot, short runs)."""

from __future__ import annotations

import logging
from dataclasses import replace

import numpy as np
import pytest

from daejnea.control.robust import DISTURBANCE_OBSERVER, RobustGains
from daejnea.core.errors import ParameterError
from daejnea.robots import load_robot
from daejnea.sim.loop import LOOP_ENV, Push
from daejnea.sim.plant import Dissipation
from daejnea.sim.sensing import Sensing
from daejnea.study import ControlSettings, Scenario, Task, run_experiment

TOL = 1e-12


@pytest.fixture(scope="module")
def paper():
    return load_robot("paper", visuals=False)


def _close(a, b, what):
    a, b = np.asarray(a, float), np.asarray(b, float)
    assert a.shape == b.shape, (what, a.shape, b.shape)
    scale = max(1.0, float(np.abs(b[np.isfinite(b)]).max(initial=0.0)))
    np.testing.assert_allclose(a, b, rtol=TOL, atol=TOL * scale, err_msg=what)


def _both(scenario, monkeypatch, caplog):
    """The scenario's runs in the compiled loop and in the Python loop (``DAEJNEA_LOOP=python``)."""
    with caplog.at_level(logging.DEBUG, logger="daejnea.sim.loop"):
        caplog.clear()
        compiled = run_experiment(scenario, progress=False)
        used = [r.getMessage() for r in caplog.records if r.name == "daejnea.sim.loop"]
    monkeypatch.setenv(LOOP_ENV, "python")
    python = run_experiment(scenario, progress=False)
    monkeypatch.delenv(LOOP_ENV)
    return compiled, python, used


def _same_runs(compiled, python):
    assert compiled.runs.keys() == python.runs.keys()
    for name, c in compiled.runs.items():
        p = python.runs[name]
        for field in ("t", "q", "dq", "theta", "tau", "F", "object_pose", "object_V"):
            _close(getattr(c, field), getattr(p, field), f"{name}: {field}")
        assert c.metrics.keys() == p.metrics.keys()
        for key, value in p.metrics.items():
            if key == "wall_time_s":
                continue
            if isinstance(value, float):
                _close(c.metrics[key], value, f"{name}: metrics {key}")
            else:
                assert c.metrics[key] == value, (name, key)
        assert c.log.keys() == p.log.keys()
        for key, value in p.log.items():
            if isinstance(value, np.ndarray) and value.dtype.kind == "f":
                _close(c.log[key], value, f"{name}: log {key}")
            else:
                assert np.array_equal(np.asarray(c.log[key]), np.asarray(value)), (name, key)


SENSING = {
    "exact": Sensing(),
    "noise": Sensing(sigma_q=1e-5, sigma_theta=2e-5, sigma_dq=1e-3, sigma_dtheta=3e-3, seed=3),
    "encoders, differenced": Sensing(link_counts=1 << 16, motor_counts=1 << 18, velocity="difference"),
    "noise, encoders, differenced, filter": Sensing(link_counts=1 << 20, motor_counts=1 << 20, sigma_q=1e-5,
                                                    sigma_dq=1e-3, velocity="difference", velocity_filter=200.0,
                                                    seed=1),
    "delay": Sensing(delay=3, sigma_q=1e-5, seed=2),
    "torque limit": Sensing(torque_limit=60.0),
    "torque rate": Sensing(torque_rate=2000.0),
    "torque limit and rate, per joint": Sensing(torque_limit=tuple(40.0 + 5 * k for k in range(14)),
                                                torque_rate=tuple(1000.0 + 100 * k for k in range(14)),
                                                sigma_q=1e-5, seed=5),
}


@pytest.mark.parametrize("name", list(SENSING))
def test_robust_compiled_equals_python_under_each_sensing_option(paper, monkeypatch, caplog, name):
    scenario = Scenario(paper, Task(duration=0.15), ControlSettings(controllers=("robust",)),
                        sensing=SENSING[name])
    compiled, python, used = _both(scenario, monkeypatch, caplog)
    assert used == ["simulate: the compiled loop"]
    _same_runs(compiled, python)


@pytest.mark.parametrize("controller", ["fl", "ct"])
def test_fl_and_ct_compiled_equal_python_with_sensing_losses_and_model_error(paper, monkeypatch, caplog,
                                                                           controller):
    sensing = Sensing(link_counts=1 << 20, motor_counts=1 << 20, sigma_q=1e-6, sigma_dq=1e-4, velocity="difference",
                      delay=1, torque_limit="effort", torque_rate=5000.0, seed=4)
    losses = Dissipation(spring_damping=1.0, viscous=0.2, coulomb=0.5, static_friction=0.7)
    scenario = Scenario(paper, Task(duration=0.1), ControlSettings(controllers=(controller,), model_error=0.05),
                        sensing=sensing, dissipation=losses)
    compiled, python, used = _both(scenario, monkeypatch, caplog)
    assert used == ["simulate: the compiled loop"]
    _same_runs(compiled, python)


def test_exact_runs_of_every_compiled_controller_and_a_push(paper, monkeypatch, caplog):
    push = Push(t=0.03, duration=0.04, force=(0.0, 0.0, -30.0), torque=(1.0, 0.0, 0.0))
    scenario = Scenario(paper, Task(duration=0.1, push=push), ControlSettings(controllers=("fl", "ct", "robust")))
    compiled, python, used = _both(scenario, monkeypatch, caplog)
    assert used == ["simulate: the compiled loop"] * 3
    _same_runs(compiled, python)
    assert compiled.runs["robust"].metrics["push_deflection_max_m"] > 0.0


def test_a_divergence_ends_both_loops_at_the_same_sample(paper, monkeypatch, caplog):
    """Computed torque on the paper's elastic arms diverges (at 0.579 s): both loops keep the same samples."""
    scenario = Scenario(paper, Task(duration=0.6), ControlSettings(controllers=("ct",)))
    compiled, python, used = _both(scenario, monkeypatch, caplog)
    assert used == ["simulate: the compiled loop"]
    assert compiled.runs["ct"].metrics["diverged_at_s"] == pytest.approx(0.579, abs=5e-4)
    _same_runs(compiled, python)


def test_the_robots_torque_rate_and_the_first_command_from_the_holding_torque(paper, monkeypatch, caplog):
    """"robot": the robot file's torque_rate limits; each command moves at most rate dt from the previous one,
    the first from the plant's initial holding torque."""
    rates = np.linspace(800.0, 2100.0, paper.nv)
    robot = replace(paper, limits=replace(paper.limits, torque_rate=rates))
    scenario = Scenario(robot, Task(duration=0.1), ControlSettings(controllers=("robust",)),
                        sensing=Sensing(torque_rate="robot"))
    compiled, python, used = _both(scenario, monkeypatch, caplog)
    assert used == ["simulate: the compiled loop"]
    _same_runs(compiled, python)
    run = compiled.runs["robust"]
    steps = np.abs(np.diff(run.tau[:-1], axis=0))
    assert np.all(steps <= rates * 1e-3 * (1 + 1e-12)) and np.any(steps >= rates * 1e-3 * (1 - 1e-12))
    from daejnea.sim.plant import ElasticPlant

    plant = ElasticPlant(compiled.planned.system.system)
    tau0 = plant.static_torque(robot.q0, hand_wrenches=compiled.plan.F[0, 0])[0]
    assert np.all(np.abs(run.tau[0] - tau0) <= rates * 1e-3 * (1 + 1e-12))
    free = run_experiment(replace(scenario, sensing=Sensing(torque_rate=np.inf)), progress=False).runs["robust"]
    # the default follows the robot file's limits, as "robot" does
    default = run_experiment(replace(scenario, sensing=Sensing()), progress=False).runs["robust"]
    assert np.array_equal(default.tau, run.tau)
    assert np.abs(free.tau[0] - tau0).max() > 10 * rates.max() * 1e-3  # the limit acts at the first command


@pytest.mark.parametrize("controller, sensing", [
    ("robust", Sensing(sigma_q=1e-5, sigma_dq=1e-3, seed=6)),
    ("fl", Sensing(link_counts=1 << 20, motor_counts=1 << 20, velocity="difference", delay=2, sigma_q=1e-6,
                   torque_rate=4000.0, seed=8)),
])
def test_the_model_observer_compiled_equals_python(paper, monkeypatch, caplog, controller, sensing):
    scenario = Scenario(paper, Task(duration=0.08), ControlSettings(controllers=(controller,), observer=300.0,
                                                                    model_error=0.05), sensing=sensing)
    compiled, python, used = _both(scenario, monkeypatch, caplog)
    assert used == ["simulate: the compiled loop"]
    _same_runs(compiled, python)


@pytest.mark.parametrize("options, reason", [
    ({}, "the controller (function) has no compiled law"),
    ({"jerk": True}, "the jerk is logged"),
])
def test_the_python_loop_runs_what_is_not_compiled(paper, caplog, options, reason):
    """What the compiled loop does not take is left to the Python loop, which says why at debug level."""
    from daejnea.sim.plant import ElasticPlant

    plant = ElasticPlant(paper.closed_chain())
    with caplog.at_level(logging.DEBUG, logger="daejnea.sim.loop"):
        plant.simulate(paper.q0, duration=0.005, controller=lambda t, *x: np.zeros(paper.nv), **options)
    assert [r.getMessage() for r in caplog.records if r.name == "daejnea.sim.loop"] == [
        f"simulate: the Python loop ({reason})"]


def test_loop_compiled_refuses_what_is_not_compiled(paper):
    from daejnea.sim.plant import ElasticPlant

    plant = ElasticPlant(paper.closed_chain())
    q0 = paper.q0
    with pytest.raises(ParameterError, match="loop = \"compiled\" but the controller \\(function\\) has no "
                                             "compiled law"):
        plant.simulate(q0, duration=0.01, controller=lambda t, *x: np.zeros(paper.nv), loop="compiled")
    with pytest.raises(ParameterError, match="loop 'c' is not one of auto, compiled, python"):
        plant.simulate(q0, duration=0.01, controller=lambda t, *x: np.zeros(paper.nv), loop="c")


@pytest.mark.parametrize("rate, message", [
    (-1.0, "torque_rate: None, \"robot\", or positive torque rates [N m/s] (inf: unlimited), got -1.0"),
    ("urdf", "torque_rate: None, \"robot\", or positive torque rates"),
])
def test_bad_torque_rates_say_what_is_valid(rate, message):
    with pytest.raises(ParameterError) as err:
        Sensing(torque_rate=rate)
    assert message in str(err.value)


def test_the_push_force_is_the_object_jacobian_transposed(paper):
    """The compiled push (J_obj(q)^T W, loop.hpp) against Pinocchio's frame Jacobian of the object."""
    import pinocchio as pin

    from daejnea.sim.plant import ElasticPlant

    plant = ElasticPlant(paper.closed_chain())
    rng = np.random.default_rng(7)
    q = paper.q0 + 0.1 * rng.standard_normal(paper.nv)
    W = np.array([3.0, -20.0, 7.0, 1.5, -0.5, 2.0])
    x = np.concatenate([q, rng.standard_normal(paper.nv), q + 0.01, rng.standard_normal(paper.nv)])
    tau = rng.standard_normal(paper.nv)
    obj = plant.model.getFrameId("object")
    J = pin.computeFrameJacobian(plant.model, plant.data, q, obj, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
    plant.kernel.set_push(np.ascontiguousarray(J.T @ W), W)
    reference = plant.derivative(x, tau)
    plant.kernel.clear_push()
    free = plant.derivative(x, tau)
    plant.set_push(q, W)
    pushed = plant.derivative(x, tau)
    assert np.abs(reference - free).max() > 1e-3
    _close(pushed, reference, "q'' under the push")


FORCE = {"force_weight": 30.0, "force_integral": 40.0}
#: robust's options that the compiled law takes: the motor-side disturbance observer (on a plant with friction the
#: model misses), the wrist force sensors (noise from their own generator, delayed like the encoders), both, the
#: observer behind a torque limit (its input the torque applied), the bumpless start
ROBUST_OPTIONS = {
    "observer": (RobustGains(disturbance_observer=DISTURBANCE_OBSERVER), Sensing(sigma_q=1e-5, sigma_dq=1e-3, seed=3)),
    "wrist sensors": (RobustGains(**FORCE), Sensing(wrist_sensor=0.1, delay=1, sigma_q=1e-5, seed=2)),
    "observer and wrist sensors": (RobustGains(disturbance_observer=DISTURBANCE_OBSERVER, **FORCE),
                                   Sensing(wrist_sensor=0.2, sigma_theta=1e-5, seed=5)),
    "observer, torque limit": (RobustGains(disturbance_observer=DISTURBANCE_OBSERVER), Sensing(torque_limit=25.0)),
    "bumpless": (RobustGains(bumpless=True), Sensing(sigma_q=1e-5, seed=7)),
    "bumpless, observer, wrist sensors, torque limit": (
        RobustGains(bumpless=True, disturbance_observer=DISTURBANCE_OBSERVER, **FORCE),
        Sensing(wrist_sensor=0.1, torque_limit=25.0, delay=2, seed=9)),
    "wrist sensors, sensed state": (RobustGains(sensed_state=True, **FORCE),
                                    Sensing(wrist_sensor=0.1, delay=1, sigma_q=1e-5, seed=4)),
    "observer, wrist sensors, sensed state": (
        RobustGains(sensed_state=True, disturbance_observer=DISTURBANCE_OBSERVER, **FORCE),
        Sensing(wrist_sensor=0.2, sigma_theta=1e-5, seed=6)),
}


@pytest.mark.parametrize("name", list(ROBUST_OPTIONS))
def test_robust_options_compiled_equal_python(paper, monkeypatch, caplog, name):
    gains, sensing = ROBUST_OPTIONS[name]
    losses = Dissipation(viscous=0.3, coulomb=0.8, static_friction=1.0)
    scenario = Scenario(paper, Task(duration=0.08, squeeze=4.0),
                        ControlSettings(controllers=("robust",), robust=gains, model_error=0.05),
                        sensing=sensing, dissipation=losses)
    compiled, python, used = _both(scenario, monkeypatch, caplog)
    assert used == ["simulate: the compiled loop"]
    _same_runs(compiled, python)
    if "limit" in name:  # the limit acts (the paper's gravity torques are above 25 N m)
        assert compiled.runs["robust"].metrics["saturated_fraction"] > 0.0


def test_robust_reading_the_wrenches_without_sensing_compiled_equals_python(paper):
    """A bare controller (no sensing chain) with the wrist sensors, the observer and the bumpless start: the
    compiled loop passes it the plant's hand wrenches of each sample, as the Python loop does."""
    from daejnea.control.robust import RobustTracking
    from daejnea.planning.planner import Planner
    from daejnea.sim.plant import ElasticPlant

    system = paper.closed_chain()
    planner = Planner(system, squeeze=4.0)
    plan = planner.plan(Scenario(paper).task.motion.trajectory(system.object_pose(paper.q0)),
                        np.arange(0, 0.0405, 1e-3))
    plant = ElasticPlant(system)
    tau0, theta0 = plant.static_torque(paper.q0, hand_wrenches=plan.F[0, 0])
    gains = RobustGains(bumpless=True, disturbance_observer=DISTURBANCE_OBSERVER, **FORCE)
    runs = {}
    for loop in ("compiled", "python"):
        ctrl = RobustTracking(system, plan, 1e-3, gains, wrench_sensor=True, held_torque=tau0 + 0.3)
        runs[loop] = plant.simulate(paper.q0, theta0=theta0, duration=0.04, controller=ctrl, loop=loop)
    for field in ("q", "dq", "theta", "dtheta", "tau", "F"):
        _close(getattr(runs["compiled"], field), getattr(runs["python"], field), field)
