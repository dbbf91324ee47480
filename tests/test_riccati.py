"""The discrete Riccati equation by doubling (``daejnea.control.riccati``) against scipy's QZ solver, on the
robust controller's own design and on random systems; a system with no stabilizing solution falls back to
scipy's solver and its error."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import expm, solve_discrete_are

import daejnea.control.robust as robust
from daejnea.control import riccati
from daejnea.control.riccati import riccati_residual, solve_dare
from daejnea.core.errors import SingularConfiguration
from daejnea.robots import load_robot
from daejnea.study.experiment import run_experiment
from daejnea.study.scenario import Scenario


def _discrete(A, B, dt):
    nx, nu = B.shape
    E = expm(np.block([[A, B], [np.zeros((nu, nx + nu))]]) * dt)
    return E[:nx, :nx], E[:nx, nx:]


def _gain(Ad, Bd, R, P):
    return np.linalg.solve(R + Bd.T @ P @ Bd, Bd.T @ P @ Ad)


@pytest.fixture(scope="module")
def design():
    """The continuous-time design (A, B, Q, R, dt) of the robust controller on the paper's robot, with a
    model error (as a sweep's runs have it)."""
    designs = []
    lqr_gain = robust.lqr_gain
    mp = pytest.MonkeyPatch()
    mp.setattr(robust, "lqr_gain", lambda *a: designs.append(a) or lqr_gain(*a))
    try:
        scenario = Scenario(load_robot("paper", visuals=False)).with_options(
            duration=0.01, controllers=("robust",), model_spread=0.1, seed=5)
        run_experiment(scenario, progress=False)
    finally:
        mp.undo()
    assert len(designs) == 1
    return designs[0]


def test_the_robust_design_by_doubling_is_scipys_to_round_off(design, monkeypatch):
    """The gain of the robust controller's LQR by doubling equals the one from scipy's QZ solution to 1e-10
    (relative, the gain's norm), and its Riccati residual is at round-off; the doubling is what ran (no fallback)."""
    A, B, Q, R, dt = design
    Ad, Bd = _discrete(A, B, dt)
    fallback = []
    monkeypatch.setattr("scipy.linalg.solve_discrete_are", lambda *a: fallback.append(1) or solve_discrete_are(*a))
    P = solve_dare(Ad, Bd, Q, R)
    assert not fallback
    P_qz = solve_discrete_are(Ad, Bd, Q, R)
    assert np.linalg.norm(P - P_qz) <= 1e-10 * np.linalg.norm(P_qz)
    G, G_qz = _gain(Ad, Bd, R, P), _gain(Ad, Bd, R, P_qz)
    assert np.linalg.norm(G - G_qz) <= 1e-10 * np.linalg.norm(G_qz)
    assert riccati_residual(Ad, Bd, Q, R, P) < 1e-14
    np.testing.assert_array_equal(P, P.T)
    assert np.abs(np.linalg.eigvals(Ad - Bd @ G)).max() < 1.0


@pytest.mark.parametrize("seed", range(4))
def test_random_stabilizable_systems_match_scipy(seed):
    """Random systems, some open-loop unstable, with a positive definite Q and R: the same P as scipy's to 1e-10."""
    rng = np.random.default_rng(seed)
    n, m = 6 + seed, 1 + seed % 3
    A = rng.normal(size=(n, n)) * (1.1 / np.sqrt(n))
    B = rng.normal(size=(n, m))
    C = rng.normal(size=(n, n))
    Q = C @ C.T + 1e-3 * np.eye(n)
    D = rng.normal(size=(m, m))
    R = D @ D.T + 0.1 * np.eye(m)
    P = solve_dare(A, B, Q, R)
    P_qz = solve_discrete_are(A, B, Q, R)
    assert np.linalg.norm(P - P_qz) <= 1e-10 * np.linalg.norm(P_qz)
    assert riccati_residual(A, B, Q, R, P) < 1e-13


def test_no_stabilizing_solution_falls_back_to_scipy_and_its_error():
    """An unstable mode the input cannot reach: the doubling does not reach a solution, scipy's solver is asked
    and raises; the robust controller's ``lqr_gain`` says so in one line."""
    A = np.diag([1.5, 0.5])
    B = np.array([[0.0], [1.0]])
    Q, R = np.eye(2), np.eye(1)
    with pytest.raises((np.linalg.LinAlgError, ValueError)):
        solve_dare(A, B, Q, R)
    A_c = np.diag([0.4, -1.0])  # continuous time: the first mode unstable, not controllable
    with pytest.raises(SingularConfiguration, match="no stabilizing solution|not stable"):
        robust.lqr_gain(A_c, B, Q, R, 1e-3)


def test_an_unconverged_doubling_is_solved_by_qz(design, monkeypatch):
    """With too few doubling steps allowed, the solution is scipy's."""
    A, B, Q, R, dt = design
    Ad, Bd = _discrete(A, B, dt)
    monkeypatch.setattr(riccati, "MAX_STEPS", 3)
    np.testing.assert_array_equal(solve_dare(Ad, Bd, Q, R), solve_discrete_are(Ad, Bd, Q, R))
