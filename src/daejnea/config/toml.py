"""Reading TOML files (robot files, scenario files) with one precise error per mistake.

:class:`Table` wraps one TOML table: it rejects unknown keys at once (listing the valid ones, so a
typo is caught before it turns into a "missing key" error) and reads each value with its type,
range and unit checked. Every error is a :class:`~daejnea.core.errors.ConfigFileError` subclass naming
the file, the table and key, the value and what is valid.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Iterable
from pathlib import Path
from typing import Any, Literal, overload

import numpy as np

from daejnea.core.errors import ConfigFileError

__all__ = ["Table", "read_toml"]


def read_toml(path, error: type[ConfigFileError]) -> tuple[dict, str]:
    """``(data, text)`` of a TOML file; ``error`` is raised (naming the file) if it cannot be read."""
    path = Path(path)
    if not path.is_file():
        raise error(path, None, "file not found" if not path.exists() else "not a regular file")
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise error(path, None, f"cannot read ({exc})") from None
    try:
        return tomllib.loads(text), text
    except tomllib.TOMLDecodeError as exc:
        raise error(path, None, f"not valid TOML ({exc})") from None


def _shown(value) -> str:
    return repr(value) if not isinstance(value, str) else f'"{value}"'


class Table:
    """One TOML table of file ``path``: ``data`` (a dict), its name ``name`` (``"[payload]"``, or ``""``
    for the top level), the keys it may hold (``keys``; None: any key, e.g. joint names)."""

    def __init__(self, path, data, name: str, keys: Iterable[str] | None, error: type[ConfigFileError]):
        self.path, self.name, self.error = Path(path), name, error
        if not isinstance(data, dict):
            raise error(path, name or "top level", f"expected a table, got {_shown(data)}")
        self.data = data
        if keys is not None:
            keys = tuple(keys)
            unknown = [k for k in data if k not in keys]
            if unknown:
                where = f"in {name}" if name else "at the top level"
                raise error(path, None, f"unknown key {unknown[0]!r} {where}; valid keys: {', '.join(keys)}")

    # ---- errors
    def where(self, key: str) -> str:
        return f"{self.name} {key}".strip() if self.name else key

    def fail(self, key: str, message: str) -> ConfigFileError:
        """The error for ``key`` of this table (to raise)."""
        value = self.data.get(key)
        shown = f" = {_shown(value)}" if key in self.data else ""
        return self.error(self.path, f"{self.where(key)}{shown}", message)

    def missing(self, key: str, what: str) -> ConfigFileError:
        return self.error(self.path, self.name or None, f"missing key {key!r} ({what})")

    # ---- values
    def __contains__(self, key: str) -> bool:
        return key in self.data

    def keys(self) -> list[str]:
        return list(self.data)

    def get(self, key: str, default=None):
        return self.data.get(key, default)

    # The overloads tell the checker what the values are: a required key, or one with a default, is never None.
    @overload
    def table(self, key: str, keys: Iterable[str] | None, *, required: Literal[True], what: str = ...) -> Table: ...
    @overload
    def table(self, key: str, keys: Iterable[str] | None, *, required: bool = ..., what: str = ...
              ) -> Table | None: ...
    def table(self, key: str, keys: Iterable[str] | None, *, required: bool = False, what: str = "a table"
              ) -> Table | None:
        """The sub-table ``[name.key]`` (None if absent and not required)."""
        if key not in self.data:
            if required:
                raise self.missing(key, what)
            return None
        sub = f"[{self.name.strip('[]')}.{key}]" if self.name else f"[{key}]"
        return Table(self.path, self.data[key], sub, keys, self.error)

    @overload
    def string(self, key: str, *, required: Literal[True], default: str | None = ...,
               choices: Iterable[str] | None = ..., what: str = ...) -> str: ...
    @overload
    def string(self, key: str, *, required: bool = ..., default: str,
               choices: Iterable[str] | None = ..., what: str = ...) -> str: ...
    @overload
    def string(self, key: str, *, required: bool = ..., default: None = ...,
               choices: Iterable[str] | None = ..., what: str = ...) -> str | None: ...
    def string(self, key: str, *, required: bool = False, default: str | None = None,
               choices: Iterable[str] | None = None, what: str = "a string") -> str | None:
        if key not in self.data:
            if required:
                raise self.missing(key, what)
            return default
        v = self.data[key]
        if not isinstance(v, str) or not v:
            raise self.fail(key, f"expected {what}")
        if choices is not None and v not in tuple(choices):
            raise self.fail(key, f"valid values: {', '.join(choices)}")
        return v

    @overload
    def number(self, key: str, *, required: Literal[True], default: float | None = ..., unit: str = ...,
               positive: bool = ..., nonnegative: bool = ..., what: str | None = ...) -> float: ...
    @overload
    def number(self, key: str, *, required: bool = ..., default: float, unit: str = ...,
               positive: bool = ..., nonnegative: bool = ..., what: str | None = ...) -> float: ...
    @overload
    def number(self, key: str, *, required: bool = ..., default: None = ..., unit: str = ...,
               positive: bool = ..., nonnegative: bool = ..., what: str | None = ...) -> float | None: ...
    def number(self, key: str, *, required: bool = False, default: float | None = None, unit: str = "",
               positive: bool = False, nonnegative: bool = False, what: str | None = None) -> float | None:
        unit_s = f" [{unit}]" if unit else ""
        if key not in self.data:
            if required:
                raise self.missing(key, (what or "a number") + unit_s)
            return default
        v = self.data[key]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise self.fail(key, f"expected a finite number{unit_s}")
        if positive and not v > 0:
            raise self.fail(key, f"must be > 0{unit_s}")
        if nonnegative and not v >= 0:
            raise self.fail(key, f"must be >= 0{unit_s}")
        return float(v)

    @overload
    def integer(self, key: str, *, default: int, minimum: int | None = ...) -> int: ...
    @overload
    def integer(self, key: str, *, default: None = ..., minimum: int | None = ...) -> int | None: ...
    def integer(self, key: str, *, default: int | None = None, minimum: int | None = None) -> int | None:
        if key not in self.data:
            return default
        v = self.data[key]
        if isinstance(v, bool) or not isinstance(v, int) or (minimum is not None and v < minimum):
            raise self.fail(key, "expected an integer" + (f" >= {minimum}" if minimum is not None else ""))
        return int(v)

    @overload
    def boolean(self, key: str, *, default: bool) -> bool: ...
    @overload
    def boolean(self, key: str, *, default: None = ...) -> bool | None: ...
    def boolean(self, key: str, *, default: bool | None = None) -> bool | None:
        if key not in self.data:
            return default
        v = self.data[key]
        if not isinstance(v, bool):
            raise self.fail(key, "expected true or false")
        return v

    @overload
    def vector(self, key: str, n: int | None = ..., *, required: Literal[True], default: Any = ..., unit: str = ...,
               what: str | None = ...) -> np.ndarray: ...
    @overload
    def vector(self, key: str, n: int | None = ..., *, required: bool = ..., default: Any, unit: str = ...,
               what: str | None = ...) -> np.ndarray: ...
    @overload
    def vector(self, key: str, n: int | None = ..., *, required: bool = ..., default: None = ..., unit: str = ...,
               what: str | None = ...) -> np.ndarray | None: ...
    def vector(self, key: str, n: int | None = 3, *, required: bool = False, default=None, unit: str = "",
               what: str | None = None) -> np.ndarray | None:
        """A list of ``n`` finite numbers (any length >= 1 if ``n`` is None)."""
        unit_s = f" [{unit}]" if unit else ""
        count = "numbers" if n is None else f"{n} numbers"
        if key not in self.data:
            if required:
                raise self.missing(key, (what or f"a list of {count}") + unit_s)
            return None if default is None else np.array(default, float)
        v = self.data[key]
        ok = isinstance(v, list) and (len(v) == n if n is not None else len(v) > 0) and all(
            isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in v)
        if not ok:
            raise self.fail(key, f"expected a list of {count}{unit_s}")
        if unit == "rad" and any(abs(x) > 2 * math.pi for x in v):
            big = max(v, key=abs)
            raise self.fail(key, f"angles are in radians: {big:g} is beyond 2 pi (if it is {big:g} degrees, write "
                                 f"{math.radians(big):.6g})")
        return np.array(v, float)

    @overload
    def strings(self, key: str, n: int | None = ..., *, required: Literal[True], default: Any = ...,
                what: str | None = ...) -> list[str]: ...
    @overload
    def strings(self, key: str, n: int | None = ..., *, required: bool = ..., default: list[str],
                what: str | None = ...) -> list[str]: ...
    @overload
    def strings(self, key: str, n: int | None = ..., *, required: bool = ..., default: None = ...,
                what: str | None = ...) -> list[str] | None: ...
    def strings(self, key: str, n: int | None = None, *, required: bool = False, default=None,
                what: str | None = None) -> list[str] | None:
        count = "strings" if n is None else f"{n} strings"
        if key not in self.data:
            if required:
                raise self.missing(key, what or f"a list of {count}")
            return default
        v = self.data[key]
        if not (isinstance(v, list) and all(isinstance(x, str) and x for x in v)
                and (len(v) == n if n is not None else len(v) > 0)):
            raise self.fail(key, f"expected a list of {count}")
        return list(v)

    def numbers_by_name(self, unit: str) -> dict[str, float]:
        """Every entry of a table of ``name = number`` (e.g. joint values)."""
        return {k: self.number(k, required=True, unit=unit) for k in self.data}
