"""Units: every dimensional input is an SI number or a string with a unit.

Everything inside flexdesign is SI (m, kg, s, N, Pa, rad).  Strings are parsed by pint and
checked against the expected dimension, so ``"0.5 mm"`` is a length and ``"0.5 MPa"`` given
as a length is an error.

>>> to_si("0.5 mm", "length", "thickness")
0.0005
>>> to_si(200e9, "pressure", "E")
200000000000.0
>>> to_si("7.8 g/cm^3", "density", "density")
7800.0
"""

from __future__ import annotations

import functools
import math
import re

import pint

from .errors import InputError

# dimension name -> (pint dimensionality string, SI unit name shown to users)
DIMENSIONS = {
    "length": ("[length]", "m"),
    "area": ("[length]**2", "m^2"),
    "pressure": ("[mass]/[length]/[time]**2", "Pa"),
    "density": ("[mass]/[length]**3", "kg/m^3"),
    "force": ("[mass]*[length]/[time]**2", "N"),
    "moment": ("[mass]*[length]**2/[time]**2", "N*m"),
    "mass": ("[mass]", "kg"),
    "moment_of_inertia": ("[mass]*[length]**2", "kg*m^2"),
    "time": ("[time]", "s"),
    "frequency": ("1/[time]", "Hz"),
    "angle": ("", "rad"),
    "dimensionless": ("", "1"),
    "stiffness": ("[mass]/[time]**2", "N/m"),
    "rotational_stiffness": ("[mass]*[length]**2/[time]**2", "N*m/rad"),
    "velocity": ("[length]/[time]", "m/s"),
    "acceleration": ("[length]/[time]**2", "m/s^2"),
    "jerk": ("[length]/[time]**3", "m/s^3"),
    "voltage": ("[mass]*[length]**2/[time]**3/[current]", "V"),
    "current": ("[current]", "A"),
    "resistance": ("[mass]*[length]**2/[time]**3/[current]**2", "ohm"),
    "inductance": ("[mass]*[length]**2/[time]**2/[current]**2", "H"),
    "force_constant": ("[mass]*[length]/[time]**2/[current]", "N/A"),
    "length_per_voltage": ("[time]**3*[current]/[mass]/[length]", "m/V"),
    # temperatures are differences from the reference state: K (or delta_degC); degC itself is refused by pint
    "temperature_difference": ("[temperature]", "K"),
    "temperature_gradient": ("[temperature]/[length]", "K/m"),
    "thermal_expansion": ("1/[temperature]", "1/K"),
}


@functools.lru_cache(maxsize=1)
def registry() -> pint.UnitRegistry:
    """pint's registry, its parsed definitions cached on disk by pint itself in flexdesign's cache folder
    (:mod:`flexdesign.paths`; 0.4 s -> 0.02 s a process); a cache that cannot be written or read falls back to
    parsing them."""
    from .paths import cache_folder

    try:
        return pint.UnitRegistry(cache_folder=cache_folder() / "pint")
    except Exception:  # noqa: BLE001 -- a cache problem must never cost the units
        return pint.UnitRegistry()


def article(noun: str) -> str:
    """``noun`` with its indefinite article ("an angle", "a length"), for messages."""
    name = noun.replace("_", " ")
    return ("an " if name[:1] in "aeiou" else "a ") + name


def quantity(value, dimension: str) -> float:
    """``value`` (a number = SI, or ``"<number> <unit>"``) as an SI float; ValueError with a message that
    does not name the parameter (the caller does).  A unit alone (``"mm"``) is not a quantity."""
    si_unit = DIMENSIONS[dimension][1]
    if isinstance(value, bool) or not isinstance(value, (int, float, str)):
        raise ValueError(f"expected {article(dimension)} (a number in {si_unit} or a string with a unit), got {value!r}")
    if isinstance(value, str):
        result = _parsed(value, dimension)
    else:
        result = float(value)
    if not math.isfinite(result):
        raise ValueError(f"must be finite, got {value!r}")
    return result


@functools.lru_cache(maxsize=8192)
def _parsed(value: str, dimension: str) -> float:
    """A string quantity as SI (memoised: a tuner's evaluations re-read the same files' strings, 7 s of pint in
    a 150-evaluation tuning)."""
    dim, si_unit = DIMENSIONS[dimension]
    text = value.strip()
    if not NUMBER_FIRST.match(text):  # pint reads "mm" as 1 mm: a unit without its number is a typo
        raise ValueError(f"cannot read {value!r} as {article(dimension)}: it must start with a number, e.g. \"1.5 {si_unit}\"")
    try:
        q = registry().Quantity(text)
    except Exception:
        raise ValueError(f"cannot read {value!r} as {article(dimension)}; write e.g. \"1.5 {si_unit}\"") from None
    if dim == "":
        if not q.dimensionless:
            raise ValueError(f"{value!r} is not {article(dimension)} (its unit is {q.units:~}); use {si_unit}")
        result = float(q.to("radian" if dimension == "angle" else "dimensionless").magnitude)
    else:
        if q.dimensionless:
            raise ValueError(f"{value!r} has no unit; write {article(dimension)} with one, e.g. \"{text} {si_unit}\"")
        if not q.check(dim):
            raise ValueError(f"{value!r} is not {article(dimension)} (its unit is {q.units:~}); use a unit of {si_unit}")
        # pint's base-unit conversion leaves round-off like 7799.999999999999
        result = float(f"{float(q.to_base_units().magnitude):.15g}")
    return result


NUMBER_FIRST = re.compile(r"^[+-]?(\d|\.\d)")


def to_si(value, dimension: str, name: str) -> float:
    """Convert ``value`` (number = SI, or ``"<number> <unit>"``) to an SI float.

    ``name`` is the parameter name used in error messages.
    """
    try:
        return quantity(value, dimension)
    except ValueError as exc:
        raise InputError(f"{name}: {exc}") from None


def positive(value, dimension: str, name: str) -> float:
    """Like :func:`to_si`, but the value must be > 0."""
    result = to_si(value, dimension, name)
    if result <= 0:
        raise InputError(f"{name}: must be > 0 {DIMENSIONS[dimension][1]}, got {value!r}")
    return result


def vector_to_si(values, dimension: str, name: str, length: int = 3) -> list[float]:
    """A list of ``length`` quantities of one dimension, e.g. a force ``["0 N", "0 N", "10 N"]``."""
    if not isinstance(values, (list, tuple)) or len(values) != length:
        raise InputError(f"{name}: expected a list of {length} {dimension} values, got {values!r}")
    return [to_si(v, dimension, f"{name}[{i}]") for i, v in enumerate(values)]


def pose_to_si(values, name: str) -> list[float]:
    """A z / theta_x / theta_y pose (or its +- range), e.g. ``["2 um", "0 urad", "0 urad"]`` -> [m, rad, rad]."""
    if not isinstance(values, (list, tuple)) or len(values) != 3:
        raise InputError(f"{name}: expected a pose [z, theta_x, theta_y], e.g. [\"2 um\", \"0 urad\", \"0 urad\"]")
    return [to_si(values[0], "length", f"{name}[0]")] + [to_si(v, "angle", f"{name}[{k}]")
                                                        for k, v in enumerate(values[1:], start=1)]


def length_scale(unit: str, name: str = "length_unit") -> float:
    """Metres per ``unit`` (the unit of a mesh file's coordinates)."""
    return to_si(f"1 {unit}", "length", name)
