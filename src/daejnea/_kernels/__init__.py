"""The compiled kernel layer: C++ (``_core``, built when the package is installed) and its packed model.

Where the compiler can, the same source is also built for x86-64-v3 CPUs (AVX2, FMA) as ``_core_avx2``;
:data:`VARIANT` says which one this process runs (see ``_load_core``). Both ship a type stub (``.pyi``).

The C++ sources beside this file hold the spatial algebra once (``spatial.hpp``: cross products, the
spatial inertia, the joint transform, the packed model and its layout), the small dense linear algebra
(``linalg.hpp``: Eigen's Cholesky, LU and symmetric eigenvalues on the kernels' buffers), the status the
kernels report (``status.hpp``), the recursion (``recursion.hpp``), world kinematics and the CRBA
(``kinematics.hpp``), the closed-chain IK (``ik.hpp``), the object and the load distribution
(``payload.hpp``), planning (``plan.hpp``), feedback linearization (``control.hpp``) and the plant
(``plant.hpp``).

The Python modules above call the functions re-exported here, on the model packed by :func:`packed`: it
gathers each joint's parent, velocity index, type, axis, placement, inertia (mass, first moment, rotational
inertia at the joint origin) and armature, and the gravity, from the Pinocchio model; the compiled ``Model``
lays out its int and float rows (the layout is written in C++ only), as ``_core.frame_row`` and
``_core.hand_row`` lay out the frame and hand rows. The IK's parameters are an :data:`IkParams`, a plan's
fixed part a :data:`PlanProblem`; a kernel's :data:`Status` becomes the library's exception through
:func:`raise_for_status`. A packed model is a snapshot of the Pinocchio model; :func:`current` gives the packed
form of a model as it is now (a cache keyed on the model object, each hit checked exactly against the
snapshot, see :data:`MODEL_CHECK`).
"""

from __future__ import annotations

import importlib
import logging
import os
import weakref
from dataclasses import dataclass, field
from functools import partial

import numpy as np
import pinocchio as pin

from daejnea.core.checks import check_array, frame_id
from daejnea.core.errors import (
    NumericalError,
    ParameterError,
    SingularConfiguration,
    UnreachableTrajectory,
    UnsupportedJoint,
)

#: The x86-64-v3 features the ``_core_avx2`` build uses (Linux ``/proc/cpuinfo`` names).
_X86_64_V3 = {"avx", "avx2", "bmi1", "bmi2", "f16c", "fma", "movbe", "xsave", "abm"}


def _cpu_runs_avx2() -> bool:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("flags"):
                    return _X86_64_V3 <= set(line.split(":", 1)[1].split())
    except OSError:
        pass
    return False


def _load_core():
    """The compiled module: ``_core_avx2`` where it was built and the CPU runs it, else ``_core``.

    ``DAEJNEA_KERNELS`` = ``baseline`` or ``avx2`` forces one (``auto``, the default, chooses).
    """
    choice = os.environ.get("DAEJNEA_KERNELS", "auto").strip().lower() or "auto"
    if choice not in ("auto", "baseline", "avx2"):
        raise ParameterError(f"environment variable DAEJNEA_KERNELS={choice!r}: expected auto, baseline or avx2")
    if choice == "avx2" or (choice == "auto" and _cpu_runs_avx2()):
        try:
            return importlib.import_module("daejnea._kernels._core_avx2"), "avx2"
        except ImportError:
            if choice == "avx2":
                raise
    return importlib.import_module("daejnea._kernels._core"), "baseline"


_core, VARIANT = _load_core()
_log = logging.getLogger(__name__)


def _load_reader():
    """The in-place reader of a ``pinocchio.Model`` (``_pinocchio``, pinocchio_model.cpp) if it was built against
    the Pinocchio this process runs (it reads Pinocchio's memory layout), else None."""
    try:
        reader = importlib.import_module("daejnea._kernels._pinocchio")
    except ImportError as exc:
        _log.info("daejnea._kernels._pinocchio unavailable (%s): packed models are checked by Model ==", exc)
        return None
    if reader.PINOCCHIO_VERSION != pin.__version__:
        _log.info("daejnea._kernels._pinocchio was built against Pinocchio %s, this is %s: packed models are "
                  "checked by Model ==", reader.PINOCCHIO_VERSION, pin.__version__)
        return None
    return reader


_reader = _load_reader()
#: How :func:`current` checks a Pinocchio model against the snapshot its packed form was made from:
#: "in place" (the model's C++ object read by ``_pinocchio``) or "Model ==" (Pinocchio's own comparison).
MODEL_CHECK = "in place" if _reader is not None else "Model =="
#: Which build of the kernels this process runs: "avx2" or "baseline".
H_N, NF = _core.H_N, _core.NF
#: The compiler (and its version) that built the kernels.
COMPILER = _core.COMPILER
Controller, Plant = _core.Controller, _core.Plant
crba, forces, frame_motion, grasp_series = _core.crba, _core.forces, _core.frame_motion, _core.grasp_series
hand_velocities, ik_step, log6 = _core.hand_velocities, _core.ik_step, _core.log6
motion_forces = _core.motion_forces
#: The parameters of one closed-chain IK sample (ik.hpp), keyword-constructed: ``IkParams(h=..., project=...,
#: levels=..., target=..., tol=..., max_newton=..., threshold=..., paper=..., want_sigma=...)``.
IkParams = _core.IkParams
#: The fixed part of a DA-EJNEA plan (plan.hpp); its ``samples(...)`` runs a chunk of samples.
PlanProblem = _core.PlanProblem
rnea, rnea_batch, rotation_series, wrench = _core.rnea, _core.rnea_batch, _core.rotation_series, _core.wrench
ejnea, ejnea_result = _core.ejnea, _core.ejnea_result
#: The compiled closed loop (loop.hpp): a run (``closed_loop``), its control laws (``Law``: ``RobustLaw``,
#: ``FLLaw``, ``CTLaw``, ``PassivityLaw``), its sensing chain (``Sensor``) and model observer (``Observer``).
closed_loop, Law, RobustLaw, FLLaw, CTLaw = _core.closed_loop, _core.Law, _core.RobustLaw, _core.FLLaw, _core.CTLaw
PassivityLaw = _core.PassivityLaw
Sensor, Observer = _core.Sensor, _core.Observer
#: What a kernel reports (status.hpp), an :class:`enum.IntEnum`: OK (0), NON_FINITE, SINGULAR, UNCONVERGED,
#: FALLBACK.
Status = _core.Status


__all__ = [
    "COMPILER", "H_N", "NF", "VARIANT", "SUPPORTED_JOINTS", "Controller", "IkParams",
    "PackedFrame", "PackedModel", "Plant", "PlanProblem", "Status", "contiguous_rows", "crba",
    "ejnea", "ejnea_result", "forces", "frame", "frame_motion", "grasp_series", "hand_rows", "hand_velocities", "ik_step",
    "log6", "motion_forces", "packed", "raise_for_status", "rnea", "rnea_batch",
    "current", "MODEL_CHECK", "closed_loop", "Law", "RobustLaw", "FLLaw", "CTLaw", "PassivityLaw", "Sensor",
    "Observer",
    "rotation_series", "wrench", "wrench_rows",
]

#: Per status: the exception and the end of its message (after the name of what failed).
_STATUS_ERRORS = {
    Status.NON_FINITE: (NumericalError,
                        "met a non-finite value (the state is far outside the model's range)"),
    Status.SINGULAR: (SingularConfiguration,
                      "met a singular matrix: the hands' Jacobians or the object's inertia are degenerate"),
    Status.UNCONVERGED: (UnreachableTrajectory, "did not converge onto the closure"),
    Status.FALLBACK: (NumericalError,
                      "could not take the step (a hand error angle near pi or a singular Newton step)"),
}


def raise_for_status(status: int, what: str) -> None:
    """Raise the library's exception for a kernel's ``status`` (a :data:`Status`; nothing for ``Status.OK``).

    ``what`` names the computation that failed (the message starts with it): NON_FINITE and FALLBACK raise
    :class:`~daejnea.core.errors.NumericalError`, SINGULAR :class:`~daejnea.core.errors.SingularConfiguration`,
    UNCONVERGED :class:`~daejnea.core.errors.UnreachableTrajectory`.
    """
    status = Status(int(status))
    if status == Status.OK:
        return
    exc, message = _STATUS_ERRORS[status]
    raise exc(f"{what} {message}")


_REVOLUTE = {"JointModelRX": (1, 0, 0), "JointModelRY": (0, 1, 0), "JointModelRZ": (0, 0, 1)}
_PRISMATIC = {"JointModelPX": (1, 0, 0), "JointModelPY": (0, 1, 0), "JointModelPZ": (0, 0, 1)}
#: The Pinocchio joint types the kernels handle (every 1-DoF joint with nq = nv = 1).
SUPPORTED_JOINTS = (
    "JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned",
    "JointModelPX", "JointModelPY", "JointModelPZ", "JointModelPrismaticUnaligned",
)


@dataclass(frozen=True, eq=False)
class PackedFrame:
    """A frame for the kernels: its parent ``joint``, ``chain`` ([joint, supporting joints base to tip]),
    ``ff`` (12,) its placement in the joint (rotation row-major, translation), ``head`` (6,) the first row of
    a packed wrench at it, ``flags`` (nj,) uint8: 1 for the joints that move it."""

    joint: int
    chain: np.ndarray
    ff: np.ndarray
    head: np.ndarray
    flags: np.ndarray


@dataclass(frozen=True, eq=False)
class PackedModel:
    """A Pinocchio model flattened for the kernels (row 0 is the universe)."""

    model: pin.Model          # a copy of the Pinocchio model packed (frames are looked up in it)
    ip: np.ndarray            # (nj, 3) int64
    fp: np.ndarray            # (nj, NF) float64
    nv: int
    core: object              # the compiled model the kernels take (ip and fp are views of its rows)
    frames: dict = field(default_factory=dict)  # frame name -> PackedFrame

    @property
    def nj(self) -> int:
        return self.ip.shape[0]


def packed(model: pin.Model) -> PackedModel:
    """The packed form of ``model`` (a snapshot). Raises :class:`~daejnea.core.errors.UnsupportedJoint`."""
    if not isinstance(model, pin.Model):
        raise TypeError(f"expected a pinocchio.Model, got {type(model).__name__}")
    nj = model.njoints
    # per joint its named parts; the rows are laid out in C++ (spatial.hpp: pack_joint)
    parents, vidx, revolute = np.zeros(nj, np.int64), np.zeros(nj, np.int64), np.zeros(nj, np.int64)
    axis, R, p = np.zeros((nj, 3)), np.tile(np.eye(3), (nj, 1, 1)), np.zeros((nj, 3))
    mass, mc, Io, armature = np.zeros(nj), np.zeros((nj, 3)), np.zeros((nj, 3, 3)), np.zeros(nj)
    gravity = np.zeros(6)
    parts = (parents, vidx, revolute, axis, R, p, mass, mc, Io, armature, gravity)
    bad = _reader.parts(model, *parts) if _reader is not None else _parts(model, *parts)
    if bad:
        raise UnsupportedJoint(model.names[bad], model.joints[bad].shortname(), SUPPORTED_JOINTS)
    core = _core.Model(*parts)
    return PackedModel(model.copy(), core.ip, core.fp, model.nv, core)


def _parts(model: pin.Model, parents, vidx, revolute, axis, R, p, mass, mc, Io, armature, gravity) -> int:
    """Each joint's parts for the packed model, read in Python (as ``_pinocchio.parts`` reads them in C++, where
    it is available): 0, or the index of the first joint that is not 1-DoF revolute or prismatic."""
    model_armature = np.array(model.armature, float)
    for i in range(1, model.njoints):
        jm = model.joints[i]
        kind = jm.shortname()
        if kind in _REVOLUTE or kind == "JointModelRevoluteUnaligned":
            revolute[i] = 1
            axis[i] = _REVOLUTE[kind] if kind in _REVOLUTE else np.array(jm.extract().axis)
        elif kind in _PRISMATIC or kind == "JointModelPrismaticUnaligned":
            axis[i] = _PRISMATIC[kind] if kind in _PRISMATIC else np.array(jm.extract().axis)
        else:
            return i
        parents[i], vidx[i] = model.parents[i], model.idx_vs[i]
        M = model.jointPlacements[i]
        R[i], p[i] = M.rotation, M.translation
        I6 = model.inertias[i].matrix()  # [[m 1, -m [c]x], [m [c]x, I_o]]
        mass[i], mc[i], Io[i] = I6[0, 0], (I6[5, 1], I6[3, 2], I6[4, 0]), I6[3:, 3:]
        armature[i] = model_armature[vidx[i]]
    gravity[:] = model.gravity.vector
    return 0


#: Per Pinocchio model object (by id): a weak reference to it and its packed form (see current).
_CURRENT: dict[int, tuple[weakref.ref, PackedModel]] = {}


def _forget(key: int, ref: weakref.ref) -> None:
    """Drop the entry of a model that no longer exists (its weak reference's callback)."""
    hit = _CURRENT.get(key)
    if hit is not None and hit[0] is ref:
        del _CURRENT[key]


def current(model: pin.Model, frames: bool = True) -> PackedModel:
    """The packed form of ``model`` as it is now: the one made at an earlier call if the model is still exactly
    what it was then, else packed anew (and kept for the next call).

    The cache is keyed on the model object (held weakly: an entry goes with its model) and every hit is
    checked exactly, never by a tolerance: each part of the model the packed form is read from (joints with
    their kinds, axes and velocity indices, parents, placements, inertias, armature, gravity) and, with
    ``frames`` (for a caller that reads a frame: :func:`frame`, :func:`wrench_rows`), the frames' names,
    parent joints and placements and the joints' supports, is compared with the snapshot taken at packing (:data:`MODEL_CHECK`).
    A model edited in place is therefore packed again at its next use. Raises as :func:`packed`.
    """
    key = id(model)
    hit = _CURRENT.get(key)
    if hit is not None:
        ref, arr = hit
        if ref() is model and (_reader.same(model, arr.model, frames) if _reader is not None
                               else model == arr.model):
            return arr
    arr = packed(model)
    try:
        _CURRENT[key] = (weakref.ref(model, partial(_forget, key)), arr)
    except TypeError:  # a model type without weak references: packed at each call
        pass
    return arr


def frame(arr: PackedModel, name: str) -> PackedFrame:
    """Parent joint, supporting chain and placement of a frame (cached on the packed model)."""
    hit = arr.frames.get(name) if isinstance(name, str) else None
    if hit is not None:
        return hit
    model = arr.model
    fr = model.frames[frame_id(model, name)]
    j = int(fr.parentJoint)
    chain = np.array([j] + list(model.supports[j])[1:], np.int64)
    ff, head = np.empty(12), np.empty(6)
    _core.frame_row(np.ascontiguousarray(fr.placement.rotation, dtype=float),
                    np.ascontiguousarray(fr.placement.translation, dtype=float), j, ff, head)  # spatial.hpp
    flags = np.zeros(arr.nj, np.uint8)
    flags[chain[1:]] = 1
    hit = PackedFrame(j, chain, ff, head, flags)
    arr.frames[name] = hit
    return hit


def hand_rows(arr: PackedModel, frames, placements=None) -> tuple[np.ndarray, np.ndarray]:
    """``(hands (2, H_N), ii (2, 1 + nj))`` of two frames for the closed-chain kernels.

    hands: per frame its placement in its joint, then (with ``placements = (aMo, bMo)``, the object in
    each hand's frame) ``cMk = kMo^-1`` and ``r_k`` in object axes (hand origin to object origin); ii: per
    frame its joint, then 1 for the joints that move it.
    """
    hands = np.zeros((2, H_N))
    ii = np.zeros((2, 1 + arr.nj), np.int64)
    for e, name in enumerate(frames):
        fr = frame(arr, name)
        kMo = None if placements is None else np.ascontiguousarray(placements[e], dtype=float)
        _core.hand_row(fr.ff, kMo, hands[e])  # ik.hpp
        ii[e, 0] = fr.joint
        ii[e, 1:] = fr.flags
    return hands, ii


_F8 = np.dtype(np.float64)


def contiguous_rows(a, nv: int, lo: int, hi: int) -> bool:
    """True if ``a`` already is a C-contiguous float64 ``(rows, nv)`` array with ``lo <= rows <= hi``: the
    kernels take it as it is (they check for NaN and infinity themselves)."""
    if type(a) is not np.ndarray or a.dtype is not _F8 or a.ndim != 2:
        return False
    r, c = a.shape
    return c == nv and lo <= r <= hi and a.flags.c_contiguous


_NO_WRENCH: dict[int, np.ndarray] = {}


def wrench_rows(arr: PackedModel, wrenches, K: int, full_check: bool = False) -> np.ndarray:
    """The wrenches for the recursion, ``(n, K+2, 6)``: per frame ``[its origin in its body, body index, 0, 0]``
    then ``W .. W^(K)``. ``wrenches``: mapping frame name -> ``(K+1, 6)`` (or None / empty);
    ``full_check``: validate every array (else only those not already float64 of the right shape)."""
    if not wrenches:
        out = _NO_WRENCH.get(K)
        if out is None:
            out = _NO_WRENCH[K] = np.zeros((0, K + 2, 6))
        return out
    wf = np.empty((len(wrenches), K + 2, 6))
    for e, (name, w) in enumerate(wrenches.items()):
        wf[e, 0] = frame(arr, name).head
        if full_check or type(w) is not np.ndarray or w.shape != (K + 1, 6):
            w = check_array(f"wrenches[{name!r}]", w, (K + 1, 6))
        wf[e, 1:] = w
    return wf
