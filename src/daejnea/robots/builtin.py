"""The robots shipped with daejnea, as package data (robot files and URDFs in ``robots/data``).

The built-in robots are ordinary robot files (:mod:`daejnea.robots.robot_file`): ``paper`` (the
paper's dual arm, Section V.B) and ``baxter`` (Rethink Baxter from example-robot-data). They load
through the same code path as a user's file.
"""

from __future__ import annotations

from pathlib import Path
from types import MappingProxyType

from daejnea.core.errors import ModelError

__all__ = ["BUILTIN_ROBOTS", "builtin_robot_file", "data_path"]

#: Built-in robot name -> its robot file in the package data.
BUILTIN_ROBOTS: MappingProxyType[str, str] = MappingProxyType({"paper": "paper.toml", "baxter": "baxter.toml"})


def data_path(name: str) -> Path:
    """Filesystem path of the package data file ``robots/data/<name>`` (found with importlib.resources)."""
    from importlib import resources  # here, not at import: it pulls in tempfile, zipfile, ...

    path = Path(str(resources.files("daejnea.robots") / "data" / name))
    if not path.is_file():
        raise ModelError(f"package data file {name!r} is missing from the daejnea installation ({path}); "
                         f"reinstall daejnea")
    return path


def builtin_robot_file(name: str) -> Path:
    """The robot file of a built-in robot (``paper``, ``baxter``)."""
    if name not in BUILTIN_ROBOTS:
        raise ModelError(f"unknown built-in robot {name!r}; built-in robots: {', '.join(BUILTIN_ROBOTS)}")
    return data_path(BUILTIN_ROBOTS[name])
