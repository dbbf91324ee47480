"""Friction compensation (daejnea.control.friction): the compensated torque against the sliding law, smooth
through zero velocity; the model spread's draws of the drives' losses; and the late tracking error of the
robust controller with and without compensation on a plant with the robot file's friction."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from daejnea.control.friction import planned_friction
from daejnea.robots import JointLosses
from daejnea.sim.sensing import Sensing

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
#: 20-bit encoders on both sides, differenced velocities, noise, torques saturated at the effort limits
REALISTIC = Sensing(link_counts=2**20, motor_counts=2**20, velocity="difference", sigma_q=1e-5, sigma_theta=1e-5,
                    sigma_dq=1e-3, sigma_dtheta=1e-3, torque_limit="effort", seed=3)
LOSSES = JointLosses(spring_damping=2.0, viscous=[0.5, 0.3], coulomb=[1.0, 0.4], static_friction=[1.3, 0.4],
                     stribeck_velocity=0.05, load_friction=[0.0, 0.01])


def _plan(w, tau_e):
    """A stand-in plan of two joints: its motor velocities ``w`` (T, 2) and elastic torques ``tau_e``."""
    T = w.shape[0]
    theta = np.zeros((T, 3, 2))
    theta[:, 1] = w
    te = np.zeros((T, 3, 2))
    te[:, 0] = tau_e
    return SimpleNamespace(theta=theta, tau_e=te)


def test_away_from_zero_velocity_it_is_the_sliding_law():
    rng = np.random.default_rng(0)
    w = rng.choice([-1.0, 1.0], (50, 2)) * rng.uniform(0.5, 3.0, (50, 2))  # |w| >= 25 x the smoothing velocity
    tau_e = rng.normal(scale=20.0, size=(50, 2))
    f = planned_friction(LOSSES.vectors(2), _plan(w, tau_e), velocity=0.02)
    # the law written out (robots.losses' module docstring)
    level = (np.array([1.0, 0.4]) + np.array([0.3, 0.0]) * np.exp(-(w / 0.05) ** 2)
             + np.array([0.0, 0.01]) * np.abs(tau_e))
    np.testing.assert_allclose(f, np.array([0.5, 0.3]) * w + np.sign(w) * level, rtol=0, atol=1e-15)
    np.testing.assert_allclose(f, LOSSES.vectors(2).sliding(w, tau_e), rtol=0, atol=1e-15)


def test_through_zero_velocity_it_is_smooth():
    """Through a reversal the compensation's slope is bounded by b + (level) / velocity: no step (the sign
    of the exact law), so nothing to chatter."""
    w = np.linspace(-0.1, 0.1, 20001)[:, None] * np.ones((1, 2))
    f = planned_friction(LOSSES.vectors(2), _plan(w, np.zeros_like(w)), velocity=0.02)
    assert np.all(f[10000] == 0.0)  # at rest it adds nothing
    slope = np.abs(np.diff(f, axis=0)) / np.diff(w, axis=0)
    bound = np.array([0.5, 0.3]) + np.array([1.3, 0.4]) / 0.02
    assert np.all(slope <= bound * (1 + 1e-6)), slope.max(axis=0)
    assert planned_friction(JointLosses(spring_damping=2.0).vectors(2), _plan(w, w)) is None  # nothing to add


def test_the_spread_draws_the_losses_after_the_other_parameters(paper_arm):
    from daejnea.control.model_error import randomly_perturbed_robot

    nv = paper_arm.nv
    losses = JointLosses(spring_damping=2.0, viscous=0.5, coulomb=1.0, static_friction=1.3, load_friction=0.01)
    lossy = replace(paper_arm, elastic=replace(paper_arm.elastic, losses=losses))
    a = randomly_perturbed_robot(lossy, 0.1, np.random.default_rng(7))
    b = randomly_perturbed_robot(paper_arm, 0.1, np.random.default_rng(7))
    # the robot's own draws are those of the lossless robot
    np.testing.assert_array_equal(a.elastic.stiffness, b.elastic.stiffness)
    np.testing.assert_array_equal(a.elastic.motor_inertia, b.elastic.motor_inertia)
    assert a.payload == b.payload
    v, v0 = a.elastic.losses.vectors(nv), losses.vectors(nv)
    for name in ("spring_damping", "viscous", "coulomb", "stribeck_velocity", "load_friction"):
        ratio = getattr(v, name) / getattr(v0, name)
        assert np.all(np.abs(ratio - 1) <= 0.1) and np.unique(ratio).size == nv, name  # each joint its own
    excess = (v.static_friction - v.coulomb) / 0.3
    assert np.all(np.abs(excess - 1) <= 0.1)  # the breakaway's excess over Coulomb: static >= coulomb
    # and the scenario's model: the controllers' model carries the perturbed losses
    from daejnea.study.scenario import Scenario

    model = Scenario(lossy).with_options(model_spread=0.1, model_seed=7).control.model(lossy)
    np.testing.assert_array_equal(model.elastic.losses.vectors(nv).coulomb, v.coulomb)


@pytest.mark.parametrize("controller", ["robust"])
def test_compensation_lowers_the_late_error(controller):
    """The light-wrist example with the robot file's friction (damping 2, viscous 0.5, Coulomb 1 on every
    joint), the controllers' model off by up to 10% (friction too), realistic sensing, fixed seeds: the late
    error with compensation is below the one without."""
    from daejnea.study.experiment import run_experiment
    from daejnea.study.scenario import load_scenario, robot_dissipation

    scenario = load_scenario(EXAMPLES / "talos" / "lift_and_turn.toml")
    robot = scenario.robot
    robot = replace(robot, elastic=replace(robot.elastic, losses=JointLosses(spring_damping=2.0, viscous=0.5,
                                                                             coulomb=1.0)))
    # the robot file's losses in the plant (the tanh's velocity 0.05 rad/s: a faster plant for the test)
    plant = replace(robot_dissipation(robot), coulomb_velocity=0.05)
    # the feedforward alone: without the observer that a model with friction turns on by default
    control = replace(scenario.control, robust=replace(scenario.control.robust, disturbance_observer=0.0))
    scenario = replace(scenario, robot=robot, sensing=REALISTIC, dissipation=plant, control=control).with_options(
        controllers=(controller,), model_spread=0.1, model_seed=3)
    late = {}
    for compensate in (False, True):
        run = run_experiment(scenario.with_options(compensate_friction=compensate), progress=False).runs[controller]
        assert run.metrics["diverged_at_s"] is None
        late[compensate] = run.metrics["object_position_error_late_max_m"]
    # measured: 2.6e-4 m without, 9.4e-5 m with (internal force peak 6.6 N and 5.9 N, planned squeeze 5 N)
    assert late[True] < 0.75 * late[False], late


def _motor_run(L, dt=1e-3, n=400, d=0.7, B=0.05, K=200.0, D=0.5):
    """A motor on a spring to a fixed link (``q = 0``), ``B theta'' = tau - K theta - D theta' - d``, under a
    held torque, integrated by SciPy at tight tolerances (a reference independent of the observer's sums);
    returns the observer's estimates (n,) of the constant disturbance ``d`` [N m]."""
    from scipy.integrate import solve_ivp

    from daejnea.control.friction import MotorDisturbanceObserver

    system = SimpleNamespace(B=np.array([B]), K=np.array([K]), losses=SimpleNamespace(spring_damping=np.array([D])))
    obs = MotorDisturbanceObserver(system, L, dt)
    x, out, z = np.array([0.0, 0.0]), [], np.zeros(1)
    for k in range(n):
        r = obs.update(z, z, x[:1], x[1:])
        out.append(r[0])
        tau = 0.5 * np.sin(7.0 * k * dt) + r[0]  # a command that moves the motor, with the estimate added
        obs.held(np.array([tau]))
        sol = solve_ivp(lambda t, y, u=tau: [y[1], (u - K * y[0] - D * y[1] - d) / B], (0, dt), x, rtol=1e-12,
                        atol=1e-14)
        x = sol.y[:, -1]
    return np.array(out)


def test_the_motor_observer_converges_to_the_missing_torque_at_its_bandwidth():
    """Its estimate follows ``r_k = d + (1 - L dt)^k (r_0 - d)`` to the trapezoid's O(dt^2) error of the
    spring's torque over a period."""
    for L in (50.0, 200.0):
        r = _motor_run(L)
        expected = 0.7 * (1.0 - (1.0 - L * 1e-3) ** np.arange(r.size))
        np.testing.assert_allclose(r, expected, rtol=0, atol=2e-3 * 0.7)  # measured: 6.3e-4 N m at L = 200
        assert abs(r[-1] - 0.7) < 1e-3
    from daejnea.control.friction import MotorDisturbanceObserver
    from daejnea.core.errors import ParameterError

    system = SimpleNamespace(B=np.ones(1), K=np.ones(1), losses=SimpleNamespace(spring_damping=np.zeros(1)))
    with pytest.raises(ParameterError, match=r"bandwidth must be in \(0, 1/dt\) = \(0, 1000\)"):
        MotorDisturbanceObserver(system, 1000.0, 1e-3)


def test_the_motor_observer_removes_what_stiction_leaves_to_the_feedback():
    """The light-wrist example on the stick-slip plant (damping 2, viscous 0.5, Coulomb 1, breakaway 1.3 N m in
    the robot file), the controllers' model off by up to 10% (friction too), realistic sensing, seed 0:
    ``robust`` with the compensation alone, and with the motor-side disturbance observer."""
    from daejnea.control.robust import DISTURBANCE_OBSERVER, RobustGains
    from daejnea.study.experiment import run_experiment
    from daejnea.study.scenario import load_scenario

    scenario = load_scenario(EXAMPLES / "talos" / "lift_and_turn.toml")
    losses = JointLosses(spring_damping=2.0, viscous=0.5, coulomb=1.0, static_friction=1.3)
    robot = replace(scenario.robot, elastic=replace(scenario.robot.elastic, losses=losses))
    scenario = replace(scenario, robot=robot, sensing=replace(REALISTIC, seed=0)).with_options(
        controllers=("robust",), model_spread=0.1, model_seed=0)
    metrics = {}
    for observer in (0.0, DISTURBANCE_OBSERVER):
        gains = RobustGains(integral=20.0, disturbance_observer=observer)
        run = replace(scenario, control=replace(scenario.control, robust=gains))
        metrics[observer] = m = run_experiment(run, progress=False).runs["robust"].metrics
        assert m["diverged_at_s"] is None
    late = {k: m["object_position_error_late_max_m"] for k, m in metrics.items()}
    force = {k: m["internal_force_error_max_N"] for k, m in metrics.items()}
    # measured: 2.9e-4 m and 3.9e-5 m; the squeeze 1.56 N and 0.66 N off the plan's 5 N
    assert late[DISTURBANCE_OBSERVER] < 1.5e-4 and late[DISTURBANCE_OBSERVER] < 0.3 * late[0.0], late
    assert force[DISTURBANCE_OBSERVER] < 1.0, force


def test_the_observer_is_on_by_default_when_the_model_has_drive_friction():
    """``disturbance_observer`` None (the default): the observer at ``DISTURBANCE_OBSERVER`` when the
    controller's model has drive friction, none without it; 0 turns it off."""
    from daejnea.control.robust import DISTURBANCE_OBSERVER, RobustGains, RobustTracking
    from daejnea.planning.planner import Planner
    from daejnea.robots import load_robot
    from daejnea.study.scenario import Scenario

    robot = load_robot("paper")
    dry = replace(robot, elastic=replace(robot.elastic, losses=JointLosses(viscous=0.5, coulomb=1.0)))
    for arm, on in ((robot, False), (dry, True)):
        system = arm.closed_chain()
        plan = Planner(system).plan(Scenario(arm).task.motion.trajectory(system.object_pose(arm.q0)),
                                    np.arange(0, 0.0101, 1e-3))
        default = RobustTracking(system, plan, 1e-3)
        assert (default.observer is not None) == on
        if on:
            assert default.observer.bandwidth == DISTURBANCE_OBSERVER
        assert RobustTracking(system, plan, 1e-3, RobustGains(disturbance_observer=0.0)).observer is None
