"""Identification (daejnea.identification): recovery of K, B, the losses and the payload from the log of a
plant with known parameters, the log's measured values, unexcited and invalid parameters, bad logs."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from clitools import run_cli as _cli

from daejnea.core.errors import ParameterError
from daejnea.identification import LogError, identify, read_log
from daejnea.identification.excite import excitation_scenario
from daejnea.identification.log import log_columns, write_log
from daejnea.robots import load_robot
from daejnea.sim.plant import Dissipation
from daejnea.sim.sensing import Sensing
from daejnea.study.experiment import run_experiment

#: 20-bit encoders on both sides, differenced velocities, noise 1e-5 rad and 1e-3 rad/s
REALISTIC = Sensing(link_counts=2**20, motor_counts=2**20, velocity="difference", sigma_q=1e-5, sigma_theta=1e-5,
                    sigma_dq=1e-3, sigma_dtheta=1e-3, seed=4)


def _true_robot(prior, seed):
    """The plant's robot: each joint's K and B off the prior by up to 10%, the payload's mass by 10%."""
    rng = np.random.default_rng(seed)
    elastic = prior.elastic.scaled(stiffness_factor=1 + rng.uniform(-0.1, 0.1, prior.nv),
                                   motor_inertia_factor=1 + rng.uniform(-0.1, 0.1, prior.nv))
    p = prior.payload
    return replace(prior, elastic=elastic, payload=type(p)(p.mass * 1.1, p.inertia * 1.1, p.size, p.com))


@pytest.fixture(scope="module")
def paper_excited():
    """The paper's robot: the excitation motion (4 s) of the nominal robot run on a plant whose K, B and
    payload are off, with the nominal robot as the controller's model, at realistic sensing."""
    prior = load_robot("paper")
    truth = _true_robot(prior, 1)
    _, scenario, _ = excitation_scenario(prior, duration=4.0, seed=2)
    out = {}
    # the drive losses of the plant's default stick-slip model: stiction (breakaway 1.3 N m), a Stribeck dip
    for name, losses in (("lossless", Dissipation()), ("losses", Dissipation(spring_damping=2.0, viscous=0.5,
                                                                               coulomb=1.0, static_friction=1.3))):
        sc = replace(scenario, robot=truth, sensing=REALISTIC, dissipation=losses)
        out[name] = run_experiment(sc, progress=False, model=prior).runs["robust"]
    return prior, truth, out


def _log_of(run, joints):
    L = run.log
    stack = [np.stack([L[f"{k}_{j}"] for j in joints], axis=1) for k in ("q", "theta", "tau")]
    from daejnea.identification.log import RobotLog

    return RobotLog(L["t"], tuple(joints), *stack)


@pytest.mark.parametrize("case", ["lossless", "losses"])
def test_recovers_the_plants_parameters(paper_excited, case):
    prior, truth, runs = paper_excited
    ident = identify(_log_of(runs[case], prior.joint_names), prior)
    K, B = truth.elastic.stiffness, truth.elastic.motor_inertia
    k_err = np.abs(ident.robot.elastic.stiffness / K - 1)
    b_err = np.abs(ident.robot.elastic.motor_inertia / B - 1)
    # targets: K within 0.05% median and 0.5% every joint; B 1% median and 3% every joint
    assert np.median(k_err) < 5e-4 and k_err.max() < 5e-3, k_err
    assert np.median(b_err) < 1e-2 and b_err.max() < 3e-2, b_err
    assert all(f.excited["stiffness"] and f.excited["motor_inertia"] for f in ident.joints)
    assert ident.payload is not None and ident.robot.payload.mass == pytest.approx(truth.payload.mass, rel=0.02)
    if case == "losses":  # the motor friction on every joint, within 3 of its standard errors (this 4 s motion,
        # measured: viscous within 13% (b_joint2, 0.4 standard errors), Coulomb 2%; the 5% target is a 20 s
        # pass's, identification.md), in the median within 2%
        values, errors = ident.values, ident.std_errors
        for name, true in (("viscous", 0.5), ("coulomb", 1.0), ("spring_damping", 2.0)):
            got = np.array([values[j][name] for j in prior.joint_names])
            se = np.array([errors[j][name] for j in prior.joint_names])
            assert np.all(np.abs(got - true) <= 3 * se) and np.median(np.abs(got / true - 1)) < 0.02, (name, got, se)
        assert np.abs(np.array([values[j]["coulomb"] for j in prior.joint_names]) - 1.0).max() < 0.05
        # and the identified robot carries them: the controllers' model, the robot file it writes
        losses = ident.robot.elastic.losses.vectors(prior.nv)
        np.testing.assert_allclose(losses.coulomb, 1.0, rtol=0.05)
        assert np.all(losses.static_friction >= losses.coulomb)


def test_the_stick_slip_plants_friction_from_its_exact_states(paper_excited):
    """The fit on the plant's exact states (the log of the stick-slip plant, without sensing): every parameter
    of every joint, the breakaway and its Stribeck velocity, to the fit's discretisation (~1e-6): the samples
    that a stick phase reaches are left out, and the others follow the motor equation exactly."""
    from daejnea.identification.log import RobotLog
    from daejnea.identification.motor import fit_motor_side

    prior, truth, runs = paper_excited
    run = runs["losses"]
    n = run.log["t"].size
    lg = RobotLog(run.log["t"], tuple(prior.joint_names), run.q[:n], run.theta[:n], run.tau[:n])
    fits = fit_motor_side(lg)
    K, B = truth.elastic.stiffness, truth.elastic.motor_inertia
    stuck = np.sum(np.diff(run.theta[:n], axis=0) == 0.0, axis=0)
    assert np.count_nonzero(stuck) >= prior.nv // 2  # the motors do stick (a motor at rest stays exactly there)
    for k, f in enumerate(fits):
        v = f.values
        assert all(f.excited.values()), (f.joint, f.excited)
        assert v["stiffness"] == pytest.approx(K[k], rel=1e-5) and v["motor_inertia"] == pytest.approx(B[k], rel=1e-5)
        assert v["spring_damping"] == pytest.approx(2.0, rel=1e-3) and v["viscous"] == pytest.approx(0.5, rel=1e-3)
        assert v["coulomb"] == pytest.approx(1.0, rel=1e-4) and v["stribeck"] == pytest.approx(0.3, rel=0.02)
        assert v["stribeck_velocity"] == 0.05


def test_the_log_holds_the_measurements_with_sensing_and_the_state_without(paper_arm):
    from daejnea.study.scenario import Scenario

    scenario = Scenario(paper_arm).with_options(controllers=("robust",), duration=0.1)
    exact = run_experiment(scenario, progress=False).runs["robust"]
    sensed = run_experiment(replace(scenario, sensing=REALISTIC), progress=False).runs["robust"]
    j = paper_arm.joint_names[1]
    n = exact.log["t"].size
    assert n == exact.t.size - 1  # every control instant (the last sample commands nothing)
    np.testing.assert_array_equal(exact.log[f"q_{j}"], exact.q[:n, 1])
    np.testing.assert_array_equal(exact.log[f"theta_{j}"], exact.theta[:n, 1])
    np.testing.assert_array_equal(exact.log[f"tau_{j}"], exact.tau[:n, 1])
    m = sensed.log[f"q_{j}"].size
    diff = np.abs(sensed.log[f"q_{j}"] - sensed.q[:m, 1])
    assert 0 < diff.max() < 1e-4  # quantized and noisy, not the plant's state
    step = 2 * np.pi / 2**20
    np.testing.assert_allclose(sensed.log[f"q_{j}"] / step, np.round(sensed.log[f"q_{j}"] / step), atol=1e-6)
    np.testing.assert_array_equal(sensed.log[f"tau_{j}"], sensed.tau[:m, 1])  # the commanded torque


def test_simulate_writes_the_log_and_identify_reads_it(tmp_path):
    out = tmp_path / "sim"
    rc, stdout, err = _cli(["simulate", "--controller", "robust,fl", "--duration", "1.5", "--out", out])
    assert rc == 0, err
    with np.load(out / "runs.npz") as z:
        assert "robust_q" in z.files and "robust_log_t" in z.files and "fl_log_tau_a_joint1" in z.files
    rc, _, err = _cli(["identify", out / "runs.npz", "--robot", "paper"])
    assert rc == 2 and "holds the logs of runs ['fl', 'robust']: pick one with --run" in err
    rc, stdout, err = _cli(["identify", out / "runs.npz", "--robot", "paper", "--run", "robust", "--out",
                            tmp_path / "id.toml"])
    assert rc == 0, err
    assert "a_joint1" in stdout and "payload" in stdout
    back = load_robot(tmp_path / "id.toml")
    assert back.nv == 14
    text = (tmp_path / "id.toml").read_text()
    assert read_log(out / "runs.npz", run="robust").sha256 in text and "1500 samples over 1.499 s" in text


def test_an_unexcited_parameter_is_flagged_and_keeps_the_prior(paper_arm, tmp_path):
    """Held at rest: nothing accelerates the motors, so B is not determined; it keeps the prior's."""
    from daejnea.study.scenario import Scenario
    from daejnea.study.task import Task, Waypoint, WaypointMotion

    rest = Scenario(paper_arm, Task(duration=1.0, motion=WaypointMotion((Waypoint(1.0),)))).with_options(
        controllers=("robust",))
    run = run_experiment(replace(rest, sensing=REALISTIC), progress=False).runs["robust"]
    ident = identify(_log_of(run, paper_arm.joint_names), paper_arm, payload=False)
    flagged = [f.joint for f in ident.joints if not f.excited["motor_inertia"]]
    assert len(flagged) >= 12
    np.testing.assert_array_equal(ident.robot.elastic.motor_inertia, paper_arm.elastic.motor_inertia)
    assert any(w.startswith(f"joint {flagged[0]}: the log does not determine motor_inertia") for w in ident.warnings)
    # a second pass: excite --focus aims at the joints the identified file's header says it left undetermined
    from daejnea.identification.excite import undetermined_joints

    path = ident.write(tmp_path / "identified.toml")
    focus = undetermined_joints(load_robot(path))
    assert set(flagged) <= set(focus) and focus == [j for j in paper_arm.joint_names if j in focus]
    rc, stdout, err = _cli(["excite", "--focus", path, "--duration", "3", "--out", tmp_path / "second.toml"])
    assert rc == 0, err
    assert f"aimed at {', '.join(focus)}" in stdout
    with pytest.raises(ParameterError, match="was not written by daejnea identify"):
        undetermined_joints(paper_arm)


def test_a_k_that_is_not_positive_is_never_used(paper_excited):
    prior, _, runs = paper_excited
    lg = _log_of(runs["lossless"], prior.joint_names)
    flipped = replace(lg, tau=-lg.tau)  # a torque of the wrong sign: K and B come out negative
    ident = identify(flipped, prior, payload=False)
    assert all(not f.excited["stiffness"] and f.values["stiffness"] < 0 for f in ident.joints)
    np.testing.assert_array_equal(ident.robot.elastic.stiffness, prior.elastic.stiffness)


def _good(n=400, joints=("j1", "j2")):
    t = 1e-3 * np.arange(n)
    q = 0.1 * np.sin(np.outer(t, [3.0, 5.0]))
    return log_columns(t, joints, q, q + 0.01, 1.0 + q)


@pytest.mark.parametrize("edit, message", [
    (lambda c: c.pop("theta_j2"), "joint 'j2' has q_j2 but no column theta_j2"),
    (lambda c: c.pop("t"), "no column 't'"),
    (lambda c: c.__setitem__("t", c["t"][::-1].copy()), "t must increase strictly: t[0] = 0.399 s"),
    (lambda c: c["t"].__setitem__(5, c["t"][4]), "t must increase strictly: t[4] = 0.004 s, t[5] = 0.004 s"),
    (lambda c: c["q_j1"].__setitem__(7, np.nan), "column q_j1 has a non-finite value (nan) at t = 0.007 s"),
    (lambda c: c["theta_j2"].__setitem__(9, np.inf), "column theta_j2 has a non-finite value (inf)"),
    (lambda c: c["q_j1"].__setitem__(slice(200, None), c["q_j1"][200:] + 20.0),
     "column q_j1 jumps by 20 between two samples (t = 0.199 s): angles are in radians"),
    (lambda c: c["tau_j1"].__setitem__(slice(None), 0.0), "the torque column tau_j1 is all zeros"),
])
def test_bad_logs_are_one_line_naming_the_file_and_the_column(tmp_path, edit, message):
    columns = _good()
    edit(columns)
    for suffix in (".npz", ".csv"):
        path = write_log(tmp_path / f"log{suffix}", columns)
        with pytest.raises(LogError) as info:
            read_log(path)
        assert str(path) in str(info.value) and message in str(info.value), str(info.value)


def test_short_logs_and_joints_the_robot_lacks(tmp_path, paper_arm):
    with pytest.raises(LogError, match="50 samples; at least 200 are needed to fit"):
        read_log(write_log(tmp_path / "short.npz", _good(50)))
    path = write_log(tmp_path / "other.csv", _good())
    with pytest.raises(LogError, match=r"joint\(s\) \['j1', 'j2'\] are not joints of robot 'dual-arm'|not joints of"):
        identify(path, paper_arm)
    rc, _, err = _cli(["identify", path, "--robot", "paper"])
    assert rc == 2 and err.startswith("daejnea: error: log ") and "are not joints of robot" in err


def test_excite_writes_a_scenario_within_the_limits(tmp_path):
    from daejnea.identification.excite import MIN_SINGULAR_MARGIN, excitation_score, singular_margin
    from daejnea.study.experiment import plan_scenario
    from daejnea.study.scenario import load_scenario

    out = tmp_path / "excite.toml"
    rc, stdout, err = _cli(["excite", "--robot", "paper", "--duration", "8", "--seed", "3", "--out", out])
    assert rc == 0, err
    scenario = load_scenario(out)
    assert scenario.robot.name == "paper" and scenario.task.duration == 8.0
    assert scenario.control.controllers == ("robust",)
    points = scenario.task.motion.waypoints
    assert len(points) >= 10 and points[-1].t == 8.0 and points[-1].xyz == (0.0, 0.0, 0.0)
    planned = plan_scenario(scenario)
    assert planned.violations == []
    plan, robot = planned.plan, scenario.robot
    # a sweep: waypoints 0.2 s or less apart on a straight line, at one speed (equal steps), rest at its ends
    steps = np.diff([np.r_[p.xyz, p.rpy] for p in points[:-1]], axis=0)
    equal = np.all(np.isclose(steps[1:], steps[:-1], rtol=1e-3, atol=1e-9), axis=1)
    assert equal.sum() >= 5
    # every joint's motor reverses its velocity, at more than one speed; no arm near a singular configuration
    w = plan.theta[:, 1]
    reversals = np.sum(np.diff(np.sign(w), axis=0) != 0, axis=0)
    assert np.all(reversals >= 4), reversals
    assert singular_margin(plan, robot)[0] >= MIN_SINGULAR_MARGIN
    assert np.all(np.isfinite(excitation_score(plan, robot)))
    rc, _, err = _cli(["excite", "--robot", "paper", "--duration", "1", "--out", out])
    assert rc == 2 and "the duration must be at least 2 s" in err


def test_the_friction_law_with_its_stribeck_dip_from_a_log_of_known_values():
    """A log written from the motor equation with the drives' friction law (robots.losses) on two joints whose
    motors sweep through the Stribeck range at several speeds: the fit recovers K, B, the viscous and Coulomb
    friction, the breakaway excess and its Stribeck velocity (a velocity of the fit's grid)."""
    from daejnea.identification.motor import fit_motor_side
    from daejnea.robots import JointLosses

    t = 1e-3 * np.arange(20000)
    # motors: velocity sweeps 0.1-1.5 rad/s, reversing (amplitude a, frequency f, phase p of each sine);
    # links: the motors minus a deflection that varies
    sines = [[(0.8, 0.2, 0.0), (0.7, 0.53, 0.0)], [(0.5, 0.31, 1.0), (0.6, 0.9, 0.0)]]
    K, B, D = np.array([800.0, 300.0]), np.array([0.05, 0.02]), np.array([2.0, 2.0])
    losses = JointLosses(viscous=[0.5, 0.3], coulomb=[1.0, 0.6], static_friction=[1.4, 0.9],
                         stribeck_velocity=0.05).vectors(2)

    def motion(s):
        """theta, theta', theta'', the deflection and its rate at the times s, exact."""
        th, w, a = (np.zeros((s.size, 2)) for _ in range(3))
        for k, terms in enumerate(sines):
            for amp, f, p in terms:
                om = 2 * np.pi * f
                th[:, k] += -amp / om * np.cos(om * s + p)
                w[:, k] += amp * np.sin(om * s + p)
                a[:, k] += amp * om * np.cos(om * s + p)
        om1, om2 = 2 * np.pi * 1.3, 2 * np.pi * 1.7
        d = np.stack([2e-3 * np.sin(om1 * s), 1e-3 * np.cos(om2 * s)], axis=1)
        dd = np.stack([2e-3 * om1 * np.cos(om1 * s), -1e-3 * om2 * np.sin(om2 * s)], axis=1)
        return th, w, a, d, dd

    theta, _, _, deflection, _ = motion(t)
    q = theta - deflection
    # the torque held over [t_k, t_k+1]: the law at mid-period (the period's average to O(T^2))
    _, w, a, d, dd = motion(t + 0.5e-3)
    tau = B * a + D * dd + K * d + losses.sliding(w, K * d)
    lg = read_log_columns(t, ("j1", "j2"), q, theta, tau)
    fits = fit_motor_side(lg)
    for k, f in enumerate(fits):
        v = f.values
        assert all(f.excited.values()), f.excited
        assert v["stiffness"] == pytest.approx(K[k], rel=1e-3) and v["motor_inertia"] == pytest.approx(B[k], rel=1e-2)
        assert v["viscous"] == pytest.approx(losses.viscous[k], rel=0.02)
        assert v["coulomb"] == pytest.approx(losses.coulomb[k], rel=0.02)
        assert v["stribeck"] == pytest.approx(losses.static_friction[k] - losses.coulomb[k], rel=0.1)
        assert v["stribeck_velocity"] == 0.05


def read_log_columns(t, joints, q, theta, tau):
    from daejnea.identification.log import RobotLog

    return RobotLog(np.asarray(t), tuple(joints), np.asarray(q), np.asarray(theta), np.asarray(tau))


def test_the_derivative_filters_reach_is_finite_and_its_settings_checked():
    """The windowed sinc: taps summing to 1 over 2 / cutoff; a step from one sample moves the filtered signal
    within the filter's reach of it and nowhere else (a stick phase reaches no sample beyond it)."""
    from daejnea.identification.motor import DerivativeFilter

    flt = DerivativeFilter()
    step = 1e-3
    h = flt.taps(step)
    assert h.size == 2 * flt.half_width(step) + 1 == 101 and h.sum() == pytest.approx(1.0, abs=1e-15)
    x = np.zeros((400, 1))
    x[200] = 1.0
    w, _ = flt.derivatives(flt.smooth(x, step), step)
    moved = np.flatnonzero(np.abs(w[:, 0]) > 0)
    assert moved.min() >= 200 - flt.reach(step) and moved.max() <= 200 + flt.reach(step)
    with pytest.raises(LogError, match="kernel 'iir' is not one of windowed-sinc, butterworth"):
        DerivativeFilter(kernel="iir")
    with pytest.raises(LogError, match="the cutoff must be > 0 Hz"):
        DerivativeFilter(cutoff=0.0)
