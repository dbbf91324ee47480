"""Lost runs (daejnea.study.metrics): one definition, shown in `simulate`'s table with the fraction of
torques at the limit, the same in every sweep summary."""

from __future__ import annotations

import numpy as np
import pytest

from daejnea.study.experiment import run_experiment
from daejnea.study.metrics import LOST_ERROR_M, LOST_SATURATED, is_lost, lost_reason
from daejnea.study.outputs import format_table
from daejnea.study.scenario import Scenario

TRACKED = {"object_position_error_late_max_m": 0.01, "saturated_fraction": 0.0, "diverged_at_s": None}


@pytest.mark.parametrize(("change", "reason"), [
    ({}, None),
    ({"object_position_error_late_max_m": LOST_ERROR_M}, None),  # at the threshold: kept
    ({"saturated_fraction": LOST_SATURATED}, None),
    ({"object_position_error_late_max_m": 0.8}, f"late error 0.8 m > {LOST_ERROR_M:g} m"),
    ({"object_position_error_late_max_m": float("nan")}, f"late error nan m > {LOST_ERROR_M:g} m"),
    ({"saturated_fraction": 0.77}, f"77% of torques at the limit > {LOST_SATURATED:.0%}"),
    ({"diverged_at_s": 0.58}, "diverged at 0.58 s"),
    ({"diverged_at_s": "0.58"}, "diverged at 0.58 s"),  # a sweep row's text
    ({"diverged_at_s": ""}, None),
    ({"error": "ShapeError: x"}, "failed"),
    ({"object_position_error_late_max_m": ""}, "no metrics"),
])
def test_lost_reason_names_the_first_criterion_a_run_meets(change, reason):
    metrics = {**TRACKED, **change}
    assert lost_reason(metrics) == reason
    assert is_lost(metrics) == (reason is not None)


@pytest.fixture(scope="module")
def saturated(paper_arm):
    """fl and ct on the paper's experiment for 0.3 s with the motor torques saturated at 40 N m."""
    scenario = Scenario(paper_arm).with_options(controllers=("fl", "ct"), duration=0.3, torque_limit=40.0)
    return run_experiment(scenario, progress=False)


def test_the_saturated_fraction_is_the_share_of_torques_at_the_limit(saturated):
    for name, run in saturated.runs.items():
        at_limit = np.abs(run.tau) >= 40.0 - 1e-9  # the torques the plant got, one row per sample
        fraction = run.metrics["saturated_fraction"]
        # the commands are the rows but the last (the plant's last sample repeats the last command), counted
        # over every sample and joint
        assert fraction == at_limit[:-1].sum() / at_limit.size, name
        assert fraction > LOST_SATURATED


def test_the_simulate_table_shows_lost_runs_and_the_saturated_fraction(saturated):
    lines = format_table(saturated).splitlines()
    row = {ln[:32].strip(): ln[32:].split() for ln in lines}
    fractions = [saturated.runs[n].metrics["saturated_fraction"] for n in ("fl", "ct")]
    assert row["torques at the limit (fraction)"] == [f"{f:.3e}" for f in fractions]
    assert row["lost"] == ["yes", "yes"]
    (why,) = [ln for ln in lines if ln.startswith("lost: ")]
    for name, f in zip(("fl", "ct"), fractions, strict=True):
        assert f"{name} ({f:.0%} of torques at the limit > {LOST_SATURATED:.0%})" in why


def test_a_tracked_run_is_not_lost_and_its_table_says_so(paper_arm):
    result = run_experiment(Scenario(paper_arm).with_options(controllers=("fl",), duration=0.2), progress=False)
    lines = format_table(result).splitlines()
    row = {ln[:32].strip(): ln[32:].split() for ln in lines}
    assert row["lost"] == ["no"] and not [ln for ln in lines if ln.startswith("lost: ")]
    assert row["torques at the limit (fraction)"] == [f"{0.0:.3e}"]
