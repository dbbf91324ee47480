"""The compiled loop's per-sample records (the link acceleration, the hand wrenches, the object's pose and
velocity, the closure errors) against the Python loop's, and the plant's period taking its first stage from
the record: the same states to the bit as a period that evaluates it (the paper's robot, short runs)."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from daejnea.control.robust import RobustGains
from daejnea.robots import load_robot
from daejnea.sim.loop import LOOP_ENV, Push
from daejnea.sim.plant import Dissipation, ElasticPlant
from daejnea.sim.sensing import Sensing
from daejnea.study import ControlSettings, Scenario, Task, run_experiment

TOL = 1e-12
RECORDS = ("ddq", "F", "object_pose", "object_V", "closure_position", "closure_velocity")
STATES = ("t", "q", "dq", "theta", "dtheta", "tau")


@pytest.fixture(scope="module")
def paper():
    return load_robot("paper", visuals=False)


def _simulations(scenario, monkeypatch, *, unrecorded: list | None = None, log: list | None = None) -> list:
    """The plant's simulations of the scenario's runs (their controllers appended to ``log``); with
    ``unrecorded`` (the simulations of a first experiment), each run without the per-sample diagnostics
    (handing the experiment the first one's records in their place)."""
    from dataclasses import replace

    original = ElasticPlant.simulate
    sims: list = []
    controllers: list = []

    def simulate(self, *args, **options):
        if unrecorded is None:
            sim = original(self, *args, **options)
            sims.append(sim)
            controllers.append(options["controller"])
            return sim
        sim = original(self, *args, **dict(options, diagnostics=False))
        sims.append(sim)
        first = unrecorded[len(sims) - 1]
        return replace(sim, F=first.F, object_pose=first.object_pose, object_V=first.object_V)

    monkeypatch.setattr(ElasticPlant, "simulate", simulate)
    run_experiment(scenario, progress=False)
    monkeypatch.setattr(ElasticPlant, "simulate", original)
    if log is not None:
        log.extend(controllers)
    return sims


def _close(a, b, what):
    a, b = np.asarray(a, float), np.asarray(b, float)
    assert a.shape == b.shape, (what, a.shape, b.shape)
    assert np.isfinite(b).all(), what
    scale = max(1.0, float(np.abs(b).max(initial=0.0)))
    np.testing.assert_allclose(a, b, rtol=TOL, atol=TOL * scale, err_msg=what)


SCENARIOS = {
    "sensed robust, a push": (Task(duration=0.08, push=Push(t=0.02, duration=0.03, force=(0.0, 0.0, -30.0),
                                                            torque=(1.0, 0.0, 0.0))),
                              ControlSettings(controllers=("robust",)),
                              Sensing(sigma_q=1e-5, sigma_dq=1e-3, link_counts=1 << 20, velocity="difference",
                                      seed=4), None),
    "fl and ct, stick-slip friction": (Task(duration=0.06), ControlSettings(controllers=("fl", "ct"),
                                                                            model_error=0.05),
                                       Sensing(torque_limit=60.0),
                                       Dissipation(spring_damping=1.0, viscous=0.2, coulomb=0.5,
                                                   static_friction=0.7)),
    "robust on wrist sensors": (Task(duration=0.05),
                                ControlSettings(controllers=("robust",),
                                                robust=RobustGains(force_weight=30.0, force_integral=40.0)),
                                Sensing(wrist_sensor=0.1, sigma_q=1e-5, seed=2), None),
}


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_the_compiled_records_equal_the_python_loops(paper, monkeypatch, caplog, name):
    task, control, sensing, losses = SCENARIOS[name]
    scenario = Scenario(paper, task, control, sensing=sensing, dissipation=losses)
    ours: list = []
    theirs: list = []
    with caplog.at_level(logging.DEBUG, logger="daejnea.sim.loop"):
        compiled = _simulations(scenario, monkeypatch, log=ours)
    assert [r.getMessage() for r in caplog.records if r.name == "daejnea.sim.loop"] == [
        "simulate: the compiled loop"] * len(control.controllers)
    monkeypatch.setenv(LOOP_ENV, "python")
    python = _simulations(scenario, monkeypatch, log=theirs)
    monkeypatch.delenv(LOOP_ENV)
    assert len(compiled) == len(python) == len(control.controllers)
    for c, p in zip(compiled, python, strict=True):
        assert c.t.size == p.t.size == round(task.duration / task.dt) + 1
        for field in STATES + RECORDS:
            _close(getattr(c, field), getattr(p, field), f"{name}: {field}")
    for c, p in zip(ours, theirs, strict=True):  # the sensed controllers' logs: as arrays, and call by call
        a, b = c.measured_arrays(), p.measured_arrays()
        assert a is not None and b is not None and len(a) == len(b) == 6
        for x, y in zip(a, b, strict=True):
            _close(x, y, f"{name}: measured")
        assert len(c.measured) == len(p.measured) == a[0].size
        for row, other in zip(c.measured, p.measured, strict=True):
            assert isinstance(row[0], float) and row[0] == other[0]
            for x, y in zip(row[1:], other[1:], strict=True):
                _close(x, y, f"{name}: measured row")


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_a_recorded_run_steps_as_an_unrecorded_one_to_the_bit(paper, monkeypatch, name):
    """The period's first stage taken from the sample's record gives the states of a run that records nothing
    (and so evaluates every stage), bit for bit."""
    task, control, sensing, losses = SCENARIOS[name]
    scenario = Scenario(paper, task, control, sensing=sensing, dissipation=losses)
    recorded = _simulations(scenario, monkeypatch)
    bare = _simulations(scenario, monkeypatch, unrecorded=recorded)
    assert len(recorded) == len(bare) == len(control.controllers)
    for r, b in zip(recorded, bare, strict=True):
        assert np.isnan(b.ddq).all() and b.F is None
        for field in STATES:
            assert np.array_equal(getattr(r, field), getattr(b, field)), (name, field)
