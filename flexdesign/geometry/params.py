"""A kind's own parameters: declared once per kind (a :class:`~flexdesign.inputs.schema.Table` of
:func:`length`, :func:`angle` ... fields: key, unit, default, range, doc) and read through
:class:`Params`, which adds the bounds one parameter sets on another (a thickness below a third of a
length) and refuses keys the kind does not use.
"""

from __future__ import annotations

from ..errors import InputError
from ..reference_data import LI2021_POSE_RANGE
from ..inputs.schema import REQUIRED, Choice, Field, Integer, Quantity, Table, Text, Vector, refuse
from ..units import pose_to_si

MIN_FEATURE = 1e-6  # m: no machined flexure feature is smaller; far above OpenCASCADE's tolerance
MAX_LENGTH = 1.0  # m: no flexure part (nor stage) is larger; a 1e30 m value must not reach OpenCASCADE


def length(key, default=REQUIRED, doc="", minimum=MIN_FEATURE, maximum=MAX_LENGTH, **kw) -> Field:
    """A length in m, by default within [1 um, 1 m]."""
    return Field(key, Quantity("length"), default, doc, minimum=minimum, maximum=maximum, **kw)


def angle(key, default=REQUIRED, doc="", minimum=None, maximum=None, **kw) -> Field:
    """An angle; a bare number is in degrees (as in every CAD tool)."""
    return Field(key, Quantity("angle", bare="deg"), default, doc, minimum=minimum, maximum=maximum, **kw)


def quantity(key, dimension, default=REQUIRED, doc="", minimum=0.0, exclusive=True, **kw) -> Field:
    return Field(key, Quantity(dimension), default, doc, minimum=minimum, exclusive=exclusive, **kw)


def integer(key, default=REQUIRED, doc="", minimum=None, maximum=None) -> Field:
    return Field(key, Integer(), default, doc, minimum=minimum, maximum=maximum)


def choice(key, values, default=REQUIRED, doc="") -> Field:
    return Field(key, Choice(tuple(values)), default, doc)


def text(key, default=REQUIRED, doc="") -> Field:
    return Field(key, Text(), default, doc)


class Params:
    """Typed access to a kind's raw parameter table, as declared by ``table``; unknown keys are refused
    at once, declared keys the kind did not read (a ``radius`` on a leaf hinge) at :meth:`done`."""

    def __init__(self, table: Table, raw: dict, where: str | None = None):
        self.table, self.raw = table, dict(raw)
        self.kind = where or table.name
        self.used: set[str] = set()
        table.check_keys(self.raw, self.kind)

    def get(self, key, default=None, *, minimum=None, maximum=None, because: str = ""):
        """``key``'s value in SI; ``default`` when the kind computes it from other parameters; ``minimum`` /
        ``maximum`` when another parameter bounds it (``because`` names how), the declared bounds otherwise."""
        self.used.add(key)
        return self.table.value(self.raw, key, self.kind, default=default, minimum=minimum, maximum=maximum,
                                because=because)

    def given(self, key) -> bool:
        return key in self.raw

    def signed_lengths(self, key, count: int, limit: float) -> tuple:
        """``count`` lengths in m of either sign with |value| <= ``limit`` (manufacturing errors); zeros when
        absent."""
        self.used.add(key)
        if key not in self.raw:
            return (0.0,) * count
        field = Field(key, Vector(Quantity("length"), count))
        values = field.read(self.raw[key], f"{self.kind}.{key}")
        for k, v in enumerate(values):
            if abs(v) > limit:
                refuse(f"{self.kind}.{key}[{k}]", f"got {self.raw[key][k]!r}", f"within +-{limit:g} m")
        return values

    def done(self):
        unused = sorted(k for k in self.raw if k not in self.used)
        if unused:
            raise InputError(f"{self.kind}: {', '.join(repr(k) for k in unused)} do{'es' if len(unused) == 1 else ''} "
                             f"not apply to this {self.table.name} (its other parameters decide; used here: "
                             f"{', '.join(sorted(self.used))})")


def stroke_field() -> Field:
    return Field("stroke", Vector((Quantity("length"), Quantity("angle"), Quantity("angle")), 3,
                                  ("z", "theta_x", "theta_y")), None,
                 "the working range +- (z, theta_x, theta_y) of the full-stroke stress check",
                 default_doc="the Li et al. stage's +-80 um, 120 urad, 120 urad")


def guide(p: Params, reference: str = "boss"):
    """A guider's ``stroke`` (its working range, default the Li stage's) -> ``Model.guide``: z, theta_x,
    theta_y free, x, y, theta_z constrained."""
    from .model import Guide

    stroke = p.get("stroke")
    stroke = tuple(LI2021_POSE_RANGE) if stroke is None else stroke
    if any(v <= 0 for v in stroke):
        refuse(f"{p.kind}.stroke", f"got {list(stroke)}", "every entry > 0 (the +- working range)")
    return Guide(reference=reference, stroke=stroke)


__all__ = ["MIN_FEATURE", "MAX_LENGTH", "Params", "angle", "choice", "guide", "integer", "length", "pose_to_si",
           "quantity", "stroke_field", "text"]
