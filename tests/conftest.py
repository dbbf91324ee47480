"""Shared fixtures: the loaded robots (loaded once per session) and a writer of broken URDFs."""

from __future__ import annotations

from pathlib import Path

import pytest


@pytest.fixture(scope="session")
def paper_arm():
    from daejnea.robots import load_robot

    return load_robot("paper")


@pytest.fixture(scope="session")
def baxter_arm():
    """Baxter without its visual meshes (loading the DAE meshes takes seconds)."""
    from daejnea.robots import load_robot

    return load_robot("baxter", visuals=False)


@pytest.fixture(scope="session")
def paper_urdf_text() -> str:
    from daejnea.robots.paper import PAPER_URDF

    return PAPER_URDF.read_text()


@pytest.fixture
def write_urdf(tmp_path):
    """``write_urdf(text, name="robot.urdf") -> Path`` of a file in the test's tmp_path."""

    def write(text: str, name: str = "robot.urdf") -> Path:
        path = tmp_path / name
        path.write_text(text)
        return path

    return write
