"""Property-based checks (hypothesis, derandomized: the same examples every run)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from daejnea._kernels import log6 as _log6
from daejnea.control.gains import check_hurwitz, hurwitz_coefficients
from daejnea.core.errors import GainError
from daejnea.core.geometry import skew
from daejnea.dynamics.recursion import rnea_derivatives
from daejnea.robots import load_robot

SETTINGS = settings(max_examples=60, deadline=None, derandomize=True)
finite = st.floats(-10.0, 10.0, allow_nan=False)


@SETTINGS
@given(st.lists(st.floats(-50.0, -0.05), min_size=1, max_size=4),
       st.lists(st.tuples(st.floats(-30.0, -0.05), st.floats(0.01, 30.0)), max_size=2))
def test_poles_in_the_left_half_plane_give_hurwitz_gains(real, pairs):
    poles = list(real) + [complex(a, b) for a, b in pairs] + [complex(a, -b) for a, b in pairs]
    c = hurwitz_coefficients(poles)
    check_hurwitz(c)  # does not raise
    assert c.shape == (len(poles),) and np.isrealobj(c)
    for s in poles:  # every pole is a root of s^n + c_{n-1} s^{n-1} + .. + c_0
        terms = np.r_[c, 1.0] * s ** np.arange(len(poles) + 1)
        assert abs(terms.sum()) <= 1e-10 * np.abs(terms).sum(), (s, terms.sum())


@SETTINGS
@given(st.lists(st.floats(-20.0, -0.1), min_size=0, max_size=3), st.floats(0.0, 20.0))
def test_a_pole_in_the_closed_right_half_plane_is_rejected(stable, bad):
    with pytest.raises(GainError, match="left half-plane"):
        hurwitz_coefficients(list(stable) + [bad])
    c = np.poly(list(stable) + [bad]).real[::-1][:-1]
    with pytest.raises(GainError, match="not Hurwitz"):
        check_hurwitz(c)


@SETTINGS
@given(st.lists(finite, min_size=3, max_size=3), st.floats(0.0, 2.99), st.lists(finite, min_size=3, max_size=3))
def test_ik_kernel_log6_equals_pinocchio(axis, angle, p):
    """The IK kernel's SE3 logarithm (closed form, and its series below 1e-2 rad) against pin.log6."""
    axis = np.asarray(axis)
    n = np.linalg.norm(axis)
    axis = axis / n if n > 1e-6 else np.array([0.0, 0.0, 1.0])
    for theta in (angle, angle * 1e-3):  # the series branch too
        R = pin.exp3(theta * axis)
        out = np.empty(6)
        assert _log6(R, np.asarray(p, float), out)
        ref = pin.log6(pin.SE3(R, np.asarray(p, float))).vector
        np.testing.assert_allclose(out, ref, rtol=0, atol=1e-12 * max(1.0, np.abs(ref).max()))


@SETTINGS
@given(st.lists(finite, min_size=3, max_size=3), st.lists(finite, min_size=3, max_size=3))
def test_skew_is_the_cross_product(a, b):
    S = skew(a)
    np.testing.assert_allclose(S @ b, np.cross(a, b), rtol=0, atol=1e-12)
    np.testing.assert_array_equal(S, -S.T)


ROBOT = load_robot("paper", visuals=False)


@SETTINGS
@given(st.integers(0, 2**31 - 1))
def test_order_zero_is_pinocchio_rnea_at_random_states(seed):
    model = ROBOT.model
    data = model.createData()
    qs = np.random.default_rng(seed).uniform(-3.0, 3.0, (3, model.nv))
    tau = rnea_derivatives(model, qs)[0]
    ref = pin.rnea(model, data, qs[0], qs[1], qs[2])
    np.testing.assert_allclose(tau, ref, rtol=0, atol=1e-11 * max(1.0, np.abs(ref).max()))
