"""A plan's dynamics on another plan's IK levels (``Planner.replan``): equal to the full plan of the same
perturbed model, used by a run whose controllers' model differs in its dynamic parameters alone; a robot of
other kinematics is planned anew."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pinocchio as pin
import pytest

from daejnea.control.model_error import perturbed_robot, randomly_perturbed_robot
from daejnea.core.errors import ParameterError
from daejnea.planning.planner import PLAN_KEYS, Planner
from daejnea.planning.trajectory import SinusoidalTrajectory
from daejnea.robots import load_robot
from daejnea.robots.contact import GraspContact, HandContact
from daejnea.study.experiment import run_experiment
from daejnea.study.scenario import Scenario

DT = 1e-3
TIMES = np.arange(0.0, 0.1 + DT / 2, DT)
SQUEEZE = 20.0


@pytest.fixture(scope="module")
def paper():
    return load_robot("paper", visuals=False)


def _motion(planner):
    return SinusoidalTrajectory(planner.initial_object_pose(), amplitude=[0.02, 0.03, 0.04],
                                frequency=[0.5, 0.7, 1.0], rotation_axis=[0.3, -0.5, 1.0],
                                rotation_amplitude=0.3, rotation_frequency=0.8)


def _planners(robot, model):
    """The robot's planner and the model's (its closed chain on the robot's grasp and gravity)."""
    nominal = Planner(robot.closed_chain(), squeeze=SQUEEZE)
    system = nominal.system
    own = Planner(model.closed_chain(system.grasp, gravity=system.gravity), squeeze=SQUEEZE)
    return nominal, own


def _assert_same_plan(a, b):
    for key in (*PLAN_KEYS, "closure_residual"):
        x, y = getattr(a, key), getattr(b, key)
        if x.dtype.kind in "fc":
            scale = max(1.0, float(np.max(np.abs(y))))
            np.testing.assert_allclose(x, y, rtol=0.0, atol=1e-12 * scale, err_msg=key)
        else:
            np.testing.assert_array_equal(x, y, err_msg=key)


@pytest.mark.parametrize("seed", [0, 1])
def test_the_dynamics_on_the_shared_ik_levels_equal_the_perturbed_models_own_plan(paper, seed):
    """Every dynamic parameter off by its own +-10% (links, payload, K, B): the replanned plan equals the
    model's own full plan (IK and DA-EJNEA) to 1e-12 of each array's size, and its dynamics differ from the
    nominal plan's (the model error is there)."""
    model = randomly_perturbed_robot(paper, 0.1, np.random.default_rng(seed))
    nominal, own = _planners(paper, model)
    assert own.same_kinematics(nominal) and nominal.same_kinematics(own)
    motion = _motion(nominal)
    planned = nominal.plan(motion, TIMES)
    full = own.plan(motion, TIMES)
    replanned = own.replan(planned, nominal)
    _assert_same_plan(replanned, full)
    np.testing.assert_array_equal(replanned.q, planned.q)
    np.testing.assert_array_equal(replanned.stiffness, own.system.K)
    assert np.max(np.abs(replanned.tau - planned.tau)) > 1e-3 * np.max(np.abs(planned.tau))


def test_a_grasp_held_by_friction_replans_its_wrenches_and_margins(paper):
    """With contacts held by friction the wrenches are the friction grasp's least squeeze, per sample: the
    replanned wrenches, torques and cone margins are the model's own plan's."""
    contact = GraspContact("friction", 0.8, 0.5, math.inf, (HandContact("patch", pad=(0.04, 0.05)), HandContact()))
    held = dataclasses.replace(paper, contact=contact)
    model = perturbed_robot(held, 0.08)
    nominal, own = _planners(held, model)
    assert own.held is not None
    times = TIMES[:41]
    planned = nominal.plan(_motion(nominal), times)
    full = own.plan(_motion(nominal), times)
    replanned = own.replan(planned, nominal)
    _assert_same_plan(replanned, full)
    np.testing.assert_allclose(replanned.cone_margin, full.cone_margin, rtol=0, atol=1e-12 * SQUEEZE)


def _moved_joint(robot, dz: float):
    """``robot`` with one joint's placement moved by ``dz`` [m] (other kinematics, the same joints)."""
    model = robot.model.copy()
    j = model.njoints - 1
    M = model.jointPlacements[j]
    model.jointPlacements[j] = pin.SE3(M.rotation, M.translation + np.array([0.0, 0.0, dz]))
    return dataclasses.replace(robot, model=model)


def test_other_kinematics_or_ik_settings_are_not_the_same_and_are_not_replanned(paper):
    """A moved joint, another q0 or another IK tolerance: ``same_kinematics`` is False and ``replan`` refuses in
    one line."""
    nominal, _ = _planners(paper, paper)
    moved = _moved_joint(paper, 1e-9)
    _, other = _planners(paper, moved)
    assert not other.same_kinematics(nominal)
    planned = nominal.plan(_motion(nominal), TIMES[:3])
    with pytest.raises(ParameterError, match="do not solve the same IK"):
        other.replan(planned, nominal)
    tighter = Planner(nominal.system, squeeze=SQUEEZE, closure_tol=1e-11)
    assert not tighter.same_kinematics(nominal)
    shifted = dataclasses.replace(paper, q0=paper.q0 + 1e-12)
    _, other = _planners(paper, shifted)
    assert not other.same_kinematics(nominal)
    assert Planner(nominal.system, squeeze=0.0).same_kinematics(nominal)  # the squeeze is dynamics


def test_run_experiment_replans_a_perturbed_model_and_plans_other_kinematics_anew(paper, monkeypatch):
    """The robust controller's feedforward: with a model error its plan is the replanned one (no IK solved
    again, the same run as with the full plan, bit for bit); a model of other kinematics (``model=``) is planned
    in full."""
    scenario = Scenario(paper).with_options(duration=0.05, controllers=("robust",), model_spread=0.1, seed=3)
    calls = []
    plan = Planner.plan
    monkeypatch.setattr(Planner, "plan", lambda self, *a, **k: calls.append(self) or plan(self, *a, **k))
    shared = run_experiment(scenario, progress=False)
    assert len(calls) == 1  # the scenario's plan only
    calls.clear()
    with monkeypatch.context() as m:
        m.setattr(Planner, "same_kinematics", lambda self, other: other is self)
        full = run_experiment(scenario, progress=False)
    assert len(calls) == 2
    a, b = shared.runs["robust"], full.runs["robust"]
    for key in ("q", "dq", "theta", "tau", "F"):
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key), err_msg=key)
    calls.clear()
    run_experiment(scenario, progress=False, model=_moved_joint(paper, 1e-6))
    assert len(calls) == 2
