"""Parameters declared once: each dataclass field carries its unit, range and help.

A parameter dataclass declares its fields with :func:`param`; from those declarations come

- :func:`read_table`: a TOML table (:class:`~daejnea.config.toml.Table`) read into the keyword
  arguments of the dataclass, each value checked by its kind, range and unit with the table's
  one-line errors (which file, which key, which value, what is valid);
- :func:`describe`: the JSON-ready record of an instance (provenance, ``sweep.json``);
- :func:`keys`: the field names that a table, or an override, may set;
- :func:`field_default`: a field's default (the command line's help shows it).

``kind`` is what a TOML value must be: ``"number"`` (``minimum`` ``"> 0"`` or ``">= 0"``),
``"integer"`` (``>= minimum``), ``"string"`` (one of ``choices``) or ``"boolean"``; ``None``: the
field is not read from a table (its owner reads it, e.g. a nested table).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterable
from typing import Any

import numpy as np

__all__ = ["Param", "describe", "field_default", "floats", "keys", "param", "params", "plain", "read_table"]


@dataclasses.dataclass(frozen=True)
class Param:
    """What one field takes: ``kind`` (see the module docstring), ``unit`` (``"rad/s"``), ``minimum``
    (``"> 0"``, ``">= 0"`` for a number, an int for an integer), ``choices`` (a string's), ``help``
    (one line, for the command line and the docs), ``read`` (a custom ``read(table, key)`` instead of
    the kind's) and ``plain`` (a custom conversion for :func:`describe`)."""

    kind: str | None = None
    unit: str = ""
    minimum: Any = None
    choices: tuple[str, ...] | None = None
    help: str = ""
    read: Callable | None = None
    plain: Callable | None = None

    def __post_init__(self):
        if self.kind not in (None, "number", "integer", "string", "boolean"):
            raise ValueError(f"Param kind: {self.kind!r} is not number, integer, string or boolean")

    @property
    def unit_text(self) -> str:
        """`` [unit]`` or ``""``."""
        return f" [{self.unit}]" if self.unit else ""


def param(default: Any = dataclasses.MISSING, *, default_factory: Any = dataclasses.MISSING,
          kind: str | None = None, unit: str = "", minimum: Any = None, choices: Iterable[str] | None = None,
          help: str = "", read: Callable | None = None, plain: Callable | None = None) -> Any:
    """A dataclass field with its :class:`Param` (see the module docstring)."""
    spec = Param(kind, unit, minimum, None if choices is None else tuple(choices), help, read, plain)
    return dataclasses.field(default=default, default_factory=default_factory, metadata={"param": spec})


def params(cls) -> dict[str, Param]:
    """Every field of the dataclass ``cls`` (or instance) and its :class:`Param` (empty if undeclared)."""
    return {f.name: f.metadata.get("param", Param()) for f in dataclasses.fields(cls)}


def field_default(cls, name: str) -> Any:
    """The default of the field ``name`` of the dataclass ``cls`` (its ``default_factory()`` if it has one)."""
    f = next(f for f in dataclasses.fields(cls) if f.name == name)
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    return f.default


def keys(cls, *, readable: bool = False) -> tuple[str, ...]:
    """The fields of ``cls`` in their order; ``readable``: only those read from a table (with a kind)."""
    return tuple(k for k, p in params(cls).items()
                 if not readable or p.kind is not None or p.read is not None)


def _read(table, key: str, p: Param):
    if p.read is not None:
        return p.read(table, key)
    if p.kind == "number":
        return table.number(key, unit=p.unit, positive=p.minimum == "> 0", nonnegative=p.minimum == ">= 0")
    if p.kind == "integer":
        return table.integer(key, minimum=p.minimum)
    if p.kind == "string":
        return table.string(key, choices=p.choices)
    return table.boolean(key)


def read_table(table, cls, only: Iterable[str] | None = None) -> dict:
    """The keyword arguments of ``cls`` that ``table`` (a :class:`~daejnea.config.toml.Table`) gives,
    every value read and checked as its field declares (``only``: these fields; default every
    readable one). A key the table lacks is left out (the dataclass's default holds)."""
    wanted = keys(cls, readable=True) if only is None else tuple(only)
    spec = params(cls)
    return {k: _read(table, k, spec[k]) for k in wanted if k in table}


def plain(value):
    """``value`` as JSON takes it: a tuple or array as a list, a numpy scalar as a float, a complex
    number as its string, a dataclass with ``describe()`` as its record."""
    if hasattr(value, "describe") and dataclasses.is_dataclass(value):
        return value.describe()
    if isinstance(value, complex):
        return str(value)
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, (tuple, list)):
        return [plain(v) for v in value]
    return value


def floats(value):
    """A number or an array of numbers as a float or a list of floats (a :func:`describe` conversion)."""
    a = np.asarray(value, float)
    return float(a) if a.ndim == 0 else a.tolist()


def describe(obj, **first) -> dict:
    """The JSON-ready record of the parameter dataclass ``obj``: ``first`` (e.g. a type tag), then every
    field in its order, each as its ``plain`` converts it (by default :func:`plain`)."""
    out = dict(first)
    for k, p in params(obj).items():
        v = getattr(obj, k)
        out[k] = p.plain(v) if p.plain is not None else plain(v)
    return out
