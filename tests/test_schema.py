"""The declared parameters (daejnea.config.schema): the tables read from them, the records derived from them,
and the one table of scenario options (its command-line flags, sweep axes and fields)."""

from dataclasses import fields, replace

import numpy as np
import pytest

from daejnea.config.schema import describe, field_default, keys, param, params, read_table
from daejnea.config.toml import Table
from daejnea.control.robust import RobustGains
from daejnea.core.errors import ScenarioFileError
from daejnea.sim.plant import Dissipation
from daejnea.sim.sensing import Sensing
from daejnea.study.control import ControlSettings
from daejnea.study.options import OPTIONS
from daejnea.study.scenario import Scenario
from daejnea.study.task import SinusoidMotion, Task, Waypoint, WaypointMotion


def test_describe_gives_the_fields_as_json_takes_them():
    s = Sensing(link_counts=4096, sigma_q=1, torque_limit=(1, 2.5), seed=3)
    assert s.describe() == {
        "link_counts": 4096,
        "motor_counts": None,
        "sigma_q": 1.0,
        "sigma_theta": 0.0,
        "sigma_dq": 0.0,
        "sigma_dtheta": 0.0,
        "velocity": "measured",
        "velocity_filter": None,
        "delay": 0,
        "torque_limit": [1.0, 2.5],
        "seed": 3,
        "wrist_sensor": None,
        "torque_rate": None,
    }
    d = Dissipation(spring_damping=1, viscous=np.array([0.1, 0.2]))
    assert d.describe() == {
        "spring_damping": 1.0,
        "viscous": [0.1, 0.2],
        "coulomb": 0.0,
        "static_friction": None,
        "stribeck_velocity": 0.05,
        "load_friction": 0.0,
        "friction_model": "stick-slip",
        "coulomb_velocity": 0.01,
    }
    assert type(d.describe()["spring_damping"]) is float
    c = ControlSettings(("fl",), (-10.0, -10.0, -12 + 3j, -12 - 3j), robust=RobustGains(bandwidth=5))
    record = c.describe()
    assert record["fl_poles"] == [-10.0, -10.0, "(-12+3j)", "(-12-3j)"] and record["controllers"] == ["fl"]
    assert record["robust"] == {
        "bandwidth": 5.0,
        "integral": 10.0,
        "motor_weight": 1.0,
        "velocity_weight": 1.0,
        "force_weight": 0.0,
        "force_integral": 0.0,
        "disturbance_observer": None,
        "bumpless": False,
        "sensed_state": False,
    }
    assert list(record) == [f.name for f in fields(ControlSettings)]
    task = Task(duration=1.0, motion=WaypointMotion((Waypoint(0.5, (0, 0, 0.02), stop=True),)))
    assert task.describe()["motion"] == {
        "type": "waypoints",
        "waypoints": [{"t": 0.5, "xyz": [0.0, 0.0, 0.02], "rpy": [0.0, 0.0, 0.0], "stop": True}],
    }
    assert list(SinusoidMotion().describe()) == ["type", "amplitude", "frequency", "direction"]
    assert describe(SinusoidMotion(), type="x")["direction"] == [0.0, 0.0, 1.0]


def test_read_table_checks_each_value_as_its_field_declares(tmp_path):
    def table(data):
        return Table(tmp_path / "s.toml", data, "[sensing]", keys(Sensing), ScenarioFileError)

    assert read_table(table({"sigma_dq": 1e-3, "delay": 2, "torque_limit": "effort"}), Sensing) == {
        "sigma_dq": 1e-3,
        "delay": 2,
        "torque_limit": "effort",
    }
    for data, message in (
        ({"sigma_q": -1.0}, "[sensing] sigma_q = -1.0: must be >= 0 [rad]"),
        ({"delay": 1.5}, "[sensing] delay = 1.5: expected an integer >= 0"),
        ({"velocity": "x"}, '[sensing] velocity = "x": valid values: measured, difference'),
        ({"velocity_filter": 0}, "[sensing] velocity_filter = 0: must be > 0 [Hz]"),
        ({"torque_limit": -2}, "[sensing] torque_limit = -2: must be > 0 [N m]"),
    ):
        with pytest.raises(ScenarioFileError) as err:
            read_table(table(data), Sensing)
        assert message in str(err.value) and str(tmp_path) in str(err.value)
    assert keys(Sensing, readable=True) == keys(Sensing)


def test_a_field_without_a_declaration_is_read_by_its_owner():
    from dataclasses import dataclass

    @dataclass(frozen=True)
    class P:
        a: float = param(1.0, kind="number", unit="m", help="the a")
        b: int = 2

    assert keys(P) == ("a", "b") and keys(P, readable=True) == ("a",)
    assert params(P)["a"].unit_text == " [m]" and params(P)["b"].kind is None
    assert describe(P()) == {"a": 1.0, "b": 2}
    with pytest.raises(ValueError, match="kind"):
        param(0, kind="float")


def test_field_default_is_the_default_or_a_fresh_factory_value():
    assert field_default(Task, "duration") == Task().duration == 2.0
    assert field_default(Task, "motion") == Task().motion == SinusoidMotion()
    assert field_default(ControlSettings, "robust") == RobustGains()


def test_the_scenario_tables_take_the_declared_fields():
    assert keys(Task, readable=True) == ("duration", "dt", "squeeze", "ik", "redundancy", "timing", "limit_margin")
    readable = ("controllers", "model_error", "model_spread", "model_seed", "compensate_friction", "friction_velocity",
                "observer")
    assert keys(ControlSettings, readable=True) == readable
    assert params(Task)["dt"].unit == "s" and params(ControlSettings)["observer"].minimum == "> 0"


def test_every_option_sets_declared_fields_and_with_options_sets_them(paper_arm):
    for option in OPTIONS.values():
        assert option.targets and option.param is not None, option.name
    s = Scenario(paper_arm).with_options(
        sigma_q=1e-5,
        sigma_dq=1e-3,
        encoder_counts=4096,
        seed=3,
        viscous=0.1,
        coulomb=0.2,
        plant="mujoco",
        stiffness_scale=2.0,
        model_spread=0.05,
        duration=1.0,
        amplitude=0.2,
    )
    assert s.sensing == Sensing(
        link_counts=4096,
        motor_counts=4096,
        sigma_q=1e-5,
        sigma_theta=1e-5,
        sigma_dq=1e-3,
        sigma_dtheta=1e-3,
        seed=3,
    )
    assert s.dissipation == Dissipation(viscous=0.1, coulomb=0.2) and s.engine == "mujoco"
    assert s.control == ControlSettings(model_spread=0.05, model_seed=3)
    assert s.task == Task(duration=1.0, motion=SinusoidMotion(amplitude=0.2))
    np.testing.assert_array_equal(s.robot.elastic.stiffness, 2 * paper_arm.elastic.stiffness)
    base = Scenario(paper_arm, sensing=Sensing(delay=3))
    assert base.with_options(sigma_q=1e-4).sensing == replace(base.sensing, sigma_q=1e-4, sigma_theta=1e-4)


def test_the_command_line_has_a_flag_for_every_option_that_is_one_and_the_sweep_an_axis():
    from daejnea.cli import build_parser
    from daejnea.study.sweep import AXES

    simulate = build_parser()._subparsers._group_actions[0].choices["simulate"]
    flags = {s for a in simulate._actions for s in a.option_strings}
    for option in OPTIONS.values():
        assert (option.flag_text in flags) == option.flag, option.name
    assert [a for a in AXES if a in OPTIONS] == [n for n, o in OPTIONS.items() if o.axis]
    assert set(AXES) - set(OPTIONS) == {"controller", "robot", "scenario"}
