"""The dual arm's Pinocchio model from its URDF: the chain of joints that moves each hand
(:func:`arm_chains`), the check that every joint left free belongs to one arm (:func:`check_locked_joints`),
and the model with the other joints locked at a value (:func:`reduced_model`)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import pinocchio as pin

from daejnea.core.checks import frame_id
from daejnea.core.errors import JointNotFound, ModelError, ParameterError, UnsupportedJoint
from daejnea.robots.urdf import URDFSource, read_urdf

__all__ = ["arm_chains", "check_locked_joints", "reduced_model"]

_ONE_DOF = ("JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned",
            "JointModelPX", "JointModelPY", "JointModelPZ", "JointModelPrismaticUnaligned")


def arm_chains(model: pin.Model, ee_frames: tuple[str, str]) -> tuple[list[int], list[int], list[int], list[int]]:
    """Joint ids ``(arm a only, arm b only, shared, neither)`` of ``model`` for the two hand frames.

    Arm k is the chain of joints that moves hand k; a joint moving both hands (a torso) is shared.
    """
    chains = []
    for f in ee_frames:
        parent = model.frames[frame_id(model, f)].parentJoint
        chains.append({j for j in model.supports[parent] if j != 0})
    shared = chains[0] & chains[1]
    neither = set(range(1, model.njoints)) - chains[0] - chains[1]
    return (sorted(chains[0] - shared), sorted(chains[1] - shared), sorted(shared), sorted(neither))


def check_locked_joints(model: pin.Model, ee_frames: tuple[str, str], locked) -> tuple[list[int], list[int]]:
    """Joint ids of arm a and arm b, once ``locked`` (joint names) is checked to hold exactly the joints that
    move neither hand or both (a torso): raises :class:`~daejnea.core.errors.ModelError` otherwise."""
    fa, fb = ee_frames
    for f in (fa, fb):
        frame_id(model, f)
    names = list(model.names)
    for jn in locked:
        if not model.existJointName(jn):
            raise JointNotFound(jn, names[1:])
    only_a, only_b, shared, neither = arm_chains(model, (fa, fb))
    for jn in locked:
        j = model.getJointId(jn)
        if j in only_a or j in only_b:
            k = 0 if j in only_a else 1
            raise ModelError(f"locked joint {jn!r} belongs to arm {'ab'[k]} (it moves hand {(fa, fb)[k]!r}); "
                             f"lock only joints that move neither hand or both")
    if not only_a or not only_b:
        empty = fa if not only_a else fb
        raise ModelError(f"hand frame {empty!r} is moved by no joint of its own: no arm moves it")
    for kind, ids in (("support both hands", shared), ("move neither hand", neither)):
        free = [names[j] for j in ids if names[j] not in locked]
        if free:
            raise ModelError(
                f"joints {free} {kind} ({fa!r}, {fb!r}); every degree of freedom must belong to one "
                f"arm: lock them (locked_joints / [locked_joints]) at a value, e.g. "
                + ", ".join(f"{n} = 0.0" for n in free))
    return only_a, only_b


def reduced_model(path, ee_frames: tuple[str, str], locked: Mapping[str, float], *, visuals: bool = True,
                  package_dirs: Sequence = ()) -> tuple[pin.Model, pin.GeometryModel | None, URDFSource]:
    """The URDF's model with the ``locked`` joints (joint -> value) held fixed: ``(model, visuals, source)``.

    Checks that every joint left free moves exactly one hand (see :meth:`daejnea.robots.DualArm.from_urdf`).
    """
    model, geom, source = read_urdf(Path(path), visuals=visuals, extra_package_dirs=package_dirs)
    check_locked_joints(model, ee_frames, locked)
    if locked:
        ref = pin.neutral(model)
        ids = []
        for jn, value in locked.items():
            j = model.getJointId(jn)
            jm = model.joints[j]
            if jm.nq != 1:
                raise UnsupportedJoint(jn, f"{jm.shortname()} (nq = {jm.nq})",
                                       ["revolute", "continuous", "prismatic (locked at a value)"])
            try:
                ref[jm.idx_q] = float(value)
            except (TypeError, ValueError):
                raise ParameterError(f"locked joint {jn!r}: value {value!r} is not a number [rad or m]") from None
            if not np.isfinite(ref[jm.idx_q]):
                raise ParameterError(f"locked joint {jn!r}: value {value!r} is not finite")
            ids.append(j)
        if geom is None:
            model = pin.buildReducedModel(model, ids, ref)
        else:
            model, geom = pin.buildReducedModel(model, geom, ids, ref)
    for j in range(1, model.njoints):
        if model.joints[j].shortname() not in _ONE_DOF:
            jm = model.joints[j]
            raise UnsupportedJoint(model.names[j], f"{jm.shortname()} (nq = {jm.nq}, nv = {jm.nv})",
                                   ["revolute", "continuous", "prismatic"])
    return model, geom, source
