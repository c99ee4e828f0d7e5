"""The declarative input engine: every table of every file flexdesign reads is declared once with
:class:`Table` and :class:`Field` (key, type, dimension, default, range, one-line doc) and checked here,
with one error format::

    table.key: message (allowed ...)

The same declarations give the JSON Schema TOML editors use (:meth:`Table.json_schema`) and the
reference pages (:meth:`Table.markdown`).  Values come back in SI (quantities through
:mod:`flexdesign.units`): a length written ``"0.5 mm"`` reads as 0.0005.

>>> MESH = Table("mesh", "meshing", [Field("size", Quantity("length"), None, "finest size", minimum=0.0,
...                                        exclusive=True), Field("order", Choice((1, 2)), 2, "element order")])
>>> MESH.read({"size": "0.5 mm"})
{'size': 0.0005, 'order': 2}
>>> MESH.read({"order": 3})
Traceback (most recent call last):
...
flexdesign.errors.InputError: mesh.order: got 3 (allowed 1 or 2)
>>> MESH.read({"sise": 1})
Traceback (most recent call last):
...
flexdesign.errors.InputError: mesh: unknown key 'sise' (allowed order, size)
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable

from ..errors import InputError
from ..units import DIMENSIONS, quantity


class Invalid(ValueError):
    """A value a :class:`ValueType` cannot take; the field adds where and what is allowed."""


REQUIRED = object()  # a Field's default when the key must be given


def refuse(where: str, message: str, allowed: str | None = None):
    """The one error format: ``where: message (allowed ...)``."""
    raise InputError(f"{where}: {message}" + (f" (allowed {allowed})" if allowed else ""))


# -- value types ---------------------------------------------------------------------------------
class ValueType:
    """What a key's value may be: ``convert`` it (to SI), describe it for the docs and the JSON Schema."""

    def convert(self, value, where: str):
        raise NotImplementedError

    def text(self) -> str:  # for the reference page and the "allowed" part of an error
        raise NotImplementedError

    def schema(self) -> dict:
        raise NotImplementedError

    def unit(self) -> str:
        return ""


@dataclass(frozen=True)
class Quantity(ValueType):
    """A physical quantity: a number in SI or a string with a unit; ``bare`` = the unit of a bare number
    (angles of a part: degrees, as in every CAD tool)."""

    dimension: str
    bare: str | None = None

    def convert(self, value, where):
        if self.bare and isinstance(value, (int, float)) and not isinstance(value, bool):
            value = f"{value} {self.bare}"
        try:
            return quantity(value, self.dimension)
        except ValueError as exc:
            raise Invalid(str(exc)) from None

    def unit(self):
        return DIMENSIONS[self.dimension][1]

    def text(self):
        return f"a {self.dimension.replace('_', ' ')} ({self.bare or self.unit()}, or a string with a unit)"

    def schema(self):
        return {"type": ["number", "string"], "pattern": r"^\s*[+-]?(\d|\.\d)",
                "description": self.text()}


@dataclass(frozen=True)
class Number(ValueType):
    """A plain (dimensionless) number."""

    def convert(self, value, where):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise Invalid(f"expected a number, got {value!r}")
        return float(value)

    def text(self):
        return "a number"

    def schema(self):
        return {"type": "number"}


@dataclass(frozen=True)
class Integer(ValueType):
    def convert(self, value, where):
        if isinstance(value, bool) or not isinstance(value, int):
            raise Invalid(f"expected a whole number, got {value!r}")
        return value

    def text(self):
        return "a whole number"

    def schema(self):
        return {"type": "integer"}


@dataclass(frozen=True)
class Boolean(ValueType):
    def convert(self, value, where):
        if not isinstance(value, bool):
            raise Invalid(f"expected true or false, got {value!r}")
        return value

    def text(self):
        return "true or false"

    def schema(self):
        return {"type": "boolean"}


@dataclass(frozen=True)
class Text(ValueType):
    what: str = "a string"

    def convert(self, value, where):
        if not isinstance(value, str):
            raise Invalid(f"expected {self.what}, got {value!r}")
        return value

    def text(self):
        return self.what

    def schema(self):
        return {"type": "string"}


@dataclass(frozen=True)
class Choice(ValueType):
    values: tuple

    def convert(self, value, where):
        if isinstance(value, bool) or value not in self.values:
            raise Invalid(f"got {value!r}")
        return value

    def text(self):
        shown = [f'"{v}"' if isinstance(v, str) else str(v) for v in self.values]
        return ", ".join(shown[:-1]) + " or " + shown[-1] if len(shown) > 1 else shown[0]

    def schema(self):
        return {"enum": list(self.values)}


@dataclass(frozen=True)
class Vector(ValueType):
    """A fixed-length list of one type (a force [fx, fy, fz], six spring stiffnesses); ``items`` may
    also be a tuple of types, one per entry (a pose: a length and two angles)."""

    items: Any
    length: int
    names: tuple | None = None  # what each entry is, for the docs

    def _item(self, k):
        return self.items[k] if isinstance(self.items, tuple) else self.items

    def convert(self, value, where):
        if not isinstance(value, (list, tuple)) or len(value) != self.length:
            raise Invalid(f"expected a list of {self.length} values, got {value!r}")
        out = []
        for k, v in enumerate(value):
            try:
                out.append(self._item(k).convert(v, f"{where}[{k}]"))
            except Invalid as exc:
                raise Invalid(f"[{k}]: {exc}") from None
        return tuple(out)

    def text(self):
        names = f" ({', '.join(self.names)})" if self.names else ""
        if isinstance(self.items, tuple):
            return f"[{', '.join(t.text() for t in self.items)}]{names}"
        return f"{self.length} x {self.items.text()}{names}"

    def schema(self):
        if isinstance(self.items, tuple):
            return {"type": "array", "prefixItems": [t.schema() for t in self.items], "items": False,
                    "minItems": self.length, "maxItems": self.length}
        return {"type": "array", "items": self.items.schema(), "minItems": self.length, "maxItems": self.length}


@dataclass(frozen=True)
class ListOf(ValueType):
    """A list of any length (at least ``min_items``) of one type."""

    items: ValueType
    min_items: int = 0

    def convert(self, value, where):
        if not isinstance(value, list) or len(value) < self.min_items:
            raise Invalid(f"expected a list of {self.items.text()}" + (f", at least {self.min_items}" if self.min_items
                                                                       else "") + f", got {value!r}")
        out = []
        for k, v in enumerate(value):
            try:
                out.append(self.items.convert(v, f"{where}[{k}]"))
            except Invalid as exc:
                raise Invalid(f"[{k}]: {exc}") from None
        return out

    def text(self):
        return f"a list of {self.items.text()}"

    def schema(self):
        return {"type": "array", "items": self.items.schema(), "minItems": self.min_items}


@dataclass(frozen=True)
class Direction(ValueType):
    """A direction [x, y, z] (dimensionless, normalised on reading)."""

    def convert(self, value, where):
        if not isinstance(value, list) or len(value) != 3 or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in value):
            raise Invalid(f"expected a direction [x, y, z] (three numbers), got {value!r}")
        n = math.sqrt(sum(float(v) ** 2 for v in value))
        if n == 0:
            raise Invalid("a direction must not be zero")
        return tuple(float(v) / n for v in value)

    def text(self):
        return "a direction [x, y, z]"

    def schema(self):
        return {"type": "array", "items": {"type": "number"}, "minItems": 3, "maxItems": 3}


@dataclass(frozen=True)
class Anything(ValueType):
    """Free-form (checked by the code that uses it, e.g. a study's parameter values)."""

    what: str = "any value"

    def convert(self, value, where):
        return value

    def text(self):
        return self.what

    def schema(self):
        return {}


@dataclass(frozen=True)
class Mapping(ValueType):
    """A table of names chosen by the user -> values of one type (a study's outputs, its simulations)."""

    values: ValueType
    what: str = "name"
    identifiers: bool = True  # names must be identifiers (they appear in expressions)

    def convert(self, value, where):
        if not isinstance(value, dict):
            raise Invalid(f"expected a table of {self.what} = {self.values.text()}, got {value!r}")
        out = {}
        for name, v in value.items():
            if self.identifiers and not name.isidentifier():
                raise InputError(f"{where}.{name}: a {self.what} must be an identifier (letters, digits, _)")
            try:
                out[name] = self.values.convert(v, f"{where}.{name}")
            except Invalid as exc:
                raise InputError(f"{where}.{name}: {exc} (allowed {self.values.text()})") from None
        return out

    def text(self):
        return f"a table {self.what} = {self.values.text()}"

    def schema(self):
        return {"type": "object", "additionalProperties": self.values.schema()}


class Nested(ValueType):
    """A sub-table (``[mesh]``), or with ``many`` an array of tables (``[[fix]]``, one table also read as one)."""

    def __init__(self, table: "Table", many: bool = False):
        self.table, self.many = table, many

    def convert(self, value, where):
        if self.many:
            if isinstance(value, dict):
                value = [value]
            if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
                raise InputError(f"{where}: expected [[{where}]] tables, got {value!r}")
            return [self.table.read(v, f"{where}[{k}]") for k, v in enumerate(value)]
        if not isinstance(value, dict):
            raise InputError(f"{where}: expected a [{where}] table, got {value!r}")
        return self.table.read(value, where)

    def text(self):
        article = "an" if self.table.name[:1] in "aeiou" else "a"
        return (f"[[{self.table.name}]] tables" if self.many else f"{article} [{self.table.name}] table")

    def schema(self):
        one = self.table.json_schema()
        return {"anyOf": [one, {"type": "array", "items": one}]} if self.many else one


# -- fields and tables ---------------------------------------------------------------------------
@dataclass
class Field:
    """One key: its type, default (``REQUIRED``, None = absent, or a raw value read as the file's would be),
    range (SI, on the converted value), one-line doc."""

    key: str
    type: ValueType
    default: Any = None
    doc: str = ""
    minimum: float | None = None
    maximum: float | None = None
    exclusive: bool = False  # the minimum itself not allowed (> rather than >=)
    default_doc: str | None = None  # how the code fills a default that depends on other keys

    def allowed(self, minimum=None, maximum=None, because: str = "") -> str:
        lo = self.minimum if minimum is None else minimum
        hi = self.maximum if maximum is None else maximum
        unit = self.type.unit()
        parts = [self.type.text()]
        if lo is not None:
            parts.append(f"{'>' if self.exclusive else '>='} {_g(lo)}{' ' + unit if unit else ''}")
        if hi is not None:
            parts.append(f"<= {_g(hi)}{' ' + unit if unit else ''}")
        return ", ".join(parts) + (f": {because}" if because else "")

    def read(self, value, where: str, minimum=None, maximum=None, because: str = ""):
        """The converted value, range-checked (``minimum`` / ``maximum`` override the declared ones: a
        bound set by another key, e.g. a thickness below a third of a length, which ``because`` names)."""
        try:
            v = self.type.convert(value, where)
        except Invalid as exc:
            refuse(where, str(exc), self.allowed(minimum, maximum, because))
        lo = self.minimum if minimum is None else minimum
        hi = self.maximum if maximum is None else maximum
        # a number, or each component of a vector of numbers
        for x in (v if isinstance(v, (tuple, list)) else (v,)):
            if isinstance(x, (int, float)) and not isinstance(x, bool):
                if lo is not None and (x < lo or (self.exclusive and x == lo)):
                    refuse(where, f"got {value!r}", self.allowed(minimum, maximum, because))
                if hi is not None and x > hi:
                    refuse(where, f"got {value!r}", self.allowed(minimum, maximum, because))
        return v

    def markdown_row(self) -> str:
        if self.default is REQUIRED:
            default = "required"
        elif self.default_doc:
            default = self.default_doc
        elif self.default is None:
            default = "—"
        else:
            default = f"`{_toml(self.default)}`"
        lo_hi = []
        unit = self.type.unit()
        if self.minimum is not None:
            lo_hi.append(f"{'>' if self.exclusive else '≥'} {_g(self.minimum)}{' ' + unit if unit else ''}")
        if self.maximum is not None:
            lo_hi.append(f"≤ {_g(self.maximum)}{' ' + unit if unit else ''}")
        return (f"| `{self.key}` | {self.type.text()} | {default} | {', '.join(lo_hi) or '—'} | "
                f"{self.doc} |")

    def json_schema(self) -> dict:
        s = dict(self.type.schema())
        s["description"] = self.doc + (f" [{self.type.text()}]" if self.type.text() else "")
        if self.default not in (None, REQUIRED) and not callable(self.default):
            s["default"] = self.default
        if isinstance(self.type, (Number, Integer)):
            if self.minimum is not None:
                s["exclusiveMinimum" if self.exclusive else "minimum"] = self.minimum
            if self.maximum is not None:
                s["maximum"] = self.maximum
        return s


def attribute(key: str) -> str:
    """A key as a Python attribute: a keyword gets a trailing underscore (``lambda`` -> ``lambda_``)."""
    import keyword

    return f"{key}_" if keyword.iskeyword(key) else key


def record(table: "Table"):
    """A frozen dataclass for ``table``'s values (one attribute per declared key, :func:`attribute` names), and
    make the table's ``read`` return it: typed values instead of a plain dict, from the one declaration."""
    import dataclasses

    fields = [(attribute(f.key), object, dataclasses.field(default=None)) for f in table.fields]
    cls = dataclasses.make_dataclass("".join(w.capitalize() for w in table.name.split("_")), fields, frozen=True)
    cls.__doc__ = table.doc
    table.build = lambda **values: cls(**{attribute(k): v for k, v in values.items()})
    return cls


class Table:
    """A TOML table: its fields, a one-line doc; ``open`` tables accept keys they do not declare (the
    description's top level carries the kind's own parameters, checked by the kind).  ``read`` returns
    a dict of converted values (defaults filled, absent optional keys None), or ``build(**values)``."""

    def __init__(self, name: str, doc: str, fields: list[Field], open: bool = False,
                 build: Callable | None = None, examples: str = ""):
        self.name, self.doc, self.fields, self.open, self.build = name, doc, fields, open, build
        self.examples = examples
        self.by_key = {f.key: f for f in fields}
        if len(self.by_key) != len(fields):
            raise ValueError(f"table {name}: a key is declared twice")

    def __getitem__(self, key) -> Field:
        return self.by_key[key]

    def keys(self):
        return list(self.by_key)

    def check_keys(self, data: dict, where: str):
        unknown = [k for k in data if k not in self.by_key]
        if unknown and not self.open:
            refuse(where, f"unknown key{'s' if len(unknown) > 1 else ''} {', '.join(repr(k) for k in unknown)}",
                   ", ".join(sorted(self.by_key)))

    def read(self, data: dict, where: str | None = None):
        """``where``: the table's key path (``mesh``, ``reference[0]``); "" for a file's top level, whose
        keys are named alone (``duration``, not ``simulation.duration``)."""
        where = self.name if where is None else where
        if not isinstance(data, dict):
            refuse(where or self.name, f"expected a table, got {data!r}")
        self.check_keys(data, where or f"{self.name} file")
        out = {}
        for f in self.fields:
            out[f.key] = self.value(data, f.key, where)
        return self.build(**out) if self.build else out

    def value(self, data: dict, key: str, where: str | None = None, default=None, minimum=None, maximum=None,
              because: str = ""):
        """One key of ``data`` (its declared default, or ``default`` where the code computes it)."""
        where = self.name if where is None else where
        f = self.by_key[key]
        at = f"{where}.{key}" if where else key
        if key in data:
            return f.read(data[key], at, minimum, maximum, because)
        if default is not None:  # computed by the caller from other keys: SI already
            return float(default) if isinstance(f.type, Quantity) else default
        if f.default is REQUIRED:
            refuse(at, "missing", f.allowed(minimum, maximum))
        if f.default is None:
            return None
        return f.read(f.default, at, minimum, maximum)  # declared as a file would write it

    # -- docs and schema ---------------------------------------------------------------------
    def json_schema(self) -> dict:
        props = {f.key: f.json_schema() for f in self.fields}
        s = {"type": "object", "description": self.doc, "properties": props,
             "additionalProperties": bool(self.open)}
        required = [f.key for f in self.fields if f.default is REQUIRED]
        if required:
            s["required"] = required
        return s

    def markdown(self, heading: str = "###", title: str | None = None) -> list[str]:
        lines = [f"{heading} {title or f'[{self.name}]'}", "", self.doc, ""]
        if self.examples:
            lines += ["```toml", self.examples.strip(), "```", ""]
        lines += ["| key | value | default | range | what |", "|---|---|---|---|---|"]
        lines += [f.markdown_row() for f in self.fields]
        return lines + [""]

    def nested(self) -> list["Table"]:
        """Sub-tables declared by this table's fields (for the reference pages)."""
        out = []
        for f in self.fields:
            if isinstance(f.type, Nested):
                out.append(f.type.table)
        return out


def _g(v) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


def _toml(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml(x) for x in v) + "]"
    return str(v)


def document(title: str, intro: str, tables: list[Table]) -> list[str]:
    """A reference page section: every table and its sub-tables, each once."""
    lines = [f"## {title}", "", intro, ""]
    seen = set()

    def walk(t, heading):
        if id(t) in seen:
            return
        seen.add(id(t))
        lines.extend(t.markdown(heading))
        for sub in t.nested():
            walk(sub, heading)

    for t in tables:
        walk(t, "###")
    return lines


__all__ = ["Anything", "Boolean", "Choice", "Direction", "Field", "Integer", "Invalid", "ListOf", "Mapping",
           "Nested", "Number", "Quantity", "REQUIRED", "Table", "Text", "ValueType", "Vector", "document", "refuse",
           ]
