"""How the hands hold the object: a weld (every direction, any force) or contacts held by friction.

The robot file's ``[grasp]`` table declares it (see :mod:`daejnea.robots.robot_file`)::

    [grasp]
    contact = "friction"        # "weld" (default: a rigid grasp) or "friction"
    friction = 0.8              # Coulomb coefficient of the hand-object contacts
    margin = 0.5                # [N] normal force kept beyond what each cone needs (default 0.5)
    max_squeeze = 40.0          # [N] the largest squeeze the hands may apply (default: no limit)
    [grasp.hand_a]              # per hand (default: a point contact)
    model = "patch"             # "point", "soft-finger" or "patch"
    pad = [0.04, 0.06]          # patch: the pad's edges along its axes t1, t2 [m]
    [grasp.hand_b]
    model = "soft-finger"
    torsion = 0.01              # soft finger: |m_n| <= torsion * f_n [m]

Each contact sits at its hand's origin. Its normal ``n`` is the squeeze direction: hand a presses
along ``u`` (from hand a's origin to hand b's), hand b along ``-u``. Its tangent axes ``t1``, ``t2``:
``t1`` is the hand frame's x axis (its y axis if x is within 25 degrees of ``n``) with its normal part
removed, ``t2 = n x t1``; a pad's edges lie along them. The linearized cones are in
:mod:`daejnea.dynamics.friction_grasp`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from daejnea.config.schema import describe, param, read_table
from daejnea.core.errors import ParameterError

__all__ = ["CONTACT_KINDS", "CONTACT_MODELS", "GraspContact", "HandContact", "read_grasp_contact"]

#: The ``[grasp] contact`` values.
CONTACT_KINDS = ("weld", "friction")
#: The ``[grasp.hand_a] model`` values.
CONTACT_MODELS = ("point", "soft-finger", "patch")


def _pad(table, key):
    pad = table.vector(key, 2, required=True, unit="m", what="the pad's two edge lengths")
    if not all(math.isfinite(v) and v > 0 for v in pad):
        raise table.fail(key, "both edge lengths must be finite and > 0 [m]")
    return (float(pad[0]), float(pad[1]))


@dataclass(frozen=True)
class HandContact:
    """One hand's contact with the object.

    ``model``: ``"point"`` (a force through the contact point, in its friction cone), ``"soft-finger"``
    (also a moment about the normal, ``|m_n| <= torsion f_n``) or ``"patch"`` (a rectangular pad of
    edges ``pad`` = (along t1, along t2) [m]: the wrench cone of a rectangle, forces, tipping and
    torsion); ``torsion`` [m] (soft finger only); ``pad`` [m] (patch only).
    """

    model: str = param("point", kind="string", choices=CONTACT_MODELS, help="the contact model of the hand")
    torsion: float | None = param(None, kind="number", unit="m", minimum="> 0",
                                  help="soft finger: torsional friction, |m_n| <= torsion f_n")
    pad: tuple[float, float] | None = param(None, read=_pad, help="patch: the pad's edge lengths (t1, t2) [m]")

    def __post_init__(self):
        if self.model not in CONTACT_MODELS:
            raise ParameterError(f"contact model: {self.model!r} is not one of {', '.join(CONTACT_MODELS)}")
        need = {"soft-finger": "torsion", "patch": "pad"}.get(self.model)
        for key in ("torsion", "pad"):
            given = getattr(self, key) is not None
            if key == need and not given:
                raise ParameterError(f"contact model {self.model!r} needs {key}"
                                     + (" [m] (|m_n| <= torsion f_n)" if key == "torsion" else
                                        " = [edge along t1, edge along t2] [m]"))
            if key != need and given:
                raise ParameterError(f"{key} is only used with model = "
                                     f"{'soft-finger' if key == 'torsion' else 'patch'}, not {self.model!r}")
        if self.torsion is not None and not (math.isfinite(self.torsion) and self.torsion > 0):
            raise ParameterError(f"torsion: must be finite and > 0 [m], got {self.torsion!r}")
        if self.pad is not None:
            pad = tuple(float(v) for v in self.pad)
            if len(pad) != 2 or not all(math.isfinite(v) and v > 0 for v in pad):
                raise ParameterError(f"pad: expected two finite edge lengths > 0 [m], got {self.pad!r}")
            object.__setattr__(self, "pad", pad)

    def describe(self) -> dict:
        return describe(self)

    def text(self) -> str:
        """``point``, ``soft-finger (torsion 0.01 m)``, ``patch 0.04 x 0.06 m``."""
        if self.model == "soft-finger":
            return f"soft-finger (torsion {self.torsion:g} m)"
        if self.model == "patch":
            assert self.pad is not None  # checked in __post_init__
            return f"patch {self.pad[0]:g} x {self.pad[1]:g} m"
        return "point"


@dataclass(frozen=True)
class GraspContact:
    """The grasp's contact: ``contact`` ``"weld"`` (rigid, the default) or ``"friction"``; ``friction``
    the Coulomb coefficient (> 0, with ``"friction"``); ``margin`` [N] (>= 0) the normal force each
    contact keeps beyond what its cone needs; ``max_squeeze`` [N] (> 0, default infinite) the largest
    squeeze ``s = (f_a - f_b) . u / 2`` the hands may apply; ``hands`` one :class:`HandContact` per hand
    (a, b)."""

    contact: str = param("weld", kind="string", choices=CONTACT_KINDS,
                         help="how the hands hold the object: a weld or contacts held by friction")
    friction: float | None = param(None, kind="number", minimum="> 0",
                                   help="Coulomb friction coefficient of the hand-object contacts")
    margin: float = param(0.5, kind="number", unit="N", minimum=">= 0",
                          help="normal force kept beyond what each friction cone needs")
    max_squeeze: float = param(math.inf, kind="number", unit="N", minimum="> 0",
                               help="the largest squeeze the hands may apply (the object's or the hands' limit)",
                               plain=lambda v: float(v) if math.isfinite(v) else None)  # JSON has no infinity
    hands: tuple[HandContact, HandContact] = param((HandContact(), HandContact()),
                                                   help="the contact model of hand a, hand b")

    def __post_init__(self):
        if self.contact not in CONTACT_KINDS:
            raise ParameterError(f"contact: {self.contact!r} is not one of {', '.join(CONTACT_KINDS)}")
        if self.contact == "friction":
            if self.friction is None or not (math.isfinite(self.friction) and self.friction > 0):
                raise ParameterError(f"contact = \"friction\" needs friction, a finite coefficient > 0; got "
                                     f"{self.friction!r}")
        if not (math.isfinite(self.margin) and self.margin >= 0):
            raise ParameterError(f"margin: must be finite and >= 0 [N], got {self.margin!r}")
        if not (self.max_squeeze > 0):
            raise ParameterError(f"max_squeeze: must be > 0 [N], got {self.max_squeeze!r}")
        if len(self.hands) != 2 or not all(isinstance(h, HandContact) for h in self.hands):
            raise ParameterError("hands: expected two HandContact (hand a, hand b)")

    @property
    def held_by_friction(self) -> bool:
        return self.contact == "friction"

    def describe(self) -> dict:
        return describe(self)

    def text(self) -> str:
        """One line: ``weld`` or ``friction 0.8, margin 0.5 N, hand a patch 0.04 x 0.06 m, hand b point``."""
        if not self.held_by_friction:
            return "weld"
        cap = f", squeeze at most {self.max_squeeze:g} N" if math.isfinite(self.max_squeeze) else ""
        return (f"friction {self.friction:g}, margin {self.margin:g} N{cap}, hand a {self.hands[0].text()}, "
                f"hand b {self.hands[1].text()}")


_HAND_KEYS = ("hand_a", "hand_b")


def read_grasp_contact(table) -> GraspContact:
    """The :class:`GraspContact` of a robot file's ``[grasp]`` table (a :class:`~daejnea.config.toml.Table`,
    or None: the weld), each value checked with the file's one-line errors."""
    if table is None:
        return GraspContact()
    kwargs = read_table(table, GraspContact, only=("contact", "friction", "margin", "max_squeeze"))
    hands = []
    for key in _HAND_KEYS:
        sub = table.table(key, ("model", "torsion", "pad"))
        try:
            hands.append(HandContact() if sub is None else HandContact(**read_table(sub, HandContact)))
        except ParameterError as exc:
            raise table.fail(key, str(exc)) from None
    if kwargs.get("contact", "weld") == "weld":
        for key in ("friction", "margin", "max_squeeze", *_HAND_KEYS):
            if key in table:
                raise table.fail(key, 'only used with contact = "friction" (the grasp is a weld)')
    if kwargs.get("contact") == "friction" and "friction" not in table:
        raise table.missing("friction", 'with contact = "friction", the Coulomb coefficient (> 0) of the '
                                        'hand-object contacts')
    try:
        return GraspContact(**kwargs, hands=(hands[0], hands[1]))
    except ParameterError as exc:
        raise table.fail("contact" if "contact" in table else "friction", str(exc)) from None
