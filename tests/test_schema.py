"""The declared parameters (daejnea.schema): the tables read from them, the records derived from them,
and the one table of scenario options (its command-line flags, sweep axes and fields)."""

from dataclasses import fields

import numpy as np
import pytest

from daejnea.config_file import Table
from daejnea.errors import ScenarioFileError
from daejnea.robust import RobustGains
from daejnea.schema import describe, keys, param, params, read_table
from daejnea.sim.plant import Dissipation
from daejnea.sim.sensing import Sensing
from daejnea.study.scenario import (
    ControlSettings,
    SinusoidMotion,
    Task,
    Waypoint,
    WaypointMotion,
)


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
    }
    d = Dissipation(spring_damping=1, viscous=np.array([0.1, 0.2]))
    assert d.describe() == {
        "spring_damping": 1.0,
        "viscous": [0.1, 0.2],
        "coulomb": 0.0,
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


def test_the_scenario_tables_take_the_declared_fields():
    from daejnea.study.scenario import ControlSettings, Task

    assert keys(Task, readable=True) == ("duration", "dt", "squeeze", "ik")
    readable = ("controllers", "model_error", "model_spread", "model_seed", "observer")
    assert keys(ControlSettings, readable=True) == readable
    assert params(Task)["dt"].unit == "s" and params(ControlSettings)["observer"].minimum == "> 0"
