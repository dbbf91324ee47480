"""Write ``two_pandas.urdf`` (next to this script): two Franka Emika Pandas of example-robot-data side by side.

The arms stand 0.6 m apart on a common base (``world``), both facing its x axis: ``left_panda_link0`` at
y = +0.3 m, ``right_panda_link0`` at y = -0.3 m. Every link and joint of ``panda.urdf`` is copied with the
prefix ``left_`` or ``right_`` (the meshes stay example-robot-data's ``package://`` URIs).

    python scripts/limits_robots/two_pandas.py
"""

from __future__ import annotations

import copy
from pathlib import Path

from lxml import etree

from daejnea.robots.urdf import cmeel_share

HERE = Path(__file__).resolve().parent
MOUNTS = {"left": 0.3, "right": -0.3}  # y of each arm's link0 in the common base [m]


def main() -> int:
    source = cmeel_share() / "example-robot-data" / "robots" / "panda_description" / "urdf" / "panda.urdf"
    panda = etree.parse(str(source), etree.XMLParser(remove_blank_text=True)).getroot()
    robot = etree.Element("robot", name="two_pandas")
    robot.append(etree.Comment(f" written by scripts/limits_robots/two_pandas.py from {source.name} "))
    etree.SubElement(robot, "link", name="world")
    for side, y in MOUNTS.items():
        joint = etree.SubElement(robot, "joint", name=f"{side}_mount", type="fixed")
        etree.SubElement(joint, "parent", link="world")
        etree.SubElement(joint, "child", link=f"{side}_panda_link0")
        etree.SubElement(joint, "origin", xyz=f"0 {y} 0", rpy="0 0 0")
        for element in panda:
            if not isinstance(element.tag, str) or element.tag not in ("link", "joint"):
                continue
            e = copy.deepcopy(element)
            e.set("name", f"{side}_{e.get('name')}")
            for ref in e.iter("parent", "child"):
                ref.set("link", f"{side}_{ref.get('link')}")
            for ref in e.iter("mimic"):
                ref.set("joint", f"{side}_{ref.get('joint')}")
            robot.append(e)
    out = HERE / "two_pandas.urdf"
    etree.ElementTree(robot).write(str(out), pretty_print=True, xml_declaration=True, encoding="utf-8")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
