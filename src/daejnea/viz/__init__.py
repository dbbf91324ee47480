"""Meshcat scenes of robot runs: a live viewer and a self-contained HTML replay.

By concept:

* :mod:`daejnea.viz.scene` -- what is drawn: one robot per :class:`Run` from its
  Pinocchio visual model (through Pinocchio's MeshcatVisualizer loaders), the carried
  object, the desired object, and their poses at one instant;
* :mod:`daejnea.viz.window` -- where it is drawn: meshcat's live server, or the
  :class:`OfflineWindow` that writes the scene as one HTML page (meshcat's viewer
  inlined, nothing loaded from the network or the disk);
* :mod:`daejnea.viz.replay` -- the motion: frame times, the animation clip,
  :func:`replay_html` and :func:`play_live`, the camera.

Poses are homogeneous transforms (4, 4) of the body in the world (robot base) frame
[m]; ``q`` is the Pinocchio configuration (nq,) of ``model``.
"""

from daejnea.viz.replay import (
    TrackAnimation,
    aim_camera,
    frame_times,
    play_live,
    quaternions_xyzw,
    replay_animation,
    replay_html,
)
from daejnea.viz.scene import Run, SceneLayout, build_scene, scene_legend, scene_placements, show_state
from daejnea.viz.window import OfflineWindow, close_visualizer, offline_visualizer, start_visualizer

__all__ = [
    "Run",
    "SceneLayout",
    "OfflineWindow",
    "offline_visualizer",
    "start_visualizer",
    "build_scene",
    "scene_legend",
    "show_state",
    "scene_placements",
    "frame_times",
    "aim_camera",
    "replay_animation",
    "replay_html",
    "play_live",
    "close_visualizer",
    "TrackAnimation",
    "quaternions_xyzw",
]
