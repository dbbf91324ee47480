"""The excitation motion's timing (daejnea.identification.excite): a drive limit that the motion's own timing
crosses is met by stretching the sections where it is crossed (the planner's time scaling), their path and
amplitude kept, within the pass's duration."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from daejnea.identification.excite import excitation_scenario
from daejnea.planning.time_scaling import limit_ratios, torque_rate
from daejnea.robots import load_robot
from daejnea.study.experiment import plan_scenario
from daejnea.study.task import LIMIT_MARGIN

DURATION, SEED = 8.0, 1


@pytest.fixture(scope="module")
def paper_pass():
    """The paper's robot (no velocity or torque-rate limit binds its pass): one draw of an 8 s pass, its plan."""
    robot = load_robot("paper")
    points, scenario, _ = excitation_scenario(robot, duration=DURATION, seed=SEED, draws=1)
    return robot, points, plan_scenario(scenario).plan


def _first_phase(points):
    return [p for p in points if p["phase"] == 0]


@pytest.mark.parametrize("kind", ["velocity", "torque_rate"])
def test_a_drive_limit_is_met_by_stretching_the_phase(paper_pass, kind):
    robot, points, plan = paper_pass
    first = _first_phase(points)
    assert all(p["amplitude"] == 1.0 and p["stretch"] == 1.0 for p in first)  # as drawn: not scaled, not stretched
    end = first[-1]["t"]
    inside = plan.t <= end + 1e-9
    # the limit at 0.7 of the first phase's peak on every joint: that phase crosses it at its own timing
    peak = np.max(np.abs(plan.q[inside, 1] if kind == "velocity" else torque_rate(plan.t, plan.tau)[inside]), axis=0)
    limits = replace(robot.limits, **{kind: 0.7 * peak})
    tight = replace(robot, limits=limits)
    points2, scenario, _ = excitation_scenario(tight, duration=DURATION, seed=SEED, draws=1)
    first2 = _first_phase(points2)
    # the same path: the first phase's waypoints at the same poses (the amplitude kept), later in time
    assert len(first2) == len(first) and all(p["amplitude"] == 1.0 for p in first2)
    for a, b in zip(first, first2, strict=True):
        assert b["xyz"] == a["xyz"] and b["rpy"] == a["rpy"] and b["stop"] == a["stop"]
    assert first2[-1]["t"] > 1.1 * end
    assert max(p["stretch"] for p in first2) > 1.1
    # the pass keeps its duration and is within the limit; where the phase was stretched the limit is the
    # active one, at the time scaling's headroom (1 - LIMIT_MARGIN) within its 1% resolution
    assert scenario.task.duration == DURATION and scenario.task.timing == "as-given"
    assert points2[-1]["t"] == DURATION
    planned = plan_scenario(scenario)
    assert planned.violations == []
    stretched = planned.plan.t <= first2[-1]["t"] + 1e-9
    window = replace(planned.plan, **{k: getattr(planned.plan, k)[stretched]
                                      for k in ("t", "q", "F", "tau", "tau_e", "theta", "object_pose", "object_V")},
                     closure_residual=None)
    use = limit_ratios(limits, window)[kind]
    assert 1.0 - LIMIT_MARGIN - 0.03 <= use <= 1.0 - LIMIT_MARGIN + 1e-9, use


@pytest.mark.parametrize("bad", [{"max_stretch": 0.5}, {"max_stretch": float("nan")}, {"attempts": 0}])
def test_bad_settings_get_one_line(bad):
    from daejnea.core.errors import ParameterError

    with pytest.raises(ParameterError, match=f"excite: {next(iter(bad))} must be"):
        excitation_scenario(load_robot("paper"), **bad)
