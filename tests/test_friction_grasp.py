"""The grasp held by friction: the robot file's [grasp] contact, the cone-constrained load distribution
(against a brute-force check of the cones: non-negative combinations of the cones' generators), the least
squeeze of a two-finger pinch in closed form, the exact derivatives F', F'' (against central differences
of the QP's solutions along a motion), and the one-line refusal of a task that cannot be held."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from scipy.optimize import nnls

from daejnea.core.errors import GraspNotHeld, ParameterError, RobotFileError
from daejnea.core.geometry import pose_from_xyz_rpy, rotation_derivatives
from daejnea.dynamics.friction_grasp import FrictionLoadDistribution, cone_faces, cone_generators, contact_frames
from daejnea.dynamics.object import grasp_matrix_derivatives
from daejnea.robots import GraspContact, HandContact, load_robot, load_robot_file
from daejnea.robots.builtin import builtin_robot_file

MODELS = {"point": HandContact(), "soft-finger": HandContact("soft-finger", torsion=0.012),
          "patch": HandContact("patch", pad=(0.04, 0.06))}


def _in_cone(gen: np.ndarray, w: np.ndarray) -> float:
    """The residual of ``w`` as a non-negative combination of the generators (0: inside the cone)."""
    return float(nnls(gen, w)[1])


@pytest.mark.parametrize("model", list(MODELS))
def test_cone_faces_are_the_generators_cone(model):
    """Faces (A w <= 0, E w = 0) and generators (non-negative combinations) describe the same cone: for
    random wrenches, each away from the boundary, both agree on inside or outside."""
    hand, mu = MODELS[model], 0.7
    A, E = cone_faces(hand, mu)
    gen = cone_generators(hand, mu)
    rng = np.random.default_rng(3)
    assert E.size == 0 or np.abs(E @ gen).max() < 1e-12  # the cone's span: E w = 0
    seen = {True: 0, False: 0}
    for _ in range(1500):  # combinations of the generators, some with negative weights: in and out
        w = gen @ rng.uniform(-0.5, 1.0, gen.shape[1])
        gap = float(np.max(A @ w))
        if abs(gap) < 1e-3 * np.linalg.norm(w):
            continue  # too close to the boundary to classify with rounding
        inside = gap < 0
        assert (_in_cone(gen, w) < 1e-9 * np.linalg.norm(w)) == inside, (model, w)
        seen[inside] += 1
    assert min(seen.values()) > 100  # both sides were tried


def _scene(hands, friction=0.6, *, margin=0.5, max_squeeze=math.inf, spin=0.0, seed=0, squeeze=0.0):
    """Two hands 0.2 m apart along object y, each with its frame rotated by ``spin`` about the normal;
    returns the distribution and a function of (R_c, omega, omega', w) -> the sample's inputs."""
    a_M_obj = np.linalg.inv(pose_from_xyz_rpy([0.0, -0.1, 0.0], [-np.pi / 2, spin, 0.0]))
    b_M_obj = np.linalg.inv(pose_from_xyz_rpy([0.0, 0.1, 0.0], [np.pi / 2, -spin, 0.0]))
    contact = GraspContact("friction", friction, margin, max_squeeze, hands)
    frames = contact_frames(a_M_obj, b_M_obj)
    dist = FrictionLoadDistribution(contact, frames, squeeze=squeeze)
    r_obj = np.array([-np.linalg.inv(M)[:3, 3] for M in (a_M_obj, b_M_obj)])  # hand -> object origin

    def inputs(R, omegas):
        Rs = rotation_derivatives(R, omegas)
        r = np.einsum("nij,kj->kni", Rs, r_obj)
        return Rs, r, grasp_matrix_derivatives(r)

    return dist, frames, inputs


def test_contact_frames_point_into_the_object():
    _, frames, _ = _scene((HandContact(), HandContact()))
    assert np.allclose(frames[0][:, 2], [0, 1, 0]) and np.allclose(frames[1][:, 2], [0, -1, 0])
    for Phi in frames:
        assert np.allclose(Phi.T @ Phi, np.eye(3), atol=1e-14) and np.linalg.det(Phi) == pytest.approx(1.0)


@pytest.mark.parametrize("pair", [("point", "point"), ("soft-finger", "patch"), ("patch", "patch")])
def test_load_distribution_inside_the_cones_and_least(pair):
    """Brute force: G F = w; every hand's wrench minus the margin's normal force is a non-negative
    combination of its cone's generators; no feasible internal wrench (random, checked by the
    generators) has a smaller norm."""
    hands = tuple(MODELS[m] for m in pair)
    mu, margin = 0.6, 0.5
    dist, frames, inputs = _scene(hands, mu, margin=margin, spin=0.3)
    rng = np.random.default_rng(7)
    R = pose_from_xyz_rpy([0, 0, 0], [0.2, -0.1, 0.4])[:3, :3]
    omegas = np.zeros((2, 3))
    Rs, r, G = inputs(R, omegas)
    w = np.zeros((3, 6))
    w[0, :3] = [1.0, -2.0, 3.2 * 9.81]  # carrying 3.2 kg, pushed sideways
    if pair != ("point", "point"):  # a moment (point contacts carry only one about the hands' axis: none)
        w[0, 3:] = [0.05, -0.08, 0.03]
    F = dist.forces(Rs, r, w, G).F[0]
    assert np.abs(G[0] @ F - w[0]).max() < 1e-9
    gens = []
    for k in (0, 1):
        L = np.zeros((6, 6))
        L[:3, :3] = L[3:, 3:] = R @ frames[k]
        local = L.T @ F[6 * k:6 * k + 6]
        gen = cone_generators(hands[k], mu)
        gens.append((L, gen))
        assert _in_cone(gen, local - margin * np.eye(6)[2]) < 1e-7, k
    E = np.zeros((0, 12))  # the components the contact models cannot carry, base axes
    for k, (L, _) in enumerate(gens):
        Ek = np.zeros((cone_faces(hands[k], mu)[1].shape[0], 12))
        Ek[:, 6 * k:6 * k + 6] = cone_faces(hands[k], mu)[1] @ L.T
        E = np.vstack((E, Ek))
    C = np.vstack((G[0], E))
    sv, Vt = np.linalg.svd(C)[1:]
    N = Vt[int(np.sum(sv > 1e-10 * sv[0])):].T  # the internal wrenches the contacts can carry
    u = (r[0, 0] - r[1, 0]) / np.linalg.norm(r[0, 0] - r[1, 0])
    squeeze = np.r_[u, 0, 0, 0, -u, 0, 0, 0]  # an internal wrench every contact model carries
    tried = 0
    for _ in range(3000):  # near F, with more or less squeeze
        Fz = F + rng.uniform(-0.2, 2.0) * squeeze + N @ rng.normal(size=N.shape[1]) * 10 ** rng.uniform(-3, 0)
        ok = all(_in_cone(gen, L.T @ Fz[6 * k:6 * k + 6] - margin * np.eye(6)[2]) < 1e-9
                 for k, (L, gen) in enumerate(gens))
        if ok:
            tried += 1
            assert Fz @ Fz >= F @ F - 1e-9
    assert tried > 20


@pytest.mark.parametrize("model", list(MODELS))
@pytest.mark.parametrize("spin, factor", [(np.pi / 4, 1.0), (0.0, math.sqrt(2.0))])
def test_two_finger_pinch_least_squeeze_closed_form(model, spin, factor):
    """A box of mass m pinched by two fingers with horizontal normals, gravity down: each finger carries
    m g / 2 tangentially, so the least normal force is m g / (2 mu) (the load along an edge of the
    inscribed pyramid, hand frames turned 45 degrees) or sqrt(2) m g / (2 mu) (along a face's normal),
    plus the margin; the squeeze is that normal force."""
    m, g, mu, margin = 3.2, 9.81, 0.5, 0.5
    hands = (MODELS[model], MODELS[model])
    dist, frames, inputs = _scene(hands, mu, margin=margin, spin=spin)
    R = np.eye(3)
    Rs, r, G = inputs(R, np.zeros((2, 3)))
    w = np.zeros((3, 6))
    w[0, 2] = m * g
    held = dist.forces(Rs, r, w, G)
    F = held.F[0]
    fn = factor * m * g / (2 * mu) + margin
    assert F[1] == pytest.approx(fn, rel=1e-9)  # hand a presses along +y
    assert -F[7] == pytest.approx(fn, rel=1e-9)
    assert 0.5 * (F[1] - F[7]) == pytest.approx(fn, rel=1e-9)  # the squeeze s
    assert F[2] == pytest.approx(m * g / 2, rel=1e-9) and F[8] == pytest.approx(m * g / 2, rel=1e-9)
    assert np.abs(F[3:6]).max() < 1e-9 and np.abs(F[9:12]).max() < 1e-9
    assert held.margin == pytest.approx([margin, margin], abs=1e-9)


def test_squeeze_floor_and_derivatives_against_central_differences():
    """Along a motion (the object turning and accelerating), F' and F'' of the KKT system equal central
    differences of the QP's solutions in time (the active faces do not change over the stencil)."""
    hands = (MODELS["patch"], MODELS["soft-finger"])
    dist, frames, inputs = _scene(hands, 0.8, margin=1.0, spin=0.2, squeeze=2.0)
    w0, w1, w2 = np.array([1.0, 0.5, 31.0, 0.1, -0.05, 0.02]), np.array([0.3, -0.2, 1.0, 0.02, 0.01, -0.03]), \
        np.array([-0.1, 0.2, 0.5, 0.01, 0.02, 0.01])
    # a rotation about a fixed axis: R(t) = exp(S(a) phi(t)), omega = a phi', omega' = a phi''
    axis = np.array([0.2, -0.3, 0.5]) / np.linalg.norm([0.2, -0.3, 0.5])

    def at(t):
        phi, dphi, ddphi = 0.3 + 0.5 * t + 0.4 * t * t, 0.5 + 0.8 * t, 0.8
        R = pin.exp3(axis * phi)
        w = np.array([w0 + w1 * t + 0.5 * w2 * t * t, w1 + w2 * t, w2])
        Rs, r, G = inputs(R, np.array([axis * dphi, axis * ddphi]))
        return dist.forces(Rs, r, w, G).F

    h = 1e-4
    F = at(0.0)
    Fp, Fm = at(h)[0], at(-h)[0]
    assert np.abs((Fp - Fm) / (2 * h) - F[1]).max() < 1e-5 * max(1.0, np.abs(F[1]).max())
    assert np.abs((Fp - 2 * F[0] + Fm) / h**2 - F[2]).max() < 1e-3 * max(1.0, np.abs(F[2]).max())
    assert 0.5 * (F[0, 1] - F[0, 7]) >= 2.0 - 1e-9  # the squeeze floor holds


def test_a_task_that_cannot_be_held_gets_one_line():
    """Within a squeeze limit too low for the friction: when, which hand, and what squeeze or friction
    would hold it (both checked by solving again with them)."""
    m, g, mu, margin = 3.2, 9.81, 0.3, 0.5
    hands = (MODELS["point"], MODELS["point"])
    dist, _, inputs = _scene(hands, mu, margin=margin, max_squeeze=30.0, spin=np.pi / 4)
    Rs, r, G = inputs(np.eye(3), np.zeros((2, 3)))
    w = np.zeros((3, 6))
    w[0, 2] = m * g
    with pytest.raises(GraspNotHeld) as info:
        dist.forces(Rs, r, w, G, time=0.25)
    text = str(info.value)
    assert "\n" not in text and text.startswith("t = 0.25 s: hands a and b cannot hold the object with friction 0.3")
    exc = info.value
    assert exc.squeeze_needed == pytest.approx(m * g / (2 * mu) + margin, rel=1e-6)
    assert exc.friction_needed == pytest.approx(m * g / (2 * (30.0 - margin)), abs=1.1e-3)
    assert f"friction {exc.friction_needed:g}" in text and "a squeeze of 52.8 N" in text
    held, _, _ = _scene(hands, exc.friction_needed, margin=margin, max_squeeze=30.0, spin=np.pi / 4)
    assert held.forces(Rs, r, w, G).F.shape == (3, 12)
    # point contacts cannot carry a moment about the axis between them, at any friction
    w[0, 4] = 0.2
    with pytest.raises(GraspNotHeld, match="cannot carry"):
        dist.forces(Rs, r, w, G)


# ---- the robot file


def _robot_file(tmp_path: Path, grasp_lines: str) -> Path:
    src = builtin_robot_file("paper")
    text = src.read_text().replace('urdf = "dual_arm.urdf"', f'urdf = "{src.parent / "dual_arm.urdf"}"')
    path = tmp_path / "robot.toml"
    assert text.rstrip().endswith("]") and text.rindex("[grasp]") > text.rindex("[payload]")  # [grasp] is last
    path.write_text(text + grasp_lines)
    return path


def test_robot_file_grasp_contact(tmp_path):
    path = _robot_file(tmp_path, 'contact = "friction"\nfriction = 0.8\nmax_squeeze = 60.0\n'
                                 '[grasp.hand_a]\nmodel = "patch"\npad = [0.04, 0.05]\n'
                                 '[grasp.hand_b]\nmodel = "soft-finger"\ntorsion = 0.01\n')
    arm = load_robot_file(path)
    assert arm.contact == GraspContact("friction", 0.8, 0.5, 60.0, (HandContact("patch", pad=(0.04, 0.05)),
                                                                   HandContact("soft-finger", torsion=0.01)))
    paper = load_robot("paper")
    assert paper.contact == GraspContact() and not paper.contact.held_by_friction
    assert np.array_equal(arm.a_M_obj, paper.a_M_obj)


@pytest.mark.parametrize("lines, message", [
    ('contact = "glue"\n', "[grasp] contact"),
    ('contact = "friction"\n', "missing key 'friction'"),
    ('contact = "friction"\nfriction = -0.2\n', "friction = -0.2"),
    ('friction = 0.5\n', 'only used with contact = "friction"'),
    ('contact = "friction"\nfriction = 0.5\nhand_a = { model = "patch" }\n', "needs pad"),
    ('contact = "friction"\nfriction = 0.5\nhand_b = { model = "point", torsion = 0.01 }\n',
     "torsion is only used with model = soft-finger"),
    ('contact = "friction"\nfriction = 0.5\nhand_a = { model = "patch", pad = [0.04, 0.0] }\n',
     "edge lengths must be finite and > 0"),
])
def test_robot_file_grasp_contact_errors(tmp_path, lines, message):
    path = _robot_file(tmp_path, lines)
    with pytest.raises(RobotFileError) as info:
        load_robot_file(path)
    text = str(info.value)
    assert "\n" not in text and str(path) in text and message in text, text


def test_contact_parameters_checked():
    with pytest.raises(ParameterError, match="needs friction"):
        GraspContact("friction")
    with pytest.raises(ParameterError, match="needs torsion"):
        HandContact("soft-finger")


# ---- the plan


@pytest.fixture(scope="module")
def friction_plans():
    """The paper's motion (0.3 s) planned with a weld and with patches (hand a) and a soft finger (hand b)
    at friction 0.8."""
    import dataclasses

    from daejnea.study.experiment import plan_scenario
    from daejnea.study.scenario import Scenario

    paper = load_robot("paper")
    contact = GraspContact("friction", 0.8, 0.5, math.inf, (MODELS["patch"], MODELS["soft-finger"]))
    held = dataclasses.replace(paper, contact=contact)
    return [plan_scenario(Scenario(arm).with_options(duration=0.3), progress=False) for arm in (paper, held)]


def test_plan_held_by_friction(friction_plans, tmp_path):
    """Every sample: the same motion and object wrench as the weld's (G F equal), each hand's wrench inside
    its cone with the margin (brute force: the generators), F' and F'' the central differences of F in
    time, and the reported cone margin that of F."""
    weld, held = (p.plan for p in friction_plans)
    planner = friction_plans[1].system
    contact = planner.contact
    grasp = planner.system.grasp
    np.testing.assert_array_equal(held.q, weld.q)
    assert weld.cone_margin is None and held.cone_margin.shape == (held.n_samples, 2)
    frames = contact_frames(*grasp.placements)
    r_obj = grasp.lever_arms_in_object
    gens = [cone_generators(h, 0.8) for h in contact.hands]
    for i in range(0, held.n_samples, 10):
        oMo = held.object_pose[i]
        r = oMo[:3, :3] @ r_obj.T
        G = grasp_matrix_derivatives(r.T[:, None, :])[0]
        np.testing.assert_allclose(G @ held.F[i, 0], G @ weld.F[i, 0], rtol=0, atol=1e-9)
        margins = []
        for k in (0, 1):
            L = np.zeros((6, 6))
            L[:3, :3] = L[3:, 3:] = oMo[:3, :3] @ frames[k]
            local = L.T @ held.F[i, 0, 6 * k:6 * k + 6]
            assert _in_cone(gens[k], local - 0.5 * np.eye(6)[2]) < 1e-7, (i, k)
            margins.append(np.min(-(cone_faces(contact.hands[k], 0.8)[0] @ local)))
        np.testing.assert_allclose(held.cone_margin[i], margins, rtol=0, atol=1e-9)
    assert held.cone_margin.min() == pytest.approx(0.5, abs=1e-9)  # the least squeeze: a cone at its margin
    dt = held.t[1] - held.t[0]
    F = held.F[:, 0]
    d1 = (F[2:] - F[:-2]) / (2 * dt)
    d2 = (F[2:] - 2 * F[1:-1] + F[:-2]) / dt**2
    # away from a change of the active faces (there F' jumps), the differences agree to O(dt^2)
    smooth = np.abs(d2 - held.F[1:-1, 2]).max(axis=1) < 1.0
    assert smooth.mean() > 0.9
    scale1, scale2 = np.abs(held.F[:, 1]).max(), np.abs(held.F[:, 2]).max()
    assert np.abs(d1 - held.F[1:-1, 1])[smooth].max() < 2e-4 * scale1
    assert np.abs(d2 - held.F[1:-1, 2])[smooth].max() < 2e-2 * scale2
    # the plan file keeps the margin
    from daejnea.planning.planner import Plan

    np.testing.assert_array_equal(Plan.load(held.save(tmp_path / "held.npz")).cone_margin, held.cone_margin)
    assert Plan.load(weld.save(tmp_path / "weld.npz")).cone_margin is None


def test_plan_refuses_in_one_line(tmp_path):
    """`daejnea plan` with a squeeze limit below what friction 0.3 needs: one line, when, which hand, and
    what squeeze or friction would hold it."""
    from clitools import one_error_line, run_cli

    path = _robot_file(tmp_path, 'contact = "friction"\nfriction = 0.3\nmax_squeeze = 30.0\n')
    rc, out, err = run_cli(["plan", "--robot", path, "--duration", "0.05", "--out", tmp_path / "p.npz"])
    line = one_error_line(err)
    assert rc != 0 and not (tmp_path / "p.npz").exists()
    assert line.startswith("daejnea: error: t = 0 s: hands a and b cannot hold the object with friction 0.3 "
                           "within the squeeze limit 30 N"), line
    assert "would hold it" in line and "a squeeze of" in line and "or friction" in line


def test_plan_reports_the_cone_margin(tmp_path):
    from clitools import run_cli

    path = _robot_file(tmp_path, 'contact = "friction"\nfriction = 0.8\n')
    rc, out, err = run_cli(["plan", "--robot", path, "--duration", "0.05", "--out", tmp_path / "p.npz"])
    assert rc == 0, err
    assert "grasp held by friction (friction 0.8, margin 0.5 N, hand a point, hand b point): least cone margin " \
           "0.500 N" in out


def test_provenance_records_a_friction_grasp():
    import dataclasses
    import json

    from daejnea.config.provenance import robot_record

    paper = load_robot("paper")
    assert "grasp_contact" not in robot_record(paper)  # a weld: the record as before
    contact = GraspContact("friction", 0.8, 0.5, math.inf, (MODELS["patch"], MODELS["point"]))
    record = json.loads(json.dumps(robot_record(dataclasses.replace(paper, contact=contact)), allow_nan=False))
    assert record["grasp_contact"] == {"contact": "friction", "friction": 0.8, "margin": 0.5, "max_squeeze": None,
                                       "hands": [{"model": "patch", "torsion": None, "pad": [0.04, 0.06]},
                                                 {"model": "point", "torsion": None, "pad": None}]}


def test_cone_margin_loss_of_a_patch_in_closed_form():
    """The loss of cone margin of a run's wrenches against the plan's, on 4 x 6 cm patches, in the object's
    rotated contact frames: none for the plan's own wrenches; a normal push of d N on hand a throughout
    gains d on every face (a loss of -d); a moment m about hand b's t1 moves its centre of pressure by m / f_n, a loss
    of m / Y (Y the half-edge along t2) on its tipping face; a tangential force t along t1 a loss of
    t sqrt(2) / mu on its friction face."""
    from daejnea.dynamics.friction_grasp import cone_margin_loss

    hand = HandContact("patch", pad=(0.04, 0.06))
    contact = GraspContact("friction", 0.8, 0.5, math.inf, (hand, hand))
    a_M_obj = pose_from_xyz_rpy([0.0, 0.2, 0.0], [0.3, 0.0, 0.1])
    b_M_obj = pose_from_xyz_rpy([0.0, -0.2, 0.0], [-0.2, 0.1, 0.0])
    frames = contact_frames(a_M_obj, b_M_obj)
    rng = np.random.default_rng(7)
    T = 5
    poses = np.repeat(np.eye(4)[None], T, axis=0)
    for k in range(T):
        poses[k, :3, :3] = pin.exp3(rng.normal(size=3))
    F_plan = rng.normal(size=(T, 12))
    assert np.allclose(cone_margin_loss(contact, frames, poses, F_plan, F_plan), 0.0, atol=1e-12)

    def lifted(k, h, local):  # a local wrench of hand h at sample k, in base axes
        Phi = poses[k, :3, :3] @ frames[h]
        F = np.zeros((T, 12))
        F[k, 6 * h:6 * h + 3], F[k, 6 * h + 3:6 * h + 6] = Phi @ local[:3], Phi @ local[3:]
        return F

    d, m, t = 2.0, 0.03, 0.4
    push = sum(lifted(k, 0, np.array([0, 0, d, 0, 0, 0.0])) for k in range(T))  # at every sample (max over t)
    loss = cone_margin_loss(contact, frames, poses, F_plan + push, F_plan)
    np.testing.assert_allclose(loss, [-d, 0.0], rtol=0, atol=1e-12)  # hand b unchanged: its loss is 0
    tip = lifted(3, 1, np.array([0, 0, 0, m, 0, 0.0]))
    np.testing.assert_allclose(cone_margin_loss(contact, frames, poses, F_plan + tip, F_plan), [0.0, m / 0.03],
                               rtol=1e-12, atol=1e-12)
    slide = lifted(2, 0, np.array([t, 0, 0, 0, 0, 0.0]))
    np.testing.assert_allclose(cone_margin_loss(contact, frames, poses, F_plan + slide, F_plan)[0],
                               t * math.sqrt(2.0) / 0.8, rtol=1e-12)
    with pytest.raises(ParameterError, match="cone_margin_loss"):
        cone_margin_loss(contact, frames, poses, F_plan[:, :6], F_plan)
