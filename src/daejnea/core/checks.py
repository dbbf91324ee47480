"""Checks of the library's inputs: arrays (shape, finite values), frames by name, optional packages.

Each raises one of :mod:`daejnea.core.errors`' exceptions naming the offending input and what is valid.
"""

from __future__ import annotations

import math

from daejnea.core.errors import FrameNotFound, MissingDependency, ParameterError, ShapeError

__all__ = ["check_array", "check_measurements", "check_positive", "frame_id", "optional_import", "per_joint"]


def optional_import(module: str, extra: str, what: str):
    """``import module``, or raise :class:`MissingDependency` naming the extra that installs it."""
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError:
        raise MissingDependency(f"{what} needs the {module!r} package, which is not installed: "
                                f"pip install 'daejnea[{extra}]'") from None


def check_array(name: str, value, shape: tuple, *, dtype=float):
    """Return ``value`` as a contiguous float array of ``shape``, else raise :class:`ShapeError`.

    ``shape`` entries may be ``None`` (any length). NaN and infinity are rejected.
    """
    import numpy as np

    try:
        arr = np.ascontiguousarray(value, dtype=dtype)
    except (TypeError, ValueError) as exc:
        raise ShapeError(f"{name}: cannot convert to a numeric array ({exc})") from None
    if arr.ndim != len(shape) or any(s is not None and s != n for s, n in zip(shape, arr.shape, strict=True)):
        want = "(" + ", ".join("any" if s is None else str(s) for s in shape) + ")"
        raise ShapeError(f"{name}: expected shape {want}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))[0]
        raise ShapeError(f"{name}: non-finite value {arr[tuple(bad)]} at index {tuple(int(i) for i in bad)}")
    return arr


def check_positive(name: str, value, unit: str) -> float:
    """``value`` as a float, finite and > 0 [``unit``], else raise :class:`ParameterError`."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{name}: expected a number [{unit}], got {value!r}") from None
    if not (math.isfinite(x) and x > 0):
        raise ParameterError(f"{name}: must be a finite number > 0 [{unit}], got {value!r}")
    return x


def frame_id(model, name: str) -> int:
    """The id of frame ``name`` in the Pinocchio ``model``, else raise :class:`FrameNotFound` listing them."""
    if not isinstance(name, str) or not model.existFrame(name):
        raise FrameNotFound(str(name), [f.name for f in model.frames], _joint_frames(model))
    return model.getFrameId(name)


def _joint_frames(model) -> list[str]:
    import pinocchio as pin

    return [f.name for f in model.frames if f.type in (pin.FrameType.JOINT, pin.FrameType.FIXED_JOINT)]


def per_joint(name: str, value, nv: int):
    """``value``, a scalar or (nv,), as a finite (nv,) float array (a copy), else :class:`ShapeError`."""
    import numpy as np

    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        arr = np.full(nv, float(arr))
    return check_array(name, arr, (nv,)).copy()


def check_measurements(nv: int, *arrays) -> list:
    """The measurements ``q, dq, theta, dtheta`` as contiguous float arrays of nv finite values (else
    :class:`ShapeError`)."""
    import numpy as np

    out = []
    for name, a in zip(("q", "dq", "theta", "dtheta"), arrays, strict=True):
        a = np.ascontiguousarray(a, dtype=float)
        if a.shape != (nv,) or not np.all(np.isfinite(a)):
            raise ShapeError(f"{name}: expected {nv} finite values, got {a!r}")
        out.append(a)
    return out
