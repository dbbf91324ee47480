"""Matplotlib figures of the paper's Section V (figs 6-10), written as PNG files.

Figures are drawn on :class:`matplotlib.figure.Figure` objects with the Agg canvas,
never through ``pyplot``: no display, no global figure state, no backend switch in
the caller's process. Every function returns the list of PNG paths it wrote.

- :func:`plot_joint_comparison`: figs 6-7, joint positions and velocities of several
  engines (e.g. the EJNEA plant and MuJoCo), and their errors against the first one.
- :func:`plot_object_tracking`: figs 8-10, the object's motion along one axis for
  several controllers against the desired one, and each controller's tracking
  errors in its own subplot (errors of controllers can differ by orders of
  magnitude; ``log_errors=True`` plots ``|e|`` on a log axis instead).
- :func:`plot_pose_errors`: for any motion, each controller's object position error per base axis
  with its 3-D norm, and its orientation error (rotation vector per base axis and angle).

:class:`daejnea.viz.background.BackgroundPlots` draws them in a process of their own.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from daejnea.core.checks import check_array
from daejnea.core.errors import ParameterError, ShapeError

__all__ = ["plot_joint_comparison", "plot_object_tracking", "plot_pose_errors", "DPI"]

DPI = 120
_STYLES = ("-", "--", ":", "-.")
_RUN_COLOURS = ("tab:blue", "tab:red", "tab:green", "tab:purple", "tab:orange", "tab:brown")
_LOG_FLOOR = 1e-16  # |e| below this is drawn at this value on log axes


def _figure(nrows, ncols=1, *, figsize, sharex=True):
    try:
        from matplotlib.figure import Figure
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError("daejnea.viz.plots needs matplotlib: `pip install matplotlib`") from exc
    fig = Figure(figsize=figsize)
    axes = fig.subplots(nrows, ncols, sharex=sharex, squeeze=False)
    return fig, axes[:, 0] if ncols == 1 else axes


# margins [inch] of the single-column figures (fixed: matplotlib's tight_layout measures every text
# again, which took as long as drawing the figure)
_LEFT, _RIGHT, _TOP, _BOTTOM, _GAP = 0.95, 0.2, 0.4, 0.55, 0.6


def _save(fig, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    W, H = fig.get_size_inches()
    rows = max(1, len(fig.axes))
    top = _TOP + (0.35 if fig.get_suptitle() else 0.0)
    axis_height = (H - top - _BOTTOM - (rows - 1) * _GAP) / rows
    fig.subplots_adjust(left=_LEFT / W, right=1.0 - _RIGHT / W, top=1.0 - top / H, bottom=_BOTTOM / H,
                        hspace=_GAP / axis_height)
    fig.savefig(path, dpi=DPI, format="png", pil_kwargs={"compress_level": 1})
    return path


def _prefix_path(path_prefix, suffix: str) -> Path:
    prefix = Path(path_prefix)
    return prefix.with_name(f"{prefix.name}_{suffix}.png")


def _plot_error(ax, t, e, *, log: bool, **style):
    if log:
        ax.semilogy(t, np.maximum(np.abs(e), _LOG_FLOOR), **style)
    else:
        ax.plot(t, e, **style)


def _check_time(t):
    t = check_array("t", t, (None,))
    if t.size < 2:
        raise ShapeError(f"t: need at least 2 samples to plot, got {t.size}")
    return t


def plot_joint_comparison(
    path_prefix,
    t,
    series: Mapping[str, tuple[np.ndarray, np.ndarray]],
    joint_labels: Sequence[str] | None = None,
    title: str = "",
    *,
    position_unit: str = "rad",
    velocity_unit: str = "rad/s",
    log_errors: bool = False,
) -> list[Path]:
    """Joint motions of several engines and their differences (paper figs 6 and 7).

    path_prefix: output prefix; writes ``<prefix>_positions.png`` with (a) positions
        and (b) velocities of every joint and engine, and, when there are at least two
        series, ``<prefix>_errors.png`` with (c) ``q_s - q_ref`` and (d)
        ``dq_s - dq_ref`` of every further series s against the first one, ref.
    t: (T,) time [s]. series: name -> (q (T, n), dq (T, n)), the first is the
        reference. joint_labels: n names (default ``q1..qn``). Units of q and dq as
        given (``position_unit``, ``velocity_unit``). log_errors: plot ``|e|`` on a
        log axis. Joints are told apart by colour, engines by line style.
    """
    t = _check_time(t)
    if not series:
        raise ParameterError("plot_joint_comparison: series is empty; give name -> (q, dq)")
    data = {}
    n: int | None = None
    for name, pair in series.items():
        if len(pair) != 2:
            raise ShapeError(f"series {name!r}: expected a pair (q, dq), got {len(pair)} items")
        q = check_array(f"series {name!r}: q", pair[0], (t.size, n))
        n = q.shape[1]
        dq = check_array(f"series {name!r}: dq", pair[1], (t.size, n))
        data[str(name)] = (q, dq)
    assert n is not None  # series is not empty
    labels = [f"q{i + 1}" for i in range(n)] if joint_labels is None else [str(s) for s in joint_labels]
    if len(labels) != n:
        raise ShapeError(f"joint_labels: {len(labels)} labels for {n} joints")

    import matplotlib

    cmap = matplotlib.colormaps["tab10" if n <= 10 else "tab20"]
    colours = [cmap(i % cmap.N) for i in range(n)]
    names = list(data)
    written = []

    def legends(ax, engine_names):
        from matplotlib.lines import Line2D

        joints = [Line2D([], [], color=colours[j], label=labels[j]) for j in range(n)]
        first = ax.legend(handles=joints, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7,
                          ncols=1 if n <= 8 else 2, title="joint", title_fontsize=8)
        ax.add_artist(first)
        engines = [Line2D([], [], color="k", linestyle=_STYLES[k % len(_STYLES)], label=s)
                   for k, s in enumerate(engine_names)]
        ax.legend(handles=engines, loc="lower left", bbox_to_anchor=(1.01, 0.0), fontsize=7,
                  title="engine", title_fontsize=8)

    fig, (ax_q, ax_dq) = _figure(2, figsize=(9.0, 6.5))
    for k, name in enumerate(names):
        q, dq = data[name]
        style = dict(linestyle=_STYLES[k % len(_STYLES)], linewidth=1.6 if k == 0 else 1.1)
        for j in range(n):
            ax_q.plot(t, q[:, j], color=colours[j], **style)
            ax_dq.plot(t, dq[:, j], color=colours[j], **style)
    ax_q.set_ylabel(f"joint position [{position_unit}]")
    ax_q.set_title("(a) joint positions")
    ax_dq.set_ylabel(f"joint velocity [{velocity_unit}]")
    ax_dq.set_title("(b) joint velocities")
    ax_dq.set_xlabel("time [s]")
    for ax in (ax_q, ax_dq):
        ax.grid(True, alpha=0.3)
        legends(ax, names)
    if title:
        fig.suptitle(title)
    written.append(_save(fig, _prefix_path(path_prefix, "positions")))

    if len(names) >= 2:
        ref = names[0]
        q0, dq0 = data[ref]
        fig, (ax_e, ax_de) = _figure(2, figsize=(9.0, 6.5))
        for k, name in enumerate(names[1:], start=1):
            q, dq = data[name]
            style = dict(linestyle=_STYLES[(k - 1) % len(_STYLES)], linewidth=1.1)
            for j in range(n):
                _plot_error(ax_e, t, q[:, j] - q0[:, j], log=log_errors, color=colours[j], **style)
                _plot_error(ax_de, t, dq[:, j] - dq0[:, j], log=log_errors, color=colours[j], **style)
        word = "|error|" if log_errors else "error"
        ax_e.set_ylabel(f"position {word} [{position_unit}]")
        ax_e.set_title(f"(c) joint position errors against {ref}")
        ax_de.set_ylabel(f"velocity {word} [{velocity_unit}]")
        ax_de.set_title(f"(d) joint velocity errors against {ref}")
        ax_de.set_xlabel("time [s]")
        for ax in (ax_e, ax_de):
            ax.grid(True, alpha=0.3, which="both")
            legends(ax, [f"{s} - {ref}" for s in names[1:]])
        if title:
            fig.suptitle(title)
        written.append(_save(fig, _prefix_path(path_prefix, "errors")))
    return written


def plot_object_tracking(
    path_prefix,
    t,
    desired: tuple[np.ndarray, np.ndarray],
    runs: Mapping[str, tuple[np.ndarray, np.ndarray]],
    *,
    axis_label: str = "z",
    unit: str = "m",
    log_errors: bool = False,
) -> list[Path]:
    """Object motion along one axis for several controllers (paper figs 8, 9 and 10).

    t: (T,) time [s]. desired: (x_d (T,), dx_d (T,)) desired position [unit] and
    velocity [unit/s] along ``axis_label``. runs: controller name -> (x, dx).
    Writes three files:

    - ``<prefix>_object_<axis>.png``: (a) velocity and (b) position, desired dashed
      black and each controller in colour (fig. 8); the axes frame the desired motion
      (a run that leaves them, e.g. a diverging controller, is clipped and says so);
    - ``<prefix>_position_error.png``: ``x - x_d`` of each controller in its own
      subplot (fig. 9), each with its own y scale and its max |e| in the title;
    - ``<prefix>_velocity_error.png``: ``dx - dx_d`` likewise (fig. 10).

    log_errors: draw ``|e|`` on a log y axis (all controllers then share it).
    """
    t = _check_time(t)
    if len(desired) != 2:
        raise ShapeError(f"desired: expected a pair (x_d, dx_d), got {len(desired)} items")
    xd = check_array(f"desired {axis_label}", desired[0], (t.size,))
    dxd = check_array(f"desired d{axis_label}", desired[1], (t.size,))
    if not runs:
        raise ParameterError("plot_object_tracking: runs is empty; give controller name -> (x, dx)")
    data = {}
    for name, pair in runs.items():
        if len(pair) != 2:
            raise ShapeError(f"run {name!r}: expected a pair (x, dx), got {len(pair)} items")
        x = check_array(f"run {name!r}: {axis_label}", pair[0], (None,))
        if not 0 < x.size <= t.size:
            raise ShapeError(f"run {name!r}: {x.size} samples, expected 1 .. {t.size} (the length of t)")
        data[str(name)] = (x, check_array(f"run {name!r}: d{axis_label}", pair[1], (x.size,)))
    names = list(data)
    colour = {s: _RUN_COLOURS[k % len(_RUN_COLOURS)] for k, s in enumerate(names)}
    letters = "abcdefghijklmnopqrstuvwxyz"
    written = []

    fig, (ax_v, ax_p) = _figure(2, figsize=(8.0, 6.0))
    for ax, index, wanted in ((ax_v, 1, dxd), (ax_p, 0, xd)):
        # the axes show the desired motion with a margin of its range on either side; a run that
        # leaves it (a diverging controller) is clipped there and labelled so
        lo, hi = float(wanted.min()), float(wanted.max())
        pad = max(hi - lo, 1e-6 * max(1.0, abs(lo), abs(hi)))
        band = (lo - pad, hi + pad)
        ax.plot(t, wanted, "k--", linewidth=1.6, label="desired")
        clipped = False
        for s in names:
            values = data[s][index]
            off = bool(values.min() < band[0] or values.max() > band[1])
            clipped |= off
            ax.plot(t[:values.size], values, color=colour[s], linewidth=1.1,
                    label=f"{s} (leaves the axes)" if off else s)
        if clipped:
            ax.set_ylim(*band)
    ax_v.set_ylabel(f"object velocity d{axis_label}/dt [{unit}/s]")
    ax_v.set_title(f"(a) object velocity along {axis_label}")
    ax_p.set_ylabel(f"object position {axis_label} [{unit}]")
    ax_p.set_title(f"(b) object position along {axis_label}")
    ax_p.set_xlabel("time [s]")
    for ax in (ax_v, ax_p):
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    written.append(_save(fig, _prefix_path(path_prefix, f"object_{axis_label}")))

    for kind, index, desired_values, err_unit in (
        ("position", 0, xd, unit),
        ("velocity", 1, dxd, f"{unit}/s"),
    ):
        fig, axes = _figure(len(names), figsize=(8.0, 2.4 * len(names) + 0.6), sharex=True)
        for k, (ax, s) in enumerate(zip(axes, names, strict=True)):
            n = data[s][index].size
            e = data[s][index] - desired_values[:n]
            _plot_error(ax, t[:n], e, log=log_errors, color=colour[s], linewidth=1.1, label=s)
            peak = float(np.max(np.abs(e)))
            ax.set_title(f"({letters[k % 26]}) {kind} tracking error along {axis_label}, {s}"
                         f" (max |e_{axis_label}| = {peak:.3g} {err_unit})", fontsize=9)
            sym = f"|e_{axis_label}|" if log_errors else f"e_{axis_label}"
            ax.set_ylabel(f"{sym} [{err_unit}]")
            ax.grid(True, alpha=0.3, which="both")
            ax.legend(fontsize=8, loc="upper right")
            if not log_errors:
                ax.ticklabel_format(axis="y", style="sci", scilimits=(-2, 3))
        axes[-1].set_xlabel("time [s]")
        written.append(_save(fig, _prefix_path(path_prefix, f"{kind}_error")))
    return written


def plot_pose_errors(path_prefix, desired_pose, runs: Mapping[str, np.ndarray], t) -> list[Path]:
    """The object's pose errors of several controllers, for any motion: ``<prefix>_pose_error.png``.

    t: (T,) time [s]; desired_pose: (T, 4, 4) desired object poses (base frame); runs: controller
    name -> (n, 4, 4) its object poses on ``t[:n]`` (a diverged run stops early). Per controller two
    panels: the position error ``p - p_d`` along the base x, y, z [m] with its 3-D norm ``|e|`` (the
    metric ``object_position_error_max_m`` of the results is its maximum), and the orientation error,
    the rotation vector of ``R R_d^T`` in base axes [rad] with its angle.
    """
    from scipy.spatial.transform import Rotation

    t = _check_time(t)
    desired = check_array("desired_pose", desired_pose, (t.size, 4, 4))
    if not runs:
        raise ParameterError("plot_pose_errors: runs is empty; give controller name -> (n, 4, 4) poses")
    poses = {}
    for name, pose in runs.items():
        pose = check_array(f"run {name!r}: object poses", pose, (None, 4, 4))
        if not 0 < pose.shape[0] <= t.size:
            raise ShapeError(f"run {name!r}: {pose.shape[0]} poses, expected 1 .. {t.size} (the length of t)")
        poses[str(name)] = pose
    fig, axes = _figure(2 * len(poses), figsize=(8.0, 4.6 * len(poses) + 0.6), sharex=True)
    letters = "abcdefghijklmnopqrstuvwxyz"
    for k, (name, pose) in enumerate(poses.items()):
        n = pose.shape[0]
        ep = pose[:, :3, 3] - desired[:n, :3, 3]
        rotvec = Rotation.from_matrix(np.einsum("tij,tkj->tik", pose[:, :3, :3], desired[:n, :3, :3])).as_rotvec()
        for row, (e, unit, what) in enumerate(((ep, "m", "position error p - p_d"),
                                               (rotvec, "rad", "orientation error log(R R_d^T)"))):
            ax = axes[2 * k + row]
            norm = np.linalg.norm(e, axis=1)
            for c, axis in enumerate("xyz"):
                ax.plot(t[:n], e[:, c], color=_RUN_COLOURS[c + 1], linewidth=1.0, label=axis)
            ax.plot(t[:n], norm, "k", linewidth=1.2, label="|e|" if row == 0 else "angle")
            ax.set_title(f"({letters[(2 * k + row) % 26]}) {name}: {what}, base axes; max "
                         f"{'|e|' if row == 0 else 'angle'} = {norm.max():.3g} {unit}", fontsize=9)
            ax.set_ylabel(f"[{unit}]")
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=7, loc="upper right", ncols=4)
            ax.ticklabel_format(axis="y", style="sci", scilimits=(-2, 3))
    axes[-1].set_xlabel("time [s]")
    return [_save(fig, _prefix_path(path_prefix, "pose_error"))]
