"""Tests of daejnea.sim.validation: the plant against MuJoCo (Section V.A, closed chain) and against
Pinocchio's constrained dynamics with a free-floating object (closed chain).

Bounds are the measured errors times a margin (measured values in the comments)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from daejnea.sim.twins.mujoco_twin import MujocoTwin, mujoco_twin_xml
from daejnea.sim.twins.pinocchio_reference import PinocchioConstraintReference
from daejnea.sim.validation import (
    TOLERANCES,
    closed_chain_plant,
    closed_chain_torque,
    compare_closed_chain,
    compare_section_va,
    run_validation,
    section_va_plant,
    section_va_torque,
)


def test_section_va_matches_mujoco():
    """Section V.A (2-link elastic arm, -50 cos(2 pi t) held per 1 ms, 2 s) vs the MuJoCo twin."""
    r = compare_section_va()
    e = r["errors"]
    assert r["substeps"] == 2
    assert e["q_range"] > 0.5  # the arm swings about 1 rad
    assert e["q"] < 1e-3  # the paper's criterion (figs 6-7)
    assert e["q"] < 2e-8  # measured 1.7e-9 rad
    assert e["dq"] < 2e-6  # measured 1.3e-7 rad/s
    assert e["theta"] < 5e-9  # measured 3.0e-10 rad
    assert e["dtheta"] < 2e-7  # measured 1.3e-8 rad/s
    assert r["mujoco"].q.shape == (2001, 2)


def test_held_torque_matters():
    """Continuous and held torque differ by ~1e-2 rad (see daejnea.sim.twins): the comparison above is
    only meaningful because both engines hold it."""
    plant = section_va_plant()
    held = plant.simulate(np.zeros(2), duration=2.0, controller=section_va_torque)
    cont = plant.simulate(np.zeros(2), duration=2.0, tau_of_t=section_va_torque)
    assert 1e-3 < np.abs(held.q - cont.q).max() < 1e-1  # measured 1.7e-2 rad


def test_twin_xml_structure():
    plant = section_va_plant()
    xml = mujoco_twin_xml(plant)
    assert xml.count("<fixed ") == 2 and xml.count('name="rotor:') == 2 and xml.count("<motor ") == 2
    assert 'integrator="RK4"' in xml and 'gravity="0.0 0.0 0.0"' in xml
    twin = MujocoTwin(plant)
    m = twin.mj_model
    assert m.nq == 4 and m.nu == 2
    assert np.all(m.dof_damping == 0) and np.all(m.dof_armature == 0)
    np.testing.assert_allclose(m.tendon_stiffness, 1000.0)


@pytest.fixture(scope="module")
def closed():
    return compare_closed_chain(duration=1.0)


def test_closed_chain_matches_pinocchio_constraint_solver(closed):
    """The plant (object on hand a, one loop, own KKT) vs a free-floating object held by two
    6-D constraints in pinocchio.constraintDynamics; 1 s under gravity and a moving torque."""
    assert closed["errors"]["q_range"] > 0.1
    e = closed["errors"]["pinocchio"]
    assert e["q"] < 1e-9  # measured 1.7e-11 rad (7e-11 over 2 s)
    assert e["dq"] < 1e-7  # measured 1.5e-9 rad/s
    assert e["object_position"] < 1e-9 and e["object_rotation"] < 1e-9  # measured 1.6e-11
    assert e["F"] < 1e-6  # measured 6e-8 (hand wrenches on the object [N, N m])
    assert closed["closure"]["daejnea"] < 1e-10


def test_closed_chain_matches_mujoco(closed):
    """Against MuJoCo (object child of hand a, weld to hand b): limited by the weld's softness."""
    e = closed["errors"]["mujoco"]
    assert e["q"] < 1e-7  # measured 5.2e-9 rad (2.8e-8 over 2 s)
    assert e["object_position"] < 1e-7  # measured 1.1e-9 m
    assert e["object_rotation"] < 1e-7  # measured 3.5e-9 rad
    assert closed["closure"]["mujoco"] < 1e-7  # MuJoCo's own closure residual, measured 5e-9


def test_rigid_closed_chain_matches_mujoco_and_pinocchio():
    plant, q0 = closed_chain_plant(rigid=True)
    tau, _ = closed_chain_torque(plant, q0)
    ours = plant.simulate(q0, duration=0.5, controller=tau)
    ref = PinocchioConstraintReference(plant).simulate(q0, duration=0.5, controller=tau, substeps=4)
    mj = MujocoTwin(plant).simulate(q0, duration=0.5, controller=tau)
    assert np.abs(ours.q - q0).max() > 0.01
    assert np.abs(ours.q - ref.q).max() < 1e-10  # measured 1e-13
    assert np.abs(ours.F - ref.F).max() < 1e-6  # measured 2e-8
    assert np.abs(ours.q - mj.q).max() < 2e-9  # measured 1.6e-10


def test_run_validation_writes_outputs(tmp_path):
    out = tmp_path / "out"
    js = tmp_path / "v.json"
    summary = run_validation(out, js, progress=False, closed_duration=0.1, losses_duration=0.1)
    data = json.loads(js.read_text())
    assert data["section_va"]["errors"]["q"] == summary["section_va"]["errors"]["q"] < 2e-8
    assert set(data["closed_chain"]["errors"]) >= {"mujoco", "pinocchio"}
    # every stated tolerance is checked, and holds; the losses run moved the arm
    assert [c["name"] for c in data["checks"]] == list(TOLERANCES) and data["passed"]
    assert all(c["value"] <= c["tolerance"] for c in data["checks"])
    assert data["losses"]["errors"]["q_range"] > 1e-4 and data["losses"]["dissipation"]["coulomb"] == 2.0
    npz = np.load(out / "validate.npz")
    for eng in ("daejnea", "mujoco"):
        for key in ("q", "dq", "theta"):
            assert npz[f"{eng}_{key}"].shape == (2001, 2)
    assert npz["t"].shape == (2001,)
    pngs = sorted(p.name for p in out.glob("*.png"))
    assert "va_positions.png" in pngs and "va_errors.png" in pngs
    assert all((out / p).stat().st_size > 1000 for p in pngs)


def test_validate_exits_1_and_names_the_check_that_exceeds_its_tolerance(monkeypatch, tmp_path, capsys):
    from daejnea.cli import main
    from daejnea.sim import validation

    real = validation.run_validation

    def strict(*args, **kwargs):  # the real comparison, with one tolerance below what the engines reach
        monkeypatch.setitem(validation.TOLERANCES, "V.A q [rad]", 1e-15)
        return real(*args, progress=False, closed_duration=0.05, losses_duration=0.05)

    monkeypatch.setattr(validation, "run_validation", strict)
    assert main(["validate", "--out", str(tmp_path)]) == 1
    out = capsys.readouterr().out
    assert "V.A q [rad]" in out and "<= 1e-15  EXCEEDED" in out
    assert "1 check(s) exceed their tolerance: V.A q [rad]" in out
    assert "closed/pinocchio q [rad]" in out and "<= 1e-09  ok" in out
