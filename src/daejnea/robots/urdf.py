"""Reading a URDF into Pinocchio for daejnea: continuous joints as angles, limits, mesh paths, a hash.

:func:`read_urdf` parses the file itself first (structure, joint types, limits), so that a broken
file gets a message naming the joint and the attribute instead of the C++ parser's, then builds
the Pinocchio model from the (possibly rewritten) XML:

* ``continuous`` joints become ``revolute`` joints without position limits, so that their angle is
  one coordinate (nq = nv; Pinocchio would model them as (cos, sin) pairs, nq = 2). The dynamics
  are the same: only the parametrisation of the configuration changes.
* Relative mesh file names are made absolute (resolved against the URDF's folder); ``package://``
  URIs are resolved by Pinocchio against :func:`package_dirs`.
* The joint limits are read from the ``<limit>`` elements (:class:`URDFJoint`): a missing,
  zero or negative ``effort`` or ``velocity`` is taken as "no limit given".

The returned :class:`URDFSource` records the file's absolute path and SHA-256, for provenance.
"""

from __future__ import annotations

import functools
import hashlib
import math
import os
import sys
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType

import pinocchio as pin

from daejnea.core.errors import ModelError, URDFError

__all__ = ["URDFJoint", "URDFSource", "cmeel_share", "file_sha256", "package_dirs", "read_urdf", "resolve_package_uri"]

_MOVABLE = ("revolute", "continuous", "prismatic")
_JOINT_TYPES = _MOVABLE + ("fixed", "floating", "planar")


@dataclass(frozen=True)
class URDFJoint:
    """A movable joint as the URDF gives it: ``type`` (revolute, continuous, prismatic); position
    limits ``lower``, ``upper`` [rad or m] (None for a continuous joint); ``velocity`` [rad/s or m/s]
    and ``effort`` [N m or N] limits (None when the URDF gives none, zero or a negative value)."""

    name: str
    type: str
    lower: float | None
    upper: float | None
    velocity: float | None
    effort: float | None


@dataclass(frozen=True, eq=False)
class URDFSource:
    """Where a model came from: ``path`` (absolute), ``sha256`` of the file's bytes, its movable
    ``joints`` (name -> :class:`URDFJoint`, in file order)."""

    path: Path
    sha256: str
    joints: MappingProxyType

    @property
    def continuous(self) -> frozenset[str]:
        """Names of the continuous joints (modelled as revolute joints without position limits)."""
        return frozenset(n for n, j in self.joints.items() if j.type == "continuous")


def file_sha256(path) -> str:
    """SHA-256 (hex) of a file's bytes."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


@functools.lru_cache(maxsize=1)
def cmeel_share() -> Path | None:
    """``<site-packages>/cmeel.prefix/share`` of the installed example-robot-data, if any (the first on
    ``sys.path``: where pip puts its files; no importlib.metadata, whose import alone takes 50 ms). The
    ``example-robot-data`` wheel ships data only (no ``example_robot_data`` module to import): its URDFs
    are under ``cmeel_share() / "example-robot-data" / "robots"``, and ``package://`` URIs resolve there
    (:func:`package_dirs`)."""
    for entry in sys.path:
        share = Path(entry or ".") / "cmeel.prefix" / "share"
        if (share / "example-robot-data").is_dir():
            return share
    return None


def package_dirs(extra: Sequence = ()) -> list[Path]:
    """Folders where ``package://NAME/...`` resolves: ``extra``, then ``$ROS_PACKAGE_PATH``, then the
    installed example-robot-data (its ``share`` and ``share/example-robot-data/robots`` folders)."""
    dirs = [Path(d) for d in extra]
    dirs += [Path(d) for d in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep) if d]
    share = cmeel_share()
    if share is not None:
        dirs += [share, share / "example-robot-data" / "robots"]
    return dirs


def resolve_package_uri(uri: str, dirs: Sequence) -> Path:
    """The file a ``package://NAME/rest`` URI names, searched in ``dirs`` (``D/NAME/rest``, or ``D/rest``
    when ``D`` is itself the package ``NAME``). Raises :class:`ModelError` naming the folders searched."""
    rest = uri[len("package://"):]
    name, _, sub = rest.partition("/")
    for d in dirs:
        d = Path(d)
        for cand in (d / name / sub, d / sub if d.name == name else None):
            if cand is not None and cand.is_file():
                return cand.resolve()
    shown = ", ".join(str(d) for d in dirs) or "none"
    share = cmeel_share()
    has_erd = share is not None and (share / "example-robot-data" / "robots").is_dir()
    hint = "" if has_erd else " (example-robot-data is not installed: pip install 'daejnea[robots]')"
    raise ModelError(f"{uri}: package {name!r} not found in the package folders ({shown}){hint}")


def _float_attr(path, joint: str, el, attr: str, required: bool) -> float | None:
    text = el.get(attr)
    if text is None:
        if required:
            raise URDFError(path, f"joint {joint!r}: <{el.tag}> lacks the attribute {attr!r}")
        return None
    try:
        value = float(text)
    except ValueError:
        raise URDFError(path, f"joint {joint!r}: <{el.tag} {attr}={text!r}> is not a number") from None
    if math.isnan(value):
        raise URDFError(path, f"joint {joint!r}: <{el.tag} {attr}={text!r}> is not a number")
    return value


def _parse(path: Path) -> ET.Element:
    if not path.exists():
        raise URDFError(path, "file not found")
    if not path.is_file():
        raise URDFError(path, "not a regular file")
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise URDFError(path, f"malformed XML ({exc})") from None
    except OSError as exc:
        raise URDFError(path, f"cannot read ({exc})") from None
    if root.tag != "robot":
        raise URDFError(path, f"root element is <{root.tag}>, a URDF needs <robot>")
    return root


def _joints(path: Path, root: ET.Element) -> dict[str, URDFJoint]:
    """Check the tree's structure and read the movable joints and their limits."""
    links = {el.get("name") for el in root.findall("link")}
    out = {}
    for el in root.findall("joint"):
        name, kind = el.get("name"), el.get("type")
        if not name:
            raise URDFError(path, "a <joint> has no name")
        if kind not in _JOINT_TYPES:
            raise URDFError(path, f"joint {name!r} has type {kind!r}; URDF joint types: {', '.join(_JOINT_TYPES)}")
        for tag in ("parent", "child"):
            sub = el.find(tag)
            link = None if sub is None else sub.get("link")
            if link not in links:
                what = (f"has no <{tag} link=...>" if link is None
                        else f"names the {tag} link {link!r}, which is not a <link>")
                raise URDFError(path, f"joint {name!r} {what}")
        if kind not in _MOVABLE:
            continue
        lim = el.find("limit")
        if lim is None and kind != "continuous":
            raise URDFError(path, f"joint {name!r} ({kind}) has no <limit>; a {kind} joint needs "
                                  f"<limit lower=... upper=... effort=... velocity=...>")
        lower = upper = velocity = effort = None
        if lim is not None:
            if kind != "continuous":
                lower = _float_attr(path, name, lim, "lower", False) or 0.0
                upper = _float_attr(path, name, lim, "upper", False) or 0.0
                if not lower <= upper:
                    raise URDFError(path, f"joint {name!r}: <limit lower={lower} upper={upper}>: lower > upper")
            velocity = _float_attr(path, name, lim, "velocity", False)
            effort = _float_attr(path, name, lim, "effort", False)
        velocity = velocity if velocity is not None and velocity > 0 else None
        effort = effort if effort is not None and effort > 0 else None
        out[name] = URDFJoint(name, kind, lower, upper, velocity, effort)
    return out


def _rewrite(path: Path, root: ET.Element) -> str:
    """The XML Pinocchio builds from: continuous -> revolute, relative mesh paths made absolute."""
    for el in root.findall("joint"):
        if el.get("type") != "continuous":
            continue
        el.set("type", "revolute")
        lim = el.find("limit")
        if lim is None:
            lim = ET.SubElement(el, "limit")
        lim.set("lower", "0")  # no position limit: daejnea's limits say so, Pinocchio's are not used
        lim.set("upper", "0")
        for attr in ("effort", "velocity"):
            if lim.get(attr) is None:
                lim.set(attr, "0")
    folder = path.resolve().parent
    for mesh in root.iter("mesh"):
        name = mesh.get("filename", "")
        if name and "://" not in name and not os.path.isabs(name):
            mesh.set("filename", str(folder / name))
    return ET.tostring(root, encoding="unicode")


def read_urdf(path, *, visuals: bool = True, extra_package_dirs: Sequence = ()
              ) -> tuple[pin.Model, pin.GeometryModel | None, URDFSource]:
    """``(model, visual geometry or None, source)`` of a URDF file (see the module docstring).

    Raises :class:`~daejnea.core.errors.URDFError` for a missing, unreadable or malformed file.
    """
    path = Path(path)
    root = _parse(path)
    joints = _joints(path, root)
    xml = _rewrite(path, root)
    try:
        model = pin.buildModelFromXML(xml)
    except Exception as exc:  # pinocchio raises ValueError/RuntimeError with the parser's reason
        raise URDFError(path, f"not a valid URDF ({exc})") from None
    model.name = model.name or path.stem
    geom = None
    if visuals:
        dirs = [str(p) for p in list(path.resolve().parents)[:4]] + [str(d) for d in package_dirs(extra_package_dirs)]
        try:
            geom = pin.buildGeomFromUrdfString(model, xml, pin.GeometryType.VISUAL, package_dirs=dirs)
        except Exception as exc:
            raise URDFError(path, f"cannot load the visual geometry ({exc}); pass visuals=False to skip it"
                            ) from None
    source = URDFSource(path.resolve(), file_sha256(path), MappingProxyType(joints))
    return model, geom, source
