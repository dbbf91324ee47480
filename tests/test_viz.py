"""Tests of daejnea.viz: the offline meshcat scene, its HTML replay, the live viewer.

References: node poses against yourdfpy's forward kinematics of the same URDF (an
independent parser and kinematics), the page's scene commands against those a real
meshcat server puts in its own ``static_html``, and a headless-Chromium screenshot
against one of an empty meshcat scene.
"""

from __future__ import annotations

import base64
import re
from collections import Counter
from pathlib import Path

import meshcat
import numpy as np
import pinocchio as pin
import pytest
import umsgpack
from browser import needs_chromium, screenshot

from daejnea import viz
from daejnea.core.errors import ModelError, ParameterError, ShapeError
from daejnea.viz import scene as viz_scene

# A 3-joint arm: box base, a cylinder, a box and a sphere with offset and rotated
# visual origins (so the pose pipeline must compose them), all bright red.
ARM_URDF = """<?xml version="1.0"?>
<robot name="tiny_arm">
  <material name="red"><color rgba="0.9 0.1 0.1 1"/></material>
  <link name="base">
    <inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 0.05"/><geometry><box size="0.3 0.3 0.1"/></geometry>
      <material name="red"/></visual>
  </link>
  <link name="link1">
    <inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 0.2"/><geometry><cylinder radius="0.06" length="0.4"/></geometry>
      <material name="red"/></visual>
  </link>
  <link name="link2">
    <inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0.2 0 0" rpy="0.3 0.2 0.1"/><geometry><box size="0.4 0.08 0.08"/></geometry>
      <material name="red"/></visual>
  </link>
  <link name="link3">
    <inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0.1 0 0"/><geometry><sphere radius="0.07"/></geometry><material name="red"/></visual>
  </link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="link1"/>
    <origin xyz="0 0 0.1"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="10" velocity="10"/></joint>
  <joint name="j2" type="revolute"><parent link="link1"/><child link="link2"/>
    <origin xyz="0 0 0.4" rpy="0 -0.5 0"/><axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" effort="10" velocity="10"/></joint>
  <joint name="j3" type="revolute"><parent link="link2"/><child link="link3"/>
    <origin xyz="0.4 0 0"/><axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="10" velocity="10"/></joint>
</robot>
"""

PAYLOAD = np.array([0.12, 0.12, 0.12])


@pytest.fixture(scope="module")
def arm(tmp_path_factory):
    path = tmp_path_factory.mktemp("urdf") / "tiny_arm.urdf"
    path.write_text(ARM_URDF)
    model, _, visual = pin.buildModelsFromUrdf(str(path))
    return path, model, visual


def _runs(model, n=12, duration=0.4):
    t = np.linspace(0.0, duration, n)
    q = np.stack([1.2 * t, -0.8 * t + 0.3, 1.5 * t], axis=1)
    data = model.createData()
    poses = []
    for qk in q:
        pin.framesForwardKinematics(model, data, qk)
        M = data.oMf[model.getFrameId("link3")].homogeneous.copy()
        M[:3, 3] += M[:3, :3] @ [0.2, 0.0, 0.0]
        poses.append(M)
    q_b = q + [0.4, 0.0, 0.0]
    return [viz.Run("a", t, q, np.array(poses)), viz.Run("b", t, q_b, None)]


def _decode(blob):
    return umsgpack.unpackb(blob)


def _animation_clips(window):
    """path -> track name -> (times, values (n, 3 or 4)), the typed arrays decoded as the viewer does."""
    (anim,) = [_decode(b) for b in window.commands() if _decode(b)["type"] == "set_animation"]
    clips = {}
    for a in anim["animations"]:
        tracks = {}
        for tr in a["clip"]["tracks"]:
            assert tr["times"].type == tr["values"].type == 0x17  # Float32Array
            times = np.frombuffer(tr["times"].data, np.float32)
            tracks[tr["name"]] = (times, np.frombuffer(tr["values"].data, np.float32).reshape(times.size, -1))
        clips[a["path"]] = tracks
    return clips


def _pose_from_keys(tracks, k):
    pos = tracks[".position"][1][k].astype(float)
    x, y, z, w = tracks[".quaternion"][1][k].astype(float).tolist()
    M = np.eye(4)
    M[:3, :3] = pin.Quaternion(w, x, y, z).matrix()
    M[:3, 3] = pos
    return M


def _yourdfpy_visual_pose(robot, link, q):
    robot.update_cfg(dict(zip(["j1", "j2", "j3"], q, strict=True)))
    return robot.get_transform(frame_to=link, frame_from="base") @ robot.link_map[link].visuals[0].origin


def _node_of_link(model, visual, layout, link):
    for g, node in zip(visual.geometryObjects, layout.geometry_nodes, strict=True):
        if model.frames[g.parentFrame].name == link:
            return node
    raise AssertionError(link)


def _build_offline(arm, fps=20):
    _, model, visual = arm
    runs = _runs(model)
    vis = viz.offline_visualizer()
    layout = viz.build_scene(vis, model, visual, payload_size=PAYLOAD, run_names=[r.name for r in runs])
    desired = runs[0].object_pose
    anim, frames = viz.replay_animation(vis, layout, model, visual, runs, desired_object_pose=desired,
                                        fps=fps)
    vis.set_animation(anim)
    return vis, layout, runs, frames


def test_animation_poses_match_yourdfpy_forward_kinematics(arm):
    import yourdfpy
    path, model, visual = arm
    fps = 20
    vis, layout, runs, frames = _build_offline(arm, fps=fps)
    clips = _animation_clips(vis.window)
    robot = yourdfpy.URDF.load(str(path), load_meshes=False)

    times = viz.frame_times(runs, fps)
    np.testing.assert_allclose(times, np.arange(9) / fps, atol=1e-12)  # 0.4 s at 20 fps
    assert len(frames) == times.size
    for run in runs:
        nearest = np.abs(run.t[None, :] - times[:, None]).argmin(axis=1)
        for link in ("base", "link1", "link2", "link3"):
            node = _node_of_link(model, visual, layout, link)
            tracks = clips[f"/meshcat/runs/{run.name}/robot/{node}"]
            assert tracks[".position"][0].tolist() == list(range(times.size))
            for k in range(times.size):
                expected = _yourdfpy_visual_pose(robot, link, run.q[nearest[k]])
                np.testing.assert_allclose(_pose_from_keys(tracks, k), expected, atol=1e-6)
    obj = clips["/meshcat/runs/a/object"]
    des = clips["/meshcat/desired_object"]
    nearest = np.abs(runs[0].t[None, :] - times[:, None]).argmin(axis=1)
    for k in range(times.size):
        np.testing.assert_allclose(_pose_from_keys(obj, k), runs[0].object_pose[nearest[k]], atol=1e-6)
        np.testing.assert_allclose(_pose_from_keys(des, k), runs[0].object_pose[nearest[k]], atol=1e-6)
    assert "/meshcat/runs/b/object" not in clips  # run b has no object pose


def test_replay_html_draws_no_object_for_a_run_without_object_pose(arm, tmp_path):
    _, model, visual = arm
    runs = _runs(model)
    html = viz.replay_html(tmp_path / "r.html", model, visual, runs, payload_size=PAYLOAD).read_text()
    blobs = re.findall(r'^"([A-Za-z0-9+/=]+)",?$', html, re.MULTILINE)
    paths = {_decode(base64.b64decode(b)).get("path") for b in blobs}
    assert "/meshcat/runs/a/object" in paths and "/meshcat/runs/b/object" not in paths
    assert "/meshcat/desired_object" not in paths  # no desired pose given


def test_shapes_materials_and_intrinsic_transforms(arm):
    _, model, visual = arm
    vis, layout, _, _ = _build_offline(arm)
    objects, transforms = {}, {}
    for blob in vis.window.commands():
        cmd = _decode(blob)
        if cmd["type"] == "set_object":
            objects[cmd["path"]] = cmd["object"]
        elif cmd["type"] == "set_transform":
            transforms[cmd["path"]] = np.array(cmd["matrix"]).reshape(4, 4).T
    cyl = _node_of_link(model, visual, layout, "link1")
    for run, opacity in (("a", 1.0), ("b", viz_scene.GHOST_OPACITY)):
        obj = objects[f"/meshcat/runs/{run}/robot/{cyl}/shape"]
        (geom,) = obj["geometries"]
        assert geom["type"] == "CylinderGeometry"
        assert (geom["height"], geom["radiusTop"]) == pytest.approx((0.4, 0.06))
        (mat,) = obj["materials"]
        assert mat["opacity"] == pytest.approx(opacity)
        assert mat["transparent"] == (opacity < 1.0)
        if run == "a":  # first run keeps the URDF colour 0.9 0.1 0.1
            rgb = [(mat["color"] >> shift) & 255 for shift in (16, 8, 0)]
            np.testing.assert_allclose(rgb, [0.9 * 255, 0.1 * 255, 0.1 * 255], atol=0.51)
        # meshcat's cylinder axis y must land on the URDF cylinder axis z: the node's transform times
        # the object's own matrix (column-major, as three.js reads it)
        M = transforms[f"/meshcat/runs/{run}/robot/{cyl}/shape"] @ _object_matrix(obj)
        np.testing.assert_allclose(np.abs(M[:3, :3] @ [0.0, 1.0, 0.0]), [0.0, 0.0, 1.0], atol=1e-12)
    box = objects["/meshcat/runs/a/object/box"]["geometries"][0]
    assert (box["width"], box["height"], box["depth"]) == pytest.approx(tuple(PAYLOAD))
    np.testing.assert_array_equal(transforms["/meshcat/runs/a/object/box"], np.eye(4))  # com at the origin
    des = objects["/meshcat/desired_object/box"]["materials"][0]
    assert des["transparent"] and des["opacity"] < 0.5


def _object_matrix(obj):
    """The 4x4 matrix of a meshcat object command's three.js object (identity if absent)."""
    return np.array(obj["object"].get("matrix", np.eye(4).ravel())).reshape(4, 4).T


def test_cone_capsule_and_ellipsoid_keep_their_shape_and_axis():
    """Primitives a URDF cannot state: the cone's apex lies on +z of its frame (coal's convention), the
    capsule spans +-(half length + radius) along z and its radius across, the ellipsoid its radii."""
    import coal

    model = pin.Model()
    visual = pin.GeometryModel()
    shapes = {"cone": coal.Cone(0.05, 0.3), "capsule": coal.Capsule(0.04, 0.2),
              "ellipsoid": coal.Ellipsoid(0.1, 0.2, 0.3)}
    for name, shape in shapes.items():
        visual.addGeometryObject(pin.GeometryObject(name, 0, pin.SE3.Identity(), shape))
    vis = viz.offline_visualizer()
    viz.build_scene(vis, model, visual)
    objects, transforms = {}, {}
    for cmd in map(_decode, vis.window.commands()):
        if cmd["type"] == "set_object":
            objects[cmd["path"].split("/")[-2]] = cmd["object"]
        elif cmd["type"] == "set_transform" and cmd["path"].endswith("/shape"):
            transforms[cmd["path"].split("/")[-2]] = np.array(cmd["matrix"]).reshape(4, 4).T
    cone = objects["cone"]
    (geom,) = cone["geometries"]
    assert geom["type"] == "CylinderGeometry" and geom["height"] == pytest.approx(0.3)
    assert sorted([geom["radiusTop"], geom["radiusBottom"]]) == pytest.approx([0.0, 0.05])
    apex_y = 0.15 if geom["radiusTop"] == 0.0 else -0.15  # three.js: radiusTop at +y
    M = transforms["cone"] @ _object_matrix(cone)
    np.testing.assert_allclose(M[:3, :3] @ [0.0, apex_y, 0.0], [0.0, 0.0, 0.15], atol=1e-12)
    (geom,) = objects["capsule"]["geometries"]
    points = np.frombuffer(geom["data"]["attributes"]["position"]["array"].data, np.float32).reshape(-1, 3)
    points = points @ (transforms["capsule"] @ _object_matrix(objects["capsule"]))[:3, :3].T
    np.testing.assert_allclose([points[:, 2].min(), points[:, 2].max()], [-0.14, 0.14], atol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(points[:, :2], axis=1).max(), 0.04, atol=1e-6)
    (geom,) = objects["ellipsoid"]["geometries"]
    assert geom["type"] == "SphereGeometry"
    M = transforms["ellipsoid"] @ _object_matrix(objects["ellipsoid"])
    np.testing.assert_allclose(np.diag(M)[:3] * geom["radius"], [0.1, 0.2, 0.3], atol=1e-12)


def test_the_payload_box_is_centred_on_its_centre_of_mass(arm):
    _, model, visual = arm
    vis = viz.offline_visualizer()
    viz.build_scene(vis, model, visual, payload_size=PAYLOAD, payload_com=(0.01, -0.02, 0.03), run_names=["a"])
    transforms = {c["path"]: np.array(c["matrix"]).reshape(4, 4).T for c in map(_decode, vis.window.commands())
                  if c["type"] == "set_transform"}
    for path in ("/meshcat/runs/a/object/box", "/meshcat/desired_object/box"):
        np.testing.assert_allclose(transforms[path][:3, 3], [0.01, -0.02, 0.03], rtol=0, atol=1e-7)


def _write_stl(path, vertices, faces):
    with open(path, "wb") as f:
        f.write(b"tetrahedron".ljust(80, b" "))
        f.write(np.uint32(len(faces)).tobytes())
        for tri in faces:
            f.write(np.zeros(3, np.float32).tobytes())
            f.write(np.asarray(vertices[list(tri)], np.float32).tobytes())
            f.write(np.uint16(0).tobytes())


def test_mesh_visual_is_drawn_with_the_urdf_scale(tmp_path):
    vertices = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.0, 0.1, 0.0], [0.0, 0.0, 0.1]])
    faces = [(0, 2, 1), (0, 1, 3), (0, 3, 2), (1, 2, 3)]
    _write_stl(tmp_path / "tet.stl", vertices, faces)
    scale = np.array([2.0, 3.0, 4.0])
    (tmp_path / "mesh.urdf").write_text(f"""<?xml version="1.0"?>
<robot name="mesh_bot">
  <link name="base"><visual><origin xyz="0.5 0 0"/>
    <geometry><mesh filename="{tmp_path / 'tet.stl'}" scale="{' '.join(map(str, scale))}"/></geometry>
  </visual></link>
</robot>
""")
    model, _, visual = pin.buildModelsFromUrdf(str(tmp_path / "mesh.urdf"))
    vis = viz.offline_visualizer()
    viz.build_scene(vis, model, visual)
    (mesh,) = [c["object"] for c in map(_decode, vis.window.commands())
               if c["type"] == "set_object" and c["path"].startswith("/meshcat/runs/run/robot/")]
    (geom,) = mesh["geometries"]
    position = geom["data"]["attributes"]["position"]
    drawn = np.frombuffer(position["array"].data, np.float32).reshape(-1, 3)
    index = np.frombuffer(geom["data"]["index"]["array"].data, np.uint32).reshape(-1, 3)
    assert index.shape == (4, 3)
    # the drawn triangles are the file's triangles, scaled per axis by the URDF scale
    def triangles(points, tris):
        rounded = np.round(np.asarray(points, dtype=float), 5)
        return {frozenset(tuple(rounded[i].tolist()) for i in tri) for tri in tris}

    assert triangles(drawn, index) == triangles(vertices * scale, faces)


def _bundle_text():
    return (Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js").read_text(encoding="utf-8")


def test_replay_html_is_self_contained(arm, tmp_path):
    _, model, visual = arm
    runs = _runs(model)
    out = viz.replay_html(tmp_path / "sub" / "replay.html", model, visual, runs,
                          desired_object_pose=runs[0].object_pose, payload_size=PAYLOAD, fps=20)
    assert out == tmp_path / "sub" / "replay.html" and out.is_file()
    html = out.read_text(encoding="utf-8")
    bundle = _bundle_text()
    assert bundle in html  # meshcat's viewer (three.js included) is inlined
    rest = html.replace(bundle, "")
    assert not re.search(r"<script[^>]*\bsrc\s*=", html, re.IGNORECASE)
    assert not re.search(r"<link[^>]*\bhref\s*=", html, re.IGNORECASE)
    assert not re.search(r"https?://", rest)
    assert "new MeshCat.Viewer" in rest
    # every embedded command decodes to a meshcat command; exactly one animation
    blobs = re.findall(r'^"([A-Za-z0-9+/=]+)",?$', rest, re.MULTILINE)
    kinds = Counter(_decode(base64.b64decode(b))["type"] for b in blobs)
    assert kinds["set_animation"] == 1 and kinds["set_object"] >= 2 * len(visual.geometryObjects)
    size = out.stat().st_size
    assert len(bundle) < size < len(bundle) + 2_000_000, size


def test_replay_html_has_a_legend_of_the_runs(arm, tmp_path):
    _, model, visual = arm
    runs = _runs(model)
    html = viz.replay_html(tmp_path / "r.html", model, visual, runs, desired_object_pose=runs[0].object_pose,
                           payload_size=PAYLOAD).read_text(encoding="utf-8")
    legend = re.search(r'<div id="daejnea-legend">(.*?)</div>\n', html).group(1)
    labels = re.findall(r"</span>([^<]+)</div>", legend)
    assert labels == ["a: robot in its own colours, solid object", "b: translucent robot and object",
                      "desired object: translucent box"]
    bare = viz.replay_html(tmp_path / "s.html", model, visual, runs, legend=False).read_text(encoding="utf-8")
    assert '<div id="daejnea-legend"></div>' in bare


def test_a_run_that_stopped_early_is_drawn_up_to_its_end(arm):
    """A diverged run is shorter than the plan: the desired poses carry their own times, the run stays
    at its last sample after it stopped."""
    _, model, visual = arm
    a, _ = _runs(model, n=12)
    full = viz.Run("full", a.t, a.q, a.object_pose)
    short = viz.Run("short", a.t[:5], a.q[:5], a.object_pose[:5])
    vis = viz.offline_visualizer()
    layout = viz.build_scene(vis, model, visual, payload_size=PAYLOAD, run_names=["short", "full"])
    with pytest.raises(ShapeError, match="first run's t"):  # without their times: they must be on runs[0].t
        viz.replay_animation(vis, layout, model, visual, [short, full], desired_object_pose=full.object_pose)
    _, frames = viz.replay_animation(vis, layout, model, visual, [short, full], desired_object_pose=full.object_pose,
                                     desired_t=full.t, fps=30)
    times = viz.frame_times([short, full], 30)
    assert len(frames) == times.size and times[-1] == pytest.approx(full.t[-1], abs=1 / 30)
    obj_short, obj_full = layout.object_path("short"), layout.object_path("full")
    for k, tk in enumerate(times):
        i = int(np.argmin(np.abs(full.t - tk)))
        np.testing.assert_allclose(frames[k][viz.SceneLayout.desired_path], full.object_pose[i], atol=1e-12)
        np.testing.assert_allclose(frames[k][obj_full], full.object_pose[i], atol=1e-12)
        np.testing.assert_allclose(frames[k][obj_short], short.object_pose[min(i, 4)], atol=1e-12)


def test_offline_page_carries_the_commands_a_meshcat_server_would(arm):
    vis, _, _, _ = _build_offline(arm)
    blobs = vis.window.commands()
    server = meshcat.Visualizer()
    try:
        for blob in blobs:
            cmd = _decode(blob)
            server.window.zmq_socket.send_multipart([cmd["type"].encode(), cmd["path"].encode(), blob])
            assert server.window.zmq_socket.recv() == b"ok"
        reference = server.static_html()
    finally:
        viz.close_visualizer(server)
    assert server.window.server_proc.poll() is not None  # no server left running
    theirs = Counter(re.findall(r"data:application/octet-binary;base64,([A-Za-z0-9+/=]+)", reference))
    ours = Counter(base64.b64encode(b).decode() for b in blobs)
    assert ours == theirs


def test_play_live_streams_the_last_frame_and_closes(arm, caplog):
    import logging

    import yourdfpy
    path, model, visual = arm
    runs = _runs(model, n=6, duration=0.25)
    with caplog.at_level(logging.INFO, logger="daejnea.viz"):
        vis = viz.play_live(model, visual, runs, payload_size=PAYLOAD, fps=20, realtime=False)
    try:
        assert f"meshcat viewer at {vis.url()}" in caplog.text and "http://127.0.0.1:" in caplog.text
        scene = vis.static_html()
    finally:
        viz.close_visualizer(vis)
        viz.close_visualizer(vis)  # idempotent
    assert vis.window.server_proc.poll() is not None
    transforms = {}
    for b in re.findall(r"data:application/octet-binary;base64,([A-Za-z0-9+/=]+)", scene):
        cmd = _decode(base64.b64decode(b))
        if cmd["type"] == "set_transform":
            transforms[cmd["path"]] = np.array(cmd["matrix"]).reshape(4, 4).T
    robot = yourdfpy.URDF.load(str(path), load_meshes=False)
    layout = viz.SceneLayout(("a", "b"), viz_scene.node_names(visual))
    for run in runs:
        node = _node_of_link(model, visual, layout, "link2")
        expected = _yourdfpy_visual_pose(robot, "link2", run.q[-1])
        np.testing.assert_allclose(transforms[f"/meshcat/runs/{run.name}/robot/{node}"], expected, atol=1e-9)


def test_invalid_inputs_raise_specific_errors(arm):
    _, model, visual = arm
    t = np.linspace(0, 1, 4)
    with pytest.raises(ParameterError, match="strictly increasing"):
        viz.Run("a", t[::-1], np.zeros((4, 3)))
    with pytest.raises(ParameterError, match="without '/'"):
        viz.Run("a/b", t, np.zeros((4, 3)))
    with pytest.raises(ShapeError, match="expected shape"):
        viz.Run("a", t, np.zeros((5, 3)))
    bad = np.tile(np.eye(4), (4, 1, 1))
    bad[2, 0, 0] = 2.0
    with pytest.raises(ParameterError, match=r"object_pose\[2\] is not a rigid transform"):
        viz.Run("a", t, np.zeros((4, 3)), bad)
    with pytest.raises(ShapeError, match="nq=3"):
        viz.replay_html("/nonexistent/x.html", model, visual, [viz.Run("a", t, np.zeros((4, 2)))])
    with pytest.raises(ParameterError, match="distinct"):
        viz.replay_html("/nonexistent/x.html", model, visual,
                        [viz.Run("a", t, np.zeros((4, 3))), viz.Run("a", t, np.zeros((4, 3)))])
    with pytest.raises(ParameterError, match="fps"):
        viz.frame_times([viz.Run("a", t, np.zeros((4, 3)))], 0)
    with pytest.raises(ModelError, match="GeometryModel"):
        viz.build_scene(viz.offline_visualizer(), model, model)


# ---------------------------------------------------------------- browser


@needs_chromium
def test_replay_renders_the_robot_in_headless_chromium(arm, tmp_path):
    _, model, visual = arm
    runs = _runs(model)[:1]
    # [m] world; both pages get the same view so that only the robot differs
    camera, target = [1.0, 0.5, 0.75], [0.0, 0.0, 0.3]
    replay = viz.replay_html(tmp_path / "replay.html", model, visual, runs, fps=20,
                             camera_position=camera, camera_target=target, legend=False)
    empty = meshcat.Visualizer()
    try:
        viz.aim_camera(empty, target, camera)
        (tmp_path / "empty.html").write_text(empty.static_html(), encoding="utf-8")
    finally:
        viz.close_visualizer(empty)
    shot = screenshot(replay, tmp_path / "replay.png", tmp_path / "profile1")
    ref = screenshot(tmp_path / "empty.html", tmp_path / "empty.png", tmp_path / "profile2")
    assert shot.shape == ref.shape == (600, 800, 3)
    changed = np.abs(shot - ref).max(axis=2) > 24
    fraction = float(changed.mean())
    # the arm is pure red under phong shading: red-dominant pixels that the
    # background (blue gradient), grid and axes never have
    red = (shot[..., 0] > 90) & (shot[..., 0] > 2 * shot[..., 1]) & (shot[..., 0] > 2 * shot[..., 2])
    red_fraction = float(red.mean())
    print(f"changed pixels {fraction:.4f}, red pixels {red_fraction:.4f}")
    assert 0.03 < fraction < 0.5, fraction  # visible, and not a blank or broken page
    # what changed is the robot: red pixels, nearly all of them among the changed ones
    assert (red & changed).sum() > 0.9 * changed.sum(), (red & changed).sum() / changed.sum()
    # the robot is framed: its red pixels are not pushed against the image border
    rows, cols = np.nonzero(red)
    assert rows.min() > 5 and rows.max() < 595 and cols.min() > 5 and cols.max() < 795


def test_quaternions_match_pinocchio_at_every_pivot():
    """The replay's rotation -> quaternion against Pinocchio's, up to the sign, on random rotations and
    on half turns about each axis (where each Shepperd pivot is the largest)."""
    rng = np.random.default_rng(7)
    axes = rng.standard_normal((200, 3))
    angles = rng.uniform(0, np.pi, 200)
    R = [pin.exp3(a / np.linalg.norm(a) * th) for a, th in zip(axes, angles, strict=True)]
    R += [np.eye(3), np.diag([1.0, -1, -1]), np.diag([-1.0, 1, -1]), np.diag([-1.0, -1, 1])]
    q = viz.quaternions_xyzw(np.array(R))
    for Rk, qk in zip(R, q, strict=True):
        ref = pin.Quaternion(Rk).coeffs()  # (x, y, z, w)
        assert np.isclose(np.linalg.norm(qk), 1.0, atol=1e-14)
        assert min(np.abs(qk - ref).max(), np.abs(qk + ref).max()) < 1e-14, (Rk, qk, ref)


def test_a_track_of_quaternions_has_no_sign_jumps():
    """Three turns about a tilted axis in 1 degree steps: q(theta) = (sin(theta/2) a, cos(theta/2)) up to one
    sign for the whole track, so consecutive key frames never sit on opposite sides."""
    axis = np.array([0.3, -0.5, 1.0]) / np.linalg.norm([0.3, -0.5, 1.0])
    theta = np.radians(np.arange(0.0, 3 * 360.0))
    q = viz.quaternions_xyzw(np.array([pin.exp3(axis * th) for th in theta]))
    ref = np.hstack((np.sin(theta / 2)[:, None] * axis, np.cos(theta / 2)[:, None]))
    sign = np.sign(q[0] @ ref[0])
    np.testing.assert_allclose(q, sign * ref, atol=1e-12)
    assert np.einsum("ti,ti->t", q[1:], q[:-1]).min() > 0.99


@needs_chromium
def test_replay_plays_to_its_last_frame_in_headless_chromium(arm, tmp_path):
    """The animation's typed-array tracks reach the viewer: once the clip has played (the screenshot waits
    3 s of page time for a 0.4 s clip), the arm stands where the run ends, not where it starts."""
    _, model, visual = arm
    t = np.linspace(0.0, 0.4, 9)
    q = np.stack([2.5 * t / 0.4, 0.0 * t, 0.0 * t], axis=1)  # j1 turns the arm by 2.5 rad about z
    camera, target = [1.0, 0.5, 0.75], [0.0, 0.0, 0.3]

    def red_mask(runs, name):
        page = viz.replay_html(tmp_path / f"{name}.html", model, visual, runs, fps=20, camera_position=camera,
                               camera_target=target)
        shot = screenshot(page, tmp_path / f"{name}.png", tmp_path / f"profile_{name}")
        return (shot[..., 0] > 90) & (shot[..., 0] > 2 * shot[..., 1]) & (shot[..., 0] > 2 * shot[..., 2])

    played = red_mask([viz.Run("a", t, q, None)], "played")
    start = red_mask([viz.Run("a", t[:1], q[:1], None)], "start")
    end = red_mask([viz.Run("a", t[:1], q[-1:], None)], "end")

    def iou(a, b):
        return (a & b).sum() / max((a | b).sum(), 1)

    assert played.mean() > 0.01 and iou(start, end) < 0.6  # the two poses look different
    print(f"IoU played-end {iou(played, end):.3f}, played-start {iou(played, start):.3f}, "
          f"start-end {iou(start, end):.3f}")
    assert iou(played, end) > 0.95, (iou(played, end), iou(played, start))
