"""What a new user meets first: a diverging controller's outputs, bounds on the sample count, the
plant's initial hand wrenches, one internal-force definition, limit reports, frame and angle hints,
and the README's Python example."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from clitools import one_error_line, run_cli

from daejnea.core.checks import frame_id
from daejnea.core.errors import FrameNotFound, ParameterError
from daejnea.study.experiment import run_experiment
from daejnea.study.metrics import internal_forces, plan_summary
from daejnea.study.scenario import Scenario
from daejnea.study.task import Task, Waypoint, WaypointMotion

ROOT = Path(__file__).resolve().parents[1]


_run = run_cli
_error_line = one_error_line


# ---- a diverging controller is a result ---------------------------------------------------------


@pytest.fixture(scope="module")
def diverged(tmp_path_factory):
    """``daejnea simulate --controller ct,fl`` on the paper's robot: ct diverges first (docs/results.md: about
    0.58 s), fl tracks."""
    out = tmp_path_factory.mktemp("diverged")
    rc, stdout, err = _run(["simulate", "--controller", "ct,fl", "--duration", "1", "--out", out])
    return rc, stdout, err, out


def test_a_diverging_first_controller_writes_every_output(diverged):
    rc, stdout, err, out = diverged
    assert rc == 0, err
    names = {p.name for p in out.iterdir()}
    assert {"results.json", "runs.npz", "replay.html", "simulate_object_z.png", "simulate_position_error.png",
            "simulate_velocity_error.png", "simulate_pose_error.png"} <= names
    results = json.loads((out / "results.json").read_text())["controllers"]
    t_div = results["ct"]["diverged_at_s"]
    assert 0.3 < t_div < 1.0 and results["fl"]["diverged_at_s"] is None
    with np.load(out / "runs.npz") as z:
        n_ct, n_fl = len(z["ct_q"]), len(z["fl_q"])
        assert n_fl == len(z["t"]) == 1001 and n_ct < n_fl
        assert z["t"][n_ct - 1] == pytest.approx(t_div, abs=1.5e-3)
    (row,) = [line for line in stdout.splitlines() if line.startswith("diverged at")]
    assert row.split()[2:] == [f"{t_div:.3f}", "s", "no", "(metrics", "up", "to", "then)"], row


def test_a_diverged_run_summarizes_its_limit_violations(diverged):
    _, stdout, _, _ = diverged
    lines = stdout.splitlines()
    k = next(i for i, line in enumerate(lines) if line.startswith("ct run:"))
    count = int(re.match(r"ct run: (\d+) limit violation\(s\):", lines[k]).group(1))
    assert count > 4
    assert lines[k + 1].startswith("  the first: joint ") and lines[k + 2].startswith("  in all: ")
    kinds = dict(re.findall(r"(position|velocity|effort) (\d+)", lines[k + 2]))
    assert sum(int(n) for n in kinds.values()) == count
    assert not lines[k + 3].startswith("  ")  # nothing more of this run


def test_play_of_a_diverged_run(diverged, monkeypatch):
    from daejnea import viz

    _, _, _, out = diverged
    seen = {}

    def fake(model, visuals, runs, **kwargs):  # the frames the viewer would stream, without a server
        vis = viz.offline_visualizer()
        layout = viz.build_scene(vis, model, visuals, payload_size=kwargs["payload_size"],
                                 run_names=[r.name for r in runs])
        seen["frames"] = viz.replay_animation(vis, layout, model, visuals, runs,
                                              desired_object_pose=kwargs["desired_object_pose"],
                                              desired_t=kwargs["desired_t"])[1]
        seen["runs"] = runs
        return vis

    monkeypatch.setattr(viz, "play_live", fake)
    monkeypatch.setattr(viz, "start_visualizer", viz.offline_visualizer)
    monkeypatch.setattr(viz.OfflineWindow, "url", lambda self: "offline", raising=False)
    rc, stdout, err = _run(["play", out / "runs.npz", "--no-wait"])
    assert rc == 0, err
    assert [r.name for r in seen["runs"]] == ["ct", "fl"] and len(seen["frames"]) > 25
    assert "ct: robot in its own colours" in stdout and "fl: translucent robot" in stdout


def test_play_help_says_the_robot_defaults_to_the_runs():
    rc, stdout, _ = run_cli(["play", "--help"])
    assert rc == 0
    text = " ".join(stdout.split())
    assert "instead of the robot recorded in the run file (the default)" in text
    assert "serve until Ctrl-C" in text


# ---- sample counts --------------------------------------------------------------------------------


@pytest.mark.parametrize("options, samples", [(["--dt", "1e-300"], "2e+300"),
                                              (["--duration", "1e300"], "1e+303"),
                                              (["--duration", "2000", "--dt", "0.001"], "2e+06")])
def test_a_sample_count_beyond_the_bound_is_one_line(tmp_path, options, samples):
    rc, _, err = _run(["plan", *options, "--out", tmp_path / "p.npz"])
    assert rc == 2
    assert f"is {samples} samples; at most 1,000,000" in _error_line(err)
    assert not (tmp_path / "p.npz").exists()


def test_a_scenario_file_with_a_tiny_dt_is_one_line(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text('robot = "paper"\n[task]\nduration = 2.0\ndt = 1e-300\n')
    rc, _, err = _run(["simulate", "--scenario", path, "--no-files"])
    assert rc == 2 and "samples; at most 1,000,000" in _error_line(err)


# ---- the plant starts at the plan's hand wrenches ---------------------------------------------------


@pytest.fixture(scope="module")
def squeezed(paper_arm):
    """A rest-to-rest waypoint motion of the paper's robot, planned with a 5 N squeeze."""
    motion = WaypointMotion((Waypoint(0.2, xyz=(0.0, 0.02, 0.03), rpy=(0.0, 0.0, 0.1)),))
    scenario = Scenario(paper_arm, Task(duration=0.2, squeeze=5.0, motion=motion)).with_options(controllers=("fl",))
    return run_experiment(scenario, progress=False)


def test_the_plant_starts_with_the_planned_hand_wrenches(squeezed):
    plan, run = squeezed.plan, squeezed.runs["fl"]
    # the motion starts at rest, so the plan's F(0) balances the object at rest: the plant holds it
    np.testing.assert_allclose(run.F[0], plan.F[0, 0], atol=1e-8)  # measured 4e-10 (N, N m)
    assert run.metrics["internal_force_error_initial_N"] < 1e-8
    assert abs(plan.F[0, 0]).max() > 5.0  # a real load, squeeze included


def test_the_minimum_norm_start_would_miss_the_squeeze(squeezed):
    """The reference the fix is measured against: the springs' minimum-norm static load also holds the
    chain at rest, but with an internal force of its own (measured -7.85 N: the hands pull the cube
    apart), not the plan's 5 N."""
    from daejnea.sim.plant import ElasticPlant

    scenario, plan = squeezed.scenario, squeezed.plan
    robot = scenario.robot
    grasp = squeezed.planned.system.system.grasp
    plant = ElasticPlant(robot.closed_chain(grasp))
    q0 = robot.q0
    tau_min, _ = plant.static_torque(q0)
    tau_plan, theta_plan = plant.static_torque(q0, hand_wrenches=plan.F[0, 0])
    zero = np.zeros(robot.nv)
    squeeze = []
    for tau in (tau_min, tau_plan):
        ddq, Fb = plant.link_acceleration(q0, zero, tau)
        assert np.abs(ddq).max() < 1e-9  # both hold the chain at rest
        F = plant.object_wrenches(q0, zero, ddq, Fb)
        squeeze.append(internal_forces(plant.object_pose(q0)[None], F[None], grasp)[0])
    assert abs(squeeze[0] - 5.0) > 1.0 and squeeze[1] == pytest.approx(5.0, abs=1e-8)
    np.testing.assert_allclose(theta_plan, q0 + tau_plan / robot.elastic.stiffness, rtol=1e-15)


def test_one_internal_force_for_the_plan_and_the_runs(squeezed):
    plan, run = squeezed.plan, squeezed.runs["fl"]
    grasp = squeezed.planned.system.system.grasp
    summary = plan_summary(plan, grasp)
    assert summary["peak_internal_force"] == pytest.approx(5.0, abs=1e-9)
    # the run's metric, the same function on the plant's wrenches: the plan's squeeze, held
    assert run.metrics["internal_force_peak_N"] == pytest.approx(5.0, abs=0.1)  # measured 5.0145
    # and an independent reading: (f_a - f_b) . u / 2 with u from the hands' positions
    from oracles import squeeze_force

    r = grasp.lever_arms(plan.object_pose[0], np.zeros((0, 3)))[:, 0]
    assert squeeze_force(plan.F[0, 0], r[0], r[1]) == pytest.approx(5.0, abs=1e-9)


def test_the_plan_command_prints_the_same_internal_force(tmp_path):
    rc, stdout, err = _run(["plan", "--duration", "0.05", "--squeeze", "5", "--out", tmp_path / "p.npz"])
    assert rc == 0, err
    assert "peak internal force (squeeze) 5.000 N" in stdout
    assert "7.071" not in stdout


# ---- messages ---------------------------------------------------------------------------------


def test_a_missing_frame_suggests_the_closest_and_lists_bodies_first(baxter_arm):
    with pytest.raises(FrameNotFound) as info:
        frame_id(baxter_arm.model, "left_hnd")
    message = str(info.value)
    assert message.endswith("did you mean 'left_hand_link' or 'left_hand_joint' or 'left_w2'?")
    shown = message.split("available frames: ")[1].split(", ... (")[0].split(", ")
    assert "left_hand_link" in shown and not any(f.endswith("_joint") for f in shown)


def test_an_angle_in_degrees_is_named(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text('robot = "paper"\n[task]\nduration = 1.0\n[[task.waypoints]]\nt = 1.0\nrpy = [0.0, 0.0, 20]\n')
    rc, _, err = _run(["plan", "--scenario", path, "--out", tmp_path / "p.npz"])
    assert rc == 2
    assert _error_line(err).endswith("rpy = [0.0, 0.0, 20]: angles are in radians: 20 is beyond 2 pi (if it is "
                                      "20 degrees, write 0.349066)")
    with pytest.raises(ParameterError, match="angles are in radians"):
        Waypoint(1.0, rpy=(0.0, 0.0, 20.0))


# ---- the README's example ------------------------------------------------------------------------


def test_the_readme_python_example_runs_on_the_pr2_example():
    done = subprocess.run([sys.executable, str(ROOT / "scripts" / "readme_example.py")], capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert float(done.stdout.strip().splitlines()[-1]) > 0  # the noisy run's late error [m]
