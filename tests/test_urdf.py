"""The committed URDFs against the paper: eqs (1)-(5) written out as printed, Table II, yourdfpy."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yourdfpy

from daejnea.robots.paper import (
    PAPER_KINEMATICS,
    PAPER_Q0,
    PAPER_URDF,
    TABLE_II,
    TABLE_II_PRINTED,
    TWO_LINK_URDF,
)
from daejnea.robots.parameters import validate_inertia

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "scripts" / "build_dual_arm_urdf.py"
K = PAPER_KINEMATICS


# ---- eqs (1)-(5) exactly as printed ---------------------------------------------------------------


def T(R, p):
    M = np.eye(4)
    M[:3, :3] = R
    M[:3, 3] = p
    return M


def paper_chain(q, arm: str, h=K.h, he=K.he, w_a=K.w_a, w_b=K.w_b):
    """[B T_1, B T_2, ..., B T_7, B T_e] of arm ``arm`` at the joint angles ``q`` (7,)."""
    c, s = np.cos(q), np.sin(q)
    h1, h2, h3, h4, h5, h6 = h
    if arm == "a":  # eq. (1)
        BT1 = T([[c[0], -s[0], 0], [s[0], c[0], 0], [0, 0, 1]], [0, w_a, 0])
    else:
        BT1 = T([[-c[0], s[0], 0], [-s[0], -c[0], 0], [0, 0, 1]], [0, -w_b, 0])
    local = [
        T([[c[1], -s[1], 0], [0, 0, -1], [s[1], c[1], 0]], [0, 0, h1]),  # eq. (2), 1T2
        T([[c[2], -s[2], 0], [0, 0, 1], [-s[2], -c[2], 0]], [0, h2, 0]),  # eq. (2), 2T3
        T([[c[3], -s[3], 0], [0, 0, 1], [-s[3], -c[3], 0]], [0, 0, h3]),  # eq. (3), 3T4
        T([[c[4], -s[4], 0], [0, 0, -1], [s[4], c[4], 0]], [0, -h4, 0]),  # eq. (3), 4T5
        T([[c[5], -s[5], 0], [0, 0, -1], [s[5], c[5], 0]], [0, 0, h5]),  # eq. (4), 5T6
        T([[c[6], -s[6], 0], [0, 0, 1], [-s[6], -c[6], 0]], [0, h6, 0]),  # eq. (4), 6T7
        T(np.eye(3), [0, 0, he]),  # eq. (5), 7Te
    ]
    out = [BT1]
    for M in local:
        out.append(out[-1] @ M)
    return out


FRAMES = {k: [f"{k}_link{i}" for i in range(1, 8)] + [f"{k}_ee"] for k in "ab"}


@pytest.fixture(scope="module")
def paper_model():
    model = pin.buildModelFromUrdf(str(PAPER_URDF))
    return model, model.createData()


@pytest.fixture(scope="module")
def yourdf():
    return yourdfpy.URDF.load(str(PAPER_URDF), load_meshes=False, build_collision_scene_graph=False)


def random_qs(n=6, nq=14, seed=0):
    rng = np.random.default_rng(seed)
    return [rng.uniform(-np.pi, np.pi, nq) for _ in range(n)] + [np.array(PAPER_Q0), np.zeros(nq)]


def test_pinocchio_fk_equals_paper_equations(paper_model):
    model, data = paper_model
    for q in random_qs():
        pin.framesForwardKinematics(model, data, q)
        for k, qk in (("a", q[:7]), ("b", q[7:])):
            for name, M in zip(FRAMES[k], paper_chain(qk, k), strict=True):
                oMf = data.oMf[model.getFrameId(name)].homogeneous
                np.testing.assert_allclose(oMf, M, rtol=0, atol=1e-12, err_msg=name)


def test_yourdfpy_fk_equals_pinocchio(paper_model, yourdf):
    model, data = paper_model
    names = [model.names[j] for j in range(1, model.njoints)]
    for q in random_qs(seed=1):
        pin.framesForwardKinematics(model, data, q)
        yourdf.update_cfg(dict(zip(names, q, strict=True)))
        for name in FRAMES["a"] + FRAMES["b"] + ["a_tool", "b_tool"]:
            oMf = data.oMf[model.getFrameId(name)].homogeneous
            bTl = yourdf.get_transform(name, "base")
            np.testing.assert_allclose(bTl, oMf, rtol=0, atol=1e-12, err_msg=name)


def test_two_link_arm_fk_equals_paper_equations():
    model = pin.buildModelFromUrdf(str(TWO_LINK_URDF))
    data = model.createData()
    assert [model.names[j] for j in range(1, model.njoints)] == ["joint1", "joint2"]
    u = yourdfpy.URDF.load(str(TWO_LINK_URDF), load_meshes=False, build_collision_scene_graph=False)
    assert u.base_link == "base"
    rng = np.random.default_rng(2)
    for _ in range(5):
        q = rng.uniform(-np.pi, np.pi, 2)
        # Arm a's first two frames with its joint-1 frame moved to the origin (w_a = 0).
        chain = paper_chain(np.r_[q, np.zeros(5)], "a", w_a=0.0)
        pin.framesForwardKinematics(model, data, q)
        u.update_cfg({"joint1": q[0], "joint2": q[1]})
        for name, M in zip(["link1", "link2"], chain[:2], strict=True):
            np.testing.assert_allclose(data.oMf[model.getFrameId(name)].homogeneous, M, rtol=0, atol=1e-12)
            np.testing.assert_allclose(u.get_transform(name, "base"), M, rtol=0, atol=1e-12)
    for i in (1, 2):
        body = TABLE_II[f"link{i}"]
        inertia = model.inertias[i]
        assert inertia.mass == body.mass
        np.testing.assert_allclose(inertia.lever, body.com, rtol=0, atol=1e-15)
        np.testing.assert_allclose(inertia.inertia, body.inertia, rtol=0, atol=1e-15)


def test_end_effectors_face_each_other_at_q0():
    """docs/paper-notes.md: at q0 the end-effectors face each other about 0.156 m apart, 0.503 m above the base."""
    Ma, Mb = paper_chain(PAPER_Q0[:7], "a")[-1], paper_chain(PAPER_Q0[7:], "b")[-1]
    pa, pb = Ma[:3, 3], Mb[:3, 3]
    d = np.linalg.norm(pb - pa)
    assert abs(d - 0.156) < 1e-3
    assert abs(pa[2] - 0.503) < 1e-3 and abs(pb[2] - 0.503) < 1e-3
    za, zb = Ma[:3, 2], Mb[:3, 2]
    assert za @ zb == pytest.approx(-1.0, abs=1e-12)
    assert za @ (pb - pa) / d == pytest.approx(1.0, abs=1e-12)  # a's approach axis points at b


def test_every_link_inertia_is_physical(yourdf):
    n = 0
    for link in yourdf.robot.links:
        if link.inertial is None:
            continue
        n += 1
        I = link.inertial.inertia
        validate_inertia(link.inertial.mass, I, link.name)
        e = np.linalg.eigvalsh(I)  # and explicitly:
        assert np.all(e > 0), link.name
        assert e[2] <= e[0] + e[1], link.name
    assert n == 16  # 7 links and a tool per arm
    obj = TABLE_II["object"]
    validate_inertia(obj.mass, obj.inertia, "object")
    e = np.linalg.eigvalsh(obj.inertia)
    assert np.all(e > 0) and e[2] <= e[0] + e[1]


def test_masses_and_inertias_are_table_ii(yourdf):
    # Table II, links 1-7 and tool: 3.2 + 2.5 + 2.3 + 1.9 + 2.3 + 1.9 + 1.1 + 1.6 = 16.8 kg per arm.
    for k in "ab":
        total = sum(yourdf.link_map[f"{k}_link{i}"].inertial.mass for i in range(1, 8))
        total += yourdf.link_map[f"{k}_tool"].inertial.mass
        assert total == pytest.approx(16.8, abs=1e-12)
        for row in [f"link{i}" for i in range(1, 8)] + ["tool"]:
            name = f"{k}_{row}"
            m, sx, sy, sz, ixx, iyy, izz, _, _, p3 = TABLE_II_PRINTED[row]
            inertial = yourdf.link_map[name].inertial
            assert inertial.mass == m
            np.testing.assert_allclose(inertial.origin[:3, 3], [sx, sy, sz], rtol=0, atol=1e-15)
            np.testing.assert_allclose(inertial.origin[:3, :3], np.eye(3), rtol=0, atol=1e-15)
            want = 1e-3 * np.array([[ixx, 0, 0], [0, iyy, p3], [0, p3, izz]])  # third column read as Iyz
            np.testing.assert_allclose(inertial.inertia, want, rtol=1e-14, atol=0)
    # The tool hangs on a fixed joint at the link-7 frame; the end-effector frame is he above it.
    assert yourdf.joint_map["a_tool_joint"].type == "fixed"
    np.testing.assert_allclose(yourdf.joint_map["a_tool_joint"].origin, np.eye(4), atol=1e-15)
    # Object row: Table II's own header order (xy, yz, xz) = (3.2, -3.2, 3.2) g m^2.
    np.testing.assert_allclose(
        TABLE_II["object"].inertia,
        1e-3 * np.array([[8.53, 3.2, 3.2], [3.2, 8.53, -3.2], [3.2, -3.2, 8.53]]),
        rtol=1e-14,
    )


def test_joints_are_revolute_about_z_with_generous_limits(yourdf):
    for k in "ab":
        for i in range(1, 8):
            j = yourdf.joint_map[f"{k}_joint{i}"]
            assert j.type == "revolute"
            np.testing.assert_array_equal(j.axis, [0, 0, 1])
            assert j.limit.lower <= -2 * np.pi + 1e-12 and j.limit.upper >= 2 * np.pi - 1e-12
            assert j.limit.effort >= 1e3 and j.limit.velocity >= 10


def test_urdf_files_are_up_to_date():
    r = subprocess.run([sys.executable, str(SCRIPT), "--check"], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr


def test_check_reports_a_stale_file(tmp_path):
    (tmp_path / "dual_arm.urdf").write_text(PAPER_URDF.read_text().replace('value="3.2"', 'value="3.3"', 1))
    (tmp_path / "two_link_arm.urdf").write_bytes(TWO_LINK_URDF.read_bytes())
    r = subprocess.run([sys.executable, str(SCRIPT), "--check", "--out-dir", str(tmp_path)],
                       capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 1
    assert "dual_arm.urdf differs" in r.stderr and "two_link_arm" not in r.stderr
