"""The passivity controller in the compiled closed loop (loop.hpp, PassivityLaw) against the Python loop, its
reference: the same numbers to 1e-12 on every record with each of the controller's options (its integrals, the
torque feedback), each sensing option, the model observer, the plant's losses, a model error and a push (the
paper's robot, short runs)."""

from __future__ import annotations

import logging

import numpy as np
import pytest
from test_compiled_loop import SENSING, _both, _close, _same_runs
from test_loop_records import RECORDS, STATES, _simulations

from daejnea.control.passivity import PassivityControl, PassivityGains
from daejnea.robots import load_robot
from daejnea.sim.loop import LOOP_ENV, Push
from daejnea.sim.plant import Dissipation, ElasticPlant
from daejnea.sim.sensing import Sensing
from daejnea.study import ControlSettings, Scenario, Task
from daejnea.study.task import SinusoidMotion

COMPILED = ["simulate: the compiled loop"]
FIELDS = ("q", "dq", "theta", "dtheta", "tau", "ddq", "F", "object_pose", "object_V", "closure_position",
          "closure_velocity")


@pytest.fixture(scope="module")
def paper():
    return load_robot("paper", visuals=False)


@pytest.mark.parametrize("name", list(SENSING))
def test_passivity_compiled_equals_python_under_each_sensing_option(paper, monkeypatch, caplog, name):
    scenario = Scenario(paper, Task(duration=0.1), ControlSettings(controllers=("passivity",)), sensing=SENSING[name])
    compiled, python, used = _both(scenario, monkeypatch, caplog)
    assert used == COMPILED
    _same_runs(compiled, python)


#: the controller's options: its two integrals (each alone, none), the torque feedback (with and without them)
OPTIONS = {
    "no integrals": PassivityGains(integral=0.0, force_integral=0.0),
    "the tracking integral alone": PassivityGains(integral=8.0, force_integral=0.0),
    "the internal-force loop alone": PassivityGains(integral=0.0, force_integral=40.0),
    "torque feedback": PassivityGains(torque_feedback=2.0),
    "torque feedback, no integrals": PassivityGains(torque_feedback=0.5, integral=0.0, force_integral=0.0),
}


@pytest.mark.parametrize("name", list(OPTIONS))
def test_passivity_options_compiled_equal_python(paper, monkeypatch, caplog, name):
    """With noise, differenced encoders, a delay and the torque limited in size and rate, a squeeze, the plant's
    losses (stick-slip friction) and the controllers' model 5% off."""
    sensing = Sensing(link_counts=1 << 20, motor_counts=1 << 20, sigma_q=1e-5, sigma_dq=1e-3, velocity="difference",
                      delay=1, torque_limit=25.0, torque_rate=5000.0, seed=4)
    losses = Dissipation(spring_damping=1.0, viscous=0.2, coulomb=0.5, static_friction=0.7)
    scenario = Scenario(paper, Task(duration=0.08, squeeze=4.0),
                        ControlSettings(controllers=("passivity",), passivity=OPTIONS[name], model_error=0.05),
                        sensing=sensing, dissipation=losses)
    compiled, python, used = _both(scenario, monkeypatch, caplog)
    assert used == COMPILED
    _same_runs(compiled, python)
    assert compiled.runs["passivity"].metrics["saturated_fraction"] > 0.0  # the limit acts (gravity's > 25 N m)


@pytest.mark.parametrize("name, task, control, sensing", [
    ("a push on the moving object", Task(duration=0.1, push=Push(t=0.02, duration=0.04, force=(0.0, 0.0, -30.0),
                                                                 torque=(1.0, 0.0, 0.0))),
     ControlSettings(controllers=("passivity",)), Sensing(sigma_q=1e-5, sigma_dq=1e-3, seed=6)),
    # the plan at rest: the integrals hold
    ("a push at rest", Task(duration=0.08, motion=SinusoidMotion(amplitude=0.0),
                            push=Push(t=0.01, duration=0.03, force=(10.0, 0.0, 0.0))),
     ControlSettings(controllers=("passivity",), passivity=PassivityGains(torque_feedback=1.0)), Sensing()),
    ("the model observer", Task(duration=0.08),
     ControlSettings(controllers=("passivity",), observer=300.0, model_error=0.05),
     Sensing(link_counts=1 << 20, motor_counts=1 << 20, velocity="difference", delay=2, sigma_q=1e-6,
             torque_rate=4000.0, seed=8)),
    # passivity reads no wrist sensors: their option leaves its run compiled and as it was
    ("wrist sensors", Task(duration=0.06), ControlSettings(controllers=("passivity",)),
     Sensing(wrist_sensor=0.1, sigma_q=1e-5, seed=2)),
])
def test_passivity_pushed_observed_and_beside_wrist_sensors_compiled_equals_python(paper, monkeypatch, caplog, name,
                                                                                   task, control, sensing):
    scenario = Scenario(paper, task, control, sensing=sensing)
    compiled, python, used = _both(scenario, monkeypatch, caplog)
    assert used == COMPILED
    _same_runs(compiled, python)
    if task.push is not None:
        assert compiled.runs["passivity"].metrics["push_deflection_max_m"] > 1e-5


def test_the_compiled_records_and_the_sensed_log_equal_the_python_loops(paper, monkeypatch, caplog):
    """Every per-sample record of the plant's simulation (the state, the torque, the link acceleration, the hand
    wrenches, the object's pose and velocity, the closure errors) and the sensed controller's log."""
    push = Push(t=0.02, duration=0.03, force=(0.0, 0.0, -30.0), torque=(1.0, 0.0, 0.0))
    scenario = Scenario(paper, Task(duration=0.06, push=push),
                        ControlSettings(controllers=("passivity",), passivity=PassivityGains(torque_feedback=1.0)),
                        sensing=Sensing(sigma_q=1e-5, sigma_dq=1e-3, link_counts=1 << 20, velocity="difference",
                                        velocity_filter=150.0, seed=4))
    ours: list = []
    theirs: list = []
    with caplog.at_level(logging.DEBUG, logger="daejnea.sim.loop"):
        compiled = _simulations(scenario, monkeypatch, log=ours)
    assert [r.getMessage() for r in caplog.records if r.name == "daejnea.sim.loop"] == COMPILED
    monkeypatch.setenv(LOOP_ENV, "python")
    python = _simulations(scenario, monkeypatch, log=theirs)
    monkeypatch.delenv(LOOP_ENV)
    (c,), (p,) = compiled, python
    assert c.t.size == p.t.size == 61
    for field in STATES + RECORDS:
        _close(getattr(c, field), getattr(p, field), field)
    a, b = ours[0].measured_arrays(), theirs[0].measured_arrays()
    assert a is not None and b is not None and a[0].size == b[0].size == 60
    for x, y in zip(a, b, strict=True):
        _close(x, y, "measured")


def test_the_compiled_law_starts_from_where_the_controller_is(paper):
    """A controller that has run (its integrals and correction tau_c moved) continues in the compiled loop as in
    the Python loop, on every record of the plant's simulation (a bare controller, no sensing)."""
    from daejnea.planning.planner import Planner

    system = paper.closed_chain()
    planner = Planner(system, squeeze=4.0)
    plan = planner.plan(Scenario(paper).task.motion.trajectory(system.object_pose(paper.q0)),
                        np.arange(0, 0.0405, 1e-3), progress=False)
    plant = ElasticPlant(system)
    tau0, theta0 = plant.static_torque(paper.q0, hand_wrenches=plan.F[0, 0])
    runs, corrections = {}, {}
    for loop in ("compiled", "python"):
        ctrl = PassivityControl(system, plan, 1e-3, PassivityGains(integral=8.0, force_integral=40.0,
                                                                   torque_feedback=1.0))
        first = plant.simulate(paper.q0, theta0=theta0, duration=0.02, controller=ctrl, loop="python")
        corrections[loop] = ctrl.correction
        runs[loop] = plant.simulate(first.q[-1], first.dq[-1], first.theta[-1], first.dtheta[-1], duration=0.04,
                                    controller=ctrl, loop=loop)
    assert np.abs(corrections["python"]).max() > 1e-3  # the integrals have moved before the second run
    for field in FIELDS:
        _close(getattr(runs["compiled"], field), getattr(runs["python"], field), field)


def test_a_bad_design_array_is_refused_in_one_line(paper):
    from daejnea import _kernels as kn

    nv, T = paper.nv, 3
    z = np.zeros
    with pytest.raises(ValueError, match=r"^PassivityLaw: expected ff \(T, nv\), qd, thd \(T, 2, nv\)"):
        kn.PassivityLaw(z((T, nv)), z((T, 2, nv)), z((T, 2, nv)), z(T), z((T, nv)), z(nv), z(nv), z((nv, nv)),
                        z((nv, nv)), z((nv, 4)), z((4, nv)), z((6, nv)), z((nv, 6)), z(4), z(5), z(nv), -1, 1e-3, 0.0)



def test_a_plan_that_does_not_start_at_zero_is_refused_as_the_python_loop_refuses_it(paper):
    from dataclasses import replace

    from daejnea.core.errors import ParameterError
    from daejnea.planning.planner import Planner

    system = paper.closed_chain()
    trajectory = Scenario(paper).task.motion.trajectory(system.object_pose(paper.q0))
    plan = Planner(system).plan(trajectory, np.arange(0, 0.0105, 1e-3), progress=False)
    late = replace(plan, t=plan.t + 0.5)
    plant = ElasticPlant(system)
    with pytest.raises(ParameterError, match=r"called at t = 0.0 s, which is not a sample of its plan \(t = 0.5"):
        plant.simulate(paper.q0, duration=0.005, controller=PassivityControl(system, late, 1e-3))
    with pytest.raises(ParameterError, match=r"loop = \"compiled\" but the controller \(PassivityControl\) has "
                                             r"options or a plan its compiled law does not take"):
        plant.simulate(paper.q0, duration=0.005, controller=PassivityControl(system, late, 1e-3), loop="compiled")
