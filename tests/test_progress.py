"""The progress bar: what it draws, when it stays silent, and that long work draws it."""

from __future__ import annotations

import io

import numpy as np

from daejnea.robots import load_robot
from daejnea.planner import DualArmSystem
from daejnea.progress import Progress, progress
from daejnea.trajectory import PaperTrajectory


def test_bar_counts_to_the_total_and_ends_its_line():
    stream = io.StringIO()
    with Progress(4, "work", enabled=True, stream=stream, width=8, max_rate=1e9) as bar:
        for _ in range(4):
            bar.update(1)
    frames = stream.getvalue().split("\r")[1:]
    assert frames[0].startswith("work [##------]  25.0%")
    assert frames[-1].startswith("work [########] 100.0%") and frames[-1].endswith("\n")


def test_silent_when_the_stream_is_not_a_terminal():
    stream = io.StringIO()  # isatty() is False
    assert list(progress(range(3), desc="quiet", stream=stream)) == [0, 1, 2]
    assert stream.getvalue() == ""


def test_planning_draws_its_bar_on_stderr(capsys):
    robot = load_robot("paper", visuals=False)
    system = DualArmSystem(robot)
    system.plan(PaperTrajectory(system.initial_object_pose()), 1e-3 * np.arange(5), progress=True)
    err = capsys.readouterr().err
    assert "DA-EJNEA plan [" in err and "100.0%" in err.split("\r")[-1]
