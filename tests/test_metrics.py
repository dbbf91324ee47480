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


# --- the hands' slip on the object: every sample at once, against Pinocchio's forward kinematics per sample

CHAIN_URDF = """<robot name="chain">
  <link name="base"/>
  <link name="l1"><inertial><mass value="1"/>{I}</inertial></link>
  <link name="l2"><inertial><mass value="1"/>{I}</inertial></link>
  <link name="l3"><inertial><mass value="1"/>{I}</inertial></link>
  <link name="tip"/>
  <joint name="slide" type="prismatic"><parent link="base"/><child link="l1"/><axis xyz="0.6 0 0.8"/>
    <origin xyz="0.1 0.2 0.3" rpy="0.3 -0.2 0.1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
  <joint name="tilt" type="revolute"><parent link="l1"/><child link="l2"/><axis xyz="0 1 0"/>
    <origin xyz="0 0 0.4" rpy="0 0.5 0"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <joint name="skew" type="{kind}"><parent link="l2"/><child link="l3"/><axis xyz="0.48 -0.6 0.64"/>
    <origin xyz="0.2 0 0.1" rpy="-0.4 0 0.7"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <joint name="tool" type="fixed"><parent link="l3"/><child link="tip"/>
    <origin xyz="0.05 -0.1 0.3" rpy="1 2 3"/></joint>
</robot>"""
_INERTIA = '<inertia ixx="1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/>'


def _positions_per_sample(model, frame_ids, q):
    import pinocchio as pin

    data = model.createData()
    out = np.empty((len(q), len(frame_ids), 3))
    for i, qi in enumerate(q):
        pin.framesForwardKinematics(model, data, qi)
        out[i] = [data.oMf[f].translation for f in frame_ids]
    return out


def test_frame_positions_are_pinocchios_forward_kinematics_to_round_off(paper_arm, baxter_arm):
    """Every 1-DoF kind (aligned and unaligned revolute, prismatic, fixed placements), on the paper's arm,
    Baxter and a chain of each kind, at random configurations (seeded)."""
    import pinocchio as pin

    from daejnea.study.metrics import frame_positions

    rng = np.random.default_rng(7)
    chain = pin.buildModelFromXML(CHAIN_URDF.format(kind="revolute", I=_INERTIA))
    models = [(paper_arm.model, [paper_arm.model.getFrameId(f) for f in paper_arm.ee_frames]),
              (baxter_arm.model, [baxter_arm.model.getFrameId(f) for f in baxter_arm.ee_frames]),
              (chain, [chain.getFrameId("tip"), chain.getFrameId("l2")])]
    for model, fids in models:
        q = rng.uniform(-2.0, 2.0, (40, model.nq))
        got = frame_positions(model, fids, q)
        assert got is not None and got.shape == (40, len(fids), 3)
        ref = _positions_per_sample(model, fids, q)
        np.testing.assert_allclose(got, ref, rtol=0, atol=1e-13 * max(1.0, np.abs(ref).max()))
    # a joint of another kind (a continuous joint: 2 coordinates): None, the caller goes per sample
    continuous = pin.buildModelFromXML(CHAIN_URDF.format(kind="continuous", I=_INERTIA))
    assert frame_positions(continuous, [continuous.getFrameId("tip")], np.zeros((3, continuous.nq))) is None


def test_grasp_slip_is_the_per_sample_reference_to_round_off(paper_arm):
    """The slip of a closed-loop run (fl on the paper's experiment, 0.2 s, a model 10% off: the closure
    drifts) as Pinocchio's per-sample forward kinematics gives it, and the row's metric from it."""
    from daejnea.dynamics.friction_grasp import contact_frames
    from daejnea.study.metrics import grasp_metrics, grasp_slip

    scenario = Scenario(paper_arm).with_options(controllers=("fl",), duration=0.2, model_error=0.1)
    result = run_experiment(scenario, progress=False)
    run, system = result.runs["fl"], result.planned.system.system
    got = grasp_slip(system, run.q, run.object_pose)
    hands = _positions_per_sample(system.model, system.frame_ids, run.q)
    frames = contact_frames(*system.grasp.placements)
    p0 = -system.grasp.lever_arms_in_object
    ref = np.empty_like(got)
    for i, oMo in enumerate(run.object_pose):
        for k in range(2):
            ref[i, k] = frames[k].T @ (oMo[:3, :3].T @ (hands[i, k] - oMo[:3, 3]) - p0[k])
    assert np.abs(ref).max() > 0  # not trivially zero: the plant's closure error
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-14)
    slip = float(np.linalg.norm(ref[:, :, :2], axis=2).max())
    assert grasp_metrics(system, run.q, run.object_pose)["grasp_slip_max_m"] == pytest.approx(slip, rel=0, abs=1e-15)
    assert run.metrics["grasp_slip_max_m"] == pytest.approx(slip, rel=0, abs=1e-15)
