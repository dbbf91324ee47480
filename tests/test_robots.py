"""daejnea.robots: parameters, validation, DualArm.from_urdf, the built-in robots."""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest
from oracles import dual_arm_urdf

from daejnea.core.errors import (
    FrameNotFound,
    InertiaError,
    JointNotFound,
    ModelError,
    ParameterError,
    ShapeError,
    URDFError,
)
from daejnea.robots import DualArm, ElasticJoints, Payload, load_robot, validate_inertia
from daejnea.robots.paper import PAPER_PAYLOAD, PAPER_Q0_ARM, PAPER_URDF, TABLE_II, TWO_LINK_URDF

BOX = Payload.uniform_box(1.0, (0.2, 0.2, 0.2))
ELASTIC = ElasticJoints(1000.0, 3.0)


def from_urdf(path, frames, **kwargs):
    """DualArm.from_urdf with test values for what it needs explicitly (K, B, payload, q0 = zeros)."""
    kwargs.setdefault("elastic", ELASTIC)
    kwargs.setdefault("payload", BOX)
    if "q0" not in kwargs:
        import pinocchio as pin

        n = pin.buildModelFromUrdf(str(path)).nv - len(kwargs.get("locked_joints", {}))
        kwargs["q0"] = np.zeros(n)
    kwargs.setdefault("visuals", False)
    return DualArm.from_urdf(path, frames, **kwargs)

# ---- ElasticJoints ---------------------------------------------------------------------------------


def test_elastic_joints_broadcast_and_resolve():
    e = ElasticJoints(1000.0, 3.0)
    np.testing.assert_array_equal(e.stiffness_vector(4), [1000.0] * 4)
    np.testing.assert_array_equal(e.motor_inertia_vector(4), [3.0] * 4)
    r = e.resolve(4)
    assert r.stiffness.shape == (4,) and r.motor_inertia.shape == (4,)
    v = ElasticJoints([1.0, 2.0, 3.0], 0.5)
    np.testing.assert_array_equal(v.stiffness_vector(3), [1.0, 2.0, 3.0])
    with pytest.raises(ShapeError, match=r"stiffness: has 3 entries, the model has nv = 4"):
        v.stiffness_vector(4)
    s = v.scaled(stiffness_factor=2.0, motor_inertia_factor=4.0)
    np.testing.assert_array_equal(s.stiffness, [2.0, 4.0, 6.0])
    assert s.motor_inertia == 2.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        e.stiffness = 1.0
    with pytest.raises(ValueError):  # arrays are read-only
        v.stiffness[0] = 5.0
    assert ElasticJoints([1.0, 2.0], 3.0) == ElasticJoints(np.array([1.0, 2.0]), 3)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        (
            dict(stiffness=0.0, motor_inertia=3.0),
            r"ElasticJoints.stiffness = 0.0 N m/rad: must be finite and > 0",
        ),
        (dict(stiffness=1000.0, motor_inertia=-3.0), r"ElasticJoints.motor_inertia = -3.0 kg m\^2: must be"),
        (dict(stiffness=[1.0, 2.0, 3.0, -1.0], motor_inertia=3.0), r"stiffness\[3\] = -1.0 N m/rad"),
        (dict(stiffness=1.0, motor_inertia=[1.0, np.nan]), r"ElasticJoints.motor_inertia\[1\] = nan kg m\^2"),
        (dict(stiffness=np.inf, motor_inertia=1.0), r"ElasticJoints.stiffness = inf"),
    ],
)
def test_elastic_joints_reject_non_positive(kwargs, message):
    with pytest.raises(ParameterError, match=message):
        ElasticJoints(**kwargs)


def test_elastic_joints_reject_bad_shapes_and_factors():
    with pytest.raises(ShapeError, match="scalar or a 1-D array"):
        ElasticJoints(np.ones((2, 2)), 1.0)
    with pytest.raises(ParameterError, match="stiffness_factor = 0"):
        ElasticJoints(1.0, 1.0).scaled(stiffness_factor=0)


# ---- inertia validation and the payload ------------------------------------------------------------


def test_validate_inertia_messages():
    validate_inertia(1.0, np.diag([1.0, 1.0, 1.0]), "ok")
    validate_inertia(1.0, np.diag([1.0, 1.0, 2.0]), "flat disc: I3 = I1 + I2 exactly")
    with pytest.raises(InertiaError, match=r"^body X: mass 0.0 kg is not > 0; valid: mass > 0"):
        validate_inertia(0.0, np.eye(3), "body X")
    with pytest.raises(InertiaError, match=r"body Y: inertia .* is not symmetric"):
        validate_inertia(1.0, [[1, 0.1, 0], [0, 1, 0], [0, 0, 1]], "body Y")
    with pytest.raises(InertiaError, match=r"body Z: inertia .* is not positive definite \(principal"):
        validate_inertia(1.0, np.diag([1.0, -1.0, 1.0]), "body Z")
    with pytest.raises(InertiaError, match=r"violates the triangle inequality .* 3 > 1 \+ 1"):
        validate_inertia(1.0, np.diag([1.0, 1.0, 3.0]), "rod")
    with pytest.raises(InertiaError, match=r"body W: inertia: expected shape \(3, 3\)"):
        validate_inertia(1.0, np.eye(2), "body W")


def test_payload_box_and_spatial_inertia():
    p = Payload.uniform_box(2.0, (0.1, 0.2, 0.3))
    np.testing.assert_allclose(np.diag(p.inertia), 2.0 / 12 * np.array([0.13, 0.10, 0.05]), rtol=1e-14)
    I = p.spatial_inertia
    assert isinstance(I, pin.Inertia)
    assert I.mass == 2.0
    np.testing.assert_array_equal(I.lever, np.zeros(3))
    np.testing.assert_allclose(I.inertia, p.inertia, rtol=0, atol=0)
    s = p.scaled(1.5)
    assert s.mass == 3.0
    np.testing.assert_allclose(s.inertia, 1.5 * p.inertia, rtol=1e-15)
    np.testing.assert_array_equal(s.size, p.size)
    with pytest.raises(ParameterError, match="mass_factor = -1"):
        p.scaled(-1)


def test_payload_rejects_invalid_bodies():
    with pytest.raises(InertiaError, match="Payload: mass -1.0 kg"):
        Payload(-1.0, np.eye(3), (0.1, 0.1, 0.1))
    with pytest.raises(InertiaError, match="Payload: inertia .* not positive definite"):
        Payload(1.0, np.diag([1.0, 1.0, -0.5]), (0.1, 0.1, 0.1))
    with pytest.raises(ParameterError, match=r"Payload.size = \[0.1, 0.0, 0.1\] m"):
        Payload(1.0, np.eye(3) * 1e-3, (0.1, 0.0, 0.1))


def test_paper_payload_is_the_table_ii_object():
    assert PAPER_PAYLOAD.mass == 3.2
    np.testing.assert_allclose(
        PAPER_PAYLOAD.inertia,
        1e-3 * np.array([[8.53, 3.2, 3.2], [3.2, 8.53, -3.2], [3.2, -3.2, 8.53]]),
        rtol=1e-14,
    )
    np.testing.assert_array_equal(PAPER_PAYLOAD.size, [0.2, 0.2, 0.2])


# ---- the paper's dual arm --------------------------------------------------------------------------


def test_paper_dual_arm(paper_arm):
    arm = paper_arm
    assert arm.nv == arm.nq == 14
    assert arm.ee_frames == ("a_ee", "b_ee")
    assert arm.arm_joints == tuple(tuple(f"{k}_joint{i}" for i in range(1, 8)) for k in "ab")
    np.testing.assert_array_equal(arm.arm_v_idx[0], np.arange(7))
    np.testing.assert_array_equal(arm.arm_v_idx[1], np.arange(7, 14))
    np.testing.assert_array_equal(arm.elastic.stiffness, np.full(14, 1000.0))
    np.testing.assert_array_equal(arm.elastic.motor_inertia, np.full(14, 3.0))
    assert arm.payload == PAPER_PAYLOAD
    np.testing.assert_array_equal(arm.arm_q(arm.q0, 0), PAPER_Q0_ARM)
    np.testing.assert_array_equal(arm.arm_q(arm.q0, "b"), PAPER_Q0_ARM)
    np.testing.assert_allclose(PAPER_Q0_ARM, np.deg2rad([90, -30, 0, -75, 0, 45, 0]), rtol=1e-15)
    stack = np.arange(3 * 14.0).reshape(3, 14)  # a derivative stack (order + 1, nv)
    np.testing.assert_array_equal(arm.arm_q(stack, 1), stack[:, 7:])
    # Links + tool of both arms: 2 x 16.8 kg (Table II).
    rows = [f"link{i}" for i in range(1, 8)] + ["tool"]
    assert arm.total_mass == pytest.approx(2 * sum(TABLE_II[n].mass for n in rows))
    assert arm.total_mass == pytest.approx(33.6, abs=1e-12)
    # Every body inertia of the Pinocchio model is physical (link 7 and the tool are merged).
    for j in range(1, arm.model.njoints):
        e = np.linalg.eigvalsh(arm.model.inertias[j].inertia)
        assert e[0] > 0 and e[2] <= e[0] + e[1]
    assert arm.visual_model is None  # meshes are read when a viewer asks for them
    model, visuals = arm.viewer_models()
    assert model.nv == arm.nv and visuals.ngeoms > 14
    summaries = arm.joint_summaries()
    assert [s.name for s in summaries] == list(arm.arm_joints[0] + arm.arm_joints[1])
    assert all(s.kind == "revolute" and np.array_equal(s.axis, [0, 0, 1]) for s in summaries)
    with pytest.raises(ParameterError, match="valid arms are"):
        arm.arm_q(arm.q0, 2)


def test_paper_end_effectors_at_q0(paper_arm):
    Ma, Mb = paper_arm.ee_placements()
    d = np.linalg.norm(Ma.translation - Mb.translation)
    assert abs(d - 0.156) < 1e-3
    assert abs(Ma.translation[2] - 0.503) < 1e-3
    assert Ma.rotation[:, 2] @ Mb.rotation[:, 2] == pytest.approx(-1.0, abs=1e-12)


# ---- from_urdf errors ------------------------------------------------------------------------------


def test_missing_urdf(tmp_path):
    path = tmp_path / "nope.urdf"
    with pytest.raises(URDFError, match=r"^URDF '.*nope.urdf': file not found$"):
        from_urdf(path, ("a", "b"), q0=np.zeros(2))
    with pytest.raises(URDFError, match="not a regular file"):
        from_urdf(tmp_path, ("a", "b"), q0=np.zeros(2))


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("<robot name='x'><link name='base'>", r"robot.urdf': malformed XML \(.*line 1"),
        ("<model name='x'/>", r"root element is <model>, a URDF needs <robot>"),
        (
            "<robot name='x'><link name='base'/><joint name='j' type='revolute'><parent link='base'/>"
            "<child link='missing'/><axis xyz='0 0 1'/><limit lower='-1' upper='1' effort='1' velocity='1'/>"
            "</joint></robot>",
            r"robot.urdf': joint 'j' names the child link 'missing', which is not a <link>",
        ),
        (
            "<robot name='x'><link name='base'/><link name='l'/><joint name='j' type='revolute'>"
            "<parent link='base'/><child link='l'/><axis xyz='0 0 1'/></joint></robot>",
            r"robot.urdf': joint 'j' \(revolute\) has no <limit>",
        ),
        (
            "<robot name='x'><link name='base'/><link name='l'/><joint name='j' type='hinge'>"
            "<parent link='base'/><child link='l'/></joint></robot>",
            r"joint 'j' has type 'hinge'; URDF joint types: revolute, continuous, prismatic",
        ),
    ],
)
def test_malformed_urdf(write_urdf, text, message):
    path = write_urdf(text)
    with pytest.raises(URDFError, match=message) as info:
        from_urdf(path, ("a", "b"), q0=np.zeros(1))
    assert info.value.path == str(path)


def test_unknown_frame():
    with pytest.raises(FrameNotFound, match=r"frame 'a_hand' not found; available frames: a_ee, a_link1, ") as info:
        from_urdf(PAPER_URDF, ("a_hand", "b_ee"))
    assert "b_ee" in info.value.available
    # the bodies and tools first, the joints' frames last
    names = info.value.available
    assert names.index("base") < names.index("a_ee_joint") and names[-1] == "universe"


def test_same_frame_for_both_arms():
    with pytest.raises(ParameterError, match="both arms use frame 'a_ee'"):
        from_urdf(PAPER_URDF, ("a_ee", "a_ee"))


def test_joints_that_move_both_hands_must_be_locked(write_urdf):
    path = write_urdf(dual_arm_urdf(head=False, continuous=()))
    with pytest.raises(ModelError, match=r"joints \['torso_lift'\] support both hands \('left_tool', "
                                         r"'right_tool'\); .* lock them .* torso_lift = 0.0"):
        from_urdf(path, ("left_tool", "right_tool"))
    arm = from_urdf(path, ("left_tool", "right_tool"), locked_joints={"torso_lift": 0.1})
    assert arm.arm_joints == tuple(tuple(f"{s}_j{i}" for i in range(1, 8)) for s in ("left", "right"))
    with pytest.raises(ModelError, match=r"hand frame 'link1' is moved by no joint of its own"):
        from_urdf(TWO_LINK_URDF, ("link1", "link2"))


def test_joints_in_neither_arm_and_locking_them():
    message = (
        r"joints \['a_joint4', 'a_joint5', 'a_joint6', 'a_joint7'\] move neither hand .* "
        r"e.g. a_joint4 = 0.0, a_joint5 = 0.0, a_joint6 = 0.0, a_joint7 = 0.0"
    )
    with pytest.raises(ModelError, match=message):
        from_urdf(PAPER_URDF, ("a_link3", "b_ee"), q0=np.zeros(10))
    locked = {f"a_joint{i}": 0.3 for i in range(4, 8)}
    arm = from_urdf(PAPER_URDF, ("a_link3", "b_ee"), locked_joints=locked)
    assert arm.nv == 10
    assert arm.arm_joints[0] == ("a_joint1", "a_joint2", "a_joint3")
    assert dict(arm.locked_joints) == locked
    np.testing.assert_array_equal(arm.arm_v_idx[1], np.arange(3, 10))
    assert arm.elastic.stiffness.shape == (10,)
    with pytest.raises(JointNotFound, match="joint 'a_joint9' not found; available joints: a_joint1"):
        from_urdf(PAPER_URDF, ("a_ee", "b_ee"), locked_joints={"a_joint9": 0.0})
    with pytest.raises(ModelError, match=r"locked joint 'a_joint2' belongs to arm a \(it moves hand 'a_ee'\)"):
        from_urdf(PAPER_URDF, ("a_ee", "b_ee"), locked_joints={"a_joint2": 0.0})


def test_invalid_inertia_in_urdf(write_urdf, paper_urdf_text):
    good = 'ixx="0.00552" ixy="0.0" ixz="0.0" iyy="0.00505" iyz="-0.00145"'
    assert paper_urdf_text.count(good) == 2  # link 3 of arm a, then of arm b: change the first only
    not_pd = paper_urdf_text.replace(good, 'ixx="0.00552" ixy="0.0" ixz="0.0" iyy="0.00505" iyz="-0.01"', 1)
    message = r"body of joint 'a_joint3' \(links a_link3\): inertia .* not positive definite"
    with pytest.raises(InertiaError, match=message):
        from_urdf(write_urdf(not_pd), ("a_ee", "b_ee"))
    rod = paper_urdf_text.replace(good, 'ixx="0.0001" ixy="0.0" ixz="0.0" iyy="0.00505" iyz="0.0"', 1)
    with pytest.raises(InertiaError, match=r"'a_joint3' .* violates the triangle inequality"):
        from_urdf(write_urdf(rod, "rod.urdf"), ("a_ee", "b_ee"))


def test_bad_q0_and_elastic():
    with pytest.raises(ShapeError, match=r"q0: expected shape \(14\), got \(7,\)"):
        from_urdf(PAPER_URDF, ("a_ee", "b_ee"), q0=np.zeros(7))
    with pytest.raises(ShapeError, match="the model has nv = 14"):
        from_urdf(PAPER_URDF, ("a_ee", "b_ee"), elastic=ElasticJoints(np.ones(7), 1.0))
    with pytest.raises(ParameterError, match=r"q0: joint 'a_joint2' = 7 is outside its position limits "
                                             r"\[-6.28319, 6.28319\]"):
        from_urdf(PAPER_URDF, ("a_ee", "b_ee"), q0=np.r_[0.0, 7.0, np.zeros(12)])
    q0 = {f"{k}_joint{i}": 0.1 for k in "ab" for i in range(1, 8)}
    arm = from_urdf(PAPER_URDF, ("a_ee", "b_ee"), q0=q0)
    np.testing.assert_array_equal(arm.q0, np.full(14, 0.1))
    del q0["b_joint3"]
    with pytest.raises(ParameterError, match=r"q0: no value for arm joint\(s\) \['b_joint3'\]"):
        from_urdf(PAPER_URDF, ("a_ee", "b_ee"), q0=q0)
    with pytest.raises(ParameterError, match="elastic must be an ElasticJoints"):
        from_urdf(PAPER_URDF, ("a_ee", "b_ee"), elastic=None)
    with pytest.raises(ParameterError, match="payload must be a Payload"):
        from_urdf(PAPER_URDF, ("a_ee", "b_ee"), payload=None)


def test_default_grasp_is_midway_with_hand_a_axes():
    arm = from_urdf(PAPER_URDF, ("a_ee", "b_ee"), q0=np.tile(PAPER_Q0_ARM, 2))
    np.testing.assert_array_equal(arm.a_M_obj[:3, :3], np.eye(3))
    Ma, Mb = arm.ee_placements()
    oMo = arm.object_pose()
    np.testing.assert_allclose(oMo[:3, 3], 0.5 * (Ma.translation + Mb.translation), atol=1e-15)
    np.testing.assert_allclose(oMo[:3, :3], Ma.rotation, atol=1e-15)
    np.testing.assert_allclose(Mb.homogeneous @ arm.b_M_obj, oMo, atol=1e-15)  # both hands hold it at q0


def test_built_in_robots_are_their_robot_files():
    from daejnea.robots.builtin import builtin_robot_file

    for name in ("paper", "baxter"):
        path = builtin_robot_file(name)
        assert path.suffix == ".toml" and path.is_file()
        arm = load_robot(name, visuals=False)
        assert arm.robot_file == path and arm.robot_file_text == path.read_text()
    with pytest.raises(ModelError, match=r"this is a URDF; daejnea needs a robot file"):
        load_robot(str(PAPER_URDF))


# ---- Baxter ----------------------------------------------------------------------------------------


def test_baxter_loads_as_two_disjoint_seven_dof_arms(baxter_arm):
    arm = baxter_arm
    assert arm.nv == 14
    names = ("s0", "s1", "e0", "e1", "w0", "w1", "w2")
    assert arm.arm_joints == (tuple(f"left_{n}" for n in names), tuple(f"right_{n}" for n in names))
    assert set(arm.arm_v_idx[0]).isdisjoint(arm.arm_v_idx[1])
    assert sorted(np.r_[arm.arm_v_idx[0], arm.arm_v_idx[1]]) == list(range(14))
    assert arm.ee_frames == ("left_gripper", "right_gripper")
    assert arm.elastic.stiffness.shape == (14,)
    assert arm.payload.mass == 1.0


def test_baxter_hands_face_each_other_at_q0(baxter_arm):
    arm = baxter_arm
    model, data = arm.model, arm.model.createData()
    q = arm.q0
    pin.framesForwardKinematics(model, data, q)
    Ml, Mr = (data.oMf[model.getFrameId(f)] for f in arm.ee_frames)
    d = Mr.translation - Ml.translation
    dist = np.linalg.norm(d)
    zl, zr = Ml.rotation[:, 2], Mr.rotation[:, 2]
    assert zl @ zr == pytest.approx(-1.0, abs=1e-8)  # approach axes opposite ...
    assert zl @ d / dist == pytest.approx(1.0, abs=1e-8)  # ... and pointing at each other
    assert abs(dist - arm.payload.size[1]) < 1e-3  # the box's y edge apart
    mid = (Ml.translation + Mr.translation) / 2
    assert 0.4 < mid[0] < 0.8 and abs(mid[1]) < 1e-6 and 0.1 < mid[2] < 0.5  # in front of the torso
    margin = np.minimum(q - model.lowerPositionLimit, model.upperPositionLimit - q)
    assert margin.min() > 0.5
    pin.computeJointJacobians(model, data, q)
    for f, idx in zip(arm.ee_frames, arm.arm_v_idx, strict=True):
        J = pin.getFrameJacobian(model, data, model.getFrameId(f), pin.LOCAL_WORLD_ALIGNED)[:, idx]
        assert np.linalg.svd(J, compute_uv=False).min() > 0.1  # far from singular


def test_baxter_visual_meshes_resolve():
    arm = load_robot("baxter", visuals=True)
    assert arm.visual_model is not None and arm.visual_model.ngeoms > 20
    assert load_robot("baxter").viewer_models()[1].ngeoms == arm.visual_model.ngeoms


def test_example_robot_data_is_data_under_the_cmeel_share_as_the_docs_say():
    """docs/your-robot.md: the wheel ships no module to import; its URDFs are under cmeel_share(), where a
    package:// URI of a robot file resolves."""
    import importlib.util

    from daejnea.robots.urdf import cmeel_share, package_dirs, resolve_package_uri

    assert importlib.util.find_spec("example_robot_data") is None
    robots = cmeel_share() / "example-robot-data" / "robots"
    urdf = robots / "pr2_description" / "urdf" / "pr2.urdf"
    assert urdf.is_file()
    assert resolve_package_uri("package://pr2_description/urdf/pr2.urdf", package_dirs()) == urdf.resolve()


def test_baxter_without_example_robot_data(monkeypatch):
    from daejnea.robots import urdf

    monkeypatch.setattr(urdf, "cmeel_share", lambda: None)
    with pytest.raises(ModelError, match=r"package 'baxter_description' not found .* pip install 'daejnea\[robots\]'"):
        load_robot("baxter", visuals=False)
