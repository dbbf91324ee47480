#!/usr/bin/env python
"""Write the package's ``dual_arm.urdf`` and ``two_link_arm.urdf`` (``src/daejnea/robots/data/``) from the paper.

The URDFs are built with yourdfpy's object model (``yourdfpy.Robot``, ``Link``, ``Joint``, ...) and
serialised by yourdfpy; this script only adds XML comments that keep the paper's choices visible.

* Frames: eqs (1)-(5). Every joint turns about the z axis of its child link frame; a joint's
  origin is the q = 0 part of the paper's homogeneous transform (e.g. 1T2 at q = 0 is
  rpy (pi/2, 0, 0), xyz (0, 0, h1)). Arm b's joint 1 is mirrored as in eq (1): rotated by pi about
  z, at y = -w_b. End-effector frames ``a_ee``, ``b_ee`` are links on fixed joints, eq (5).
* Mass properties: Table II, read as documented in :mod:`daejnea.robots.paper` (g m^2 -> kg m^2; the
  third product column is Iyz for the links; the tool's centre of mass is in the link-7 frame; the
  tool is a link ``a_tool``/``b_tool`` on a fixed joint at the link-7 frame).
* Joint limits: the paper gives none; generous ones are chosen here (+-2 pi, 1e4 N m, 100 rad/s).
* ``two_link_arm.urdf`` is the Section V.A arm: joints 1-2 of arm a with links 1-2 of Table I,
  base frame = arm a's joint-1 frame at the origin, no tool.

Usage::

    python scripts/build_dual_arm_urdf.py           # (re)write both files
    python scripts/build_dual_arm_urdf.py --check   # exit 1 if a committed file is out of date
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import yourdfpy
from lxml import etree

from daejnea.robots.paper import PAPER_KINEMATICS, TABLE_II, TABLE_II_PRINTED

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "src" / "daejnea" / "robots" / "data"

PI = np.pi
K = PAPER_KINEMATICS

# Joint limits: not in the paper; generous values chosen here.
LIMIT = dict(lower=-2 * PI, upper=2 * PI, effort=1.0e4, velocity=100.0)

# (rpy, xyz) of joints 2..7 in the parent link frame: the q = 0 part of eqs (2)-(4).
JOINT_ORIGINS = {
    2: ((PI / 2, 0, 0), (0, 0, K.h1), "eq. (2), 1T2"),
    3: ((-PI / 2, 0, 0), (0, K.h2, 0), "eq. (2), 2T3"),
    4: ((-PI / 2, 0, 0), (0, 0, K.h3), "eq. (3), 3T4"),
    5: ((PI / 2, 0, 0), (0, -K.h4, 0), "eq. (3), 4T5"),
    6: ((PI / 2, 0, 0), (0, 0, K.h5), "eq. (4), 5T6"),
    7: ((-PI / 2, 0, 0), (0, K.h6, 0), "eq. (4), 6T7"),
}
# Distance from link frame i to the next frame (joint i+1, or the end-effector for link 7).
LINK_LENGTH = {1: K.h1, 2: K.h2, 3: K.h3, 4: K.h4, 5: K.h5, 6: K.h6, 7: K.he}

COLOURS = {
    "arm_a": (0.20, 0.45, 0.85, 1.0),
    "arm_b": (0.90, 0.50, 0.15, 1.0),
    "joint": (0.25, 0.25, 0.28, 1.0),
    "tool": (0.75, 0.75, 0.78, 1.0),
    "base": (0.50, 0.50, 0.50, 1.0),
    "ee": (0.85, 0.15, 0.15, 1.0),
}
JOINT_RADIUS, JOINT_LENGTH, LINK_RADIUS = 0.035, 0.07, 0.022
TOOL_SIZE = (0.06, 0.06, K.he)


def pose(xyz=(0.0, 0.0, 0.0), rpy=(0.0, 0.0, 0.0)) -> np.ndarray:
    """4x4 homogeneous matrix of a URDF origin: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    M = np.eye(4)
    M[:3, :3] = Rz @ Ry @ Rx
    M[:3, 3] = xyz
    return M


def material(name: str) -> yourdfpy.Material:
    return yourdfpy.Material(name=name, color=yourdfpy.Color(rgba=np.array(COLOURS[name])))


def joint_visual(name: str) -> yourdfpy.Visual:
    """A cylinder along the joint axis (the link frame's z) at the link frame origin."""
    geom = yourdfpy.Geometry(cylinder=yourdfpy.Cylinder(radius=JOINT_RADIUS, length=JOINT_LENGTH))
    return yourdfpy.Visual(name=name, origin=pose(), geometry=geom, material=material("joint"))


def segment_visual(name: str, end, colour: str) -> yourdfpy.Visual:
    """A cylinder from the link frame origin to ``end`` (a point on the y or z axis)."""
    end = np.asarray(end, dtype=float)
    length = float(np.linalg.norm(end))
    rpy = (PI / 2, 0.0, 0.0) if abs(end[1]) > 0 else (0.0, 0.0, 0.0)  # a cylinder's axis is its z
    geom = yourdfpy.Geometry(cylinder=yourdfpy.Cylinder(radius=LINK_RADIUS, length=length))
    return yourdfpy.Visual(name=name, origin=pose(end / 2, rpy), geometry=geom, material=material(colour))


def inertial(row: str) -> yourdfpy.Inertial:
    body = TABLE_II[row]
    return yourdfpy.Inertial(origin=pose(body.com), mass=body.mass, inertia=np.array(body.inertia))


def revolute(name: str, parent: str, child: str, xyz, rpy) -> yourdfpy.Joint:
    return yourdfpy.Joint(
        name=name,
        type="revolute",
        parent=parent,
        child=child,
        origin=pose(xyz, rpy),
        axis=np.array([0.0, 0.0, 1.0]),
        limit=yourdfpy.Limit(**LIMIT),
    )


def fixed(name: str, parent: str, child: str, xyz=(0.0, 0.0, 0.0)) -> yourdfpy.Joint:
    return yourdfpy.Joint(name=name, type="fixed", parent=parent, child=child, origin=pose(xyz))


def link_comment(i: int) -> str:
    m, sx, sy, sz, ixx, iyy, izz, _, _, p3 = TABLE_II_PRINTED[f"link{i}"]
    s = float(np.linalg.norm([sx, sy, sz]))
    nxt = f"h{i}" if i < 7 else "he"
    odd = f", LONGER than {nxt} = {LINK_LENGTH[i]} m: kept as printed" if s > LINK_LENGTH[i] else ""
    return (
        f" Table II link {i}: m = {m} kg; com s = ({sx}, {sy}, {sz}) m in the link frame "
        f"(|s| = {s:.3f} m{odd}); inertia about the com [g m^2]: Ixx {ixx}, Iyy {iyy}, Izz {izz}, "
        f"Iyz {p3} (third product column read as Iyz), Ixy = Ixz = 0; written in kg m^2. "
    )


def build_arm(prefix: str, joint1_xyz, joint1_rpy, colour: str, n: int = 7, tool: bool = True,
              joint_names=None, link_names=None, parent: str = "base"):
    """Links, joints and comments of one arm (joints 1..n)."""
    jname = joint_names or (lambda i: f"{prefix}_joint{i}")
    lname = link_names or (lambda i: f"{prefix}_link{i}")
    links, joints, comments = [], [], {}
    for i in range(1, n + 1):
        visuals = [joint_visual(f"{lname(i)}_joint")]
        if i < 7:  # segment to the next joint's origin (on the y or z axis of this frame)
            visuals.append(segment_visual(f"{lname(i)}_segment", JOINT_ORIGINS[i + 1][1], colour))
        links.append(yourdfpy.Link(name=lname(i), inertial=inertial(f"link{i}"), visuals=visuals))
        comments[("link", lname(i))] = link_comment(i)
        if i == 1:
            joints.append(revolute(jname(1), parent, lname(1), joint1_xyz, joint1_rpy))
        else:
            rpy, xyz, eq = JOINT_ORIGINS[i]
            joints.append(revolute(jname(i), lname(i - 1), lname(i), xyz, rpy))
            comments[("joint", jname(i))] = f" {eq} at q = 0; rotation about the child frame's z axis "
    if tool:
        t = TABLE_II_PRINTED["tool"]
        box = yourdfpy.Geometry(box=yourdfpy.Box(size=np.array(TOOL_SIZE)))
        links.append(
            yourdfpy.Link(
                name=f"{prefix}_tool",
                inertial=inertial("tool"),
                visuals=[yourdfpy.Visual(name=f"{prefix}_tool_box", origin=pose((0, 0, K.he / 2)),
                                         geometry=box, material=material("tool"))],
            )
        )
        joints.append(fixed(f"{prefix}_tool_joint", lname(7), f"{prefix}_tool"))
        comments[("link", f"{prefix}_tool")] = (
            f" Table II tool: m = {t[0]} kg; its centre of mass ({t[1]}, {t[2]}, {t[3]}) m is given in the "
            f"LINK-7 frame (the tool frame coincides with it); inertia about the com [g m^2]: Ixx {t[4]}, "
            f"Iyy {t[5]}, Izz {t[6]}, no products. "
        )
        sphere = yourdfpy.Geometry(sphere=yourdfpy.Sphere(radius=0.012))
        marker = yourdfpy.Visual(
            name=f"{prefix}_ee_marker", origin=pose(), geometry=sphere, material=material("ee")
        )
        links.append(yourdfpy.Link(name=f"{prefix}_ee", visuals=[marker]))
        joints.append(fixed(f"{prefix}_ee_joint", lname(7), f"{prefix}_ee", (0.0, 0.0, K.he)))
        comments[("joint", f"{prefix}_ee_joint")] = (
            " eq. (5), 7Te: the end-effector frame, he along the link-7 z axis "
        )
    return links, joints, comments


HEADER = """
  Generated by scripts/build_dual_arm_urdf.py from the paper "A Recursive Dynamic Modeling and Control
  for Dual-arm Manipulator With Elastic Joints" (DA-EJNEA). DO NOT EDIT: change the script and rerun it.
  {what}
  Frames follow eqs (1)-(5): each joint rotates about the z axis of its child link frame; a joint's
  origin is the q = 0 part of the paper's transform. Units: m, rad, kg, kg m^2.
  Mass properties from Table II (printed in g m^2, written here in kg m^2 = 1e-3 g m^2); centres of mass
  in the link frame; the links have sx = 0 (mirror symmetric about x = 0), so Ixy = Ixz = 0 and the third
  product column is read as Iyz (Table I's header order xy, xz, yz).
  Oddity kept as printed: several centre-of-mass offsets are longer than the links.
  Joint limits: the paper gives none; generous ones are chosen here (+-2 pi rad, 1e4 N m, 100 rad/s).
  Visual geometry (cylinders at joints and along links, a box tool) is for display only.
"""

DUAL_WHAT = """Dual arm of Section V.B: arms a and b (joints a_joint1..7, b_joint1..7), tool on link 7,
  end-effector frames a_ee, b_ee. Arm b's joint 1 is arm a's rotated by pi about z at y = -w_b (eq (1)).
  The tool's centre of mass (Table II) is given in the link-7 frame.
  The carried object is not in this file: it is daejnea.model.PAPER_PAYLOAD (Table II row obj, products
  read in Table II's header order xy, yz, xz; its 8.53 g m^2 is not the 21.3 g m^2 of a uniform 0.2 m
  cube: kept as printed)."""

TWO_LINK_WHAT = """Single arm of Section V.A: joints 1-2 of arm a (joint1, joint2), links 1-2 of Table I,
  no tool; the base frame is arm a's joint-1 frame at the origin."""


def build_dual_arm() -> tuple[yourdfpy.URDF, dict]:
    base_visual = yourdfpy.Visual(
        name="base_bar",
        origin=pose((0.0, (K.w_a - K.w_b) / 2, -0.06)),
        geometry=yourdfpy.Geometry(box=yourdfpy.Box(size=np.array([0.08, K.w_a + K.w_b + 0.08, 0.04]))),
        material=material("base"),
    )
    links, joints = [yourdfpy.Link(name="base", visuals=[base_visual])], []
    comments = {("robot", None): HEADER.format(what=DUAL_WHAT)}
    for prefix, xyz, rpy, colour, eq in (
        ("a", (0.0, K.w_a, 0.0), (0.0, 0.0, 0.0), "arm_a", "eq. (1), BT1a at q = 0: at y = +w_a"),
        ("b", (0.0, -K.w_b, 0.0), (0.0, 0.0, PI), "arm_b",
         "eq. (1), BT1b at q = 0: rotated by pi about z, at y = -w_b"),
    ):
        arm_links, arm_joints, arm_comments = build_arm(prefix, xyz, rpy, colour)
        links += arm_links
        joints += arm_joints
        comments.update(arm_comments)
        comments[("joint", f"{prefix}_joint1")] = f" {eq} "
    robot = yourdfpy.Robot(name="daejnea_dual_arm", links=links, joints=joints)
    return yourdfpy.URDF(robot=robot, build_scene_graph=False, load_meshes=False), comments


def build_two_link_arm() -> tuple[yourdfpy.URDF, dict]:
    base_visual = yourdfpy.Visual(
        name="base_plate",
        origin=pose((0.0, 0.0, -0.06)),
        geometry=yourdfpy.Geometry(box=yourdfpy.Box(size=np.array([0.12, 0.12, 0.04]))),
        material=material("base"),
    )
    links, joints, arm_comments = build_arm(
        "", (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), "arm_a", n=2, tool=False,
        joint_names=lambda i: f"joint{i}", link_names=lambda i: f"link{i}",
    )
    comments = {("robot", None): HEADER.format(what=TWO_LINK_WHAT), **arm_comments}
    comments[("joint", "joint1")] = " arm a's joint-1 frame placed at the origin (Section V.A) "
    links = [yourdfpy.Link(name="base", visuals=[base_visual])] + links
    robot = yourdfpy.Robot(name="daejnea_two_link_arm", links=links, joints=joints)
    return yourdfpy.URDF(robot=robot, build_scene_graph=False, load_meshes=False), comments


def to_xml(urdf: yourdfpy.URDF, comments: dict) -> bytes:
    """yourdfpy's XML tree of ``urdf`` with ``comments`` inserted before the named elements."""
    tree = urdf.write_xml()
    root = tree.getroot()
    for (tag, name), text in comments.items():
        assert "--" not in text, text  # not allowed inside an XML comment
        if tag == "robot":
            root.insert(0, etree.Comment(text))
            continue
        (element,) = root.findall(f"{tag}[@name='{name}']")
        element.addprevious(etree.Comment(text))
    return etree.tostring(tree, xml_declaration=True, encoding="utf-8", pretty_print=True)


TARGETS = {
    "dual_arm.urdf": build_dual_arm,
    "two_link_arm.urdf": build_two_link_arm,
}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--check", action="store_true", help="exit 1 if a committed URDF differs from what this script writes"
    )
    parser.add_argument(
        "--out-dir", type=Path, default=DATA, help="directory of the URDFs (default: src/daejnea/robots/data/)"
    )
    args = parser.parse_args(argv)
    stale = []
    for fname, build in TARGETS.items():
        path = args.out_dir / fname
        xml = to_xml(*build())
        if args.check:
            if not path.is_file() or path.read_bytes() != xml:
                stale.append(path)
        else:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(xml)
            print(f"wrote {path}")
    if stale:
        for path in stale:
            state = "is missing" if not path.is_file() else "differs from what the script generates"
            msg = f"build_dual_arm_urdf: {path} {state}; run python scripts/build_dual_arm_urdf.py"
            print(msg, file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
