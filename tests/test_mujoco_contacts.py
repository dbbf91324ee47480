"""The MuJoCo plant with real contacts: with a grasp held by friction the object is a free body held by pads
on the hands. The contact forces MuJoCo measures agree with the plan's; the slip is zero in the weld limit
(a very high friction) to MuJoCo's creep; with too little friction the object is dropped."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

pytest.importorskip("mujoco")

from daejnea.control.fl import FeedbackLinearization  # noqa: E402
from daejnea.control.gains import FLGains  # noqa: E402
from daejnea.robots import GraspContact, HandContact, load_robot  # noqa: E402
from daejnea.sim.plant import ElasticPlant  # noqa: E402
from daejnea.sim.twins.mujoco_twin import MujocoTwin, mujoco_twin_xml  # noqa: E402
from daejnea.study.experiment import plan_scenario, run_experiment  # noqa: E402
from daejnea.study.metrics import grasp_slip, is_lost  # noqa: E402
from daejnea.study.scenario import Scenario  # noqa: E402

PATCH = HandContact("patch", pad=(0.04, 0.04))
POINT = HandContact()


def _arm(friction, hand):
    return dataclasses.replace(load_robot("paper"),
                               contact=GraspContact("friction", friction, 0.5, math.inf, (hand, hand)))


def _normal_forces(F, grasp_u):
    return np.array([F[:3] @ grasp_u, -F[6:9] @ grasp_u])


def test_weld_limit_no_slip():
    """Friction 1000 with a 20 N squeeze: the hands do not slip, beyond MuJoCo's creep of its soft friction
    (measured 9.1e-6 m over the 0.3 s, from the plan's start), and the contact forces are the plan's (normal
    force within 1 N of the plan: like a weld's, the internal force of the real chain drifts from the plan's)."""
    scenario = Scenario(_arm(1000.0, POINT)).with_options(controllers=("fl",), duration=0.3, squeeze=20.0,
                                                          engine="mujoco")
    result = run_experiment(scenario, progress=False)
    run = result.runs["fl"]
    m = run.metrics
    assert m["grasp_slip_max_m"] < 5e-5 and not m["grasp_dropped"] and not is_lost(m)
    assert m["diverged_at_s"] is None
    planned = result.plan.F[:, 0]
    oMo = result.plan.object_pose[0]
    r = result.planned.system.system.grasp.lever_arms_in_object
    u = oMo[:3, :3] @ (r[0] - r[1]) / np.linalg.norm(r[0] - r[1])
    gaps = [np.abs(_normal_forces(run.F[k], u) - _normal_forces(planned[k], u)).max() for k in (50, 150, 300)]
    assert max(gaps) < 1.0, gaps  # the internal force is the chain's: measured 0.006, 0.042, 0.54 N
    # the own plant (a weld) runs the same plan: its slip is its closure's error
    own = run_experiment(scenario.with_options(engine="own"), progress=False).runs["fl"].metrics
    assert own["grasp_slip_max_m"] < 1e-9 and not own["grasp_dropped"]


def test_patch_at_friction_0_8_holds_with_the_least_squeeze():
    """Patches at friction 0.8 with the least squeeze the plan finds: held, slip below 0.1 mm (measured
    3.0e-5 m over the 0.3 s)."""
    scenario = Scenario(_arm(0.8, PATCH)).with_options(controllers=("fl",), duration=0.3, engine="mujoco")
    m = run_experiment(scenario, progress=False).runs["fl"].metrics
    assert m["grasp_slip_max_m"] < 1e-4 and not m["grasp_dropped"]


def test_too_little_friction_drops_the_object():
    """The plan for friction 0.8, MuJoCo's pads at friction 0.2: the hands slide off, the object is dropped."""
    arm = _arm(0.8, POINT)
    planned = plan_scenario(Scenario(arm).with_options(duration=0.2), progress=False)
    system = planned.system.system
    plant = ElasticPlant(system)
    _, theta0 = plant.static_torque(arm.q0, hand_wrenches=planned.plan.F[0, 0])
    gains = FLGains.from_poles(Scenario(arm).control.fl_poles, arm.nv)
    ctrl = FeedbackLinearization(system, planned.plan, gains)
    twin = MujocoTwin(plant, contact=dataclasses.replace(arm.contact, friction=0.2))
    run = twin.simulate(arm.q0, None, theta0, None, duration=0.2, dt=1e-3, controller=ctrl)
    slip = np.linalg.norm(grasp_slip(system, run.q, run.object_pose)[:, :, :2], axis=2).max()
    assert slip > 0.02  # slid off the faces (FACE_OVERHANG_M beyond the pads)


def test_the_weld_twin_is_unchanged():
    """A welded grasp builds the twin as before: no geoms, no contacts, the hand-b weld."""
    arm = load_robot("paper")
    xml = mujoco_twin_xml(ElasticPlant(arm.closed_chain()))
    assert "<geom" not in xml and 'contact="disable"' in xml and '<weld name="closure"' in xml
    held = mujoco_twin_xml(ElasticPlant(_arm(0.8, PATCH).closed_chain()))
    assert 'contact="enable"' in held and "<freejoint" in held and "<weld" not in held
    assert held.count('type="box"') == 4  # two pads, two faces


def test_the_wrist_sensors_read_the_contact_forces():
    """With wrist force sensors (noise 0) the MuJoCo twin passes its contact forces to the controller, the
    hands' wrenches it logs (the twin's weld: the plant's at the twin's state); the loop runs."""
    from daejnea.control.robust import RobustGains
    from daejnea.sim.sensing import Sensing

    seen = []

    def record(ctrl):
        call = ctrl.__call__

        class Spy:
            wants_wrenches = True

            def __call__(self, t, q, dq, theta, dtheta, F=None):
                seen.append(F)
                return call(t, q, dq, theta, dtheta, F=F)
        return Spy()

    arm = _arm(0.8, PATCH)
    scenario = Scenario(arm).with_options(controllers=("robust",), duration=0.02, engine="mujoco")
    gains = RobustGains(force_weight=30.0, force_integral=40.0)
    scenario = dataclasses.replace(scenario, control=dataclasses.replace(scenario.control, robust=gains),
                                   sensing=Sensing(wrist_sensor=0.0))
    m = run_experiment(scenario, progress=False).runs["robust"].metrics
    assert m["diverged_at_s"] is None and not m["grasp_dropped"]
    planned = plan_scenario(Scenario(arm).with_options(duration=0.02), progress=False)
    system = planned.system.system
    plant = ElasticPlant(system)
    _, theta0 = plant.static_torque(arm.q0, hand_wrenches=planned.plan.F[0, 0])
    from daejnea.control.robust import RobustTracking

    ctrl = record(RobustTracking(system, planned.plan, 1e-3, gains, wrench_sensor=True))
    run = MujocoTwin(plant).simulate(arm.q0, None, theta0, None, duration=0.02, dt=1e-3, controller=ctrl)
    F = np.array(seen)
    assert F.shape == (20, 12)
    # the wrench passed at sample k is the one the twin logs at k (the contact forces of the last step)
    np.testing.assert_allclose(F, run.F[:20], rtol=0, atol=1e-9)
    assert np.abs(F[5:, :3]).max() > 1.0  # the pads press: the squeeze reads through the sensors


def test_the_contact_plant_starts_in_the_plans_state():
    """On the contact plant the run starts in the plan's state (the motors at theta_d(0), the springs carrying
    the plan's tau_e(0)); the weld plant keeps the static start (the springs holding the chain at rest)."""
    from daejnea.sim.twins.mujoco_twin import plan_start

    scenario = Scenario(_arm(0.8, PATCH)).with_options(controllers=("fl",), duration=0.005, engine="mujoco")
    result = run_experiment(scenario, progress=False)
    plan = result.plan
    tau_held, theta0, dtheta0 = plan_start(plan)
    np.testing.assert_array_equal(result.runs["fl"].theta[0], plan.theta[0, 0])
    q0 = result.runs["fl"].q[0]
    own = run_experiment(dataclasses.replace(scenario, robot=load_robot("paper")).with_options(engine="own"),
                         progress=False).runs["fl"]
    plant = ElasticPlant(result.planned.system.system)
    _, static = plant.static_torque(q0, hand_wrenches=plan.F[0, 0])
    assert np.abs(theta0 - static).max() > 1e-3  # the paper's plan starts accelerating: the two starts differ
    np.testing.assert_allclose(plant.K * (theta0 - q0), tau_held, rtol=0, atol=1e-9)  # eq. 14
    np.testing.assert_allclose(dtheta0, plan.theta[0, 1], rtol=0, atol=0)
    weld = plan_scenario(Scenario(load_robot("paper")).with_options(duration=0.005), progress=False)
    _, weld_static = ElasticPlant(weld.system.system).static_torque(q0, hand_wrenches=weld.plan.F[0, 0])
    np.testing.assert_array_equal(own.theta[0], weld_static)


def test_robust_holds_the_object_from_the_plans_start():
    """Patches at friction 0.8, the least squeeze, `robust` with its internal-force loop, exact model: from the
    plan's start the pads stay closed (slip measured 2.8e-5 m over 0.3 s; from the static start the
    first 50 ms of feedback press and open the pads, slip 6e-3 m and internal force errors above 1 kN)."""
    from daejnea.control.robust import RobustGains

    scenario = Scenario(_arm(0.8, PATCH)).with_options(controllers=("robust",), duration=0.3, engine="mujoco")
    gains = RobustGains(force_weight=30.0, force_integral=40.0)
    scenario = dataclasses.replace(scenario, control=dataclasses.replace(scenario.control, robust=gains))
    m = run_experiment(scenario, progress=False).runs["robust"].metrics
    assert m["grasp_slip_max_m"] < 1e-4 and not m["grasp_dropped"] and not is_lost(m)
