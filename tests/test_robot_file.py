"""Robot files (TOML): what they describe, every bad input's one-line message, q0 by inverse kinematics,
and the template `daejnea robot-template` writes."""

from __future__ import annotations

import json
import re

import numpy as np
import pinocchio as pin
import pytest
from oracles import dual_arm_urdf

from daejnea.cli import main
from daejnea.core.errors import RobotFileError
from daejnea.robots import load_robot
from daejnea.robots.template import robot_template

ARM = [f"{s}_j{i}" for s in ("left", "right") for i in range(1, 8)]
Q0 = {n: v for n, v in zip(ARM, [0.3, 0.4, 0.0, -1.2, 0.0, 0.6, 0.0] * 2, strict=True)}


def _robot_text(**replace) -> str:
    """A valid robot file for the test dual arm (torso and head locked), with tables replaced or removed."""
    tables = {
        "top": 'name = "test-arm"\nurdf = "arm.urdf"\nee_frames = ["left_tool", "right_tool"]\n',
        "locked_joints": "[locked_joints]\ntorso_lift = 0.1\nhead_pan = 0.0\n",
        "q0": "[q0]\n" + "".join(f"{n} = {v}\n" for n, v in Q0.items()),
        "elastic": ("[elastic.default]\nstiffness = 1000.0\nmotor_inertia = 0.05\n"
                    "[elastic.joints.left_j7]\nstiffness = 300.0\n"),
        "payload": ("[payload]\nmass = 1.0\ncom = [0.0, 0.01, 0.0]\n"
                    "inertia = { ixx = 0.01, ixy = 0.0, ixz = 0.0, iyy = 0.01, iyz = 0.0, izz = 0.01 }\n"
                    "size = [0.2, 0.3, 0.2]\n"),
    }
    tables.update(replace)
    return "\n".join(v for v in tables.values() if v)


@pytest.fixture
def write_robot(tmp_path):
    (tmp_path / "arm.urdf").write_text(dual_arm_urdf())

    def write(text: str):
        path = tmp_path / "robot.toml"
        path.write_text(text)
        return path

    return write


def test_a_robot_file_describes_the_dual_arm(write_robot):
    path = write_robot(_robot_text())
    arm = load_robot(path, visuals=False)
    assert arm.name == "test-arm" and arm.robot_file == path and arm.robot_file_text == path.read_text()
    assert list(arm.joint_names) == ARM and dict(arm.locked_joints) == {"torso_lift": 0.1, "head_pan": 0.0}
    np.testing.assert_array_equal(arm.q0, list(Q0.values()))
    K = np.full(14, 1000.0)
    K[6] = 300.0  # [elastic.joints.left_j7] stiffness; its motor inertia from the default
    np.testing.assert_array_equal(arm.elastic.stiffness, K)
    np.testing.assert_array_equal(arm.elastic.motor_inertia, np.full(14, 0.05))
    np.testing.assert_array_equal(arm.payload.com, [0.0, 0.01, 0.0])
    kinds = {s.name: s.kind for s in arm.joint_summaries()}
    assert kinds["left_j1"] == "continuous" and kinds["left_j2"] == "revolute"
    # default grasp: the object frame midway between the hands at q0, with hand a's axes
    Ma, Mb = arm.ee_placements()
    np.testing.assert_allclose(arm.object_pose()[:3, 3], 0.5 * (Ma.translation + Mb.translation), atol=1e-14)
    np.testing.assert_allclose(arm.object_pose()[:3, :3], Ma.rotation, atol=1e-14)


def test_without_a_grasp_a_warning_gives_the_grasp_that_aligns_the_object_with_the_base(write_robot, caplog):
    """Hand a's axes are not the base's at q0: loading without [grasp] warns, and the [grasp] the warning
    prints puts the object frame at the same point with the base's axes (and loads without a warning)."""
    import logging

    with caplog.at_level(logging.WARNING, logger="daejnea"):
        arm = load_robot(write_robot(_robot_text()), visuals=False)
    (record,) = [r for r in caplog.records if "without [grasp]" in r.getMessage()]
    message = record.getMessage()
    xyz, rpy = (re.search(rf"{key} = \[([^\]]*)\]", message).group(1) for key in ("xyz", "rpy"))
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="daejnea"):
        aligned = load_robot(write_robot(_robot_text(grasp=f"[grasp]\nxyz = [{xyz}]\nrpy = [{rpy}]\n")),
                             visuals=False)
    assert not [r for r in caplog.records if "without [grasp]" in r.getMessage()]
    np.testing.assert_allclose(aligned.object_pose()[:3, :3], np.eye(3), atol=1e-5)  # rpy printed to 1e-6 rad
    np.testing.assert_allclose(aligned.object_pose()[:3, 3], arm.object_pose()[:3, 3], atol=1e-5)
    # the hand's rotation the warning names is the one Pinocchio computes at q0
    rpy_a = [float(x) for x in re.search(r"rotated by rpy \[([^\]]*)\]", message).group(1).split(",")]
    np.testing.assert_allclose(rpy_a, pin.rpy.matrixToRpy(arm.ee_placements()[0].rotation), atol=1e-4)


def test_grasp_gravity_and_limit_overrides(write_robot):
    top = 'urdf = "arm.urdf"\nee_frames = ["left_tool", "right_tool"]\ngravity = [0.0, 0.0, -9.8]\n'
    text = _robot_text(top=top) + ("[grasp]\nxyz = [0.0, 0.0, 0.1]\nrpy = [0.0, 0.0, 1.0]\n"
                                   "[limits.joints.left_j2]\nposition = [-1.0, 1.0]\nvelocity = 2.0\neffort = 15.0\n")
    arm = load_robot(write_robot(text), visuals=False)
    np.testing.assert_array_equal(arm.gravity, [0.0, 0.0, -9.8])
    np.testing.assert_allclose(arm.a_M_obj[:3, 3], [0.0, 0.0, 0.1])
    np.testing.assert_allclose(arm.a_M_obj[:3, :3], pin.rpy.rpyToMatrix(0.0, 0.0, 1.0), atol=1e-15)
    Mb = arm.ee_placements()[1].homogeneous
    np.testing.assert_allclose(Mb @ arm.b_M_obj, arm.object_pose(), atol=1e-14)  # hand b holds it too
    k = ARM.index("left_j2")
    assert (arm.limits.lower[k], arm.limits.upper[k], arm.limits.velocity[k], arm.limits.effort[k]) == (
        -1.0, 1.0, 2.0, 15.0)
    assert arm.limits.origin["left_j2"]["velocity"] == "robot file"
    assert arm.limits.origin["left_j3"]["velocity"] == "urdf" and arm.limits.velocity[ARM.index("left_j3")] == 3.0


_IK = ("[initial_object]\nxyz = [0.45, 0.0, 0.6]\nrpy = [0.0, 0.0, 0.0]\n"
       "[grasp]\nxyz = [0.0, 0.0, 0.12]\nrpy = [-1.5707963267948966, 0.0, 0.0]\n"
       "[grasp_b]\nxyz = [0.0, 0.0, 0.12]\nrpy = [1.5707963267948966, 0.0, 0.0]\n"
       "[ik_seed]\nleft_j4 = -1.0\nright_j4 = -1.0\n")


def test_q0_by_inverse_kinematics_from_the_initial_object_pose(write_robot):
    arm = load_robot(write_robot(_robot_text(q0=_IK)), visuals=False)
    oMo = np.eye(4)
    oMo[:3, 3] = [0.45, 0.0, 0.6]
    Ma, Mb = (M.homogeneous for M in arm.ee_placements())
    np.testing.assert_allclose(Ma @ arm.a_M_obj, oMo, atol=1e-10)
    np.testing.assert_allclose(Mb @ arm.b_M_obj, oMo, atol=1e-10)
    assert np.all((arm.q0 >= arm.limits.lower) & (arm.q0 <= arm.limits.upper))


def test_an_unreachable_initial_object_names_the_hand_and_the_miss(write_robot):
    far = _IK.replace("xyz = [0.45, 0.0, 0.6]", "xyz = [2.5, 0.0, 0.6]")
    with pytest.raises(RobotFileError, match=r"\[initial_object\]: hand a \('left_tool'\) cannot reach its grasp "
                                             r"pose within the joint limits: it misses by [\d.]+ m and [\d.e-]+ rad"):
        load_robot(write_robot(_robot_text(q0=far)), visuals=False)


_ELASTIC_DEFAULT = "[elastic.default]\nstiffness = 1000.0\nmotor_inertia = 0.05\n"
#: Bad elastic values, per joint or by default, and their message: the same whichever check rejects them,
#: the file's own or ElasticJoints' (test_bad_elastic_values_name_their_table_whatever_check_rejects_them).
_BAD_ELASTIC = [
    ({"elastic": _ELASTIC_DEFAULT + "[elastic.joints.left_j7]\nstiffness = -300.0\n"},
     r"\[elastic.joints.left_j7\] stiffness = -300.0: must be > 0 \[N m/rad\]"),
    ({"elastic": _ELASTIC_DEFAULT + "[elastic.joints.right_j2]\nstiffness = 800.0\nmotor_inertia = 0.0\n"},
     r"\[elastic.joints.right_j2\] motor_inertia = 0.0: must be > 0 \[kg m\^2\]"),
    ({"elastic": _ELASTIC_DEFAULT + "[elastic.joints.left_j3]\nstiffness = inf\n"},
     r"\[elastic.joints.left_j3\] stiffness = inf: expected a finite number \[N m/rad\]"),
    ({"elastic": "[elastic.default]\nstiffness = 1000.0\nmotor_inertia = nan\n"},
     r"\[elastic.default\] motor_inertia = nan: expected a finite number \[kg m\^2\]"),
]


@pytest.mark.parametrize(("replace", "message"), [
    ({"top": 'urdf = "arm.urdf"\nee_frames = ["left_tool", "right_tool"]\nstifness = 3\n'},
     r"unknown key 'stifness' at the top level; valid keys: name, description, urdf, package_dirs, ee_frames"),
    ({"elastic": "[elastic.default]\nstifness = 1000.0\nmotor_inertia = 0.05\n"},
     r"unknown key 'stifness' in \[elastic.default\]; valid keys: stiffness, motor_inertia"),
    ({"elastic": "[elastic.joints.left_j1]\nstiffness = 1000.0\nmotor_inertia = 0.05\n"},
     r"\[elastic.joints.left_j2\] stiffness: missing for arm joint 'left_j2' \[N m/rad\], and \[elastic.default\] "
     r"gives no stiffness"),
    ({"elastic": "[elastic.default]\nstiffness = -5.0\nmotor_inertia = 0.05\n"},
     r"\[elastic.default\] stiffness = -5.0: must be > 0 \[N m/rad\]"),
    ({"elastic": "[elastic.default]\nstiffness = 5.0\nmotor_inertia = 0.0\n"},
     r"\[elastic.default\] motor_inertia = 0.0: must be > 0 \[kg m\^2\]"),
    *_BAD_ELASTIC,
    ({"elastic": "[elastic.default]\nstiffness = 5.0\nmotor_inertia = 1.0\n"
                 "[elastic.joints.head_pan]\nstiffness = 1.0\n"},
     r"\[elastic.joints\] head_pan = .*'head_pan' is not an arm joint; valid joints: left_j1"),
    ({"payload": "[payload]\nmass = 0.0\ninertia = { ixx = 0.01, ixy = 0.0, ixz = 0.0, iyy = 0.01, iyz = 0.0, "
                 "izz = 0.01 }\nsize = [0.2, 0.3, 0.2]\n"},
     r"\[payload\] mass = 0.0: must be > 0 \[kg\]"),
    ({"payload": "[payload]\nmass = 1.0\ninertia = { ixx = 0.01, ixy = 0.0, ixz = 0.0, iyy = 0.01, iyz = 0.0, "
                 "izz = 0.05 }\nsize = [0.2, 0.3, 0.2]\n"},
     r"\[payload\] inertia: inertia .* violates the triangle inequality \(principal moments .* 0.05 > 0.01 \+ 0.01"),
    ({"payload": "[payload]\nmass = 1.0\ninertia = { ixx = 0.01, iyy = 0.01, izz = 0.01 }\nsize = [0.2, 0.3, 0.2]\n"},
     r"\[payload.inertia\]: missing key 'ixy'"),
    ({"locked_joints": "[locked_joints]\ntorso_lift = 0.1\nhead_pan = 0.0\nleft_j2 = 0.0\n"},
     r"locked joint 'left_j2' belongs to arm a \(it moves hand 'left_tool'\); lock only joints that move neither"),
    ({"locked_joints": "[locked_joints]\ntorso_lift = 0.1\nhead_tilt = 0.0\n"},
     r"\[locked_joints\] head_tilt = 0.0: 'head_tilt' is not a movable joint of the URDF; valid joints: "
     r"torso_lift, head_pan, left_j1"),
    ({"locked_joints": "[locked_joints]\nhead_pan = 0.0\n"},
     r"joints \['torso_lift'\] support both hands .* lock them .* torso_lift = 0.0"),
    ({"q0": "[q0]\n" + "".join(f"{n} = 0.1\n" for n in ARM[:-1])},
     r"\[q0\]: no value for arm joint\(s\) right_j7; \[q0\] gives every arm joint \[rad or m\]: left_j1, "),
    ({"q0": "[q0]\n" + "".join(f"{n} = 0.1\n" for n in ARM) + "left_j8 = 0.0\n"},
     r"\[q0\] left_j8 = 0.0: 'left_j8' is not an arm joint; valid joints: left_j1"),
    ({"q0": "[q0]\n" + "".join(f"{n} = {3.0 if n == 'left_j2' else 0.1}\n" for n in ARM)},
     r"q0: joint 'left_j2' = 3 is outside its position limits \[-2.9, 2.9\]"),
    ({"q0": None}, r"give exactly one of \[q0\] \(every arm joint\) and \[initial_object\]"),
    ({"top": 'urdf = "missing.urdf"\nee_frames = ["left_tool", "right_tool"]\n'},
     r"urdf = \"missing.urdf\": no such file: .*missing.urdf"),
    ({"top": 'urdf = "arm.urdf"\nee_frames = ["left_tool"]\n'},
     r"ee_frames = \['left_tool'\]: expected a list of 2 strings"),
    ({"top": 'urdf = "arm.urdf"\nee_frames = ["left_tool", "right_hand"]\n'},
     r"frame 'right_hand' not found; available frames: "),
    ({"top": 'urdf = "package://nopkg/arm.urdf"\nee_frames = ["left_tool", "right_tool"]\n'},
     r"urdf = \"package://nopkg/arm.urdf\": package://nopkg/arm.urdf: package 'nopkg' not found in the package "
     r"folders"),
    ({"top": 'urdf = "arm.urdf"\nee_frames = ["left_tool", "right_tool"]\n[grasp_b]\nxyz = [0.0, 0.0, 0.1]\n'},
     r"grasp_b = .*only used with \[initial_object\]"),
    ({"top": "urdf = 'arm.urdf'\nee_frames = [\n"}, r"not valid TOML \("),
])
def test_bad_robot_files_are_one_clear_error(write_robot, replace, message):
    path = write_robot(_robot_text(**replace))
    with pytest.raises(RobotFileError, match=message) as info:
        load_robot(path, visuals=False)
    assert str(info.value).startswith(f"robot file {str(path)!r}: ")
    assert "\n" not in str(info.value)


@pytest.mark.parametrize(("replace", "message"), _BAD_ELASTIC)
def test_bad_elastic_values_name_their_table_whatever_check_rejects_them(write_robot, monkeypatch, replace,
                                                                        message):
    """With the file's own number checks removed (Table.number takes any number), the value still fails,
    in ElasticJoints, and the error still names the file, the table, the key and the value."""
    from daejnea.config.toml import Table

    checked = Table.number

    def unchecked(self, key, **kw):
        return float(self.data[key]) if key in self.data else checked(self, key, **kw)

    monkeypatch.setattr(Table, "number", unchecked)
    path = write_robot(_robot_text(**replace))
    with pytest.raises(RobotFileError, match=message) as info:
        load_robot(path, visuals=False)
    assert str(info.value).startswith(f"robot file {str(path)!r}: ")
    assert "ElasticJoints" not in str(info.value)


def test_the_command_line_error_is_one_line(write_robot, capsys):
    path = write_robot(_robot_text(elastic="[elastic.default]\nstiffness = -5.0\nmotor_inertia = 0.05\n"))
    assert main(["info", "--robot", str(path)]) == 2
    (line,) = capsys.readouterr().err.splitlines()
    assert line == (f"daejnea: error: robot file {str(path)!r}: [elastic.default] stiffness = -5.0: must be > 0 "
                    f"[N m/rad]")


def test_the_template_lists_the_urdf_and_invents_no_number(tmp_path):
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(dual_arm_urdf())
    out = tmp_path / "robots" / "mine.toml"
    assert main(["robot-template", str(urdf), "--out", str(out)]) == 0
    text = out.read_text()
    assert 'urdf = "../arm.urdf"' in text
    assert 'ee_frames = ["left_tool", "right_tool"]  # GUESS' in text
    for name in ARM + ["torso_lift", "head_pan"]:  # every joint with its type and limits
        assert re.search(rf"^#   {name}\s+(revolute|continuous|prismatic)\s+arm [ab-]\s+position ", text, re.M), name
    assert re.search(r"^#   left_j1\s+continuous\s+arm a\s+position none\s+velocity 3.0\s+effort 80.0", text, re.M)
    assert re.search(r"^#   torso_lift\s+prismatic\s+arm -\s+position \[0.0, 0.3\]", text, re.M)
    assert "torso_lift = 0.0" in text.split("[locked_joints]")[1].split("[q0]")[0]
    # K, B and the payload are left to fill in: no invented physical number
    assert "# stiffness = FILL IN" in text and "# motor_inertia = FILL IN" in text and "# mass = FILL IN" in text
    assert re.search(r"^\s*stiffness\s*=\s*\d", text, re.M) is None
    # until filled in, loading it says what is missing
    with pytest.raises(RobotFileError, match=r"\[elastic.joints.left_j1\] stiffness: missing for arm joint"):
        load_robot(out, visuals=False)
    filled = text.replace("[elastic.default]\n# stiffness = FILL IN\n# motor_inertia = FILL IN",
                          "[elastic.default]\nstiffness = 500.0\nmotor_inertia = 0.1")
    filled = filled.replace("# [payload]\n# mass = FILL IN\n# com = [0.0, 0.0, 0.0]\n"
                            "# inertia = { ixx = FILL IN, ixy = 0.0, ixz = 0.0, iyy = FILL IN, iyz = 0.0, "
                            "izz = FILL IN }\n"
                            "# size = [FILL IN, FILL IN, FILL IN]",
                            "[payload]\nmass = 1.0\ninertia = { ixx = 0.01, ixy = 0.0, ixz = 0.0, iyy = 0.01, "
                            "iyz = 0.0, izz = 0.01 }\nsize = [0.1, 0.1, 0.1]")
    out.write_text(filled)
    arm = load_robot(out, visuals=False)
    assert list(arm.joint_names) == ARM

def test_the_template_lists_wheels_as_continuous_and_no_wheel_or_camera_as_a_hand(tmp_path):
    """A wheeled base (two continuous wheels) and a pan-tilt head with a camera: the wheels are listed as
    the URDF's continuous joints without position limits; the hand candidates are the ends of the arms
    (by the chain of revolute joints from the base), not the wheels, the head or its camera frames."""
    from daejnea.robots.template import hand_candidates
    from daejnea.robots.urdf import read_urdf

    urdf = tmp_path / "wheeled.urdf"
    urdf.write_text(dual_arm_urdf(wheels=True, camera=True))
    text = robot_template(urdf)
    for side in ("left", "right"):
        assert re.search(rf"^#   {side}_wheel_joint\s+continuous\s+arm -\s+position none\s+velocity 3.0", text, re.M)
    model, _, _ = read_urdf(urdf, visuals=False)
    candidates = hand_candidates(model)
    assert candidates[:2] == ["left_tool", "right_tool"]
    assert not [c for c in candidates if "wheel" in c or "head" in c], candidates
    assert 'ee_frames = ["left_tool", "right_tool"]  # GUESS' in text
    assert "left_wheel_joint = 0.0" in text.split("[locked_joints]")[1].split("[q0]")[0]


def test_short_arms_still_have_hand_candidates(tmp_path):
    """Two arms of 2 revolute joints (fewer than MIN_ARM_REVOLUTE): their ends are still the candidates."""
    from daejnea.robots.template import MIN_ARM_REVOLUTE, hand_candidates
    from daejnea.robots.urdf import read_urdf

    inertial = ('<inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>'
                '</inertial>')
    links, joints = ['<link name="base"/>'], []
    for side, y in (("left", 0.2), ("right", -0.2)):
        parent = "base"
        for i in (1, 2):
            links.append(f'<link name="{side}_l{i}">{inertial}</link>')
            joints.append(f'<joint name="{side}_j{i}" type="revolute"><parent link="{parent}"/>'
                          f'<child link="{side}_l{i}"/><origin xyz="0 {y if i == 1 else 0} 0.3"/><axis xyz="0 1 0"/>'
                          '<limit lower="-2" upper="2" effort="10" velocity="2"/></joint>')
            parent = f"{side}_l{i}"
        links.append(f'<link name="{side}_tool">{inertial}</link>')
        joints.append(f'<joint name="{side}_tool_joint" type="fixed"><parent link="{parent}"/>'
                      f'<child link="{side}_tool"/><origin xyz="0 0 0.2"/></joint>')
    urdf = tmp_path / "short.urdf"
    urdf.write_text('<robot name="short">' + "".join(links + joints) + "</robot>")
    model, _, _ = read_urdf(urdf, visuals=False)
    assert MIN_ARM_REVOLUTE > 2 and hand_candidates(model)[:2] == ["left_tool", "right_tool"]
    assert 'ee_frames = ["left_tool", "right_tool"]  # GUESS' in robot_template(urdf)


def test_the_template_does_not_overwrite_silently(tmp_path, capsys):
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(dual_arm_urdf())
    out = tmp_path / "mine.toml"
    out.write_text("mine")
    assert main(["robot-template", str(urdf), "--out", str(out)]) == 2
    assert "exists; pass --force to overwrite it" in capsys.readouterr().err
    assert out.read_text() == "mine"
    assert main(["robot-template", str(urdf), "--out", str(out), "--force"]) == 0
    assert out.read_text().startswith("# Robot file for arm.urdf")


def test_the_template_prefers_package_uris_for_installed_robots():
    from oracles import erd_robot

    text = robot_template(erd_robot("pr2_description/urdf/pr2.urdf"))
    assert 'urdf = "package://pr2_description/urdf/pr2.urdf"' in text
    assert 'ee_frames = ["l_gripper_tool_frame", "r_gripper_tool_frame"]  # GUESS' in text


# ---- the drives' losses: [elastic.default] and [elastic.joints.NAME] take JointLosses' keys

_LOSSY = ("[elastic.default]\nstiffness = 1000.0\nmotor_inertia = 0.05\nspring_damping = 2.0\nviscous = 0.5\n"
          "coulomb = 1.0\nstatic_friction = 1.3\nstribeck_velocity = 0.05\n"
          "[elastic.joints.left_j7]\nstiffness = 300.0\ncoulomb = 0.4\nstatic_friction = 0.4\nload_friction = 0.01\n"
          "[elastic.joints.right_j1]\nviscous = 0.25\n")


def test_the_losses_per_joint_and_by_default(write_robot):
    from daejnea.sim.plant import Dissipation

    arm = load_robot(write_robot(_robot_text(elastic=_LOSSY)), visuals=False)
    v = arm.elastic.losses.vectors(arm.nv)
    j7, r1 = ARM.index("left_j7"), ARM.index("right_j1")
    expected = {"spring_damping": np.full(14, 2.0), "viscous": np.full(14, 0.5), "coulomb": np.full(14, 1.0),
                "static_friction": np.full(14, 1.3), "stribeck_velocity": np.full(14, 0.05),
                "load_friction": np.zeros(14)}
    expected["coulomb"][j7] = expected["static_friction"][j7] = 0.4
    expected["load_friction"][j7] = 0.01
    expected["viscous"][r1] = 0.25
    for key, want in expected.items():
        np.testing.assert_array_equal(getattr(v, key), want, err_msg=key)
    # the closed chain and a scenario on it carry them: the controllers' model and the plant's default

    system = arm.closed_chain()
    np.testing.assert_array_equal(system.losses.coulomb, expected["coulomb"])
    from daejnea.study.scenario import Scenario

    plant = Scenario(arm).dissipation
    np.testing.assert_array_equal(plant.viscous, expected["viscous"])
    np.testing.assert_array_equal(plant.spring_damping, expected["spring_damping"])
    # the sweep's row records them (the plant as run), and an option replaces one for every joint
    from daejnea.study.sweep.run import loss_record

    row = loss_record(Scenario(arm))
    assert json.loads(row["viscous"]) == expected["viscous"].tolist() and row["friction_model"] == "stick-slip"
    row = loss_record(Scenario(arm).with_options(viscous=0.3))
    assert row["viscous"] == 0.3 and json.loads(row["coulomb"]) == expected["coulomb"].tolist()
    # without loss keys the drives are lossless, as before
    plain = load_robot(write_robot(_robot_text()), visuals=False)
    assert not plain.elastic.losses.active and Scenario(plain).dissipation == Dissipation()
    # a static level given nowhere is each joint's Coulomb level
    one = load_robot(write_robot(_robot_text(elastic="[elastic.default]\nstiffness = 1.0e3\nmotor_inertia = 0.05\n"
                                                     "[elastic.joints.left_j1]\ncoulomb = 0.7\n")), visuals=False)
    np.testing.assert_array_equal(one.elastic.losses.vectors(14).static_friction, [0.7] + [0.0] * 13)


def test_a_scenario_plant_table_and_a_flag_override_the_robot_files_losses(write_robot, tmp_path):
    from daejnea.study.scenario import load_scenario

    robot = write_robot(_robot_text(elastic=_LOSSY))
    scenario = tmp_path / "s.toml"
    scenario.write_text(f'robot = "{robot}"\n[plant]\ncoulomb = 0.2\n')
    sc = load_scenario(scenario)
    assert sc.dissipation.coulomb == 0.2  # the scenario's, every joint
    np.testing.assert_array_equal(sc.dissipation.viscous, sc.robot.elastic.losses.viscous)  # the robot file's
    flagged = sc.with_options(viscous=0.1, spring_damping=0.0)
    assert (flagged.dissipation.viscous, flagged.dissipation.spring_damping, flagged.dissipation.coulomb) == (
        0.1, 0.0, 0.2)


@pytest.mark.parametrize(("elastic", "message"), [
    (_ELASTIC_DEFAULT + "viscous = -0.5\n", r"\[elastic.default\] viscous = -0.5: must be >= 0 \[N m s/rad\]"),
    (_ELASTIC_DEFAULT + "[elastic.joints.right_j3]\ncoulomb = -1.0\n",
     r"\[elastic.joints.right_j3\] coulomb = -1.0: must be >= 0 \[N m\]"),
    (_ELASTIC_DEFAULT + "coulomb = 1.0\n[elastic.joints.left_j2]\nstatic_friction = 0.8\n",
     r"\[elastic.joints.left_j2\] static_friction = 0.8: the breakaway torque static_friction = 0.8 N m of joint "
     r"'left_j2' is below its Coulomb level 1 N m: it must be >= coulomb"),
    (_ELASTIC_DEFAULT + "stribeck_velocity = 0.0\n",
     r"\[elastic.default\] stribeck_velocity = 0.0: must be > 0 \[rad/s\]"),
    (_ELASTIC_DEFAULT + "static = 1.0\n", r"unknown key 'static' in \[elastic.default\]; valid keys: stiffness, "
                                          r"motor_inertia, spring_damping, viscous, coulomb, static_friction"),
])
def test_bad_losses_are_one_clear_error(write_robot, elastic, message):
    path = write_robot(_robot_text(elastic=elastic))
    with pytest.raises(RobotFileError, match=message) as info:
        load_robot(path, visuals=False)
    assert str(info.value).startswith(f"robot file {str(path)!r}: ") and "\n" not in str(info.value)


def test_info_and_the_template_show_the_losses(write_robot, tmp_path, capsys):
    assert main(["info", "--robot", str(write_robot(_robot_text(elastic=_LOSSY)))]) == 0
    out = capsys.readouterr().out
    assert re.search(r"^  viscous \[N m s/rad\]:\s+\[ 0.5000, ", out, re.M), out
    assert re.search(r"^  static_friction \[N m\]:\s+\[ 1.3000,  1.3000,  1.3000,  1.3000,  1.3000,  1.3000,  0.4000, ",
                     out, re.M), out
    assert main(["info", "--robot", str(write_robot(_robot_text()))]) == 0
    assert "  losses: none (lossless drives)" in capsys.readouterr().out
    urdf = tmp_path / "arm.urdf"
    out = tmp_path / "t.toml"
    assert main(["robot-template", str(urdf), "--out", str(out)]) == 0
    text = out.read_text()
    for key in ("spring_damping", "viscous", "coulomb", "static_friction", "stribeck_velocity", "load_friction"):
        assert re.search(rf"^# {key} = [0-9.]+  # ", text, re.M), key
