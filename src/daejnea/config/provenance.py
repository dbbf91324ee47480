"""Provenance: what every written plan, run and results file records about the robot and the scenario.

:func:`robot_record` is a JSON-ready description of a :class:`~daejnea.robots.DualArm`: its name,
the robot file (path and contents) it was loaded from, the URDF's absolute path and SHA-256, the
hand frames and the locked joints. :func:`replay_model` rebuilds the kinematic model of a run from
that record, whatever robot made it, after :func:`check_urdf` has compared the URDF's hash.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np

from daejnea.core.errors import DaejneaError
from daejnea.robots.urdf import file_sha256

__all__ = ["PROVENANCE_KEY", "check_urdf", "provenance_array", "read_provenance", "replay_model", "robot_record"]

log = logging.getLogger(__name__)

#: The name of the provenance entry in a plan's or a run's npz (a JSON string).
PROVENANCE_KEY = "provenance"


def robot_record(robot) -> dict:
    """The robot's provenance (JSON-ready)."""
    from daejnea import __version__

    record = {
        "name": robot.name,
        "robot_file": None if robot.robot_file is None else str(robot.robot_file),
        "robot_file_text": robot.robot_file_text,
        "urdf": str(robot.source.path),
        "urdf_sha256": robot.source.sha256,
        "ee_frames": list(robot.ee_frames),
        "locked_joints": dict(robot.locked_joints),
        "package_dirs": list(robot.package_dirs),
        "joint_names": list(robot.joint_names),
        "payload_size": [float(x) for x in robot.payload.size],
        "payload_com": [float(x) for x in robot.payload.com],
        "daejnea_version": __version__,
    }
    contact = getattr(robot, "contact", None)
    if contact is not None and contact.held_by_friction:  # a grasp held by friction (a weld: no entry)
        record["grasp_contact"] = contact.describe()
    return record


def provenance_array(record: dict) -> np.ndarray:
    """``record`` as the 0-d string array an npz stores."""
    return np.array(json.dumps(record))


def read_provenance(npz, where: str) -> dict | None:
    """The provenance dict of an open npz (``numpy.load``), or None if the file has none."""
    if PROVENANCE_KEY not in npz.files:
        return None
    try:
        return json.loads(str(npz[PROVENANCE_KEY]))
    except (ValueError, TypeError) as exc:
        raise DaejneaError(f"{where}: its provenance record is not valid JSON ({exc})") from None


def check_urdf(robot: dict, where: str, *, allow_changed: bool = False) -> None:
    """Raise unless the URDF a record names still exists with the same SHA-256 (``allow_changed``: log it)."""
    path = Path(robot["urdf"])
    if not path.is_file():
        msg = (f"{where}: the URDF it was made with, {path}, no longer exists; replay it with --robot FILE.toml "
               f"naming the robot")
        if not allow_changed:
            raise DaejneaError(msg)
        log.warning(msg)
        return
    now = file_sha256(path)
    if now != robot["urdf_sha256"]:
        msg = (f"{where}: the URDF {path} changed since it was made (sha256 {robot['urdf_sha256'][:12]}... "
               f"then, {now[:12]}... now); its robot is not the one that made it. Use "
               f"--allow-changed-urdf to replay it anyway")
        if not allow_changed:
            raise DaejneaError(msg)
        log.warning(msg)


def replay_model(robot: dict):
    """``(model, visual_model)`` of the robot a record describes: its URDF with the same joints locked."""
    from daejnea.robots.reduction import reduced_model

    model, geom, _ = reduced_model(robot["urdf"], tuple(robot["ee_frames"]), robot["locked_joints"],
                                   visuals=True, package_dirs=robot.get("package_dirs", ()))
    names = [model.names[j] for j in range(1, model.njoints)]
    if names != list(robot["joint_names"]):
        raise DaejneaError(f"the URDF {robot['urdf']} gives joints {names}, the run has {robot['joint_names']}")
    return model, geom
