"""Progress bars (tqdm): drawn on a terminal, silent elsewhere, and long work draws them."""

from __future__ import annotations

import io
import sys

import numpy as np

from daejnea.planning.planner import Planner
from daejnea.planning.trajectory import PaperTrajectory


class _Terminal(io.StringIO):
    def isatty(self):
        return True


def _plan(robot, progress):
    system = Planner(robot.closed_chain())
    system.plan(PaperTrajectory(system.initial_object_pose()), 1e-3 * np.arange(5), progress=progress)


def test_planning_draws_its_bar_on_a_terminal_only(paper_arm, monkeypatch):
    err = _Terminal()
    monkeypatch.setattr(sys, "stderr", err)
    _plan(paper_arm, None)
    assert "DA-EJNEA plan:" in err.getvalue() and "/5 [" in err.getvalue()  # tqdm, erased at the end (leave=False)
    err.seek(0)
    err.truncate()
    _plan(paper_arm, False)  # never
    assert err.getvalue() == ""
    quiet = io.StringIO()  # not a terminal
    monkeypatch.setattr(sys, "stderr", quiet)
    _plan(paper_arm, None)
    assert quiet.getvalue() == ""
