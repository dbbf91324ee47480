"""daejnea.study: scenarios (files and overrides), planning a scenario, provenance of what it writes."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from daejnea.core.errors import ParameterError, ScenarioFileError
from daejnea.planning.planner import Plan
from daejnea.study.control import ControlSettings
from daejnea.study.experiment import plan_scenario
from daejnea.study.metrics import plan_summary
from daejnea.study.scenario import Scenario, load_scenario
from daejnea.study.task import SinusoidMotion, Task, Waypoint, WaypointMotion


def test_plan_a_scenario(paper_arm, tmp_path):
    scenario = Scenario(paper_arm, Task(duration=0.02, squeeze=5.0))
    planned = plan_scenario(scenario)
    plan = planned.plan
    summary = plan_summary(plan, planned.system.system.grasp)
    assert summary["samples"] == 21
    # one definition of the internal force: the squeeze along the hands' line, as the runs' metric
    assert summary["peak_internal_force"] == pytest.approx(5.0, abs=1e-9)
    assert "peak_squeeze_force" not in summary
    assert summary["worst_closure_residual"] < 1e-10
    assert planned.violations == []
    np.testing.assert_allclose(list(summary["peak_motor_torque"].values()), np.abs(plan.tau).max(axis=0))
    # the object moves as the paper says: z' = -0.3 sin(2 pi t)
    np.testing.assert_allclose(plan.object_V[:, 0, 2], -0.3 * np.sin(2 * np.pi * plan.t), atol=1e-15)
    path = plan.save(tmp_path / "new" / "dir" / "p")
    assert path == tmp_path / "new" / "dir" / "p.npz"
    back = Plan.load(path)
    assert back.provenance["robot"]["urdf_sha256"] == paper_arm.source.sha256
    assert back.provenance["task"]["squeeze"] == 5.0
    np.testing.assert_array_equal(back.tau, plan.tau)
    scaled = plan_scenario(scenario.with_options(amplitude=0.1, frequency=2.0, duration=0.004)).plan
    np.testing.assert_allclose(scaled.object_V[:, 0, 2], -0.1 * np.sin(4 * np.pi * scaled.t), atol=1e-15)


def test_task_validation():
    with pytest.raises(ParameterError, match="dt: must be a finite number > 0"):
        Task(duration=0.01, dt=0.0)
    with pytest.raises(ParameterError, match="not a whole number of periods"):
        Task(duration=0.0105, dt=1e-3)
    with pytest.raises(ParameterError, match=r"waypoint 2: t = 3 s lies outside the duration \(0, 2\] s"):
        Task(motion=WaypointMotion((Waypoint(1.0), Waypoint(3.0))))
    with pytest.raises(ParameterError, match="ik: 'newton' is not one of exact, paper"):
        Task(ik="newton")
    with pytest.raises(ParameterError, match=r"unknown controller\(s\) \['pid'\]"):
        ControlSettings(controllers=("fl", "pid"))
    with pytest.raises(ParameterError, match="needs 4 poles, got 2"):
        ControlSettings(fl_poles=(-1, -2))


def test_options_override_the_scenario(paper_arm):
    base = Scenario(paper_arm, Task(motion=WaypointMotion((Waypoint(1.0, (0.0, 0.0, 0.02)),))))
    s = base.with_options(duration=1.5, controllers=("fl",), model_error=0.1)
    assert s.task.duration == 1.5 and s.control.controllers == ("fl",) and s.control.model_error == 0.1
    assert s.task.motion == base.task.motion
    with pytest.raises(ParameterError, match="amplitude and frequency apply to the sinusoid motion only"):
        base.with_options(amplitude=0.2)


def _write(tmp_path: Path, text: str, name: str = "scenario.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_scenario_file(tmp_path, paper_arm):
    path = _write(tmp_path, """
robot = "paper"
[task]
duration = 1.0
dt = 0.002
squeeze = 3.0
[[task.waypoints]]
t = 0.5
xyz = [0.0, 0.0, 0.02]
rpy = [0.0, 0.0, 0.1]
stop = true
[[task.waypoints]]
t = 0.9
xyz = [0.01, 0.0, 0.0]
[control]
controllers = ["fl"]
model_error = 0.05
[control.fl]
poles = [-10, -10, "-12+3j", "-12-3j"]
hold_compensation = false
""")
    s = load_scenario(path)
    assert s.robot.name == "paper" and s.file == path and s.file_text == path.read_text()
    assert s.task.duration == 1.0 and s.task.dt == 0.002 and s.task.squeeze == 3.0
    assert s.task.motion == WaypointMotion((Waypoint(0.5, (0.0, 0.0, 0.02), (0.0, 0.0, 0.1), True),
                                            Waypoint(0.9, (0.01, 0.0, 0.0))))
    assert s.control == ControlSettings(("fl",), (-10.0, -10.0, -12 + 3j, -12 - 3j), (-20.0, -20.0), 0.05, False)
    record = s.describe()
    json.dumps(record)  # JSON-ready
    assert record["scenario_file_text"] == path.read_text()
    assert record["robot"]["urdf"] == str(paper_arm.source.path)
    default = load_scenario(_write(tmp_path, "", "empty.toml"))
    assert default.task == Task() and default.control == ControlSettings()
    assert default.task.motion == SinusoidMotion()


@pytest.mark.parametrize(("text", "message"), [
    ("robt = 'paper'", r"unknown key 'robt' at the top level; valid keys: robot, task, control"),
    ("[task]\nduraton = 1.0", r"unknown key 'duraton' in \[task\]; valid keys: duration, dt, squeeze, ik, "
                              r"redundancy, timing, limit_margin, sinusoid, waypoints"),
    ("[task]\nduration = -1.0", r"\[task\] duration = -1.0: must be > 0 \[s\]"),
    ("[task]\n[[task.waypoints]]\nt = 1.0\n[[task.waypoints]]\nt = 0.5",
     r"\[\[task.waypoints\]\] #2 t = 0.5: waypoint times must increase: waypoint 1 is at 1 s"),
    ("[task]\n[[task.waypoints]]\nt = 2.5", r"waypoint 1: t = 2.5 s lies outside the duration \(0, 2\] s"),
    ("[task]\n[[task.waypoints]]\nt = 1.0\nxyz = [0.0, 0.1]",
     r"\[\[task.waypoints\]\] #1 xyz = \[0.0, 0.1\]: expected a list of 3 numbers \[m\]"),
    ("[task.sinusoid]\namplitude = 0.1\n[[task.waypoints]]\nt = 1.0", r"give either \[task.sinusoid\] or"),
    ("[control]\ncontrollers = ['fl', 'lqr']", r"\[control\] controllers = \['fl', 'lqr'\]: unknown controller 'lqr'"),
    ("[control.fl]\npoles = [-1, -2]", r"\[control.fl\] poles = \[-1, -2\]: expected 4 poles"),
    ("robot = 'nothere.toml'", r"robot file '.*nothere.toml': file not found"),
    ("[task\n", r"not valid TOML"),
])
def test_scenario_file_errors(tmp_path, text, message):
    path = _write(tmp_path, text)
    with pytest.raises(ScenarioFileError, match=message) as info:
        load_scenario(path)
    assert str(path) in str(info.value)


def test_an_unreachable_waypoint_is_named_with_the_time(paper_arm):
    far = WaypointMotion((Waypoint(0.3, (0.0, 0.0, 0.02)), Waypoint(1.0, (0.0, 0.0, 0.8))))
    from daejnea.core.errors import DaejneaError

    with pytest.raises(DaejneaError, match=r"^waypoint 2 \(t = 1 s, xyz \[0.0, 0.0, 0.8\] m, rpy \[0.0, 0.0, 0.0\] "
                                           r"rad\) is out of the robot's reach; there, hand '[ab]_ee' misses its grasp "
                                           r"by (0\.\d+) m towards \[(.*)\] \(base axes\) and .* rad at best; on the "
                                           r"way to it, t = 0\.\d+ s: hand '[ab]_ee' cannot reach") as info:
        plan_scenario(Scenario(paper_arm, Task(duration=1.0, motion=far)))
    assert info.value.waypoint == 1 and 0.3 < info.value.time < 1.0
    # 0.8 m up: the arms (0.79 m to the hands' line at q0, arm reach about 1 m) miss it upwards
    found = re.search(r"misses its grasp by (0\.\d+) m towards \[(.*?)\]", str(info.value))
    miss, direction = float(found.group(1)), np.array([float(x) for x in found.group(2).split(",")])
    assert 0.1 < miss < 0.8 and direction[2] > 0.9, (miss, direction)


def test_joint_limits_check_reports_the_worst_sample_per_joint_and_kind():
    from daejnea.robots.limits import JointLimits, format_violations

    lim = JointLimits(("j1", "j2"), np.array([-1.0, -np.inf]), np.array([1.0, np.inf]), np.array([2.0, 3.0]),
                      np.array([10.0, np.inf]), {})
    t = np.array([0.0, 0.1, 0.2, 0.3])
    q = np.array([[0.0, 5.0], [1.2, -50.0], [1.5, 0.0], [0.9, 100.0]])  # j2 has no position limit
    dq = np.array([[0.0, 0.0], [-2.5, 3.5], [0.0, 0.0], [0.0, -3.0]])
    tau = np.array([[0.0, 1e6], [11.0, 0.0], [-12.0, 0.0], [0.0, 0.0]])
    v = lim.check(t, q, dq, tau)
    assert [(x.joint, x.kind, x.value, x.limit, x.time, x.first_time, x.samples) for x in v] == [
        ("j1", "position", 1.5, 1.0, 0.2, 0.1, 2),
        ("j1", "velocity", -2.5, -2.0, 0.1, 0.1, 1),
        ("j2", "velocity", 3.5, 3.0, 0.1, 0.1, 1),
        ("j1", "effort", -12.0, -10.0, 0.2, 0.1, 2),
    ]
    lines = format_violations(v, "plan")
    assert lines[0] == "plan: 4 limit violation(s):"
    assert lines[1] == ("  joint j1: position 1.5 rad beyond its limit 1 rad at t = 0.200 s (first at 0.100 s, "
                        "2 samples)")
    assert format_violations([], "fl run") == ["fl run: within every joint limit"]
    assert lim.check(t, q=np.zeros((4, 2))) == []
