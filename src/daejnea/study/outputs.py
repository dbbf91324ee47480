"""What ``daejnea simulate`` prints and writes: the metrics table, the plots, the metrics JSON, the
runs npz and the HTML replay, each file with the provenance of the robot and the scenario; and the
runs npz read back (:func:`load_runs`, for ``daejnea play`` and ``daejnea identify``)."""

from __future__ import annotations

import json
import logging
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from daejnea.config.provenance import PROVENANCE_KEY, check_urdf, provenance_array, read_provenance
from daejnea.core.errors import DaejneaError
from daejnea.study.control import CONTROLLER_NAMES
from daejnea.study.metrics import lost_reason

if TYPE_CHECKING:
    from daejnea.study.experiment import ExperimentResult

__all__ = ["SavedRuns", "format_table", "load_runs", "write_outputs"]

log = logging.getLogger(__name__)


def format_table(result: ExperimentResult) -> str:
    """The per-controller metrics as a text table, the fraction of torques at the limit and whether each run
    is lost (and why: :func:`~daejnea.study.metrics.lost_reason`) included."""
    keys = [
        ("object position error max", "object_position_error_max_m", "m"),
        ("object position error rms", "object_position_error_rms_m", "m"),
        ("  ... max over the second half", "object_position_error_late_max_m", "m"),
        ("object velocity error max", "object_velocity_error_max_m_s", "m/s"),
        ("object orientation error max", "object_orientation_error_max_rad", "rad"),
        ("joint error max", "joint_error_max_rad", "rad"),
        ("motor torque peak", "motor_torque_peak_Nm", "N m"),
        ("internal force peak", "internal_force_peak_N", "N"),
        ("  ... error against the plan", "internal_force_error_max_N", "N"),
        ("torques at the limit (fraction)", "saturated_fraction", ""),
        ("wall time", "wall_time_s", "s"),
    ]
    names = list(result.runs)
    if result.scenario.task.push is not None:
        keys[-1:-1] = [("push: deflection max", "push_deflection_max_m", "m"),
                       ("push: deflection at its end", "push_deflection_end_m", "m"),
                       ("push: recovery time", "push_recovery_s", "s")]
    held = result.scenario.robot.contact.held_by_friction
    if held:  # a grasp held by friction: the slip of the hands on the object
        keys.insert(-1, ("grasp slip max", "grasp_slip_max_m", "m"))
    lines = [f"{'metric':<32}" + "".join(f"{n:>14}" for n in names) + "  unit"]
    for label, key, unit in keys:
        lines.append(f"{label:<32}" + "".join(f"{'-':>14}" if result.runs[n].metrics.get(key) is None
                                              else f"{result.runs[n].metrics[key]:14.3e}" for n in names)
                     + f"  {unit}")
    lines.append(f"{'diverged at':<32}" + "".join(
        f"{'no':>14}" if result.runs[n].metrics["diverged_at_s"] is None
        else f"{result.runs[n].metrics['diverged_at_s']:>12.3f} s" for n in names)
        + "  (metrics up to then)" * any(result.runs[n].metrics["diverged_at_s"] is not None for n in names))
    if held:
        lines.append(f"{'object dropped':<32}" + "".join(
            f"{'yes' if result.runs[n].metrics['grasp_dropped'] else 'no':>14}" for n in names))
    reasons = {n: lost_reason(result.runs[n].metrics) for n in names}
    lines.append(f"{'lost':<32}" + "".join(f"{'no' if reasons[n] is None else 'yes':>14}" for n in names))
    lost = [f"{n} ({why})" for n, why in reasons.items() if why is not None]
    if lost:
        lines.append(f"lost: {'; '.join(lost)} (see daejnea.study.metrics.lost_reason)")
    if "fl" in result.runs and "ct" in result.runs:
        ratio = (result.runs["ct"].metrics["object_position_error_max_m"]
                 / result.runs["fl"].metrics["object_position_error_max_m"])
        lines.append(f"computed torque / feedback linearization, max object position error: {ratio:.3g}")
    return "\n".join(lines)


def write_outputs(result: ExperimentResult, out_dir, *, json_path=None, html_path=None, plots=None) -> dict:
    """PNG plots (figs 8-10), JSON metrics, run npz and the HTML replay; returns the paths.

    ``plots``: a :class:`~daejnea.viz.background.BackgroundPlots` to draw the figures in while this process writes
    the rest (default: drawn here first)."""
    from daejnea.viz import Run, replay_html
    from daejnea.viz.background import BackgroundPlots
    from daejnea.viz.plots import plot_object_tracking, plot_pose_errors

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    plan = result.plan
    robot = result.scenario.robot
    record = result.scenario.describe()
    paths: dict[str, str | list[str]] = {}
    z_d, dz_d = plan.object_pose[:, 2, 3], plan.object_V[:, 0, 2]
    runs = {CONTROLLER_NAMES[n]: (r.object_pose[:, 2, 3], r.object_V[:, 2]) for n, r in result.runs.items()}
    plots = BackgroundPlots(process=False) if plots is None else plots
    figures = [plots.submit(plot_object_tracking, out / "simulate", plan.t, (z_d, dz_d), runs),
               plots.submit(plot_pose_errors, out / "simulate", plan.object_pose,
                            {n: r.object_pose for n, r in result.runs.items()}, plan.t)]
    json_path = Path(json_path) if json_path else out / "results.json"
    json_path.parent.mkdir(parents=True, exist_ok=True)
    json_path.write_text(json.dumps(result.to_json(), indent=2))
    paths["json"] = str(json_path)
    npz = out / "runs.npz"
    arrays = {"t": plan.t, "desired_q": plan.q[:, 0], "desired_object_pose": plan.object_pose,
              "desired_object_V": plan.object_V[:, 0], "payload_size": np.asarray(robot.payload.size, float),
              "controllers": np.array(list(result.runs)), PROVENANCE_KEY: provenance_array(record)}
    for n, r in result.runs.items():
        for key in ("q", "dq", "theta", "tau", "F", "object_pose", "object_V"):
            arrays[f"{n}_{key}"] = getattr(r, key)
        arrays.update({f"{n}_log_{c}": v for c, v in r.log.items()})
    np.savez(npz, **arrays)
    paths["npz"] = str(npz)
    html = Path(html_path) if html_path else out / "replay.html"
    html.parent.mkdir(parents=True, exist_ok=True)
    model, visuals = robot.viewer_models()
    replay_html(html, model, visuals, [Run(n, r.t, r.q, r.object_pose) for n, r in result.runs.items()],
                desired_object_pose=plan.object_pose, desired_t=plan.t, payload_size=robot.payload.size,
                payload_com=robot.payload.com)
    paths["html"] = str(html)
    paths["plots"] = [str(p) for job in figures for p in job.result()]
    for k, v in paths.items():
        log.info("wrote %s: %s", k, v)
    return paths


@dataclass(frozen=True, eq=False)
class SavedRuns:
    """A ``runs.npz`` read back: the ``provenance`` record, the runs (:class:`~daejnea.viz.Run`; a
    diverged run is shorter than the plan), the desired object poses at the plan's times
    ``desired_t``, the payload's box size and centre of mass."""

    provenance: dict
    runs: list
    desired_object_pose: np.ndarray
    desired_t: np.ndarray
    payload_size: np.ndarray
    payload_com: np.ndarray


def load_runs(path, *, allow_changed_urdf: bool = False) -> SavedRuns:
    """Read ``runs.npz`` written by :func:`write_outputs`; raise if the URDF changed since (see
    :func:`~daejnea.config.provenance.check_urdf`)."""
    from daejnea.viz import Run

    path = Path(path)
    where = f"run file {str(path)!r}"
    if not path.is_file():
        raise DaejneaError(f"{where} not found (write one with `daejnea simulate`)")
    try:
        with np.load(path, allow_pickle=False) as z:
            names = [str(n) for n in z["controllers"]] if "controllers" in z.files else []
            need = ["t", "controllers", "desired_object_pose", "payload_size", PROVENANCE_KEY]
            need += [f"{n}_{k}" for n in names for k in ("q", "object_pose")]
            missing = [k for k in need if k not in z.files]
            if missing:
                raise DaejneaError(f"{where} lacks arrays {missing}; is it a `daejnea simulate` runs.npz?")
            record = read_provenance(z, where)
            assert record is not None  # PROVENANCE_KEY is among the arrays checked above
            t = z["t"]
            runs = [Run(n, t[:len(z[f"{n}_q"])], z[f"{n}_q"], z[f"{n}_object_pose"]) for n in names]
            saved = SavedRuns(record, runs, z["desired_object_pose"], t, z["payload_size"],
                              np.array(record["robot"].get("payload_com", (0.0, 0.0, 0.0)), float))
    except (OSError, ValueError, KeyError, zipfile.BadZipFile) as exc:
        raise DaejneaError(f"{where} is not a `daejnea simulate` runs.npz ({exc})") from None
    check_urdf(saved.provenance["robot"], where, allow_changed=allow_changed_urdf)
    return saved
