"""The losses of an elastic drive: spring damping and the friction of a harmonic drive, per joint.

:class:`JointLosses` is the record that a robot file's ``[elastic.default]`` and
``[elastic.joints.NAME]`` tables hold beside K and B, that the plant integrates and that the
controllers' model carries. With the motor velocity ``w = theta'`` [rad/s] and the elastic torque
``tau_e = K (theta - q) + D (theta' - q')`` [N m]:

* spring damping ``D`` [N m s/rad] enters ``tau_e`` above;
* while the motor slides (``w != 0``) the friction torque on it is

  ``f(w) = b w + sign(w) (c + (s - c) exp(-(w / v_s)^2) + mu_L |tau_e|)``

  with ``b`` the viscous coefficient [N m s/rad], ``c`` the Coulomb level [N m], ``s >= c`` the
  static (breakaway) level [N m], ``v_s > 0`` the Stribeck velocity [rad/s] and ``mu_L >= 0`` the
  load-dependent coefficient [-] (the friction of a harmonic drive grows with its transmitted
  torque);
* while it sticks (``w = 0``) the friction torque is whatever holds it at rest, up to the breakaway
  torque ``s + mu_L |tau_e|``: it breaks away when the net torque exceeds that.

All entries are scalars (every joint) or (nv,) arrays in the model's velocity order. ``static_friction``
``None`` means "equal to ``coulomb``" (no stiction beyond the Coulomb level, no Stribeck dip).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from daejnea.config.schema import describe, floats, param
from daejnea.core.errors import ParameterError, ShapeError

__all__ = ["JointLosses", "LossVectors"]

_FIELDS = ("spring_damping", "viscous", "coulomb", "static_friction", "stribeck_velocity", "load_friction")


def _entries(name: str, value) -> np.ndarray:
    try:
        a = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ShapeError(f"JointLosses.{name}: expected a number or a 1-D array of numbers, got {value!r}") from None
    if a.ndim > 1:
        raise ShapeError(f"JointLosses.{name}: expected a scalar or a 1-D array, got shape {a.shape}")
    return a


def _check(name: str, a: np.ndarray, unit: str, *, positive: bool = False) -> None:
    ok = np.isfinite(a) & ((a > 0.0) if positive else (a >= 0.0))
    bad = np.flatnonzero(~np.atleast_1d(ok))
    if bad.size:
        i = int(bad[0])
        where = "" if a.ndim == 0 else f"[{i}]"
        value = float(np.atleast_1d(a)[i])
        raise ParameterError(f"JointLosses.{name}{where} = {value} {unit}: must be finite and "
                             f"{'> 0' if positive else '>= 0'}")


@dataclass(frozen=True)
class LossVectors:
    """:class:`JointLosses` resolved to read-only (nv,) arrays (``static_friction`` filled in)."""

    spring_damping: np.ndarray
    viscous: np.ndarray
    coulomb: np.ndarray
    static_friction: np.ndarray
    stribeck_velocity: np.ndarray
    load_friction: np.ndarray

    @property
    def has_friction(self) -> bool:
        """Whether any joint has viscous, Coulomb or static friction."""
        return bool(np.any(self.viscous) or np.any(self.coulomb) or np.any(self.static_friction))

    def sliding(self, w, tau_e) -> np.ndarray:
        """The friction torque ``f(w)`` [N m] of a sliding motor (module docstring), (nv,) for (nv,) inputs.
        At ``w = 0`` it gives the viscous part only (0): sticking is the integrator's to resolve."""
        w = np.asarray(w, float)
        level = (self.coulomb + (self.static_friction - self.coulomb) * np.exp(-(w / self.stribeck_velocity) ** 2)
                 + self.load_friction * np.abs(tau_e))
        return self.viscous * w + np.sign(w) * level

    def breakaway(self, tau_e) -> np.ndarray:
        """The breakaway torque ``s + mu_L |tau_e|`` [N m]: a motor at rest stays there while the net
        torque on it is at most this."""
        return self.static_friction + self.load_friction * np.abs(tau_e)


@dataclass(frozen=True, eq=False)
class JointLosses:
    """Spring damping and drive friction per joint (the module docstring gives the model). Zero by default."""

    spring_damping: float | np.ndarray = param(
        0.0, kind="number", unit="N m s/rad", minimum=">= 0", plain=floats,
        help="spring damping D: tau_e = K (theta - q) + D (theta' - q')")
    viscous: float | np.ndarray = param(0.0, kind="number", unit="N m s/rad", minimum=">= 0", plain=floats,
                                        help="viscous friction on the motor")
    coulomb: float | np.ndarray = param(0.0, kind="number", unit="N m", minimum=">= 0", plain=floats,
                                        help="Coulomb friction level on the motor")
    static_friction: float | np.ndarray | None = param(
        None, kind="number", unit="N m", minimum=">= 0", plain=lambda v: None if v is None else floats(v),
        help="breakaway (static) friction, >= coulomb (default: coulomb)")
    stribeck_velocity: float | np.ndarray = param(
        0.05, kind="number", unit="rad/s", minimum="> 0", plain=floats,
        help="Stribeck velocity: the static level decays to Coulomb as exp(-(w/v_s)^2)")
    load_friction: float | np.ndarray = param(
        0.0, kind="number", unit="", minimum=">= 0", plain=floats,
        help="load-dependent friction: adds load_friction |tau_e| to the Coulomb and static levels")

    def __post_init__(self):
        units = {"spring_damping": "N m s/rad", "viscous": "N m s/rad", "coulomb": "N m", "static_friction": "N m",
                 "stribeck_velocity": "rad/s", "load_friction": ""}
        for name in _FIELDS:
            value = getattr(self, name)
            if value is None:
                continue
            a = _entries(name, value)
            _check(name, a, units[name], positive=name == "stribeck_velocity")
            a.setflags(write=False)
            object.__setattr__(self, name, float(a) if a.ndim == 0 else a)
        if self.static_friction is not None:
            s, c = np.broadcast_arrays(np.asarray(self.static_friction, float), np.asarray(self.coulomb, float))
            below = np.flatnonzero(np.atleast_1d(s < c))
            if below.size:
                i = int(below[0])
                where = "" if s.ndim == 0 else f"[{i}]"
                raise ParameterError(
                    f"JointLosses.static_friction{where} = {float(np.atleast_1d(s)[i])} N m is below the Coulomb level "
                    f"{float(np.atleast_1d(c)[i])} N m: the breakaway torque must be >= coulomb")

    def __eq__(self, other):
        if not isinstance(other, JointLosses):
            return NotImplemented
        return all((getattr(self, n) is None and getattr(other, n) is None)
                   or (getattr(self, n) is not None and getattr(other, n) is not None
                       and np.array_equal(getattr(self, n), getattr(other, n))) for n in _FIELDS)

    __hash__ = None  # type: ignore[assignment]  # arrays are not hashable

    @property
    def active(self) -> bool:
        """Whether any loss is nonzero."""
        return any(getattr(self, n) is not None and np.any(np.asarray(getattr(self, n)) != 0.0)
                   for n in ("spring_damping", "viscous", "coulomb", "static_friction", "load_friction"))

    def vectors(self, nv: int) -> LossVectors:
        """Every field as a read-only (nv,) array (:class:`ShapeError` on a length mismatch)."""
        out = {}
        for name in _FIELDS:
            value = self.coulomb if name == "static_friction" and self.static_friction is None else getattr(self, name)
            a = np.asarray(value, float)
            if a.ndim == 0:
                a = np.full(nv, float(a))
            elif a.shape != (nv,):
                raise ShapeError(f"JointLosses.{name}: has {a.shape[0]} entries, the model has nv = {nv}")
            a = np.array(a)
            a.setflags(write=False)
            out[name] = a
        return LossVectors(**out)

    def resolve(self, nv: int) -> JointLosses:
        """The same losses with every field an (nv,) array (``static_friction`` None stays None)."""
        v = self.vectors(nv)
        return JointLosses(**{n: getattr(v, n) for n in _FIELDS
                              if n != "static_friction" or self.static_friction is not None})

    def scaled(self, **factors) -> JointLosses:
        """The losses with each named field multiplied by its factor (> 0; a scalar or an (nv,) array),
        e.g. the model spread of a robustness study. ``static_friction``'s factor scales its excess over
        the Coulomb level (``s' = c' + f (s - c)``), so that it stays >= ``coulomb``."""
        unknown = set(factors) - set(_FIELDS)
        if unknown:
            raise ParameterError(f"JointLosses.scaled: unknown field(s) {sorted(unknown)}; valid: {', '.join(_FIELDS)}")
        for name, f in factors.items():
            f = np.asarray(f, float)
            if not np.all(np.isfinite(f) & (f > 0)):
                raise ParameterError(f"JointLosses.scaled: the factor of {name} = {f.tolist()} must be finite and > 0")
        out = {n: getattr(self, n) for n in _FIELDS}
        for name, f in factors.items():
            if name != "static_friction":
                out[name] = np.asarray(getattr(self, name), float) * np.asarray(f, float)
        if self.static_friction is not None:
            excess = np.asarray(self.static_friction, float) - np.asarray(self.coulomb, float)
            out["static_friction"] = (np.asarray(out["coulomb"], float)
                                      + excess * np.asarray(factors.get("static_friction", 1.0), float))
        return JointLosses(**out)

    def describe(self) -> dict:
        return describe(self)
