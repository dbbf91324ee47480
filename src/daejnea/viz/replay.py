"""Replays of runs: a meshcat animation of their poses, as a self-contained HTML page or streamed live.

Time: a run is sampled at the replay rate ``fps`` by taking, at each frame time
``t0 + k / fps``, the run's sample nearest in time (runs shorter than the longest hold
their last pose). The HTML replay plays in real time (meshcat clip fps = ``fps``).

Self-contained HTML: :func:`replay_html` never starts the meshcat server; it drives a
:class:`meshcat.Visualizer` whose window is :class:`~daejnea.viz.window.OfflineWindow`.

Camera: meshcat 0.3.2's camera orbits the world origin; :func:`aim_camera` frames a
target by shifting ``/meshcat``, ``/Grid`` and ``/Axes`` together (see there).
"""

from __future__ import annotations

import logging
import math
import numbers
import time
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from daejnea.core.checks import check_array
from daejnea.core.errors import ParameterError, ShapeError
from daejnea.core.geometry import rotation_quaternions
from daejnea.viz.scene import Run, build_scene, check_poses, scene_legend, scene_placements
from daejnea.viz.window import offline_visualizer, start_visualizer

log = logging.getLogger(__name__)

__all__ = ["TrackAnimation", "aim_camera", "frame_times", "play_live", "quaternions_xyzw", "replay_animation",
           "replay_html"]


def frame_times(runs: Sequence[Run], fps: float) -> np.ndarray:
    """Replay frame times [s]: ``t0 + k / fps`` from the earliest start to the latest end."""
    if not (isinstance(fps, numbers.Real) and math.isfinite(fps) and fps > 0):
        raise ParameterError(f"fps must be a positive number of frames per second, got {fps!r}")
    t0 = min(float(r.t[0]) for r in runs)
    t1 = max(float(r.t[-1]) for r in runs)
    n = int(math.floor((t1 - t0) * fps + 1e-9)) + 1
    return t0 + np.arange(n) / float(fps)


def _nearest(t, times):
    """Index of the sample of ``t`` nearest to each of ``times`` (clamped to the ends)."""
    i = np.clip(np.searchsorted(t, times), 1, max(t.size - 1, 1))
    if t.size == 1:
        return np.zeros(times.size, dtype=int)
    left = t[i - 1]
    right = t[i]
    return np.where(np.abs(times - left) <= np.abs(right - times), i - 1, i)


def _check_runs(model, runs, desired_object_pose, desired_t=None):
    runs = list(runs)
    if not runs:
        raise ParameterError("no runs given; pass at least one daejnea.viz.Run")
    for r in runs:
        if not isinstance(r, Run):
            raise ParameterError(f"runs must be daejnea.viz.Run objects, got {type(r).__name__}")
        if r.q.shape[1] != model.nq:
            raise ShapeError(f"Run {r.name!r}: q has {r.q.shape[1]} columns, the model has nq={model.nq}")
    names = [r.name for r in runs]
    if len(set(names)) != len(names):
        raise ParameterError(f"run names must be distinct, got {names}")
    desired = None
    if desired_object_pose is not None:
        arr = np.asarray(desired_object_pose, dtype=float)
        if arr.shape == (4, 4):
            desired = (np.zeros(1), check_poses("desired_object_pose", arr[None], 1))
        elif desired_t is None:
            desired = (runs[0].t, check_poses("desired_object_pose (on the first run's t)", arr, runs[0].t.size))
        else:
            td = check_array("desired_t", desired_t, (None,))
            desired = (td, check_poses("desired_object_pose (on desired_t)", arr, td.size))
    return runs, desired


def _frame_placements(layout, model, visual_model, runs, desired, times):
    """Per frame, {path: (4, 4)}; desired is (times (T0,), poses (T0, 4, 4)) or None. A run that ended
    early (a diverged loop) stays at its last sample."""
    idx = {r.name: _nearest(r.t, times) for r in runs}
    i0 = None if desired is None else _nearest(desired[0], times)
    frames = []
    for k in range(times.size):
        q = {r.name: r.q[idx[r.name][k]] for r in runs}
        obj = {r.name: r.object_pose[idx[r.name][k]] for r in runs if r.object_pose is not None}
        des = None if desired is None else desired[1][i0[k]]
        frames.append(scene_placements(layout, model, visual_model, q, obj, des))
    return frames


def aim_camera(vis, target, position) -> None:
    """Make meshcat's default camera look at ``target`` from ``position`` (world, [m]).

    meshcat 0.3.2's orbit camera always looks at the world origin, from a position
    given in ``/Cameras/default/rotated`` (y up: world (x, y, z) is (x, z, -y)
    there). To look at ``target``, the scene (``/meshcat``) and the ground grid and
    axes (``/Grid``, ``/Axes``) are shifted together by ``-target``; relative
    placements, hence the picture, are those of the unshifted world.
    """
    c = check_array("camera target", target, (3,))
    p = check_array("camera position", position, (3,)) - c
    if not np.linalg.norm(p) > 1e-6:
        raise ParameterError(f"camera position {position} coincides with its target {target}")
    shift = np.eye(4)
    shift[:3, 3] = -c
    for node in ("/meshcat", "/Grid", "/Axes"):
        vis[node].set_transform(shift)
    vis["/Cameras/default/rotated/<object>"].set_property("position", [p[0], p[2], -p[1]])


def _aim_camera(vis, first_frame: Mapping[str, np.ndarray], camera_position=None, camera_target=None):
    """Frame the first frame: target its node origins' box centre, from (+x, +y/2, +z/2).

    The distance (2 x the bounding radius + 0.15 m) holds the scene in meshcat's 75
    deg field of view. Returns (target, position).
    """
    pts = np.array([M[:3, 3] for M in first_frame.values()]) if first_frame else np.zeros((1, 3))
    centre = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
    target = centre if camera_target is None else check_array("camera_target", camera_target, (3,))
    if camera_position is None:
        radius = max(float(np.linalg.norm(pts - target, axis=1).max()), 0.25) + 0.15
        direction = np.array([1.0, 0.5, 0.5]) / np.linalg.norm([1.0, 0.5, 0.5])
        camera_position = target + 2.0 * radius * direction
    aim_camera(vis, target, camera_position)
    return target, np.asarray(camera_position, dtype=float)


def _drop_missing_objects(vis, layout, runs):
    for r in runs:
        if r.object_pose is None:
            vis[layout.object_path(r.name)].delete()


def quaternions_xyzw(R: np.ndarray) -> np.ndarray:
    """Unit quaternions ``(x, y, z, w)`` (three.js order) of rotation matrices ``R`` (n, 3, 3) along a
    track: :func:`daejnea.core.geometry.rotation_quaternions`, each on the side of the one before (so the
    viewer's interpolation between key frames never takes the long way round)."""
    return rotation_quaternions(R, scalar_first=False, continuous=True)


class TrackAnimation:
    """A meshcat animation whose clips carry, per scene node, its position and quaternion tracks as
    typed arrays: three.js's ``KeyframeTrack`` form ``{times, values}``, sent as msgpack Float32Array
    extensions (the viewer's msgpack decoder makes them typed arrays), instead of meshcat's one map per
    key frame. ``tracks``: meshcat path -> (4, 4) poses per frame (F, 4, 4); times are frame numbers,
    the clip's ``fps`` scales them to seconds (as meshcat's own clips)."""

    def __init__(self, fps: float, tracks: Mapping[str, np.ndarray]):
        self.fps = float(fps)
        self.tracks = dict(tracks)

    def lower(self) -> list:
        import umsgpack

        def f32(a):
            return umsgpack.Ext(0x17, np.ascontiguousarray(a, np.float32).tobytes())

        out = []
        for path, poses in self.tracks.items():
            times = f32(np.arange(poses.shape[0]))
            out.append({"path": path, "clip": {"fps": self.fps, "name": "default", "tracks": [
                {"name": ".position", "type": "vector3", "times": times, "values": f32(poses[:, :3, 3])},
                {"name": ".quaternion", "type": "quaternion", "times": times,
                 "values": f32(quaternions_xyzw(poses[:, :3, :3]))},
            ]}})
        return out


def replay_animation(vis, layout, model, visual_model, runs, *, desired_object_pose=None, desired_t=None, fps=30):
    """A meshcat animation (:class:`TrackAnimation`) of the runs at ``fps`` (see the module doc).

    desired_object_pose: (4, 4), or (T0, 4, 4) at the times ``desired_t`` (T0,) (default: the first
    run's). Returns (animation, frames) with frames the list of per-frame placements.
    """
    runs, desired = _check_runs(model, runs, desired_object_pose, desired_t)
    times = frame_times(runs, fps)
    frames = _frame_placements(layout, model, visual_model, runs, desired, times)
    tracks = {vis[path].path.lower(): np.array([f[path] for f in frames]) for path in frames[0]}
    return TrackAnimation(fps, tracks), frames


def _scene_and_clip(vis, model, visual_model, runs, desired_object_pose, desired_t, payload_size, payload_com, fps):
    """Build the scene of ``runs`` in ``vis`` and their clip: ``(animation, frames)``."""
    layout = build_scene(vis, model, visual_model, payload_size=payload_size, payload_com=payload_com,
                         show_desired=desired_object_pose is not None, run_names=[r.name for r in runs])
    _drop_missing_objects(vis, layout, runs)
    return replay_animation(vis, layout, model, visual_model, runs, desired_object_pose=desired_object_pose,
                            desired_t=desired_t, fps=fps)


def replay_html(
    path,
    model,
    visual_model,
    runs: Sequence[Run],
    *,
    desired_object_pose=None,
    desired_t=None,
    payload_size=None,
    payload_com=None,
    fps: float = 30,
    camera_position=None,
    camera_target=None,
    title: str = "daejnea replay",
    legend: bool = True,
) -> Path:
    """Write a self-contained HTML page that plays ``runs`` (no server, works offline).

    path: output file (parents created). runs: :class:`Run` list, one robot each.
    desired_object_pose: (4, 4) fixed, or (T0, 4, 4) at the times ``desired_t`` (T0,) [s]
        (default: ``runs[0].t``); drawn when
        ``payload_size`` (3,) [m] is given (centred at ``payload_com``, see
        :func:`build_scene`). fps: replay frame rate [1/s].
    camera_position, camera_target: (3,) world points [m] the camera looks from and
        at (see :func:`aim_camera`); default: framed on the first frame.
    The page opens at the first frame and plays the clip once (meshcat's
    Animations panel replays and scrubs). A run without ``object_pose`` has no
    object drawn. legend: a key of the runs' colours in the page's corner (:func:`scene_legend`).
    Returns the path written.
    """
    runs, _ = _check_runs(model, runs, desired_object_pose, desired_t)
    vis = offline_visualizer()
    anim, frames = _scene_and_clip(vis, model, visual_model, runs, desired_object_pose, desired_t, payload_size,
                                   payload_com, fps)
    for p, M in frames[0].items():  # the pose shown before the clip starts
        vis[p].set_transform(M)
    _aim_camera(vis, frames[0], camera_position, camera_target)
    vis.set_animation(anim, play=True, repetitions=1)
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    key = scene_legend([r.name for r in runs], desired_object_pose is not None and payload_size is not None)
    out.write_text(vis.window.get_scene(title=title, legend=key if legend else ()), encoding="utf-8")
    return out


def play_live(
    model,
    visual_model,
    runs: Sequence[Run],
    *,
    desired_object_pose=None,
    desired_t=None,
    payload_size=None,
    payload_com=None,
    fps: float = 30,
    realtime: bool = True,
    vis=None,
    camera_position=None,
    camera_target=None,
    open_browser: bool = False,
):
    """Play the runs in a live meshcat viewer by streaming transforms.

    vis: an existing ``meshcat.Visualizer``; None starts meshcat's server (a
    subprocess on loopback ports 7000+ / 6000+) and logs its URL. With
    ``realtime`` each frame waits for its wall-clock time. At the end the same
    clip is loaded as a (paused) animation so the browser can replay it. Returns
    the visualizer; stop a server it started with :func:`close_visualizer`.
    """
    runs, _ = _check_runs(model, runs, desired_object_pose, desired_t)
    if vis is None:
        vis = start_visualizer()
        log.info("meshcat viewer at %s", vis.url())
    if open_browser:
        vis.open()
    anim, frames = _scene_and_clip(vis, model, visual_model, runs, desired_object_pose, desired_t, payload_size,
                                   payload_com, fps)
    _aim_camera(vis, frames[0], camera_position, camera_target)
    start = time.perf_counter()
    for k, poses in enumerate(frames):
        if realtime:
            delay = start + k / float(fps) - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
        for p, M in poses.items():
            vis[p].set_transform(M)
    vis.set_animation(anim, play=False, repetitions=1)
    return vis
