"""The plant's drive friction (daejnea.sim.plant with daejnea.robots.losses): stiction holds a motor below its
breakaway torque and releases it above; the stick-slip integration against an event-driven reference of one
elastic joint (scipy's DOP853 between the stick and slip events) and against MuJoCo's ``frictionloss`` on the
paper's closed chain; runs without dry friction unchanged; bad input in one line. Numbers in the comments are
the values measured when the tests were written."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from oracles import one_joint_model, stick_slip_reference

from daejnea.core.errors import ParameterError, ScenarioFileError
from daejnea.sim.plant import Dissipation, ElasticPlant

K1, B1, DT = 100.0, 0.2, 1e-3  # the single joint: spring [N m/rad], rotor [kg m^2]; the control period [s]


def _one_joint(dissipation):
    m = one_joint_model()
    inertia = float(pin.crba(m, m.createData(), np.zeros(1))[0, 0])
    return ElasticPlant(m, K1, B1, dissipation=dissipation), inertia


def _held(value):
    return lambda t, *_: np.array([value(t) if callable(value) else value])


def test_a_motor_at_rest_stays_exactly_at_rest_below_its_breakaway_torque_and_breaks_away_above():
    """One joint at rest, a constant motor torque: the motor feels it all (the spring is unloaded). Below the
    breakaway torque s + mu |tau_e| (= s here) nothing moves at all; the tanh model creeps under the same
    torque (measured 0.49 rad in 1 s); above it, the motor and the link move."""
    losses = dict(coulomb=1.0, static_friction=1.3, stribeck_velocity=0.05, viscous=0.05)
    plant, _ = _one_joint(Dissipation(**losses))
    below = plant.simulate(np.zeros(1), duration=1.0, controller=_held(0.99 * 1.3))
    for a in (below.q, below.dq, below.theta, below.dtheta):
        assert np.all(a == 0.0)
    creep = _one_joint(Dissipation(**losses, friction_model="tanh"))[0].simulate(
        np.zeros(1), duration=1.0, controller=_held(0.99 * 1.3))
    assert np.abs(creep.theta).max() > 0.05  # measured 0.49 rad
    above = plant.simulate(np.zeros(1), duration=0.2, controller=_held(1.01 * 1.3))
    assert above.theta[-1, 0] > 1e-4 and above.q[-1, 0] > 1e-4 and np.all(above.dtheta >= 0.0)


def test_a_loaded_closed_chain_holds_still_under_torques_below_the_breakaway(tmp_path):
    """The paper's dual arm holding the cube at rest, springs loaded to hold it (static torque): every motor
    gets 0.8 N m more than the static torque, below its Coulomb level 1 N m. The motors stay exactly where
    they are and so do the links (to round-off: measured 9e-17 rad; 2e-15 rad without friction under the
    static torque alone); at 1.2 N m they move."""
    from daejnea.sim.validation import closed_chain_plant

    plant, q0 = closed_chain_plant(dissipation=Dissipation(coulomb=1.0, spring_damping=2.0, viscous=0.5))
    tau_s, theta0 = plant.static_torque(q0)
    sign = np.where(np.arange(plant.nv) % 2 == 0, 1.0, -1.0)
    held = plant.simulate(q0, theta0=theta0, duration=0.5, controller=lambda *_: tau_s + 0.8 * sign)
    assert np.all(held.theta == theta0) and np.all(held.dtheta == 0.0)
    assert np.abs(held.q - q0).max() < 1e-10, np.abs(held.q - q0).max()
    moved = plant.simulate(q0, theta0=theta0, duration=0.5, controller=lambda *_: tau_s + 1.2 * sign)
    assert np.abs(moved.theta - theta0).max() > 1e-3


CASES = {  # losses; max |q, theta - reference| [rad] at 2 and at 8 substeps (measured: 8.3e-7, 3.2e-8 and so on)
    "coulomb": (dict(coulomb=1.0), 2e-6, 8e-8),
    "stribeck": (dict(coulomb=1.0, static_friction=1.3, stribeck_velocity=0.05), 7e-6, 4e-7),  # 2.7e-6, 1.5e-7
    "load and viscous": (dict(coulomb=1.0, load_friction=0.05, viscous=0.05), 2e-6, 8e-8),  # 7.1e-7, 3.0e-8
    "all, spring damping": (dict(coulomb=1.0, static_friction=1.3, stribeck_velocity=0.05, load_friction=0.05,
                                 viscous=0.05, spring_damping=0.2), 2e-6, 1.3e-7),  # 7.1e-7, 5.0e-8
}


@pytest.mark.parametrize("case", list(CASES))
def test_stick_slip_follows_an_event_driven_reference(case):
    """One elastic joint under 2.5 sin(2 pi t) N m held per period, 2 s: it sticks at first, breaks away,
    reverses and sticks again (5% of the samples stuck). The plant against :func:`oracles.stick_slip_reference`:
    the same stick/slip state at every sample (but one at most), the tracks within the errors measured
    (x2.5): second order in the substep (4x the substeps, 14x to 26x smaller)."""
    losses, tol2, tol8 = CASES[case]
    diss = Dissipation(**losses)
    plant, inertia = _one_joint(diss)
    n = 2000
    Q, TH, stuck = stick_slip_reference(inertia, K1, B1, diss.losses, lambda k: 2.5 * np.sin(2 * np.pi * k * DT),
                                        DT, n)
    assert 0.02 < stuck.mean() < 0.5 and np.abs(TH).max() > 0.3
    errors = []
    for substeps in (2, 8):
        r = plant.simulate(np.zeros(1), duration=n * DT, substeps=substeps,
                           controller=_held(lambda t: 2.5 * np.sin(2 * np.pi * t)))
        assert np.mean((r.dtheta[:, 0] == 0.0) != stuck) <= 1e-3  # one sample at most
        errors.append(max(np.abs(r.theta[:, 0] - TH).max(), np.abs(r.q[:, 0] - Q).max()))
    assert errors[0] < tol2 and errors[1] < tol8, errors
    assert plant.default_substeps(np.zeros(1)) == 2  # the implicit friction step adds no stiffness


def test_the_open_loop_path_resolves_the_same_friction():
    """``tau_of_t`` (Python RK4, the torque at every stage) and the compiled period agree for a constant
    torque (measured 1.4e-17 rad)."""
    plant, _ = _one_joint(Dissipation(coulomb=1.0, static_friction=1.3, load_friction=0.05))
    a = plant.simulate(np.zeros(1), duration=0.3, controller=_held(1.5))
    b = plant.simulate(np.zeros(1), duration=0.3, tau_of_t=lambda t: np.array([1.5]))
    assert np.abs(a.theta).max() > 1e-3
    np.testing.assert_allclose(b.theta, a.theta, rtol=0, atol=1e-13)
    np.testing.assert_allclose(b.q, a.q, rtol=0, atol=1e-13)


def test_without_dry_friction_the_two_models_are_the_same_plant():
    """Spring damping and viscous friction only: the stick-slip and tanh models give bit-identical runs, and
    no losses at all is the plant without a Dissipation."""
    from daejnea.sim.validation import closed_chain_plant, closed_chain_torque

    runs = []
    for diss in (Dissipation(spring_damping=2.0, viscous=0.5),
                 Dissipation(spring_damping=2.0, viscous=0.5, friction_model="tanh"), Dissipation(), None):
        plant, q0 = closed_chain_plant(dissipation=diss)
        tau, theta0 = closed_chain_torque(plant, q0)
        runs.append(plant.simulate(q0, theta0=theta0, duration=0.1, controller=tau))
    for a, b in ((runs[0], runs[1]), (runs[2], runs[3])):
        for key in ("q", "dq", "theta", "dtheta", "F"):
            np.testing.assert_array_equal(getattr(a, key), getattr(b, key))
    assert np.abs(runs[0].q - runs[2].q).max() > 1e-6  # the losses do act


def test_mujoco_frictionloss_agrees_on_the_stick_and_the_slip():
    """The validation's stick-slip check (1 s, the paper's closed chain, Coulomb 1 N m on every motor)
    against MuJoCo's frictionloss: 24% of the motor-samples stuck in both, the same stick state in all but
    0.05% of them, the tracks within the stated tolerances."""
    pytest.importorskip("mujoco")
    from daejnea.sim.validation import STICK_VELOCITY, TOLERANCES, VALIDATION_STICK_SLIP, compare_closed_chain

    r = compare_closed_chain(duration=1.0, engines=("mujoco",), dissipation=VALIDATION_STICK_SLIP)
    e = r["errors"]["mujoco"]
    assert 0.1 < r["errors"]["stuck_fraction"] < 0.9 and 0.1 < e["stuck_fraction"] < 0.9
    assert e["stick_mismatch"] <= TOLERANCES["stick-slip/mujoco stick mismatch [-]"]
    for key, name in (("q", "q [rad]"), ("dq", "dq [rad/s]"), ("theta", "theta [rad]"),
                      ("object_position", "object p [m]")):
        assert e[key] <= TOLERANCES[f"stick-slip/mujoco {name}"], (key, e[key])
    assert np.mean(np.abs(r["mujoco"].dtheta) <= STICK_VELOCITY) == e["stuck_fraction"]


def test_the_mujoco_twin_refuses_a_friction_it_cannot_model():
    pytest.importorskip("mujoco")
    from daejnea.sim.twins.mujoco_twin import MujocoTwin

    plant, _ = _one_joint(Dissipation(coulomb=1.0, static_friction=1.3))
    with pytest.raises(ParameterError, match="static_friction = coulomb and load_friction = 0"):
        MujocoTwin(plant)


def test_bad_losses_are_one_line_naming_the_key():
    with pytest.raises(ParameterError, match=r"plant static_friction = 0.5 N m is below the Coulomb level 1.0"):
        Dissipation(coulomb=1.0, static_friction=0.5)
    with pytest.raises(ParameterError, match=r"plant coulomb = -1.0 N m: must be finite and >= 0"):
        Dissipation(coulomb=-1.0)
    with pytest.raises(ParameterError, match=r"plant stribeck_velocity = 0.0 rad/s: must be finite and > 0"):
        Dissipation(stribeck_velocity=0.0)
    with pytest.raises(ParameterError, match="friction_model: 'coulomb' is not one of stick-slip, tanh"):
        Dissipation(friction_model="coulomb")
    m = one_joint_model()
    with pytest.raises(ParameterError, match="stick-slip friction model needs elastic joints"):
        ElasticPlant(m, None, 1.0, rigid=True, dissipation=Dissipation(coulomb=1.0))
    ElasticPlant(m, None, 1.0, rigid=True, dissipation=Dissipation(coulomb=1.0, friction_model="tanh"))


@pytest.mark.parametrize("plant_table, message", [
    ("coulomb = 1.0\nstatic_friction = 0.5\n", "[plant]: plant static_friction = 0.5 N m is below the Coulomb"),
    ("coulomb = -1.0\n", "coulomb"),
    ("stribeck_velocity = 0.0\n", "stribeck_velocity"),
    ("friction_model = \"coulomb\"\n", "friction_model"),
])
def test_a_scenarios_bad_losses_name_the_file_and_the_key(tmp_path, plant_table, message):
    from daejnea.study.scenario import load_scenario

    path = tmp_path / "s.toml"
    path.write_text("[plant]\n" + plant_table)
    with pytest.raises(ScenarioFileError) as err:
        load_scenario(path)
    text = str(err.value)
    assert "s.toml" in text and message in text and "\n" not in text, text


def test_the_command_line_surfaces_a_bad_breakaway_in_one_line(capsys):
    from daejnea.cli import main

    assert main(["simulate", "--friction", "0.5,1", "--static-friction", "0.5", "--duration", "0.01"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "static_friction = 0.5 N m is below the Coulomb level 1.0 N m" in err, err


def test_a_coulomb_level_over_a_kept_static_level_names_what_to_give(tmp_path):
    """A scenario's static level 0.7 kept, the Coulomb level 1.0 given over it (as --friction gives it): one line
    that says the static level was kept and how to give it; given too, it runs."""
    from daejnea.study.scenario import load_scenario

    path = tmp_path / "s.toml"
    path.write_text("[plant]\ncoulomb = 0.5\nstatic_friction = 0.7\n")
    scenario = load_scenario(path)
    with pytest.raises(ParameterError, match=r"static_friction = 0.7 N m is below the Coulomb level 1.0 N m: .* "
                                             r"\(the static level kept from the robot file or the scenario, .*"
                                             r"--static-friction or \[plant\] static_friction\)"):
        scenario.with_options(coulomb=1.0)
    assert scenario.with_options(coulomb=1.0, static_friction=1.2).plant_dissipation.static_friction == 1.2


def test_a_scenarios_losses_reach_the_plant(tmp_path):
    from daejnea.study.scenario import load_scenario

    path = tmp_path / "s.toml"
    path.write_text("[plant]\nspring_damping = 2.0\nviscous = 0.5\ncoulomb = 1.0\nstatic_friction = 1.3\n"
                    "stribeck_velocity = 0.02\nload_friction = 0.01\n")
    d = load_scenario(path).with_options(coulomb=1.1).plant_dissipation
    assert (d.spring_damping, d.viscous, d.coulomb, d.static_friction, d.stribeck_velocity, d.load_friction,
            d.friction_model) == (2.0, 0.5, 1.1, 1.3, 0.02, 0.01, "stick-slip")
