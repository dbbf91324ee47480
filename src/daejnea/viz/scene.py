"""What a replay draws: a robot per run from its Pinocchio visual model, the carried and the desired object.

The scene (all paths under meshcat's default root ``/meshcat``)::

    /meshcat/runs/<name>/robot/<geometry>        one node per visual GeometryObject,
                                                 posed at oMg (world frame)
    /meshcat/runs/<name>/robot/<geometry>/shape  the meshcat object of the shape, as
                                                 Pinocchio's MeshcatVisualizer loads it
                                                 (a cylinder's axis y -> z turn is in
                                                 the object's own matrix)
    /meshcat/runs/<name>/object                  the carried object (a payload box, or a
                                                 triad when no size is given)
    /meshcat/desired_object                      the desired object, translucent green,
                                                 shown once for all runs

Several runs (e.g. two controllers on the same task) are shown at once, one robot per
run, each in its own subtree so the meshcat tree lets the user hide either. The first
run keeps the URDF colours and is opaque; every further run is drawn in a translucent
tint of its own (orange, blue, ...), so where two controllers agree one sees a single
robot and where they differ one sees the translucent ghost beside it.

Meshes are sent as the triangles Pinocchio loaded (URDF scale applied), not as the mesh
files. Poses are homogeneous transforms (4, 4) of the body in the world (robot base)
frame [m]; ``q`` is the Pinocchio configuration (nq,) of ``model``.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from daejnea.core.checks import check_array
from daejnea.core.errors import ModelError, ParameterError, ShapeError
from daejnea.viz.window import require_meshcat

__all__ = ["GHOST_OPACITY", "Run", "SceneLayout", "build_scene", "check_poses", "node_names", "scene_legend",
           "scene_placements", "show_state"]

# Colours [0, 1] RGB of runs after the first, and their opacity.
_RUN_TINTS = ((1.0, 0.55, 0.1), (0.15, 0.45, 1.0), (0.75, 0.2, 0.85), (0.1, 0.7, 0.6))
#: The opacity of every run's robot but the first (the first is opaque).
GHOST_OPACITY = 0.4
_OBJECT_RGB = (0.85, 0.45, 0.1)
_DESIRED_RGB = (0.1, 0.8, 0.2)
_DESIRED_OPACITY = 0.3
_TRIAD_LENGTH = 0.1  # [m] object frame drawn when no payload size is given
_MESH_FORMATS = {".stl": "stl", ".dae": "dae", ".obj": "obj"}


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
            pose = check_poses(f"Run {self.name!r}: object_pose", self.object_pose, t.size)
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


def check_poses(name, value, n):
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


# ------------------------------------------------------------------ geometry


def _rgb_int(rgb) -> int:
    r, g, b = (int(round(255 * min(max(float(c), 0.0), 1.0))) for c in rgb[:3])
    return (r << 16) | (g << 8) | b


def _material(rgb, opacity):
    mg = require_meshcat().geometry
    opacity = float(opacity)
    return mg.MeshPhongMaterial(color=_rgb_int(rgb), opacity=opacity, transparent=opacity < 1.0)


def _translation(p):
    m = np.eye(4)
    m[:3, 3] = p
    return m


def _shape(geometry_object):
    """``(meshcat geometry, 4x4 transform of its node)`` drawing one GeometryObject in its frame.

    Pinocchio's MeshcatVisualizer loaders draw the primitives (a cylinder or cone turned from
    meshcat's axis y onto the z axis by the object's own matrix, the cone's apex at +z as in
    coal; a capsule as one triangle mesh) and the meshes Pinocchio loaded (its BVH triangles,
    URDF scale applied); an ellipsoid, which they do not draw, is meshcat's own; a mesh file
    Pinocchio did not load is read here, its URDF scale in the node's transform."""
    try:
        import coal  # Pinocchio >= 3.4
    except ImportError:  # pragma: no cover - older Pinocchio
        import hppfcl as coal
    from pinocchio.visualize import meshcat_visualizer as pin_meshcat

    mg = require_meshcat().geometry
    geom = geometry_object.geometry
    if isinstance(geom, coal.Ellipsoid):
        return mg.Ellipsoid(np.asarray(geom.radii)), np.eye(4)
    if isinstance(geom, (coal.Box, coal.Sphere, coal.Cylinder, coal.Cone, coal.Capsule)):
        return pin_meshcat.loadPrimitive(geometry_object), np.eye(4)
    if isinstance(geom, coal.BVHModelBase) and geom.num_tris > 0:
        return pin_meshcat.loadMesh(geom), np.eye(4)
    mesh_path = geometry_object.meshPath
    ext = os.path.splitext(mesh_path)[1].lower()
    if ext in _MESH_FORMATS and os.path.isfile(mesh_path):  # a mesh Pinocchio did not load
        scale = np.diag([*np.asarray(geometry_object.meshScale, dtype=float), 1.0])
        if _MESH_FORMATS[ext] == "stl":
            return mg.StlMeshGeometry.from_file(mesh_path), scale
        with open(mesh_path, encoding="utf-8", errors="replace") as f:
            return mg.MeshGeometry(f.read(), _MESH_FORMATS[ext]), scale
    if ext in _MESH_FORMATS:
        raise ModelError(f"visual geometry {geometry_object.name!r}: mesh file {mesh_path!r} does not exist")
    raise ModelError(
        f"visual geometry {geometry_object.name!r} of type {type(geom).__name__} (mesh {mesh_path!r}) "
        f"cannot be drawn; supported: Box, Sphere, Ellipsoid, Cylinder, Cone, Capsule and mesh files "
        f"{sorted(_MESH_FORMATS)}"
    )


def node_names(visual_model) -> tuple[str, ...]:
    """The scene's node name of each geometry object of ``visual_model`` (in its order): the geometry's
    name with ``/`` replaced, or ``geometry<i>``; a repeated name gets ``_<i>`` appended."""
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
    mg = require_meshcat().geometry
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
    nodes = node_names(visual_model)
    shapes = [_shape(g) for g in visual_model.geometryObjects]
    layout = SceneLayout(names, nodes, show_desired=bool(show_desired and size is not None))
    for k, run in enumerate(names):
        vis[f"runs/{run}"].delete()
        for g, node, (shape, transform) in zip(visual_model.geometryObjects, nodes, shapes, strict=True):
            if k == 0:
                rgba = np.asarray(g.meshColor, dtype=float)
                material = _material(rgba[:3], rgba[3])
            else:
                material = _material(_RUN_TINTS[(k - 1) % len(_RUN_TINTS)], GHOST_OPACITY)
            leaf = vis[layout.robot_path(run, node)]["shape"]
            leaf.set_object(shape, material)
            leaf.set_transform(transform)
        obj = vis[layout.object_path(run)]
        if size is None:
            obj.set_object(mg.triad(_TRIAD_LENGTH))
        else:
            rgb = _OBJECT_RGB if k == 0 else _RUN_TINTS[(k - 1) % len(_RUN_TINTS)]
            obj["box"].set_object(mg.Box(size), _material(rgb, 1.0 if k == 0 else GHOST_OPACITY))
            obj["box"].set_transform(_translation(com))
    vis[SceneLayout.desired_path].delete()
    if layout.show_desired:
        assert size is not None  # shown only with the payload's size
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
        for node, oMg in zip(layout.geometry_nodes, gdata.oMg, strict=True):
            out[layout.robot_path(run, node)] = oMg.homogeneous
        if object_pose_by_run and object_pose_by_run.get(run) is not None:
            out[layout.object_path(run)] = check_poses(
                f"object pose of run {run!r}", np.asarray(object_pose_by_run[run])[None], 1
            )[0]
    if layout.show_desired and desired_object_pose is not None:
        desired = np.asarray(desired_object_pose)[None]
        out[SceneLayout.desired_path] = check_poses("desired_object_pose", desired, 1)[0]
    return out


def show_state(vis, layout, model, visual_model, q_by_run, object_pose_by_run=None, desired_object_pose=None):
    """Pose the scene at one instant (see :func:`scene_placements`); returns the placements."""
    poses = scene_placements(layout, model, visual_model, q_by_run, object_pose_by_run, desired_object_pose)
    for path, M in poses.items():
        vis[path].set_transform(M)
    return poses


