"""A pinocchio.Model passed to the recursion and edited in place is read as it is at each call.

The recursion keeps a model's packed form from one call to the next (daejnea._kernels.current) and checks
it exactly against the model at every call. Each edit below is made after a first call, in place (through
the views Pinocchio's Python objects give), and the next call must equal the same call on a model packed
afresh from a copy, bit for bit, and Pinocchio's own RNEA to round-off. Models: random chains and trees
with arbitrary axes (not in the repository) and the paper's dual arm.
"""

from __future__ import annotations

import gc

import numpy as np
import pinocchio as pin
import pytest
from oracles import random_urdf

from daejnea import _kernels as kn
from daejnea.core.errors import FrameNotFound, UnsupportedJoint
from daejnea.dynamics.elastic import ejnea
from daejnea.dynamics.recursion import frame_motion, kernel_model, rnea_derivatives
from daejnea.robots import ElasticJoints
from daejnea.robots.paper import PAPER_URDF


@pytest.fixture(params=["in place", "Model =="])
def check(request, monkeypatch):
    """Both ways of checking a model against its snapshot: the C++ reader and Pinocchio's Model ==."""
    if request.param == "in place":
        if kn._reader is None:
            pytest.skip("daejnea._kernels._pinocchio is not built against this Pinocchio")
    else:
        monkeypatch.setattr(kn, "_reader", None)
    return request.param


def _model(seed: int) -> pin.Model:
    m = pin.buildModelFromXML(random_urdf(seed, 7, tree=seed % 2 == 0))
    m.armature[:] = np.random.default_rng(seed).uniform(0.0, 0.3, m.nv)
    return m


def _qs(model, rows: int, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).standard_normal((rows, model.nv))


def _fresh(model, qs):
    """The reference: the same call on a model packed afresh from a copy (no cache involved)."""
    return rnea_derivatives(kn.packed(model.copy()), qs)


def _agrees(model, qs):
    """The call on the (edited) model equals the fresh packing exactly and pin.rnea at order 0."""
    tau = rnea_derivatives(model, qs)
    np.testing.assert_array_equal(tau, _fresh(model, qs))
    data = model.createData()
    np.testing.assert_allclose(tau[0], pin.rnea(model, data, qs[0], qs[1], qs[2]), rtol=0, atol=1e-10)
    return tau


def _edit_inertia(m):
    m.inertias[3].mass *= 1.5
    m.inertias[5].lever[1] += 0.02


def _edit_inertia_whole(m):
    m.inertias[2] = pin.Inertia.Random()


def _edit_placement(m):
    m.jointPlacements[4].translation[2] += 0.05


def _edit_rotation(m):
    m.jointPlacements[2].rotation = pin.rpy.rpyToMatrix(0.1, -0.2, 0.3) @ m.jointPlacements[2].rotation


def _edit_axis(m):  # the same joint, another axis
    jm = m.joints[3]
    kind = type(jm.extract())
    axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    new = pin.JointModel(kind(axis))
    new.setIndexes(jm.id, jm.idx_q, jm.idx_v)
    m.joints[3] = new


def _edit_type(m):  # a revolute joint made prismatic about the same axis
    jm = m.joints[1]
    new = pin.JointModel(pin.JointModelPrismaticUnaligned(np.array(jm.extract().axis)))
    new.setIndexes(jm.id, jm.idx_q, jm.idx_v)
    m.joints[1] = new


def _edit_gravity(m):
    m.gravity.linear = np.array([0.3, -0.2, -9.7])


def _edit_armature(m):
    m.armature[2] += 0.4


EDITS = [_edit_inertia, _edit_inertia_whole, _edit_placement, _edit_rotation, _edit_axis, _edit_type,
         _edit_gravity, _edit_armature]


@pytest.mark.parametrize("edit", EDITS, ids=[e.__name__[6:] for e in EDITS])
@pytest.mark.parametrize("seed", [1, 2])
def test_an_edit_in_place_is_read_at_the_next_call(check, edit, seed):
    m = _model(seed)
    qs = _qs(m, 5, seed)
    before = _agrees(m, qs)
    _agrees(m, qs)  # the second call: the kept packed form
    edit(m)
    after = _agrees(m, qs)
    assert not np.allclose(after, before)  # the edit changes the result: the comparison means something
    _agrees(m, qs)  # and the packed form of the edited model is kept in turn


def test_ejnea_reads_an_edited_model(check):
    """The documented call, ejnea(model, ...), with the motor side: every output follows the edit."""
    m = _model(3)
    qs = _qs(m, 5, 3)
    elastic = ElasticJoints(np.full(m.nv, 500.0), np.full(m.nv, 0.05))
    first = ejnea(m, qs, elastic)
    m.inertias[4].inertia = m.inertias[4].inertia * 2.0
    second = ejnea(m, qs, elastic)
    fresh = ejnea(kn.packed(m.copy()), qs, elastic)
    for a, b in zip(second, fresh, strict=True):
        np.testing.assert_array_equal(a, b)
    assert not np.allclose(first.tau, second.tau)


def test_adding_a_joint_is_read_at_the_next_call(check):
    m = _model(4)
    _agrees(m, _qs(m, 4))
    parent = m.njoints - 1
    j = m.addJoint(parent, pin.JointModelRY(), pin.SE3(np.eye(3), np.array([0.0, 0.1, 0.2])), "extra")
    m.appendBodyToJoint(j, pin.Inertia(1.2, np.array([0.0, 0.05, 0.0]), np.diag([0.01, 0.02, 0.03])),
                        pin.SE3.Identity())
    tau = _agrees(m, _qs(m, 4))
    assert tau.shape == (2, 8)


def test_a_frame_added_or_moved_is_read_at_the_next_call(check):
    m = _model(5)
    qs = _qs(m, 5)
    with pytest.raises(FrameNotFound):
        frame_motion(m, qs, "tool")
    m.addFrame(pin.Frame("tool", 6, pin.SE3(np.eye(3), np.array([0.1, 0.0, 0.0])), pin.FrameType.OP_FRAME))
    first = frame_motion(m, qs, "tool")
    np.testing.assert_array_equal(first, frame_motion(kn.packed(m.copy()), qs, "tool"))
    data = m.createData()  # order 0 against Pinocchio: the frame's LOCAL_WORLD_ALIGNED velocity
    pin.forwardKinematics(m, data, qs[0], qs[1])
    v = pin.getFrameVelocity(m, data, m.getFrameId("tool"), pin.LOCAL_WORLD_ALIGNED)
    np.testing.assert_allclose(first[0], v.vector, rtol=0, atol=1e-12)
    m.frames[m.getFrameId("tool")].placement.translation[1] = 0.3
    moved = frame_motion(m, qs, "tool")
    np.testing.assert_array_equal(moved, frame_motion(kn.packed(m.copy()), qs, "tool"))
    assert not np.allclose(moved, first)


def test_an_unsupported_joint_added_later_is_refused(check):
    m = _model(6)
    _agrees(m, _qs(m, 3))
    m.addJoint(m.njoints - 1, pin.JointModelSpherical(), pin.SE3.Identity(), "ball")
    with pytest.raises(UnsupportedJoint, match="ball"):
        rnea_derivatives(m, _qs(m, 3))


def test_kernel_model_is_a_snapshot_and_follows_the_model():
    """kernel_model(model) is the packed form of the model as it is: the same object while the model is
    unchanged, a new one after an edit, and the one taken before stays what it was."""
    m = _model(7)
    qs = _qs(m, 3)
    km = kernel_model(m)
    assert kernel_model(m) is km
    before = rnea_derivatives(km, qs)
    m.inertias[2].mass += 1.0
    km2 = kernel_model(m)
    assert km2 is not km
    np.testing.assert_array_equal(rnea_derivatives(km, qs), before)
    np.testing.assert_array_equal(rnea_derivatives(km2, qs), _fresh(m, qs))


def test_a_new_model_at_a_reused_address_is_packed_anew(check):
    """The cache is keyed on the object: a model that takes a freed one's place is still checked."""
    for seed in range(8, 14):
        m = _model(seed)
        _agrees(m, _qs(m, 3))
        del m
        gc.collect()


@pytest.mark.skipif(kn._reader is None, reason="daejnea._kernels._pinocchio is not built against this Pinocchio")
def test_the_joint_parts_read_in_cpp_are_those_read_in_python():
    """The C++ reader and the Python loop give the same packed rows, bit for bit."""
    models = [_model(s) for s in (1, 2, 3)] + [pin.buildModelFromUrdf(str(PAPER_URDF))]
    for m in models:
        nj = m.njoints
        parts = [np.zeros(nj, np.int64), np.zeros(nj, np.int64), np.zeros(nj, np.int64), np.zeros((nj, 3)),
                 np.tile(np.eye(3), (nj, 1, 1)), np.zeros((nj, 3)), np.zeros(nj), np.zeros((nj, 3)),
                 np.zeros((nj, 3, 3)), np.zeros(nj), np.zeros(6)]
        other = [a.copy() for a in parts]
        assert kn._reader.parts(m, *parts) == 0
        assert kn._parts(m, *other) == 0
        for a, b in zip(parts, other, strict=True):
            np.testing.assert_array_equal(a, b)
    with pytest.raises(TypeError, match="pinocchio.Model"):
        kn._reader.same(models[0], "not a model")


def test_the_cache_keeps_no_model_alive():
    """A model used once is freed with its last reference (the cache holds it weakly), its entry with it."""
    import weakref

    m = _model(15)
    rnea_derivatives(m, _qs(m, 3))
    key, ref = id(m), weakref.ref(m)
    assert key in kn._CURRENT
    del m
    gc.collect()
    assert ref() is None
    assert key not in kn._CURRENT


def test_a_reader_built_for_another_pinocchio_is_not_used(monkeypatch, caplog):
    """The reader reads Pinocchio's memory layout: built against another version, it is left aside (and the
    packed models are checked by Model ==)."""
    if kn._reader is None:
        pytest.skip("daejnea._kernels._pinocchio is not built against this Pinocchio")
    monkeypatch.setattr(pin, "__version__", "0.0.1")
    with caplog.at_level("INFO", logger="daejnea._kernels"):
        assert kn._load_reader() is None
    assert "0.0.1" in caplog.text
