"""Meshcat scenes of robot runs: a live viewer and a self-contained HTML replay.

The scene (all paths under meshcat's default root ``/meshcat``)::

    /meshcat/runs/<name>/robot/<geometry>        one node per visual GeometryObject,
                                                 posed at oMg (world frame)
    /meshcat/runs/<name>/robot/<geometry>/shape  the meshcat object; its fixed transform
                                                 holds the shape's intrinsic part
                                                 (cylinder axis y -> z); a capsule
                                                 is shape0..shape2 (cylinder, 2 spheres)
    /meshcat/runs/<name>/object                  the carried object (a payload box, or a
                                                 triad when no size is given)
    /meshcat/desired_object                      the desired object, translucent green,
                                                 shown once for all runs

Several runs (e.g. two controllers on the same task) are shown at once, one robot per
run, each in its own subtree so the meshcat tree lets the user hide either. The first
run keeps the URDF colours and is opaque; every further run is drawn in a translucent
tint of its own (orange, blue, ...), so where two controllers agree one sees a single
robot and where they differ one sees the translucent ghost beside it.

Time: a run is sampled at the replay rate ``fps`` by taking, at each frame time
``t0 + k / fps``, the run's sample nearest in time (runs shorter than the longest hold
their last pose). The HTML replay plays in real time (meshcat clip fps = ``fps``).

Self-contained HTML: :func:`replay_html` never starts the meshcat server. It drives a
:class:`meshcat.Visualizer` whose window is :class:`OfflineWindow`, an in-process
stand-in for meshcat's ZMQ window that keeps the same scene tree the server keeps
(:mod:`meshcat.servers.tree`) and writes the page itself: meshcat's bundled viewer
(``viewer/dist/main.min.js``, three.js included) inlined in a ``<script>``, and every
scene command as a base64 string of its msgpack bytes, decoded and fed to
``viewer.handle_command_bytearray`` synchronously in order (floats packed in single
precision). The page loads nothing from the network or the disk. Meshes are sent as
the triangles Pinocchio loaded (URDF scale applied), not as the mesh files.

Camera: meshcat 0.3.2's camera orbits the world origin; :func:`aim_camera` frames a
target by shifting ``/meshcat``, ``/Grid`` and ``/Axes`` together (see there).

Poses are homogeneous transforms (4, 4) of the body in the world (robot base) frame
[m]; ``q`` is the Pinocchio configuration (nq,) of ``model``.
"""

from __future__ import annotations

import base64
import logging
import math
import numbers
import os
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from daejnea.checks import check_array
from daejnea.errors import ModelError, ParameterError, ShapeError

log = logging.getLogger(__name__)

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
]

# Colours [0, 1] RGB of runs after the first, and their opacity.
_RUN_TINTS = ((1.0, 0.55, 0.1), (0.15, 0.45, 1.0), (0.75, 0.2, 0.85), (0.1, 0.7, 0.6))
_GHOST_OPACITY = 0.4
_OBJECT_RGB = (0.85, 0.45, 0.1)
_DESIRED_RGB = (0.1, 0.8, 0.2)
_DESIRED_OPACITY = 0.3
_TRIAD_LENGTH = 0.1  # [m] object frame drawn when no payload size is given
_MESH_FORMATS = {".stl": "stl", ".dae": "dae", ".obj": "obj"}


def _meshcat():
    try:
        import meshcat
        import meshcat.animation
        import meshcat.geometry
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError(
            "daejnea.viz needs meshcat: `pip install meshcat` (or `pip install daejnea`, which depends on it)"
        ) from exc
    return meshcat


# --------------------------------------------------------------------------- data


@dataclass(frozen=True, eq=False)
class Run:
    """One recorded motion to show.

    name: label, also the meshcat subtree ``/meshcat/runs/<name>`` (no ``/``).
    t: (T,) sample times [s], strictly increasing.
    q: (T, nq) Pinocchio configurations.
    object_pose: (T, 4, 4) world pose of the carried object, or None.
    """

    name: str
    t: np.ndarray
    q: np.ndarray
    object_pose: np.ndarray | None = None

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name or "/" in self.name:
            raise ParameterError(f"Run name must be a non-empty string without '/', got {self.name!r}")
        t = check_array(f"Run {self.name!r}: t", self.t, (None,))
        if t.size == 0:
            raise ShapeError(f"Run {self.name!r}: t is empty; a run needs at least one sample")
        if np.any(np.diff(t) <= 0):
            k = int(np.argmax(np.diff(t) <= 0))
            raise ParameterError(
                f"Run {self.name!r}: t must be strictly increasing; t[{k}]={t[k]} >= t[{k + 1}]={t[k + 1]}"
            )
        q = check_array(f"Run {self.name!r}: q", self.q, (t.size, None))
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "q", q)
        if self.object_pose is not None:
            pose = _check_poses(f"Run {self.name!r}: object_pose", self.object_pose, t.size)
            object.__setattr__(self, "object_pose", pose)


@dataclass(frozen=True)
class SceneLayout:
    """What :func:`build_scene` put into the scene, to pose it later.

    runs: run names, in drawing order (the first is opaque).
    geometry_nodes: meshcat node name of each visual GeometryObject (same order as
        ``visual_model.geometryObjects``).
    show_desired: whether ``desired_object`` exists.
    """

    runs: tuple[str, ...]
    geometry_nodes: tuple[str, ...]
    show_desired: bool = True

    def robot_path(self, run: str, node: str) -> str:
        return f"runs/{run}/robot/{node}"

    def object_path(self, run: str) -> str:
        return f"runs/{run}/object"

    desired_path = "desired_object"


def _check_poses(name, value, n):
    pose = check_array(name, value, (n, 4, 4))
    rot = pose[:, :3, :3]
    err = np.abs(np.einsum("tji,tjk->tik", rot, rot) - np.eye(3)).max(axis=(1, 2))
    bottom = np.abs(pose[:, 3, :] - [0.0, 0.0, 0.0, 1.0]).max(axis=1)
    bad = np.flatnonzero((err > 1e-6) | (bottom > 1e-9))
    if bad.size:
        k = int(bad[0])
        raise ParameterError(
            f"{name}[{k}] is not a rigid transform (rotation orthonormality error {err[k]:.2e}, "
            f"last row {pose[k, 3].tolist()}); expected [[R, p], [0, 0, 0, 1]] with R in SO(3)"
        )
    return pose


def _check_model(model, visual_model):
    import pinocchio as pin

    if not isinstance(model, pin.Model):
        raise ModelError(f"expected a pinocchio.Model, got {type(model).__name__}")
    if not isinstance(visual_model, pin.GeometryModel):
        raise ModelError(
            f"expected a pinocchio.GeometryModel for the visuals, got {type(visual_model).__name__}"
        )
    for g in visual_model.geometryObjects:
        if g.parentJoint >= model.njoints:
            raise ModelError(
                f"visual geometry {g.name!r} hangs on joint index {g.parentJoint}, but the model has only "
                f"{model.njoints} joints: the GeometryModel belongs to another model"
            )


# ------------------------------------------------------------------ offline window


class OfflineWindow:
    """In-process stand-in for meshcat's ``ViewerWindow`` that needs no server.

    It receives commands exactly like the ZMQ window (``send(command)`` with a meshcat
    command object having ``lower()``), stores them in meshcat's own scene tree with
    the server's rules (a later ``set_object`` replaces the object and its
    properties, ``delete`` removes a subtree), and renders the tree with
    :meth:`get_scene` as a self-contained HTML page.
    """

    web_url = None

    def __init__(self):
        _meshcat()
        from meshcat.servers.tree import SceneTree

        self._new_tree = SceneTree
        self.tree = SceneTree()

    def send(self, command):
        import umsgpack
        from meshcat.servers.tree import find_node

        data = command.lower()
        kind = data["type"]
        path = [p for p in data.get("path", "").split("/") if p]
        packed = umsgpack.packb(data, force_float_precision="single")  # 1e-7 relative is plenty to look at
        if kind == "set_transform":
            find_node(self.tree, path).transform = packed
        elif kind == "set_object":
            node = find_node(self.tree, path)
            node.object = packed
            node.properties = []
        elif kind == "set_property":
            find_node(self.tree, path).properties.append(packed)
        elif kind == "set_animation":
            find_node(self.tree, path).animation = packed
        elif kind == "delete":
            if path:
                parent = find_node(self.tree, path[:-1])
                parent.pop(path[-1], None)
            else:
                self.tree = self._new_tree()
        else:
            raise ParameterError(f"OfflineWindow cannot handle meshcat command {kind!r} (it has no browser)")

    def commands(self) -> list[bytes]:
        """The msgpack command blobs of the scene, in the order the page replays them."""
        from meshcat.servers.tree import walk

        blobs, animations = [], []
        for node in walk(self.tree):
            if node.object is not None:
                blobs.append(node.object)
            blobs.extend(node.properties)
            if node.transform is not None:
                blobs.append(node.transform)
            if node.animation is not None:
                animations.append(node.animation)
        return blobs + animations  # animations last: their target nodes then exist

    def get_scene(self, title: str = "daejnea replay", legend: Sequence[tuple[str, tuple]] = ()) -> str:
        """The scene as one HTML page that embeds meshcat's viewer bundle; ``legend`` (label, rgb)
        pairs are drawn as a key in the page's corner (see :func:`scene_legend`)."""
        import html

        bundle = _viewer_bundle()
        data = ",\n".join(f'"{base64.b64encode(b).decode("ascii")}"' for b in self.commands())
        key = "".join(f'<div><span style="background: rgb({", ".join(str(round(255 * c)) for c in rgb)})">'
                      f'</span>{html.escape(label)}</div>' for label, rgb in legend)
        return _PAGE.format(title=html.escape(title), bundle=bundle, commands=data, legend=key)

    def close(self):
        """Nothing to release (no server, no socket)."""

    def __repr__(self):
        return "<daejnea OfflineWindow (no server)>"


_PAGE = """<!DOCTYPE html>
<html>
<head>
<meta charset="utf-8">
<title>{title}</title>
<style>
body {{ margin: 0; }}
#meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
#daejnea-legend {{ position: absolute; left: 8px; bottom: 8px; padding: 4px 8px; font: 13px sans-serif;
  background: rgba(255, 255, 255, 0.8); border-radius: 4px; pointer-events: none; }}
#daejnea-legend span {{ display: inline-block; width: 12px; height: 12px; margin-right: 6px;
  vertical-align: middle; }}
</style>
</head>
<body>
<div id="meshcat-pane"></div>
<div id="daejnea-legend">{legend}</div>
<script>
{bundle}
</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
var daejneaCommands = [
{commands}
];
for (const encoded of daejneaCommands) {{
  const raw = atob(encoded);
  const bytes = new Uint8Array(raw.length);
  for (let i = 0; i < raw.length; i++) {{ bytes[i] = raw.charCodeAt(i); }}
  viewer.handle_command_bytearray(bytes);
}}
</script>
</body>
</html>
"""


def _viewer_bundle() -> str:
    meshcat = _meshcat()
    path = Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js"
    if not path.is_file():  # pragma: no cover - broken installation
        raise ModelError(f"meshcat's viewer bundle {path} is missing; reinstall meshcat")
    text = path.read_text(encoding="utf-8")
    if "</script" in text.lower():  # pragma: no cover - would end the inline script early
        raise ModelError(f"{path} contains '</script>' and cannot be inlined")
    return text


def scene_legend(run_names: Sequence[str], show_desired: bool = True) -> list[tuple[str, tuple]]:
    """What each run's colours are in a scene of :func:`build_scene`: (label, rgb) per run and for the
    desired object. The first run is in the URDF's colours with an opaque object; the others in
    translucent tints."""
    out = []
    for k, name in enumerate(run_names):
        if k == 0:
            out.append((f"{name}: robot in its own colours, solid object", _OBJECT_RGB))
        else:
            out.append((f"{name}: translucent robot and object", _RUN_TINTS[(k - 1) % len(_RUN_TINTS)]))
    if show_desired:
        out.append(("desired object: translucent box", _DESIRED_RGB))
    return out


def start_visualizer():
    """A live ``meshcat.Visualizer``: meshcat's server in a subprocess (loopback ports 7000+ / 6000+);
    stop it with :func:`close_visualizer`."""
    return _meshcat().Visualizer()


def offline_visualizer():
    """A :class:`meshcat.Visualizer` backed by :class:`OfflineWindow` (no server, no port).

    ``vis.static_html()`` then returns the self-contained page of the scene.
    """
    meshcat = _meshcat()
    return meshcat.Visualizer(window=OfflineWindow())


def close_visualizer(vis) -> None:
    """Stop the meshcat server that ``meshcat.Visualizer()`` started, and close its socket.

    meshcat 0.3.2's ``Visualizer.close`` calls a method its window lacks, and its
    server is only killed at interpreter exit; this ends it now. Safe to call twice,
    and a no-op for an :func:`offline_visualizer`.
    """
    window = vis.window
    proc = getattr(window, "server_proc", None)
    if proc is not None and proc.poll() is None:
        proc.kill()
        proc.wait(timeout=10)
    if proc is not None:
        for stream in (proc.stdout, proc.stderr):
            if stream is not None:
                stream.close()
    sock = getattr(window, "zmq_socket", None)
    if sock is not None and not sock.closed:
        sock.close(linger=0)


# ------------------------------------------------------------------ geometry


def _rgb_int(rgb) -> int:
    r, g, b = (int(round(255 * min(max(float(c), 0.0), 1.0))) for c in rgb[:3])
    return (r << 16) | (g << 8) | b


def _material(rgb, opacity):
    mg = _meshcat().geometry
    opacity = float(opacity)
    return mg.MeshPhongMaterial(color=_rgb_int(rgb), opacity=opacity, transparent=opacity < 1.0)


def _rot_x_90():
    m = np.eye(4)
    m[1:3, 1:3] = [[0.0, -1.0], [1.0, 0.0]]  # maps meshcat's cylinder axis y onto z
    return m


def _translation(p):
    m = np.eye(4)
    m[:3, 3] = p
    return m


def _shape_parts(geometry_object):
    """[(meshcat geometry, intrinsic 4x4 transform)] drawing one GeometryObject."""
    try:
        import coal  # Pinocchio >= 3.4
    except ImportError:  # pragma: no cover - older Pinocchio
        import hppfcl as coal

    mg = _meshcat().geometry
    geom = geometry_object.geometry
    if isinstance(geom, coal.Box):
        return [(mg.Box(2.0 * np.asarray(geom.halfSide)), np.eye(4))]
    if isinstance(geom, coal.Sphere):
        return [(mg.Sphere(geom.radius), np.eye(4))]
    if isinstance(geom, coal.Ellipsoid):
        return [(mg.Ellipsoid(np.asarray(geom.radii)), np.eye(4))]
    if isinstance(geom, coal.Cylinder):
        return [(mg.Cylinder(2.0 * geom.halfLength, geom.radius), _rot_x_90())]
    if isinstance(geom, coal.Cone):  # apex at +z, like meshcat's radiusTop at +y
        return [(mg.Cylinder(2.0 * geom.halfLength, radiusTop=0.0, radiusBottom=geom.radius), _rot_x_90())]
    if isinstance(geom, coal.Capsule):
        h = geom.halfLength
        return [
            (mg.Cylinder(2.0 * h, geom.radius), _rot_x_90()),
            (mg.Sphere(geom.radius), _translation([0.0, 0.0, h])),
            (mg.Sphere(geom.radius), _translation([0.0, 0.0, -h])),
        ]
    if isinstance(geom, coal.BVHModelBase) and geom.num_tris > 0:
        # Pinocchio loaded the mesh file into this BVH with meshScale applied:
        # send its triangles (float32 / uint32, far smaller than the file's text).
        vertices = np.asarray(geom.vertices(), dtype=float)
        faces = np.empty((geom.num_tris, 3), dtype=np.uint32)
        for i in range(geom.num_tris):
            tri = geom.tri_indices(i)
            faces[i] = (tri[0], tri[1], tri[2])
        return [(mg.TriangularMeshGeometry(vertices, faces), np.eye(4))]
    mesh_path = geometry_object.meshPath
    ext = os.path.splitext(mesh_path)[1].lower()
    if ext in _MESH_FORMATS and os.path.isfile(mesh_path):  # a mesh Pinocchio did not load
        scale = np.diag([*np.asarray(geometry_object.meshScale, dtype=float), 1.0])
        if _MESH_FORMATS[ext] == "stl":
            return [(mg.StlMeshGeometry.from_file(mesh_path), scale)]
        with open(mesh_path, encoding="utf-8", errors="replace") as f:
            return [(mg.MeshGeometry(f.read(), _MESH_FORMATS[ext]), scale)]
    if ext in _MESH_FORMATS:
        raise ModelError(f"visual geometry {geometry_object.name!r}: mesh file {mesh_path!r} does not exist")
    raise ModelError(
        f"visual geometry {geometry_object.name!r} of type {type(geom).__name__} (mesh {mesh_path!r}) "
        f"cannot be drawn; supported: Box, Sphere, Ellipsoid, Cylinder, Cone, Capsule and mesh files "
        f"{sorted(_MESH_FORMATS)}"
    )


def _node_names(visual_model) -> tuple[str, ...]:
    names, seen = [], set()
    for i, g in enumerate(visual_model.geometryObjects):
        base = (g.name or f"geometry{i}").replace("/", "_")
        name = base if base not in seen else f"{base}_{i}"
        seen.add(name)
        names.append(name)
    return tuple(names)


def build_scene(
    vis,
    model,
    visual_model,
    *,
    payload_size=None,
    payload_com=None,
    show_desired: bool = True,
    run_names: Sequence[str] = ("run",),
) -> SceneLayout:
    """Put one robot per run, its object, and the desired object into a meshcat scene.

    vis: a ``meshcat.Visualizer`` (live, or :func:`offline_visualizer`).
    model, visual_model: Pinocchio model and its visual GeometryModel.
    payload_size: (3,) side lengths [m] of the object box, drawn in the child node
        ``object/box`` centred at ``payload_com`` (3,) [m] (the centre of mass in
        the object frame, default its origin), edges along the object axes; None
        draws each run's object frame as a triad instead, and no desired object.
    show_desired: draw the translucent desired object box (needs payload_size).
    run_names: one robot subtree per name; the first opaque in the URDF colours,
        the others translucent tints.

    Nodes start at the identity pose; pose them with :func:`show_state` or an
    animation (:func:`replay_animation`). Returns the :class:`SceneLayout`.
    """
    mg = _meshcat().geometry
    _check_model(model, visual_model)
    names = tuple(run_names)
    if not names:
        raise ParameterError("build_scene: run_names is empty; give at least one run name")
    for n in names:
        if not isinstance(n, str) or not n or "/" in n:
            raise ParameterError(f"build_scene: run name {n!r} must be a non-empty string without '/'")
    if len(set(names)) != len(names):
        raise ParameterError(f"build_scene: run names must be distinct, got {list(names)}")
    size = None if payload_size is None else check_array("payload_size", payload_size, (3,))
    if size is not None and np.any(size <= 0):
        raise ParameterError(f"payload_size must be positive side lengths [m], got {size.tolist()}")
    com = np.zeros(3) if payload_com is None else check_array("payload_com", payload_com, (3,))
    nodes = _node_names(visual_model)
    parts = [_shape_parts(g) for g in visual_model.geometryObjects]
    layout = SceneLayout(names, nodes, show_desired=bool(show_desired and size is not None))
    for k, run in enumerate(names):
        vis[f"runs/{run}"].delete()
        for g, node, shapes in zip(visual_model.geometryObjects, nodes, parts):
            if k == 0:
                rgba = np.asarray(g.meshColor, dtype=float)
                material = _material(rgba[:3], rgba[3])
            else:
                material = _material(_RUN_TINTS[(k - 1) % len(_RUN_TINTS)], _GHOST_OPACITY)
            for j, (shape, intrinsic) in enumerate(shapes):
                leaf = vis[layout.robot_path(run, node)][f"shape{j}" if len(shapes) > 1 else "shape"]
                leaf.set_object(shape, material)
                leaf.set_transform(intrinsic)
        obj = vis[layout.object_path(run)]
        if size is None:
            obj.set_object(mg.triad(_TRIAD_LENGTH))
        else:
            rgb = _OBJECT_RGB if k == 0 else _RUN_TINTS[(k - 1) % len(_RUN_TINTS)]
            obj["box"].set_object(mg.Box(size), _material(rgb, 1.0 if k == 0 else _GHOST_OPACITY))
            obj["box"].set_transform(_translation(com))
    vis[SceneLayout.desired_path].delete()
    if layout.show_desired:
        # 2 % larger, so that its faces do not flicker against a coinciding object box
        desired_material = _material(_DESIRED_RGB, _DESIRED_OPACITY)
        vis[SceneLayout.desired_path]["box"].set_object(mg.Box(size * 1.02), desired_material)
        vis[SceneLayout.desired_path]["box"].set_transform(_translation(com))
    return layout


# ------------------------------------------------------------------ poses


def scene_placements(
    layout: SceneLayout,
    model,
    visual_model,
    q_by_run: Mapping[str, np.ndarray],
    object_pose_by_run: Mapping[str, np.ndarray] | None = None,
    desired_object_pose=None,
) -> dict[str, np.ndarray]:
    """World poses (4, 4) of the scene nodes for one instant, keyed by meshcat path.

    q_by_run: configuration (nq,) per run name (runs left out are not posed);
    object_pose_by_run: object pose (4, 4) per run name, or None;
    desired_object_pose: (4, 4) or None. Robot nodes get oMg from
    ``pinocchio.updateGeometryPlacements``.
    """
    import pinocchio as pin

    data = model.createData()
    gdata = pin.GeometryData(visual_model)
    out = {}
    for run in layout.runs:
        if run not in q_by_run:
            continue
        q = check_array(f"q of run {run!r}", q_by_run[run], (model.nq,))
        pin.updateGeometryPlacements(model, data, visual_model, gdata, q)
        for node, oMg in zip(layout.geometry_nodes, gdata.oMg):
            out[layout.robot_path(run, node)] = oMg.homogeneous
        if object_pose_by_run and object_pose_by_run.get(run) is not None:
            out[layout.object_path(run)] = _check_poses(
                f"object pose of run {run!r}", np.asarray(object_pose_by_run[run])[None], 1
            )[0]
    if layout.show_desired and desired_object_pose is not None:
        desired = np.asarray(desired_object_pose)[None]
        out[SceneLayout.desired_path] = _check_poses("desired_object_pose", desired, 1)[0]
    return out


def show_state(vis, layout, model, visual_model, q_by_run, object_pose_by_run=None, desired_object_pose=None):
    """Pose the scene at one instant (see :func:`scene_placements`); returns the placements."""
    poses = scene_placements(layout, model, visual_model, q_by_run, object_pose_by_run, desired_object_pose)
    for path, M in poses.items():
        vis[path].set_transform(M)
    return poses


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
            desired = (np.zeros(1), _check_poses("desired_object_pose", arr[None], 1))
        elif desired_t is None:
            desired = (runs[0].t, _check_poses("desired_object_pose (on the first run's t)", arr, runs[0].t.size))
        else:
            td = check_array("desired_t", desired_t, (None,))
            desired = (td, _check_poses("desired_object_pose (on desired_t)", arr, td.size))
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
    for node in ("/meshcat", "/Grid", "/Axes"):
        vis[node].set_transform(_translation(-c))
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
    """Unit quaternions ``(x, y, z, w)`` (three.js order) of rotation matrices ``R`` (n, 3, 3), by the
    largest of the four Shepperd pivots per matrix (stable at any angle)."""
    R = np.asarray(R, float)
    tr = R[:, 0, 0] + R[:, 1, 1] + R[:, 2, 2]
    pivots = np.stack([tr, R[:, 0, 0], R[:, 1, 1], R[:, 2, 2]], axis=1)
    k = pivots.argmax(axis=1)
    q = np.empty((R.shape[0], 4))
    s = np.sqrt(np.maximum(1.0 + 2.0 * pivots[np.arange(R.shape[0]), k] - tr, 1e-300)) * 2.0  # 4 |component|
    d = (R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1])  # 4 w (x, y, z)
    p = (R[:, 0, 1] + R[:, 1, 0], R[:, 0, 2] + R[:, 2, 0], R[:, 1, 2] + R[:, 2, 1])  # 4 (xy, xz, yz)
    cases = {
        0: (d[0], d[1], d[2], s * s / 4.0),
        1: (s * s / 4.0, p[0], p[1], d[0]),
        2: (p[0], s * s / 4.0, p[2], d[1]),
        3: (p[1], p[2], s * s / 4.0, d[2]),
    }
    for c, (x, y, z, w) in cases.items():
        m = k == c
        q[m] = np.stack([x[m], y[m], z[m], w[m]], axis=1) / s[m, None]
    return q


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
