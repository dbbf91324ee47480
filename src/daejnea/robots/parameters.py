"""Physical parameters of an elastic dual arm: elastic joints, rigid bodies, the carried payload.

* :class:`ElasticJoints`: Spong's reduced elastic-joint model, eqs (14), (24)-(26) of the paper:
  ``tau_e = K (theta - q)``, ``B theta'' + tau_e = tau`` (stiffness ``K``, motor inertia ``B``).
* :class:`BodyParameters` and :func:`validate_inertia`: the mass properties of one rigid body and
  the check that they are physical (positive mass, positive-definite inertia, triangle inequality).
* :class:`Payload`: the rigidly grasped object of eq (48) (mass, centre of mass, inertia, a box for
  display).

Units are SI throughout: [m], [rad], [kg], [kg m^2], [N m/rad].
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from daejnea.core.checks import check_array
from daejnea.core.errors import InertiaError, ParameterError, ShapeError
from daejnea.robots.losses import JointLosses

__all__ = ["BodyParameters", "ElasticJoints", "Payload", "validate_inertia"]


def readonly(a) -> np.ndarray:
    """A read-only float copy of ``a``."""
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


def _parameter_error(message: str, field_name: str, index: int | None, value: float) -> ParameterError:
    """A :class:`ParameterError` that also carries the offending entry: ``field`` (the field's name),
    ``index`` (its index, None for a scalar) and ``value``, for a caller to name where it came from."""
    exc = ParameterError(message)
    exc.field, exc.index, exc.value = field_name, index, value
    return exc


def _positive_parameter(owner: str, field_name: str, value, unit: str):
    """``value`` as a float (scalar) or read-only (n,) array, every entry finite and > 0 (else a
    :class:`ParameterError` with the entry's ``field``, ``index`` and ``value``)."""
    if np.ndim(value) == 0:
        try:
            x = float(value)
        except (TypeError, ValueError):
            raise ShapeError(f"{owner}.{field_name}: expected a number or an array, got {value!r}") from None
        if not (math.isfinite(x) and x > 0):
            raise _parameter_error(f"{owner}.{field_name} = {x} {unit}: must be finite and > 0", field_name,
                                   None, x)
        return x
    if np.ndim(value) != 1:
        raise ShapeError(f"{owner}.{field_name}: expected a scalar or a 1-D array, got shape {np.shape(value)}")
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ShapeError(f"{owner}.{field_name}: cannot convert {value!r} to a numeric array") from None
    bad = np.flatnonzero(~(np.isfinite(arr) & (arr > 0)))
    if bad.size:
        i = int(bad[0])
        raise _parameter_error(f"{owner}.{field_name}[{i}] = {arr[i]} {unit}: must be finite and > 0",
                               field_name, i, float(arr[i]))
    return readonly(arr)


@dataclass(frozen=True, eq=False)
class ElasticJoints:
    """Spong's elastic-joint parameters, eqs (14), (24)-(26): ``tau_e = K (theta - q)``,
    ``B theta'' + tau_e = tau``.

    ``stiffness`` K [N m/rad] and ``motor_inertia`` B [kg m^2] (motor inertia reflected to the
    link side) are scalars (the same for every joint) or arrays of shape (nv,), in the model's
    velocity order. Every entry must be finite and > 0 (:class:`ParameterError` otherwise).
    ``losses``: the drives' spring damping and friction (:class:`~daejnea.robots.losses.JointLosses`,
    default lossless), what the plant integrates by default and the controllers' model compensates.
    """

    stiffness: float | np.ndarray
    motor_inertia: float | np.ndarray
    losses: JointLosses = field(default_factory=JointLosses)
    _vectors: dict[int, tuple[np.ndarray, np.ndarray]] = field(
        default_factory=dict, init=False, repr=False, compare=False)  # nv -> (K, B), what the kernels take

    def __post_init__(self):
        object.__setattr__(
            self, "stiffness", _positive_parameter("ElasticJoints", "stiffness", self.stiffness, "N m/rad")
        )
        object.__setattr__(
            self,
            "motor_inertia",
            _positive_parameter("ElasticJoints", "motor_inertia", self.motor_inertia, "kg m^2"),
        )
        if not isinstance(self.losses, JointLosses):
            raise ParameterError(f"ElasticJoints.losses: expected a JointLosses, got {type(self.losses).__name__}")

    def __eq__(self, other):
        if not isinstance(other, ElasticJoints):
            return NotImplemented
        return bool(
            np.array_equal(self.stiffness, other.stiffness)
            and np.array_equal(self.motor_inertia, other.motor_inertia)
            and self.losses == other.losses
        )

    __hash__ = None  # type: ignore[assignment]  # arrays are not hashable

    @staticmethod
    def _vector(name: str, value, nv: int) -> np.ndarray:
        if np.ndim(value) == 0:
            return readonly(np.full(nv, float(value)))
        if value.shape != (nv,):
            raise ShapeError(f"ElasticJoints.{name}: has {value.shape[0]} entries, the model has nv = {nv}")
        return value

    def stiffness_vector(self, nv: int) -> np.ndarray:
        """K as an (nv,) array [N m/rad] (a scalar is broadcast; :class:`ShapeError` on a length mismatch)."""
        return self._vector("stiffness", self.stiffness, nv)

    def motor_inertia_vector(self, nv: int) -> np.ndarray:
        """B as an (nv,) array [kg m^2] (a scalar is broadcast; :class:`ShapeError` on a length mismatch)."""
        return self._vector("motor_inertia", self.motor_inertia, nv)

    def vectors(self, nv: int) -> tuple[np.ndarray, np.ndarray]:
        """``(K, B)`` as read-only (nv,) arrays (computed once per nv)."""
        out = self._vectors.get(nv)
        if out is None:
            out = self._vectors[nv] = (self.stiffness_vector(nv), self.motor_inertia_vector(nv))
        return out

    def resolve(self, nv: int) -> ElasticJoints:
        """The same parameters with every field (the losses' too) as (nv,) arrays."""
        return ElasticJoints(self.stiffness_vector(nv), self.motor_inertia_vector(nv), self.losses.resolve(nv))

    def scaled(self, stiffness_factor=1.0, motor_inertia_factor=1.0) -> ElasticJoints:
        """K and B multiplied by the given factors (> 0; scalars or (nv,) arrays), e.g. for robustness studies
        (the losses are kept; :meth:`~daejnea.robots.losses.JointLosses.scaled` scales them)."""
        factors = (("stiffness_factor", stiffness_factor), ("motor_inertia_factor", motor_inertia_factor))
        for name, f in factors:
            f = np.asarray(f, float)
            if not np.all(np.isfinite(f) & (f > 0)):
                raise ParameterError(f"ElasticJoints.scaled: {name} = {f.tolist()} must be finite and > 0")
        return ElasticJoints(self.stiffness * np.asarray(stiffness_factor, float),
                             self.motor_inertia * np.asarray(motor_inertia_factor, float), self.losses)


def validate_inertia(mass, inertia, where: str) -> None:
    """Raise :class:`InertiaError` unless (mass, inertia) is a physically valid rigid body.

    Valid: ``mass`` > 0 [kg]; ``inertia`` (3, 3) [kg m^2] about the centre of mass, symmetric,
    positive definite, and its principal moments ``I1 <= I2 <= I3`` satisfy the triangle
    inequality ``I3 <= I1 + I2`` (up to a relative tolerance of 1e-9). ``where`` names the body
    in the message.
    """
    valid = (
        "valid: mass > 0 and a symmetric, positive-definite inertia about the centre of mass whose "
        "principal moments satisfy the triangle inequality (each <= the sum of the other two)"
    )
    try:
        m = float(mass)
    except (TypeError, ValueError):
        raise InertiaError(f"{where}: mass {mass!r} is not a number; {valid}") from None
    if not (math.isfinite(m) and m > 0):
        raise InertiaError(f"{where}: mass {m} kg is not > 0; {valid}")
    try:
        inertia = check_array(f"{where}: inertia", inertia, (3, 3))
    except ShapeError as exc:
        raise InertiaError(f"{exc}; {valid}") from None
    shown = np.array2string(inertia, precision=6, separator=", ").replace("\n", "")
    scale = max(float(np.abs(inertia).max()), np.finfo(float).tiny)
    if np.abs(inertia - inertia.T).max() > 1e-9 * scale:
        raise InertiaError(f"{where}: inertia {shown} kg m^2 is not symmetric (mass {m} kg); {valid}")
    moments = np.linalg.eigvalsh(0.5 * (inertia + inertia.T))
    moments_shown = np.array2string(moments, precision=6, separator=", ")
    if moments[0] <= 0:
        raise InertiaError(
            f"{where}: inertia {shown} kg m^2 is not positive definite (principal moments "
            f"{moments_shown}, mass {m} kg); {valid}"
        )
    if moments[2] > moments[0] + moments[1] + 1e-9 * moments[2]:
        raise InertiaError(
            f"{where}: inertia {shown} kg m^2 violates the triangle inequality (principal moments "
            f"{moments_shown}: {moments[2]:.6g} > {moments[0]:.6g} + {moments[1]:.6g}, mass {m} kg); {valid}"
        )


@dataclass(frozen=True, eq=False)
class BodyParameters:
    """Mass properties of one rigid body.

    ``mass`` [kg]; ``com`` (3,) centre of mass in the body frame [m]; ``inertia`` (3, 3) about the
    centre of mass, axes parallel to the body frame [kg m^2]. Arrays are read-only.
    """

    mass: float
    com: np.ndarray
    inertia: np.ndarray

    def __post_init__(self):
        object.__setattr__(self, "mass", float(self.mass))
        object.__setattr__(self, "com", readonly(check_array("com", self.com, (3,))))
        object.__setattr__(self, "inertia", readonly(check_array("inertia", self.inertia, (3, 3))))


def _zeros3() -> np.ndarray:
    return readonly(np.zeros(3))


@dataclass(frozen=True, eq=False)
class Payload:
    """The rigidly grasped object of eq (48).

    ``mass`` [kg] > 0; ``inertia`` (3, 3) [kg m^2] about the centre of mass, axes of the object
    frame; ``size`` (3,) edge lengths [m] of a box used for display only, centred on the centre of
    mass with its edges along the object frame's axes; ``com`` (3,) the centre of mass in the object
    frame [m] (default the object frame's origin). Validated with :func:`validate_inertia`.
    """

    mass: float
    inertia: np.ndarray
    size: np.ndarray
    com: np.ndarray = field(default_factory=_zeros3)

    def __post_init__(self):
        validate_inertia(self.mass, self.inertia, "Payload")
        object.__setattr__(self, "mass", float(self.mass))
        object.__setattr__(self, "inertia", readonly(self.inertia))
        size = check_array("Payload.size", self.size, (3,))
        if np.any(size <= 0):
            raise ParameterError(f"Payload.size = {size.tolist()} m: every edge length must be > 0")
        object.__setattr__(self, "size", readonly(size))
        object.__setattr__(self, "com", readonly(check_array("Payload.com", self.com, (3,))))

    def __eq__(self, other):
        if not isinstance(other, Payload):
            return NotImplemented
        return bool(
            self.mass == other.mass
            and np.array_equal(self.inertia, other.inertia)
            and np.array_equal(self.size, other.size)
            and np.array_equal(self.com, other.com)
        )

    __hash__ = None  # type: ignore[assignment]  # arrays are not hashable

    @classmethod
    def uniform_box(cls, mass: float, size, com=(0.0, 0.0, 0.0)) -> Payload:
        """A homogeneous box of ``mass`` [kg] and edge lengths ``size`` (3,) [m], centred on ``com``."""
        a, b, c = check_array("Payload.size", size, (3,))
        inertia = mass / 12.0 * np.diag([b * b + c * c, a * a + c * c, a * a + b * b])
        return cls(mass, inertia, np.array((a, b, c)), np.asarray(com, float))

    @property
    def spatial_inertia(self) -> pin.Inertia:
        """The object's spatial inertia in the object frame (centre of mass at ``com``)."""
        return pin.Inertia(self.mass, np.array(self.com), np.array(self.inertia))

    def scaled(self, mass_factor: float) -> Payload:
        """The same shape with mass and inertia multiplied by ``mass_factor`` (> 0)."""
        if not (math.isfinite(mass_factor) and mass_factor > 0):
            raise ParameterError(f"Payload.scaled: mass_factor = {mass_factor} must be finite and > 0")
        return Payload(self.mass * mass_factor, self.inertia * mass_factor, self.size, self.com)
