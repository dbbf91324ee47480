"""Provenance: plans and runs record the robot file and the URDF's hash; `daejnea play` replays a run made
by any robot, and says so when its URDF changed since."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from daejnea import viz
from daejnea.cli import main
from daejnea.planning.planner import Plan
from daejnea.robots.builtin import builtin_robot_file
from daejnea.robots.paper import PAPER_URDF


@pytest.fixture
def own_robot(tmp_path):
    """The paper's robot file and URDF copied to a folder of the test's, under another name."""
    shutil.copy(PAPER_URDF, tmp_path / "dual_arm.urdf")
    text = builtin_robot_file("paper").read_text().replace('name = "paper"', 'name = "my-copy"')
    (tmp_path / "mine.toml").write_text(text)
    return tmp_path / "mine.toml"


@pytest.fixture
def run_file(own_robot, tmp_path):
    out = tmp_path / "sim"
    assert main(["simulate", "--robot", str(own_robot), "--duration", "0.05", "--controller", "fl",
                 "--out", str(out)]) == 0
    return out / "runs.npz"


def _stub_player(monkeypatch):
    calls = []

    def play_live(model, visual_model, runs, **kwargs):
        calls.append((model, visual_model, runs, kwargs))
        return viz.offline_visualizer()

    monkeypatch.setattr(viz, "play_live", play_live)
    return calls


def test_runs_and_results_record_the_robot_file_and_the_urdf(run_file, own_robot):
    with np.load(run_file) as z:
        record = json.loads(str(z["provenance"]))
    robot = record["robot"]
    assert robot["name"] == "my-copy" and robot["robot_file"] == str(own_robot)
    assert robot["robot_file_text"] == own_robot.read_text()
    assert robot["urdf"] == str(own_robot.parent / "dual_arm.urdf")
    assert robot["urdf_sha256"] == __import__("hashlib").sha256(PAPER_URDF.read_bytes()).hexdigest()
    results = json.loads((run_file.parent / "results.json").read_text())
    assert results["scenario"]["robot"] == robot
    assert results["scenario"]["task"]["duration"] == 0.05


def test_play_rebuilds_the_robot_that_made_the_run(run_file, monkeypatch, capsys):
    calls = _stub_player(monkeypatch)
    assert main(["play", str(run_file), "--no-realtime", "--no-wait"]) == 0
    (model, visuals, runs, kwargs), = calls
    assert model.nv == 14 and visuals.ngeoms > 14
    assert [r.name for r in runs] == ["fl"]
    np.testing.assert_array_equal(kwargs["payload_size"], [0.2, 0.2, 0.2])


def test_play_says_when_the_urdf_changed(run_file, own_robot, monkeypatch, capsys):
    calls = _stub_player(monkeypatch)
    urdf = own_robot.parent / "dual_arm.urdf"
    urdf.write_text(urdf.read_text().replace('value="3.2"', 'value="3.3"', 1))
    assert main(["play", str(run_file), "--no-realtime"]) == 2
    (line,) = capsys.readouterr().err.splitlines()
    assert line.startswith(f"daejnea: error: run file {str(run_file)!r}: the URDF {urdf} changed since it was "
                           f"made (sha256 ")
    assert "--allow-changed-urdf" in line and not calls
    assert main(["play", str(run_file), "--no-realtime", "--no-wait", "--allow-changed-urdf"]) == 0
    assert "daejnea: warning: run file" in capsys.readouterr().err and len(calls) == 1
    urdf.unlink()
    assert main(["play", str(run_file), "--no-realtime"]) == 2
    assert "no longer exists" in capsys.readouterr().err
    # replay on a given robot
    assert main(["play", str(run_file), "--no-realtime", "--no-wait", "--robot", "paper"]) == 0


def test_a_plan_loaded_after_its_urdf_changed_says_so(own_robot, tmp_path):
    path = tmp_path / "plan.npz"
    assert main(["plan", "--robot", str(own_robot), "--duration", "0.01", "--out", str(path)]) == 0
    assert Plan.load(path).provenance["robot"]["name"] == "my-copy"
    urdf = own_robot.parent / "dual_arm.urdf"
    urdf.write_text(urdf.read_text() + "\n")
    from daejnea.core.errors import DaejneaError

    with pytest.raises(DaejneaError, match=r"the URDF .*dual_arm.urdf changed since it was made"):
        Plan.load(path)
    assert Plan.load(path, allow_changed_urdf=True).n_samples == 11
