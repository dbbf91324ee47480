"""The passivity controller (daejnea.control.passivity), the internal-force map it and the robust controller
share (daejnea.control.internal_force), and a push on the object (daejnea.sim.loop.Push).

References: the plant's own energy (Pinocchio's CRBA and potential energy) for passivity, the plant's logged
hand wrenches for the internal force, the commanded stiffness ``K_x^-1 f`` for the push."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from daejnea.control.internal_force import internal_force_map
from daejnea.control.model_error import perturbed_robot, randomly_perturbed_robot
from daejnea.control.passivity import PassivityControl, PassivityGains
from daejnea.control.robust import FORCE_INTEGRAL, FORCE_WEIGHT, RobustGains
from daejnea.core.errors import ParameterError, ScenarioFileError
from daejnea.planning.planner import Planner
from daejnea.sim.loop import Push
from daejnea.sim.plant import ElasticPlant
from daejnea.study.experiment import run_experiment
from daejnea.study.metrics import internal_forces
from daejnea.study.scenario import Scenario, load_scenario
from daejnea.study.task import SinusoidMotion, Task, Waypoint, WaypointMotion


def _at_rest(robot, duration=0.6, dt=1e-3):
    """A plan that holds the object still (the sinusoid of amplitude 0) and the controller's own plan."""
    task = Task(duration=duration, dt=dt, motion=SinusoidMotion(amplitude=0.0))
    planner = Planner(robot.closed_chain())
    trajectory = task.motion.trajectory(planner.initial_object_pose())
    return planner, planner.plan(trajectory, task.times, progress=False)


def test_the_internal_force_map_against_the_plant(paper_arm):
    """``C d tau_e`` against the internal part of the plant's hand wrenches after a change of the elastic
    torques at rest (finite difference of the plant's KKT solution, no gravity: the map is the linearization
    at rest)."""
    system = paper_arm.closed_chain(gravity=np.zeros(3))
    plant = ElasticPlant(system)
    q0 = paper_arm.q0
    fmap = internal_force_map(system, q0)
    assert np.abs(fmap.C @ fmap.JtU - np.eye(6)).max() < 1e-9
    rng = np.random.default_rng(1)
    nv = system.nv
    theta = q0 + 1e-4 * rng.normal(size=nv)
    F = plant.object_state(q0, np.zeros(nv), theta, np.zeros(nv), np.zeros(nv))[0]
    predicted = fmap.C @ (system.K * (theta - q0))
    np.testing.assert_allclose(fmap.U.T @ F, predicted, rtol=0, atol=1e-6 * np.abs(predicted).max())


@pytest.mark.parametrize("error", ["+10%", "-10%", "+30%", "-30%", "spread 30%"])
def test_the_stored_energy_never_rises_at_rest(paper_arm, error):
    """Desired motion at rest, no friction, the controllers' model off the plant's: from a disturbed state,
    kinetic + springs + gravity + the controller's virtual springs never rise (sampled at 1 ms)."""
    own = {"+10%": lambda r: perturbed_robot(r, 0.1), "-10%": lambda r: perturbed_robot(r, -0.1),
           "+30%": lambda r: perturbed_robot(r, 0.3), "-30%": lambda r: perturbed_robot(r, -0.3),
           "spread 30%": lambda r: randomly_perturbed_robot(r, 0.3, np.random.default_rng(5))}[error](paper_arm)
    _, plan = _at_rest(own)
    ctrl = PassivityControl(own.closed_chain(), plan, 1e-3)
    plant, sim = _disturbed_run(paper_arm, plan, ctrl)
    tau_c = ctrl._ff[0] + ctrl.correction  # the constant torque at rest
    e = sim.theta - ctrl.reference(0)
    stored = np.array([plant.energy(sim.q[k], sim.dq[k], sim.theta[k], sim.dtheta[k]) for k in range(sim.t.size)])
    stored += 0.5 * np.einsum("ti,ij,tj->t", e, ctrl.stiffness, e) - sim.theta @ tau_c
    rise = np.diff(stored)
    print(f"{error}: energy drop {stored[0] - stored[-1]:.4g} J, largest rise {rise.max():.3g} J")
    # measured: the energy falls by 6.2-8.0 J over the run and at every sample (largest step -3e-4 J)
    assert stored[0] - stored[-1] > 0.5
    assert rise.max() < 1e-7 * (stored[0] - stored[-1])


def _disturbed_run(paper_arm, plan, ctrl):
    """``(plant, 0.6 s of the plant under ctrl)`` from the plan's rest disturbed at random (seed 2)."""
    plant = ElasticPlant(paper_arm.closed_chain())
    nv = paper_arm.nv
    rng = np.random.default_rng(2)
    q0 = paper_arm.q0
    theta0 = plan.theta[0, 0] + 0.02 * rng.normal(size=nv)
    dq0 = plant.project_velocity(q0, 0.3 * rng.normal(size=nv))
    return plant, plant.simulate(q0, dq0, theta0, 0.3 * rng.normal(size=nv), duration=0.6, dt=1e-3,
                                 controller=ctrl)


@pytest.mark.parametrize("error", ["+30%", "-30%", "spread 30%"])
def test_with_torque_feedback_the_stored_energy_never_rises_at_rest(paper_arm, error):
    """The torque feedback (``torque_feedback`` K_T = 9) with the joints' K known and every other parameter
    of the controllers' model off: the motors' kinetic energy is that of their apparent inertia
    ``B / (1 + K_T)`` and the rest of the storage as without it; it never rises (sampled at 1 ms)."""
    own = {"+30%": lambda r: perturbed_robot(r, 0.3), "-30%": lambda r: perturbed_robot(r, -0.3),
           "spread 30%": lambda r: randomly_perturbed_robot(r, 0.3, np.random.default_rng(5))}[error](paper_arm)
    own = replace(own, elastic=replace(own.elastic, stiffness=paper_arm.elastic.stiffness))
    kT = 9.0
    _, plan = _at_rest(own)
    ctrl = PassivityControl(own.closed_chain(), plan, 1e-3, PassivityGains(torque_feedback=kT))
    plant, sim = _disturbed_run(paper_arm, plan, ctrl)
    # the constant torque of the shaped motors: (tau_d + K_T tau_e_d) / (1 + K_T) + tau_c
    tau_0 = (ctrl._ff[0] + kT * ctrl._tau_e[0]) / (1.0 + kT) + ctrl.correction
    e = sim.theta - ctrl.reference(0)
    B = np.asarray(plant.system.B, float)
    stored = np.array([plant.energy(sim.q[k], sim.dq[k], sim.theta[k], sim.dtheta[k]) for k in range(sim.t.size)])
    stored -= 0.5 * (kT / (1.0 + kT)) * np.einsum("ti,i,ti->t", sim.dtheta, B, sim.dtheta)
    stored += 0.5 * np.einsum("ti,ij,tj->t", e, ctrl.stiffness, e) - sim.theta @ tau_0
    rise = np.diff(stored)
    print(f"{error}: energy drop {stored[0] - stored[-1]:.4g} J, largest rise {rise.max():.3g} J")
    assert stored[0] - stored[-1] > 0.05
    assert rise.max() < 1e-7 * (stored[0] - stored[-1])


#: A smooth rest-to-rest motion (no step of acceleration at its start) with a turn.
SMOOTH = WaypointMotion((Waypoint(1.5, (0.0, 0.03, 0.02), (0.0, 0.0, 0.1)),))


def test_with_the_exact_model_it_tracks_and_holds_the_planned_squeeze(paper_arm):
    """The exact model's plan as feedforward: the loop keeps the plant on it, the squeeze with it (the
    plant's logged hand wrenches against the plan's)."""
    scenario = Scenario(paper_arm, Task(duration=2.0, squeeze=4.0, motion=SMOOTH)).with_options(
        controllers=("passivity",))
    m = run_experiment(scenario, progress=False).runs["passivity"].metrics
    # measured: 1.3e-8 m and 1.9e-5 N
    assert m["diverged_at_s"] is None
    assert m["object_position_error_max_m"] < 1e-6
    assert m["internal_force_error_max_N"] < 1e-3


def test_robust_holds_the_planned_squeeze(paper_arm):
    """The internal-force loop of robust against the plan at fixed seeds: the paper's experiment (exact
    model) within 0.5 N of the plan with its tracking within 1.5 times the loop without it; at +-10% model
    error on a smooth motion with a 4 N squeeze, closer to the plan than without the loop."""
    off, regulated = RobustGains(), RobustGains(force_weight=FORCE_WEIGHT, force_integral=FORCE_INTEGRAL)

    def metrics(scenario, gains):
        scenario = replace(scenario, control=replace(scenario.control, robust=gains))
        return run_experiment(scenario, progress=False).runs["robust"].metrics

    paper = Scenario(paper_arm).with_options(controllers=("robust",))
    on, before = metrics(paper, regulated), metrics(paper, off)
    # measured: 0.44 N (8.56 N without the loop); 1.22e-3 m (9.44e-4 m)
    assert on["internal_force_error_max_N"] < 0.5 < before["internal_force_error_max_N"]
    assert on["object_position_error_max_m"] < 1.5 * before["object_position_error_max_m"]
    for error in (0.1, -0.1):
        smooth = Scenario(paper_arm, Task(duration=2.0, squeeze=4.0, motion=SMOOTH)).with_options(
            controllers=("robust",), model_error=error)
        on, before = metrics(smooth, regulated), metrics(smooth, off)
        # measured: +10% 1.07 N (2.90 N without), -10% 0.81 N (2.60 N)
        assert on["internal_force_error_max_N"] < 1.2 < before["internal_force_error_max_N"]


def test_a_push_deflects_the_object_as_its_commanded_stiffness(paper_arm):
    """10 N on the object held at rest for 4 s: the deflection at the push's end is ``f / k`` of the
    commanded stiffness k within 10% (the joints' springs and gravity's stiffness compensated), and the
    object comes back after the push."""
    push = Push(0.2, 4.0, (10.0, 0.0, 0.0))
    task = Task(duration=8.0, motion=SinusoidMotion(amplitude=0.0), push=push)
    scenario = Scenario(paper_arm, task).with_options(controllers=("passivity",))
    result = run_experiment(scenario, progress=False)
    m = result.runs["passivity"].metrics
    # the default impedance, as the controller computes it; the object's x axis is the base's here
    k = PassivityControl(result.planned.system.system, result.plan, task.dt).gains.stiffness[0]
    # measured: 3.18e-4 m against 3.18e-4 m (-0.1%), back within 10% of it 0.52 s after
    assert abs(m["push_deflection_end_m"] / (10.0 / k) - 1.0) < 0.1
    assert m["push_recovery_s"] is not None and m["push_recovery_s"] < 3.5


def test_the_push_reaches_the_object_and_the_logged_wrenches_are_the_hands(paper_arm):
    """A push in the plant: the hands' logged wrenches plus the push give the object's Newton-Euler wrench
    (eq. 48) at the acceleration the plant computes, and the push's generalized force does its virtual work
    on the object's displacement."""
    import pinocchio as pin

    system = paper_arm.closed_chain()
    plant = ElasticPlant(system)
    nv = paper_arm.nv
    q0 = paper_arm.q0
    tau, theta = plant.static_torque(q0)
    W = np.array([3.0, -2.0, 5.0, 0.1, 0.2, -0.3])
    plant.set_push(q0, W)
    F = plant.object_state(q0, np.zeros(nv), theta, np.zeros(nv), tau)[0]
    ddq = plant.accelerations(q0, np.zeros(nv), theta, np.zeros(nv), tau)[0]
    plant.set_push(q0, None)
    assert np.abs(plant.accelerations(q0, np.zeros(nv), theta, np.zeros(nv), tau)[0]).max() < 1e-9
    assert np.abs(ddq).max() > 1e-3  # the push accelerates the chain
    oMc, v, a = system.object_motion(q0, np.zeros(nv), ddq)
    Y = system.payload
    g_local = pin.Motion(oMc.rotation.T @ system.gravity, np.zeros(3))
    need = (Y * a - Y * g_local).vector  # eq. (48), object axes, about its origin
    R, p_o = oMc.rotation, oMc.translation
    need = np.r_[R @ need[:3], R @ need[3:]]
    oMa, oMb = system.hand_poses(oMc.homogeneous)
    total = W.copy()
    for Fk, oMk in ((F[:6], oMa), (F[6:], oMb)):
        total[:3] += Fk[:3]
        total[3:] += Fk[3:] + np.cross(oMk[:3, 3] - p_o, Fk[:3])
    np.testing.assert_allclose(total, need, rtol=0, atol=1e-6 * np.abs(need).max())


def test_gains_push_and_scenario_file(tmp_path):
    with pytest.raises(ParameterError, match="stiffness must be 3 positive numbers"):
        PassivityGains(stiffness=(1.0, -1.0, 1.0))
    with pytest.raises(ParameterError, match="torque_feedback must be a non-negative number"):
        PassivityGains(torque_feedback=-1.0)
    with pytest.raises(ParameterError, match="push duration"):
        Push(1.0, 0.0, (1.0, 0.0, 0.0))
    (tmp_path / "s.toml").write_text(
        'robot = "paper"\n[task]\nduration = 0.5\n[task.push]\nt = 0.1\nduration = 0.2\nforce = [10, 0, 0]\n'
        '[control]\ncontrollers = ["passivity"]\n[control.passivity]\nstiffness = [800, 900, 1000]\n'
        'damping_ratio = 0.8\ntorque_feedback = 4\n')
    scenario = load_scenario(tmp_path / "s.toml")
    assert scenario.task.push == Push(0.1, 0.2, (10.0, 0.0, 0.0))
    assert scenario.control.passivity.stiffness == (800.0, 900.0, 1000.0)
    assert scenario.control.passivity.torque_feedback == 4.0
    assert scenario.describe()["task"]["push"]["force"] == [10.0, 0.0, 0.0]
    (tmp_path / "bad.toml").write_text('robot = "paper"\n[task.push]\nt = 0.1\nduration = 0.2\n')
    with pytest.raises(ScenarioFileError, match="force"):
        load_scenario(tmp_path / "bad.toml")
    with pytest.raises(ParameterError, match="softer"):
        PassivityControl(load_scenario(tmp_path / "s.toml").robot.closed_chain(),
                         _at_rest(scenario.robot, 0.01)[1], 1e-3, PassivityGains(stiffness=(1e6, 1e6, 1e6)))


def test_the_default_impedance_takes_the_springs_share(paper_arm):
    """The default impedance (no stiffness given): the link-side stiffness it asks, ``S = (K_theta^-1 + K^-1)^-1``
    from the motor stiffness, takes ``spring_share`` of the joint springs in the closure's tangent space (the
    largest eigenvalue of ``K^-1/2 N N^T S N N^T K^-1/2``), for two shares; its stiffness per axis is in the
    proportions of the springs' own at the object (motors held); one value given keeps the other's former
    default."""
    from scipy.linalg import null_space

    system = paper_arm.closed_chain()
    _, plan = _at_rest(paper_arm, 0.01)
    K = np.asarray(system.K, float)
    N = null_space(system.closure_jacobian(plan.q[0, 0]))
    P = N @ N.T
    Ks = 1.0 / np.sqrt(K)
    stiffer = {}
    for share in (0.5, 0.75):
        ctrl = PassivityControl(system, plan, 1e-3, PassivityGains(spring_share=share))
        S = np.linalg.inv(np.linalg.inv(ctrl.stiffness) + np.diag(1.0 / K))
        got = np.linalg.eigvalsh(Ks[:, None] * (P @ S @ P) * Ks[None, :]).max()
        # measured: 0.5 and 0.75 to 3 digits (the stiffness is rounded to 3 digits)
        assert abs(got - share) < 5e-3 * share
        stiffer[share] = np.r_[ctrl.gains.stiffness, ctrl.gains.rotational_stiffness]
    np.testing.assert_allclose(stiffer[0.75] / stiffer[0.5], (stiffer[0.75] / stiffer[0.5])[0], rtol=1e-2)
    assert (stiffer[0.75] > stiffer[0.5]).all()
    assert PassivityGains(stiffness=(800.0, 900.0, 1000.0)).rotational_stiffness == (100.0, 100.0, 100.0)
    assert PassivityGains(rotational_stiffness=(50.0, 50.0, 50.0)).stiffness == (1000.0, 1000.0, 1000.0)
    with pytest.raises(ParameterError, match="spring_share must be below 1"):
        PassivityGains(spring_share=1.0)


def test_internal_forces_of_the_plan(paper_arm):
    """The plan's squeeze reads back as planned (the metric's definition)."""
    planner, plan = _at_rest(paper_arm, 0.01)
    planner = Planner(paper_arm.closed_chain(), squeeze=4.0)
    plan = planner.plan(SinusoidMotion(amplitude=0.0).trajectory(planner.initial_object_pose()),
                        np.arange(3) * 1e-3, progress=False)
    np.testing.assert_allclose(internal_forces(plan.object_pose, plan.F[:, 0], planner.system.grasp), 4.0, atol=1e-9)
