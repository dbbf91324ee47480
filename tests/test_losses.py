"""The drive-loss record: validation, per-joint vectors and the sliding friction law."""

import numpy as np
import pytest

from daejnea.core.errors import ParameterError, ShapeError
from daejnea.robots.losses import JointLosses


def test_defaults_are_lossless_and_static_defaults_to_coulomb():
    assert not JointLosses().active
    v = JointLosses(coulomb=[1.0, 2.0]).vectors(2)
    np.testing.assert_array_equal(v.static_friction, [1.0, 2.0])
    assert v.has_friction and not v.spring_damping.flags.writeable


def test_sliding_law_against_its_formula():
    L = JointLosses(viscous=0.5, coulomb=1.0, static_friction=1.3, stribeck_velocity=0.1, load_friction=0.02)
    v = L.vectors(3)
    w, te = np.array([0.05, -0.2, 2.0]), np.array([10.0, -5.0, 0.0])
    level = 1.0 + 0.3 * np.exp(-(w / 0.1) ** 2) + 0.02 * np.abs(te)
    np.testing.assert_allclose(v.sliding(w, te), 0.5 * w + np.sign(w) * level, rtol=0, atol=1e-15)
    np.testing.assert_allclose(v.breakaway(te), 1.3 + 0.02 * np.abs(te), rtol=0, atol=1e-15)
    assert v.sliding(np.zeros(3), te).tolist() == [0.0, 0.0, 0.0]


@pytest.mark.parametrize("kwargs, message", [
    ({"viscous": -0.1}, r"JointLosses.viscous = -0.1 N m s/rad: must be finite and >= 0"),
    ({"coulomb": [1.0, float("nan")]}, r"JointLosses.coulomb\[1\] = nan N m"),
    ({"coulomb": 1.0, "static_friction": 0.5}, r"static_friction = 0.5 N m is below the Coulomb level 1.0"),
    ({"stribeck_velocity": 0.0}, r"stribeck_velocity = 0.0 rad/s: must be finite and > 0"),
])
def test_bad_values_get_one_line(kwargs, message):
    with pytest.raises(ParameterError, match=message):
        JointLosses(**kwargs)


def test_length_mismatch():
    with pytest.raises(ShapeError, match="viscous: has 2 entries, the model has nv = 3"):
        JointLosses(viscous=[1.0, 2.0]).vectors(3)
