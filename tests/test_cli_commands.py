"""The command line's working subcommands, run in-process through ``daejnea.cli.main``.

``plan``, ``simulate``, ``play`` and ``validate`` are checked against references computed
another way: Pinocchio (forward kinematics, RNEA, frame Jacobians) on a model built straight
from the package's ``dual_arm.urdf``, the closed form of the paper's object motion, the elastic-joint
relations (eqs 14, 27, 44, 45) on the file's own arrays, and metrics recomputed from the saved
runs. Short runs (0.2 s) keep the file fast; ``validate`` (about 5 s) runs once.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from browser import needs_chromium, screenshot
from clitools import one_error_line, run_cli

from daejnea.cli import main
from daejnea.robots.paper import PAPER_URDF

DURATION = "0.2"
DT = 1e-3
T_SAMPLES = 201  # 0.2 s at 1 ms, both ends included
NV = 14
GRAVITY = np.array([0.0, 0.0, -9.8])  # Section V.B
PLAN_KEYS = {"t", "joint_names", "q", "F", "tau", "tau_e", "theta", "object_pose", "object_V",
             "stiffness", "motor_inertia", "provenance"}
METRIC_KEYS = ("object_position_error_max_m", "object_position_error_rms_m",
               "object_velocity_error_max_m_s", "object_orientation_error_max_rad",
               "joint_error_max_rad", "motor_torque_peak_Nm", "internal_force_peak_N")
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


_run = run_cli
_one_error_line = one_error_line


def _load(path) -> dict:
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


@pytest.fixture(scope="module")
def urdf_model():
    """The paper's dual arm built by Pinocchio straight from the URDF (no armature), g of Section V.B."""
    model = pin.buildModelFromUrdf(str(PAPER_URDF))
    model.gravity = pin.Motion(np.concatenate((GRAVITY, np.zeros(3))))
    assert model.nq == model.nv == NV and not np.any(np.asarray(model.armature))
    return model


def _hands(model, data, q, frames=("a_ee", "b_ee")):
    """(oMa, oMb) as 4x4 arrays at ``q`` (Pinocchio FK)."""
    pin.framesForwardKinematics(model, data, q)
    return tuple(data.oMf[model.getFrameId(f)].homogeneous.copy() for f in frames)


# ---- daejnea plan -------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def plan_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("plan") / "plan.npz"
    rc, out, err = _run(["plan", "--duration", DURATION, "--out", path])
    assert rc == 0, err
    assert str(path) in out
    return path


@pytest.fixture(scope="module")
def plan(plan_file):
    return _load(plan_file)


def test_plan_file_keys_and_shapes(plan, paper_arm):
    assert set(plan) == PLAN_KEYS
    T = T_SAMPLES
    expected = {"t": (T,), "joint_names": (NV,), "q": (T, 5, NV), "F": (T, 3, 12), "tau": (T, NV),
                "tau_e": (T, 3, NV), "theta": (T, 3, NV), "object_pose": (T, 4, 4),
                "object_V": (T, 4, 6), "stiffness": (NV,), "motor_inertia": (NV,), "provenance": ()}
    assert {k: v.shape for k, v in plan.items()} == expected
    np.testing.assert_allclose(plan["t"], DT * np.arange(T), rtol=0, atol=1e-15)
    assert list(plan["joint_names"]) == [f"{arm}_joint{i}" for arm in "ab" for i in range(1, 8)]
    # the paper's elastic joints (Section V.B): K = 1000 N m/rad, B = 3 kg m^2
    np.testing.assert_array_equal(plan["stiffness"], np.full(NV, 1000.0))
    np.testing.assert_array_equal(plan["motor_inertia"], np.full(NV, 3.0))
    # provenance: the robot file's contents and the URDF's absolute path and hash
    record = json.loads(str(plan["provenance"]))
    robot = record["robot"]
    assert robot["robot_file_text"] == paper_arm.robot_file.read_text()
    assert robot["urdf"] == str(PAPER_URDF.resolve())
    assert robot["urdf_sha256"] == hashlib.sha256(PAPER_URDF.read_bytes()).hexdigest()
    assert record["task"]["duration"] == float(DURATION) and record["task"]["motion"]["type"] == "sinusoid"


def _check_elastic_relations(plan):
    """eqs (14), (27), (44), (45) on the file's own arrays (K, B diagonal)."""
    q, tau_e, theta = plan["q"], plan["tau_e"], plan["theta"]
    K, B = plan["stiffness"], plan["motor_inertia"]
    for k in range(3):  # theta^(k) = q^(k) + tau_e^(k) / K
        np.testing.assert_allclose(theta[:, k], q[:, k] + tau_e[:, k] / K, rtol=0, atol=1e-12)
    # tau = B theta'' + tau_e, theta'' = q'' + tau_e'' / K
    np.testing.assert_allclose(plan["tau"], B * (tau_e[:, 2] / K + q[:, 2]) + tau_e[:, 0], rtol=0, atol=1e-9)


def test_plan_elastic_relations(plan):
    _check_elastic_relations(plan)
    assert np.abs(plan["tau_e"][:, 2]).max() > 1.0  # the motor-side term is not trivially zero


def test_plan_object_starts_at_the_hands_midpoint(plan, urdf_model, paper_arm):
    data = urdf_model.createData()
    oMa, oMb = _hands(urdf_model, data, np.asarray(paper_arm.q0))
    np.testing.assert_allclose(plan["q"][0, 0], paper_arm.q0, rtol=0, atol=1e-12)
    expected = np.eye(4)  # midpoint of the hand origins, base orientation
    expected[:3, 3] = 0.5 * (oMa[:3, 3] + oMb[:3, 3])
    np.testing.assert_allclose(plan["object_pose"][0], expected, rtol=0, atol=1e-12)


def test_plan_follows_the_paper_motion_and_closes_the_chain(plan, urdf_model):
    """Object pose/twist against the closed form z' = -0.3 sin(2 pi t); hands from FK of q at every sample."""
    t = plan["t"]
    w = 2 * np.pi
    p0 = plan["object_pose"][0, :3, 3]
    z = 0.3 / w * (np.cos(w * t) - 1.0)
    np.testing.assert_allclose(plan["object_pose"][:, :3, 3], p0 + z[:, None] * [0, 0, 1], rtol=0, atol=1e-12)
    np.testing.assert_allclose(plan["object_pose"][:, :3, :3], np.broadcast_to(np.eye(3), (t.size, 3, 3)),
                               rtol=0, atol=1e-12)
    Vz = np.stack([-0.3 * np.sin(w * t), -0.3 * w * np.cos(w * t), 0.3 * w**2 * np.sin(w * t),
                   0.3 * w**3 * np.cos(w * t)], axis=1)  # v, a, jerk, snap along z
    expected_V = np.zeros((t.size, 4, 6))
    expected_V[:, :, 2] = Vz
    np.testing.assert_allclose(plan["object_V"], expected_V, rtol=0, atol=1e-9)
    data = urdf_model.createData()
    oMa0, oMb0 = _hands(urdf_model, data, plan["q"][0, 0])
    for i in range(t.size):
        oMa, oMb = _hands(urdf_model, data, plan["q"][i, 0])
        np.testing.assert_allclose(0.5 * (oMa[:3, 3] + oMb[:3, 3]), plan["object_pose"][i, :3, 3],
                                   rtol=0, atol=1e-9)
        np.testing.assert_allclose(oMa[:3, :3], oMa0[:3, :3], rtol=0, atol=1e-9)  # orientation fixed
        np.testing.assert_allclose(oMb[:3, :3], oMb0[:3, :3], rtol=0, atol=1e-9)


def test_plan_forces_carry_the_object(plan, urdf_model, paper_arm):
    """Newton-Euler of the object (no rotation): sum of hand forces = m (p_c^(k+2) - g); moments balance."""
    m = paper_arm.payload.mass
    F = plan["F"]
    net = F[:, :, 0:3] + F[:, :, 6:9]
    expected = m * plan["object_V"][:, 1:4, :3]
    expected[:, 0] -= m * GRAVITY
    np.testing.assert_allclose(net, expected, rtol=0, atol=1e-9)
    data = urdf_model.createData()
    for i in range(0, T_SAMPLES, 10):
        oMa, oMb = _hands(urdf_model, data, plan["q"][i, 0])
        pc = plan["object_pose"][i, :3, 3]
        moment = (F[i, 0, 3:6] + F[i, 0, 9:12] + np.cross(oMa[:3, 3] - pc, F[i, 0, 0:3])
                  + np.cross(oMb[:3, 3] - pc, F[i, 0, 6:9]))
        np.testing.assert_allclose(moment, 0.0, rtol=0, atol=1e-9)


def test_plan_elastic_torque_is_pinocchio_rnea_with_the_hand_wrenches(plan, urdf_model):
    """tau_e = RNEA(q, q', q'') - sum_k J_k^T f_ext,k with f_ext,k = -F_k, the wrench the object applies on
    hand k (link side, no armature; J LOCAL_WORLD_ALIGNED, wrench at the hand origin in base axes)."""
    data = urdf_model.createData()
    frames = [urdf_model.getFrameId(f) for f in ("a_ee", "b_ee")]
    for i in range(0, T_SAMPLES, 20):
        q, dq, ddq = plan["q"][i, :3]
        tau = pin.rnea(urdf_model, data, q, dq, ddq).copy()
        pin.computeJointJacobians(urdf_model, data, q)
        pin.updateFramePlacements(urdf_model, data)
        for k, fid in enumerate(frames):
            J = pin.getFrameJacobian(urdf_model, data, fid, pin.LOCAL_WORLD_ALIGNED)
            tau -= J.T @ -plan["F"][i, 0, 6 * k:6 * k + 6]
        np.testing.assert_allclose(plan["tau_e"][i, 0], tau, rtol=0, atol=1e-9)


def test_plan_squeeze_adds_an_internal_force(plan, urdf_model, tmp_path):
    path = tmp_path / "squeeze.npz"
    rc, _, err = _run(["plan", "--duration", DURATION, "--squeeze", "10", "--out", path])
    assert rc == 0, err
    sq = _load(path)
    np.testing.assert_allclose(sq["q"], plan["q"], rtol=0, atol=1e-12)  # same motion
    data = urdf_model.createData()
    for i in range(0, T_SAMPLES, 10):
        oMa, oMb = _hands(urdf_model, data, plan["q"][i, 0])
        u = (oMb[:3, 3] - oMa[:3, 3]) / np.linalg.norm(oMb[:3, 3] - oMa[:3, 3])  # hand a -> hand b
        expected = np.concatenate((10.0 * u, np.zeros(3), -10.0 * u, np.zeros(3)))  # eq. (49)
        np.testing.assert_allclose(sq["F"][i, 0] - plan["F"][i, 0], expected, rtol=0, atol=1e-9)
    # u is fixed in the (non-rotating) object: the derivatives of F do not change
    np.testing.assert_allclose(sq["F"][:, 1:], plan["F"][:, 1:], rtol=0, atol=1e-9)
    assert np.abs(sq["tau"] - plan["tau"]).max() > 0.1  # the squeeze reaches the motors
    _check_elastic_relations(sq)


def test_plan_baxter(tmp_path, baxter_arm):
    path = tmp_path / "baxter.npz"
    rc, out, err = _run(["plan", "--robot", "baxter", "--duration", DURATION, "--out", path])
    assert rc == 0, err
    assert "robot baxter" in out
    z = _load(path)
    assert set(z) == PLAN_KEYS
    nv = baxter_arm.nv
    assert z["q"].shape == (T_SAMPLES, 5, nv) and z["tau"].shape == (T_SAMPLES, nv)
    assert "left_s0" in z["joint_names"] and "right_w2" in z["joint_names"]
    _check_elastic_relations(z)
    model = baxter_arm.model
    data = model.createData()
    for i in (0, T_SAMPLES - 1):
        oMa, oMb = _hands(model, data, z["q"][i, 0], baxter_arm.ee_frames)
        np.testing.assert_allclose(0.5 * (oMa[:3, 3] + oMb[:3, 3]), z["object_pose"][i, :3, 3],
                                   rtol=0, atol=1e-9)


def test_plan_bad_input(capsys, tmp_path):
    out = tmp_path / "x.npz"
    assert main(["plan", "--duration", DURATION]) == 2  # --out is required (argparse)
    assert "the following arguments are required: --out" in capsys.readouterr().err
    assert main(["plan", "--duration", "-1", "--out", str(out)]) == 2
    assert "argument --duration: must be a positive number, got -1" in capsys.readouterr().err
    assert main(["plan", "--duration", "0.2", "--dt", "0.5", "--out", str(out)]) == 2
    assert _one_error_line(capsys.readouterr().err) == "daejnea: error: dt = 0.5 s exceeds the duration 0.2 s"
    assert main(["plan", "--duration", "0.2", "--squeeze", "nan", "--out", str(out)]) == 2
    assert "squeeze: must be a finite number" in _one_error_line(capsys.readouterr().err)
    assert not out.exists()


# ---- daejnea simulate ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def sim_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("simulate") / "out"
    rc, stdout, err = _run(["simulate", "--duration", DURATION, "--out", out])
    assert rc == 0, err
    assert "joint error max" in stdout
    return out


@pytest.fixture(scope="module")
def sim_results(sim_dir):
    return json.loads((sim_dir / "results.json").read_text())


def _check_png(path: Path):
    data = path.read_bytes()
    assert data[:8] == PNG_SIGNATURE and data[12:16] == b"IHDR", path
    width, height = int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")
    assert width > 100 and height > 100


def _check_self_contained_html(path: Path):
    text = path.read_text(encoding="utf-8")
    assert "<html" in text.lower()
    tags = re.findall(r"<script\b[^>]*>", text, flags=re.I)
    assert tags and not [tag for tag in tags if re.search(r"\bsrc\s*=", tag, flags=re.I)]
    links = re.findall(r"<link\b[^>]*>", text, flags=re.I)
    assert not [tag for tag in links if re.search(r"href\s*=\s*[\"']?(https?:)?//", tag, flags=re.I)]


def test_simulate_writes_its_files(sim_dir, sim_results):
    names = {p.name for p in sim_dir.iterdir()}
    assert {"results.json", "replay.html", "runs.npz"} <= names
    pngs = sorted(sim_dir.glob("*.png"))
    assert [p.name for p in pngs] == ["simulate_object_z.png", "simulate_pose_error.png", "simulate_position_error.png",
                                      "simulate_velocity_error.png"]
    for p in pngs:
        _check_png(p)
    _check_self_contained_html(sim_dir / "replay.html")
    r = sim_results
    assert r["scenario"]["robot"]["name"] == "paper" and r["duration"] == 0.2 and r["dt"] == DT
    assert r["scenario"]["robot"]["urdf_sha256"] == hashlib.sha256(PAPER_URDF.read_bytes()).hexdigest()
    assert set(r["controllers"]) == {"fl", "ct", "robust"}  # the default controllers
    for name in ("fl", "ct", "robust"):
        metrics = r["controllers"][name]
        assert set(METRIC_KEYS) <= set(metrics)
        assert all(np.isfinite(metrics[k]) and metrics[k] >= 0 for k in METRIC_KEYS)
        assert metrics["diverged_at_s"] is None


@needs_chromium
def test_simulate_replay_shows_the_dual_arm_in_headless_chromium(sim_dir, tmp_path):
    """The replay of `daejnea simulate` renders the robots, the object and the base in a browser."""
    shot = screenshot(sim_dir / "replay.html", tmp_path / "replay.png", tmp_path / "profile")
    # warm pixels (red above blue): arm a (orange), the object and the base; meshcat's background
    # (a blue gradient), its grid (grey) and arm b (blue) have none
    warm = (shot[..., 0] > 100) & (shot[..., 0] > shot[..., 2] + 50)
    rows, cols = np.nonzero(warm)
    print(f"warm pixels {warm.mean():.4f}")
    assert warm.mean() > 0.01, warm.mean()
    # framed: the scene is within the image, not cut at its border
    assert rows.min() > 5 and rows.max() < 595 and cols.min() > 5 and cols.max() < 795


def test_simulate_replay_holds_both_runs_and_the_desired_object(sim_dir):
    """The replay's scene commands: a robot per controller (every visual of the URDF), the two
    carried objects, the desired object, and an animation that moves them."""
    import base64

    import umsgpack

    html = (sim_dir / "replay.html").read_text(encoding="utf-8")
    blobs = re.findall(r'^"([A-Za-z0-9+/=]+)",?$', html, re.MULTILINE)
    cmds = [umsgpack.unpackb(base64.b64decode(b)) for b in blobs]
    paths = {c.get("path") for c in cmds}
    visuals = pin.buildGeomFromUrdf(pin.buildModelFromUrdf(str(PAPER_URDF)), str(PAPER_URDF),
                                    pin.GeometryType.VISUAL)
    for run in ("fl", "ct", "robust"):
        assert f"/meshcat/runs/{run}/object/box" in paths
        robot = {p for p in paths if p and p.startswith(f"/meshcat/runs/{run}/robot/")}
        assert len({p.split("/")[5] for p in robot}) == visuals.ngeoms, run  # one node per visual
    assert "/meshcat/desired_object/box" in paths
    assert any(c.get("type") == "set_animation" for c in cmds)


def _rotation_angle(R):
    return np.arccos(np.clip((np.trace(R, axis1=-2, axis2=-1) - 1.0) / 2.0, -1.0, 1.0))


_FK_MODEL = pin.buildModelFromUrdf(str(PAPER_URDF))
_FK_DATA = _FK_MODEL.createData()


def _hand_positions(q) -> np.ndarray:
    """Origins of a_ee and b_ee (2, 3) [m] at q, by Pinocchio from the URDF."""
    pin.framesForwardKinematics(_FK_MODEL, _FK_DATA, q)
    return np.array([_FK_DATA.oMf[_FK_MODEL.getFrameId(f)].translation for f in ("a_ee", "b_ee")])


def test_simulate_metrics_recomputed_from_runs(sim_dir, sim_results, plan):
    runs = _load(sim_dir / "runs.npz")
    assert list(runs["controllers"]) == ["fl", "ct", "robust"]
    assert json.loads(str(runs["provenance"]))["robot"]["name"] == "paper"
    np.testing.assert_allclose(runs["t"], plan["t"], rtol=0, atol=1e-15)
    # the desired motion is the one `daejnea plan` writes for the same duration
    np.testing.assert_allclose(runs["desired_q"], plan["q"][:, 0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(runs["desired_object_pose"], plan["object_pose"], rtol=0, atol=1e-12)
    for name in ("fl", "ct", "robust"):
        m = sim_results["controllers"][name]
        q, pose, tau = runs[f"{name}_q"], runs[f"{name}_object_pose"], runs[f"{name}_tau"]
        assert q.shape == (T_SAMPLES, NV) and pose.shape == (T_SAMPLES, 4, 4) and tau.shape == (T_SAMPLES, NV)
        assert m["joint_error_max_rad"] == pytest.approx(np.abs(q - plan["q"][:, 0]).max(), rel=1e-12)
        ep = np.linalg.norm(pose[:, :3, 3] - plan["object_pose"][:, :3, 3], axis=1)
        assert m["object_position_error_max_m"] == pytest.approx(ep.max(), rel=1e-12)
        assert m["object_position_error_rms_m"] == pytest.approx(np.sqrt(np.mean(ep**2)), rel=1e-12)
        assert m["motor_torque_peak_Nm"] == pytest.approx(np.abs(tau).max(), rel=1e-12)
        V, F = runs[f"{name}_object_V"], runs[f"{name}_F"]
        assert V.shape == (T_SAMPLES, 6) and F.shape == (T_SAMPLES, 12)
        ev = np.linalg.norm(V[:, :3] - runs["desired_object_V"][:, :3], axis=1)
        assert m["object_velocity_error_max_m_s"] == pytest.approx(ev.max(), rel=1e-12)
        # the object's velocity is the derivative of its pose (central differences, O(dt^2))
        dp = (pose[2:, :3, 3] - pose[:-2, :3, 3]) / (2 * DT)
        np.testing.assert_allclose(dp, V[1:-1, :3], rtol=0, atol=1e-3 * np.abs(V[:, :3]).max() + 1e-9)
        # squeeze: the hand forces along the line from hand a to hand b (hands by forward kinematics)
        d = np.array([_hand_positions(qk) for qk in q])
        u = (d[:, 1] - d[:, 0]) / np.linalg.norm(d[:, 1] - d[:, 0], axis=1)[:, None]
        fa, fb = F[:, :3], F[:, 6:9]
        squeeze = 0.5 * (np.einsum("ti,ti->t", fa, u) - np.einsum("ti,ti->t", fb, u))
        assert m["internal_force_peak_N"] == pytest.approx(np.abs(squeeze).max(), rel=1e-9, abs=1e-9)
        R_err = np.einsum("tji,tjk->tik", plan["object_pose"][:, :3, :3], pose[:, :3, :3])
        assert m["object_orientation_error_max_rad"] == pytest.approx(_rotation_angle(R_err).max(),
                                                                      rel=1e-6, abs=1e-9)
        # the run starts at rest at q0
        np.testing.assert_allclose(q[0], plan["q"][0, 0], rtol=0, atol=1e-12)


def test_simulate_json_html_paths_and_one_controller(tmp_path, sim_results):
    out, jpath, hpath = tmp_path / "out", tmp_path / "elsewhere.json", tmp_path / "page.html"
    rc, stdout, err = _run(["simulate", "--duration", DURATION, "--controller", "fl", "--out", out,
                            "--json", jpath, "--html", hpath])
    assert rc == 0, err
    assert not (out / "results.json").exists() and not (out / "replay.html").exists()
    r = json.loads(jpath.read_text())
    assert set(r["controllers"]) == {"fl"}
    _check_self_contained_html(hpath)
    runs = _load(out / "runs.npz")
    assert list(runs["controllers"]) == ["fl"]
    assert not [k for k in runs if k.startswith("ct_")]
    # fl alone gives the same (deterministic) run as fl next to ct
    for k in METRIC_KEYS:
        assert r["controllers"]["fl"][k] == pytest.approx(sim_results["controllers"]["fl"][k], rel=1e-12), k
    (header,) = [line for line in stdout.splitlines() if line.startswith("metric")]
    assert header.split() == ["metric", "fl", "unit"]


def test_simulate_model_error(tmp_path, sim_results):
    out = tmp_path / "out"
    rc, _, err = _run(["simulate", "--duration", DURATION, "--model-error", "0.05", "--out", out])
    assert rc == 0, err
    r = json.loads((out / "results.json").read_text())
    assert r["scenario"]["control"]["model_error"] == 0.05
    for name in ("fl", "ct"):
        m, exact = r["controllers"][name], sim_results["controllers"][name]
        assert m["diverged_at_s"] is None
        assert all(np.isfinite(m[k]) for k in METRIC_KEYS)
        # the controllers really use the perturbed model
        e, e0 = m["joint_error_max_rad"], exact["joint_error_max_rad"]
        assert abs(e - e0) > 1e-6 * e0


# ---- daejnea play -------------------------------------------------------------------------------


def _child_pids() -> set[int]:
    """PIDs of this process's children, from /proc (Linux)."""
    me, kids = os.getpid(), set()
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == me:  # field 4: ppid (after "(comm)")
                kids.add(int(entry.name))
    return kids


def test_play_streams_the_runs_and_stops_the_server(sim_dir, monkeypatch, capsys):
    from daejnea import viz

    calls = []
    real_play_live = viz.play_live

    def spy(*args, **kwargs):
        vis = real_play_live(*args, **kwargs)
        calls.append((args, kwargs, vis))
        return vis

    monkeypatch.setattr(viz, "play_live", spy)
    before = _child_pids() if sys.platform.startswith("linux") else None
    assert main(["play", str(sim_dir / "runs.npz"), "--no-realtime", "--no-wait"]) == 0
    assert "http://127.0.0.1:" in capsys.readouterr().out
    (args, kwargs, vis) = calls[0]
    assert len(calls) == 1
    # the runs handed to the viewer are the file's
    runs = _load(sim_dir / "runs.npz")
    model, played = args[0], args[2]
    assert model.nv == NV and [r.name for r in played] == ["fl", "ct", "robust"]
    for r in played:
        np.testing.assert_array_equal(r.q, runs[f"{r.name}_q"])
        np.testing.assert_array_equal(r.object_pose, runs[f"{r.name}_object_pose"])
    np.testing.assert_array_equal(kwargs["desired_object_pose"], runs["desired_object_pose"])
    assert kwargs["realtime"] is False and kwargs["open_browser"] is False
    # close_visualizer was effective: the zmq server subprocess is gone (reaped) and the socket closed
    proc = vis.window.server_proc
    assert proc.poll() is not None
    with pytest.raises(ProcessLookupError):
        os.kill(proc.pid, 0)
    assert vis.window.zmq_socket.closed
    if before is not None:
        assert _child_pids() <= before


def test_play_bad_input(capsys, tmp_path, plan_file):
    missing = tmp_path / "missing.npz"
    assert main(["play", str(missing)]) == 2
    assert _one_error_line(capsys.readouterr().err) == (
        f"daejnea: error: run file {str(missing)!r} not found (write one with `daejnea simulate`)")
    assert main(["play", str(plan_file)]) == 2  # a plan is not a run file
    assert "lacks arrays" in _one_error_line(capsys.readouterr().err)
    assert main(["play"]) == 2  # argparse: the file is required
    assert "the following arguments are required: file" in capsys.readouterr().err


# Bugs found while writing these tests: OS and file-format errors escape as tracebacks instead of the
# one-line `daejnea: error:` contract. Remove the marker when fixed.
def _bad_output_dir(tmp_path, sim_dir):  # missing folders are created; a file in the way is an error
    (tmp_path / "a_file").write_text("")
    return ["plan", "--duration", DURATION, "--out", tmp_path / "a_file" / "dir" / "x.npz"]


def _bad_json_dir(tmp_path, sim_dir):
    (tmp_path / "a_file").write_text("")
    return ["simulate", "--duration", "0.01", "--controller", "ct", "--out", tmp_path / "o",
            "--json", tmp_path / "a_file" / "r.json"]


def _not_an_npz(tmp_path, sim_dir):
    (tmp_path / "bad.npz").write_text("not an npz")
    return ["play", tmp_path / "bad.npz"]


def _run_file_without_a_controller_array(tmp_path, sim_dir):
    runs = _load(sim_dir / "runs.npz")
    del runs["ct_q"]
    np.savez(tmp_path / "partial.npz", **runs)
    return ["play", tmp_path / "partial.npz", "--no-realtime"]


@pytest.mark.parametrize("make_argv", [_bad_output_dir, _bad_json_dir, _not_an_npz,
                                       _run_file_without_a_controller_array])
def test_file_errors_are_one_line(make_argv, tmp_path, sim_dir):
    argv = make_argv(tmp_path, sim_dir)
    rc, _, err = _run(argv)
    assert rc == 2
    _one_error_line(err)
    if make_argv in (_bad_output_dir, _bad_json_dir):
        assert "a_file" in err, err  # names the path


# ---- daejnea validate ---------------------------------------------------------------------------


def test_validate_writes_json_and_npz(tmp_path):
    jpath, out = tmp_path / "v" / "errors.json", tmp_path / "val"
    rc, stdout, err = _run(["validate", "--json", jpath, "--out", out])
    assert rc == 0, err
    assert "V.A q [rad]" in stdout
    summary = json.loads(jpath.read_text())
    e = summary["section_va"]["errors"]
    for k in ("q", "dq", "theta"):  # the paper's criterion (figs 6-7)
        assert 0 <= e[k] < 1e-3, (k, e[k])
    z = _load(out / "validate.npz")
    keys = ("daejnea_q", "daejnea_dq", "daejnea_theta", "mujoco_q", "mujoco_dq", "mujoco_theta")
    assert set(z) == {"t", *keys}
    T = z["t"].size
    assert T == 2001  # 2 s at 1 ms
    np.testing.assert_allclose(z["t"], DT * np.arange(T), rtol=0, atol=1e-12)
    assert all(z[k].shape == (T, 2) for k in keys)
    assert e["q"] == float(np.abs(z["daejnea_q"] - z["mujoco_q"]).max())
    assert e["dq"] == float(np.abs(z["daejnea_dq"] - z["mujoco_dq"]).max())
    assert e["theta"] == float(np.abs(z["daejnea_theta"] - z["mujoco_theta"]).max())
    assert np.abs(z["daejnea_q"]).max() > 0.5  # the arm really swings (about 1 rad)
    for name in ("va_positions.png", "va_errors.png", "closed_chain_positions.png",
                 "closed_chain_errors.png"):
        _check_png(out / name)


# ---- daejnea bench ------------------------------------------------------------------------------


def test_bench_prints_every_row_with_its_ratio(monkeypatch):
    """The plumbing of `daejnea bench --quick` (short batches here: no timing is asserted): every row, its
    min <= median <= max, the ratio to the pin.rnea of its group, and the machine it ran on."""
    from daejnea import bench

    monkeypatch.setattr(bench, "MIN_TIME", 1e-3)
    report = bench.run_bench(quick=True)
    calls = {(g, c) for g, c, _, _ in report.rows}
    for model in ("one arm (7 dof)", "dual arm (14 dof)"):
        for call in ("pin.rnea", "rnea_derivatives K=0", "rnea_derivatives K=2", "ejnea", "ejnea + ee wrench",
                     "frame_motion K=3", "batch K=2, per sample"):
            assert (model, call) in calls, (model, call, calls)
    assert {("dual arm system", "DA-EJNEA plan step"), ("dual arm system", "FL control step")} <= calls
    # the rows of the speed targets: the documented call beside its packed form, Pinocchio's derivative
    # route, the plant step, and on the PR2 example a plant step, a sensed run's step and a sweep's rate
    for model in ("one arm (7 dof)", "dual arm (14 dof)"):
        for call in ("ejnea, kernel_model", "rnea_derivatives K=1", "Pinocchio's route K=1"):
            assert (model, call) in calls, (model, call)
        factor = report.factors[f"{model}: rnea_derivatives K=1, x faster than Pinocchio's route"]
        assert factor == (report.time(model, "Pinocchio's route K=1").median
                          / report.time(model, "rnea_derivatives K=1").median)
    assert ("dual arm system", "plant step") in calls
    assert {("PR2 example", c) for c in ("pin.rnea", "plant step", "sensed robust run, per step")} <= calls
    assert report.factors["PR2 sweep: runs per second per core"] > 0
    for group, call, t, ref in report.rows:
        assert 0 < t.min <= t.median <= t.max, (group, call, t)
        pin_row = next(r for g, c, r, _ in report.rows if (g, c) == (group, "pin.rnea"))
        assert ref is pin_row  # the ratio's reference is its group's own pin.rnea, timed in this run
        assert report.ratio(group, call) == t.median / ref.median
    assert set(report.machine) == {"cpu", "python", "pinocchio", "numpy", "kernels"}
    assert "DA-EJNEA plan of 2 s at 1 kHz (2001 samples), median" in report.once
    monkeypatch.setattr(bench, "run_bench", lambda quick: report)
    rc, stdout, err = _run(["bench", "--quick"])
    assert rc == 0, err
    lines = stdout.splitlines()
    assert lines[0].startswith("cpu ") and "x pin.rnea" in lines[len(report.machine)]
    for group, call, t, ref in report.rows:
        line = next(ln for ln in lines if ln.startswith(f"{group:<20} {call:<28}"))
        assert float(line.split()[-2]) == pytest.approx(t.median / ref.median, abs=0.051), line
