"""Time scaling under the drives' limits (daejnea.planning.time_scaling): each kind of limit met where it is the active
one, the retimed joint path the same, an infeasible task refused with its one line."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from daejnea.core.errors import LimitsExceeded
from daejnea.planning.time_scaling import RESOLUTION, limit_ratios, torque_rate
from daejnea.robots import load_robot
from daejnea.study.experiment import plan_scenario
from daejnea.study.scenario import Scenario
from daejnea.study.task import Task, Waypoint, WaypointMotion

DT = 2e-3


@pytest.fixture(scope="module")
def baxter():
    return load_robot("baxter", visuals=False)


def _task(timing: str, duration: float = 2.0, margin: float = 0.0) -> Task:
    """The task of these tests, with no headroom unless ``margin`` (the search meets the limits themselves)."""
    w = WaypointMotion((Waypoint(0.5 * duration, (0.03, 0.0, 0.02), (0.0, 0.0, 0.25)), Waypoint(duration)))
    return Task(duration=duration, dt=DT, squeeze=2.0, motion=w, timing=timing, limit_margin=margin)


@pytest.fixture(scope="module")
def given(baxter):
    """The as-given plan with every drive limit lifted: the reference use of each limit."""
    free = replace(baxter.limits, velocity=np.full(baxter.nv, np.inf), effort=np.full(baxter.nv, np.inf))
    return plan_scenario(Scenario(replace(baxter, limits=free), _task("as-given")))


def _with(robot, **limits):
    inf = np.full(robot.nv, np.inf)
    return replace(robot, limits=replace(robot.limits, **{"velocity": inf, "effort": inf, "torque_rate": inf,
                                                          **limits}))


def _peaks(plan):
    return {"velocity": np.abs(plan.q[:, 1]).max(0), "effort": np.abs(plan.tau).max(0),
            "torque_rate": np.abs(torque_rate(plan.t, plan.tau)).max(0)}


@pytest.mark.parametrize("kind", ["velocity", "effort", "torque_rate"])
def test_each_limit_is_met_where_it_is_the_active_one(baxter, given, kind):
    """One kind of limit at 0.6 of the as-given plan's peak of the joint that uses it most (the others lifted;
    for the effort, at the peak of an 8x slower plan, nearly static, plus 0.6 of the motion's part): 'scaled'
    stretches the task until the limit holds within RESOLUTION of the duration, no longer; 'as-given' refuses
    it, naming that joint."""
    peaks = _peaks(given.plan)[kind]
    floor = np.zeros(baxter.nv)
    if kind == "effort":  # the torque holding the object along the path is the floor of any timing
        task = _task("as-given")
        slow = plan_scenario(Scenario(given.scenario.robot, task.retimed(8 * task.periods))).plan
        floor = _peaks(slow)["effort"]
    k = int(np.argmax(peaks - floor))
    limit = np.full(baxter.nv, np.inf)
    limit[k] = floor[k] + 0.6 * (peaks[k] - floor[k])
    robot = _with(baxter, **{kind: limit})
    timed = plan_scenario(Scenario(robot, _task("scaled")))
    assert timed.violations == []
    use = _peaks(timed.plan)[kind][k]
    assert use <= limit[k]
    duration = timed.scenario.task.duration
    assert duration > 2.0
    # the shortest within RESOLUTION: the retiming a step shorter crosses the limit
    shorter = timed.scenario.task.retimed(timed.scenario.task.periods - max(1, int(RESOLUTION * _task("as-given")
                                                                                    .periods)))
    again = plan_scenario(Scenario(robot, replace(shorter, timing="as-given")), allow_violations=True)
    assert any(v.kind == kind and v.joint == baxter.joint_names[k] for v in again.violations)
    with pytest.raises(LimitsExceeded, match=f"joint {baxter.joint_names[k]}: {kind.replace('_', ' ')} limit"):
        plan_scenario(Scenario(robot, _task("as-given")))


def test_a_retimed_task_has_the_same_joint_path(baxter, given):
    """Stretched by 3/2, the plan passes through the same joint positions at the matching path points, and its
    velocities scale by 2/3 (the null-space gain per task duration keeps the path: k-th derivative as c^k)."""
    task = _task("as-given")
    slow = task.retimed(task.periods * 3 // 2)
    free = given.scenario.robot
    plan = plan_scenario(Scenario(free, slow)).plan
    ref = given.plan
    np.testing.assert_allclose(plan.q[::3, 0], ref.q[::2, 0], atol=1e-7)
    np.testing.assert_allclose(plan.q[::3, 1], ref.q[::2, 1] * 2 / 3, atol=1e-6)


def test_fastest_shrinks_a_task_with_room(baxter, given):
    """With a velocity limit at 1.5 times the as-given peak, 'fastest' shortens the task, to a plan within it,
    at most a step of the search short of the bound 1/1.5 (velocity scales as c exactly)."""
    peaks = _peaks(given.plan)["velocity"]
    robot = _with(baxter, velocity=1.5 * peaks)
    timed = plan_scenario(Scenario(robot, _task("fastest")))
    assert timed.violations == []
    assert timed.scenario.task.duration < 2.0
    assert limit_ratios(robot.limits, timed.plan)["velocity"] <= 1.0
    assert timed.scenario.task.duration <= 2.0 / 1.5 * (1 + 2 * RESOLUTION)


def test_an_infeasible_task_gets_its_one_line(baxter):
    """A position limit the path crosses: no timing helps; the one line names the joint, the limit, where on the
    path (t and the share of the path) and by how much. An effort limit below the torque at rest likewise,
    after the longest stretch."""
    plan = plan_scenario(Scenario(baxter, _task("as-given"))).plan
    k = int(np.argmax(np.ptp(plan.q[:, 0], axis=0)))
    upper = baxter.limits.upper.copy()
    upper[k] = 0.5 * (baxter.q0[k] + plan.q[:, 0, k].max())
    narrow = replace(baxter, limits=replace(baxter.limits, upper=upper))
    with pytest.raises(LimitsExceeded) as exc:
        plan_scenario(Scenario(narrow, replace(_task("scaled"), redundancy="min-norm")))
    line = str(exc.value)
    assert "\n" not in line
    assert f"joint {baxter.joint_names[k]}: position limit {upper[k]:.4g} rad exceeded by " in line
    assert "% of the path" in line and "no timing avoids it" in line and "--allow-limit-violations" in line
    v = exc.value.violation
    assert v.kind == "position" and np.isclose(v.value, plan.q[:, 0, k].max(), atol=1e-6)
    effort = np.full(baxter.nv, np.inf)
    j = int(np.argmax(np.abs(plan.tau[0])))
    effort[j] = 0.5 * abs(plan.tau[0, j])
    with pytest.raises(LimitsExceeded, match=rf"joint {baxter.joint_names[j]}: effort limit .* \(timing 'scaled', "
                                             r"duration 32 s \(16x the task's\)\)"):
        plan_scenario(Scenario(_with(baxter, effort=effort), _task("scaled")))


def test_allowed_violations_are_reported(baxter):
    """allow_violations keeps today's behaviour: the plan as timed, its violations listed."""
    plan = plan_scenario(Scenario(_with(baxter, velocity=np.full(baxter.nv, 0.05)), _task("as-given")),
                         allow_violations=True)
    assert plan.violations and {v.kind for v in plan.violations} == {"velocity"}
    assert plan.scenario.task.duration == 2.0


def test_the_command_line_refuses_and_allows(tmp_path, capsys):
    """plan refuses (exit 2, its one line on stderr) a timing that crosses a limit; --allow-limit-violations
    plans it with the report (and --strict exit 1); the default timing stretches it within the limits."""
    from daejnea.cli import main

    scenario = tmp_path / "task.toml"
    scenario.write_text('robot = "baxter"\n[task]\nduration = 2.0\ndt = 0.002\n[[task.waypoints]]\nt = 1.0\n'
                        'xyz = [0.04, 0.0, 0.02]\nrpy = [0.0, 0.0, 0.35]\n[[task.waypoints]]\nt = 2.0\n')
    out = str(tmp_path / "plan.npz")
    assert main(["plan", "--scenario", str(scenario), "--timing", "as-given", "--out", out]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and err.startswith("daejnea: error: plan refused: joint ") and "velocity limit" in err
    assert main(["plan", "--scenario", str(scenario), "--timing", "as-given", "--allow-limit-violations",
                 "--strict", "--out", out]) == 1
    assert "limit violation(s)" in capsys.readouterr().out
    assert main(["plan", "--scenario", str(scenario), "--out", out]) == 0
    text = capsys.readouterr().out
    assert "timing scaled: the task's 2 s retimed to " in text and "plan: within every joint limit" in text


@pytest.mark.parametrize("kind", ["velocity", "torque_rate"])
def test_the_margin_is_kept_by_the_plan(baxter, given, kind):
    """With limit_margin = 0.25, 'scaled' keeps the active limit within 0.75 of it (RESOLUTION of the duration from
    it: a step shorter uses more than 0.75), longer than without a margin; 'as-given' is checked against the limit
    itself (a plan at 0.8 of it is accepted)."""
    margin = 0.25
    k = int(np.argmax(_peaks(given.plan)[kind]))
    limit = np.full(baxter.nv, np.inf)
    limit[k] = 0.6 * _peaks(given.plan)[kind][k]
    robot = _with(baxter, **{kind: limit})
    timed = plan_scenario(Scenario(robot, _task("scaled", margin=margin)))
    use = _peaks(timed.plan)[kind][k] / limit[k]
    assert use <= 1.0 - margin + 1e-12
    task = timed.scenario.task
    shorter = task.retimed(task.periods - max(1, int(RESOLUTION * _task("as-given").periods)))
    again = plan_scenario(Scenario(robot, replace(shorter, timing="as-given")), allow_violations=True).plan
    assert _peaks(again)[kind][k] / limit[k] > 1.0 - margin
    plain = plan_scenario(Scenario(robot, _task("scaled"))).scenario.task.duration
    assert task.duration > plain
    # as-given: the margin is no limit of its own
    limit[k] = _peaks(given.plan)[kind][k] / 0.8
    ok = plan_scenario(Scenario(_with(baxter, **{kind: limit}), _task("as-given", margin=margin)))
    assert ok.violations == [] and ok.scenario.task.duration == 2.0


def test_a_scaled_task_runs_robust_within_every_limit(baxter):
    """Baxter's own limits, a task 1.7x too fast for its velocity limits, the default margin, robust on a model
    off by 20% (seeded): the plan is stretched and the closed loop crosses no limit (position, velocity, effort,
    torque rate), its worst velocity within (1 - margin / 2) of the limit."""
    from daejnea.study.control import ControlSettings
    from daejnea.study.experiment import run_experiment
    from daejnea.study.task import LIMIT_MARGIN

    xyz, rpy = (0.04, 0.0, 0.02), (0.0, 0.0, 0.35)
    w = WaypointMotion((Waypoint(1.0, xyz, rpy), Waypoint(2.0, tuple(-x for x in xyz), tuple(-r for r in rpy)),
                        Waypoint(3.0)))
    task = Task(duration=3.0, dt=DT, squeeze=2.0, motion=w)
    assert task.limit_margin == LIMIT_MARGIN
    run = run_experiment(Scenario(baxter, task, ControlSettings(controllers=("robust",), model_spread=0.2,
                                                                model_seed=3)), progress=False)
    assert run.scenario.task.duration > 3.0
    robust = run.runs["robust"]
    assert robust.violations == []
    velocity = np.max(np.abs(robust.dq) / baxter.limits.velocity)
    assert velocity <= 1.0 - 0.5 * LIMIT_MARGIN


@pytest.mark.parametrize("margin", [-0.1, 1.0, float("nan")])
def test_a_margin_outside_0_1_is_refused(margin):
    from daejnea.core.errors import ParameterError

    with pytest.raises(ParameterError, match=r"limit_margin: .* is not a fraction in \[0, 1\)"):
        _task("scaled", margin=margin)


def test_a_runs_torque_rate_is_the_change_of_its_held_command():
    """A run's command is held over each period: its rate is the step from the previous command, the first one's
    from the torque held before t = 0 (a single step counted in full, not halved as a central difference does)."""
    from daejnea.study.metrics import command_rate

    dt = 1e-3
    t = dt * np.arange(6)
    held = np.array([1.0, -2.0])
    tau = np.array([[1.5, -2.0], [1.5, -2.0], [1.5, -1.9], [1.5, -1.8], [1.5, -1.7], [1.5, -1.7]])
    expected = np.array([[500.0, 0.0], [0.0, 0.0], [0.0, 100.0], [0.0, 100.0], [0.0, 100.0], [0.0, 0.0]])
    np.testing.assert_allclose(command_rate(t, tau, held), expected, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(command_rate(t, tau)[0], expected[1], atol=1e-12)  # no held torque: the second's
    central = torque_rate(t, tau)
    assert abs(central[1, 1] - 50.0) < 1e-9  # a central difference spreads the step at t_2 over two periods


def test_a_runs_first_command_is_checked_against_the_holding_torque(baxter):
    """The run's limit report takes the first command's rate from the plant's holding torque: on the exact model
    robust starts where the plant holds (no step), on a model 10% off its first command steps away from it, and
    a torque-rate limit between the two is crossed at t = 0 by the second run alone."""
    from daejnea.sim.plant import ElasticPlant
    from daejnea.study.control import ControlSettings
    from daejnea.study.experiment import run_experiment

    task = replace(_task("as-given"), limit_margin=0.1)
    runs = {}
    for error in (0.0, 0.1):
        scenario = Scenario(baxter, task, ControlSettings(controllers=("robust",), model_error=error))
        runs[error] = run_experiment(scenario, progress=False)
    plan = runs[0.0].planned.plan
    held, _ = ElasticPlant(runs[0.0].planned.system.system).static_torque(baxter.q0, hand_wrenches=plan.F[0, 0])
    steps = {e: np.abs(r.runs["robust"].tau[0] - held).max() / DT for e, r in runs.items()}
    peak = np.abs(torque_rate(plan.t, plan.tau)).max()
    assert steps[0.0] < 0.5 * peak < 10.0 * peak < steps[0.1]
    limit = np.full(baxter.nv, 2.0 * peak)
    limited = replace(baxter, limits=replace(baxter.limits, torque_rate=limit))
    found = {}
    for error in (0.0, 0.1):
        scenario = Scenario(limited, task, ControlSettings(controllers=("robust",), model_error=error))
        found[error] = [v for v in run_experiment(scenario, progress=False, allow_violations=True).runs["robust"]
                        .violations if v.kind == "torque_rate"]
    assert found[0.0] == []
    assert found[0.1] and min(v.first_time for v in found[0.1]) == 0.0


def test_the_g1_task_plans_and_runs_within_the_limits():
    """A robot outside the examples (scripts/limits_robots: Unitree G1, its drives' friction and a torque-rate limit)
    on its task (the box moved 5 cm and turned 0.35 rad one way, the other and back, at a 2 ms step): the plan is
    within every limit and its closure exact; robust on the exact model crosses none, and on a model 10% off none of
    position, velocity and effort (its torque rate: the controller's start, docs/limits.md)."""
    from pathlib import Path

    from daejnea.study.control import ControlSettings
    from daejnea.study.experiment import run_experiment
    from daejnea.study.scenario import load_scenario

    path = Path(__file__).resolve().parents[1] / "scripts" / "limits_robots" / "g1_task.toml"
    scenario = load_scenario(path)
    scenario = replace(scenario, task=replace(scenario.task, dt=DT))
    assert np.all(np.isfinite(scenario.robot.limits.torque_rate))
    for error in (0.0, 0.1):
        run = run_experiment(replace(scenario, control=ControlSettings(controllers=("robust",), model_error=error)),
                             progress=False)
        assert run.planned.violations == [] and run.scenario.task.duration == 3.0
        assert np.max(run.planned.plan.closure_residual) <= 1e-9
        crossed = run.runs["robust"].violations
        assert crossed == [] if error == 0.0 else all(v.kind == "torque_rate" for v in crossed)


def test_a_plans_torque_rate_converges_at_second_order(baxter):
    """The plan's torque rate (central differences on its grid) against the same task planned at half the step:
    the difference falls 4x per halving (second order) and is a few 1e-5 of the peak at 1 ms."""
    rates = {}
    for dt in (4e-3, 2e-3, 1e-3):
        plan = plan_scenario(Scenario(baxter, replace(_task("as-given"), dt=dt)), allow_violations=True).plan
        rates[dt] = torque_rate(plan.t, plan.tau)[::round(4e-3 / dt)]
    peak = np.abs(rates[1e-3]).max()
    coarse, fine = (np.abs(rates[2 * dt] - rates[dt]).max() / peak for dt in (2e-3, 1e-3))
    assert 3.0 < coarse / fine < 5.0
    assert fine < 1e-4
