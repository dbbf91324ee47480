"""The plant's link dynamics on branching trees: the mass matrix factored along the tree (plant.hpp, kinematics.hpp
TreeFactor) and the bias in world coordinates (world_bias) against Pinocchio's ABA with armature."""

import numpy as np
import pinocchio as pin
import pytest
from oracles import random_urdf

from daejnea.sim.plant import ElasticPlant

G = [0.0, 0.0, -9.8]


@pytest.mark.parametrize("seed", [11, 12, 13])
def test_rigid_tree_equals_aba_with_armature(seed):
    """Random trees (joints hung on any earlier link, some prismatic): (M + B) q'' + h = tau as pin.aba."""
    model = pin.buildModelFromXML(random_urdf(seed, 9, tree=True))
    assert len(set(model.parents[1:])) < model.njoints - 1  # a branching tree, not a chain
    rng = np.random.default_rng(seed)
    B = rng.uniform(0.05, 1.0, model.nv)
    plant = ElasticPlant(model, None, B, rigid=True, gravity=G)
    ref = model.copy()
    ref.armature = B
    ref.gravity = pin.Motion(np.r_[G, 0, 0, 0])
    data = ref.createData()
    for _ in range(4):
        q, dq = pin.randomConfiguration(ref), rng.normal(scale=2.0, size=model.nv)
        tau = rng.normal(scale=5.0, size=model.nv)
        ddq, _ = plant.accelerations(q, dq, None, None, tau)
        expected = pin.aba(ref, data, q, dq, tau)
        np.testing.assert_allclose(ddq, expected, rtol=0, atol=1e-10 * (1 + np.abs(expected).max()))
