"""Reading a kind's own parameters: names, units, ranges, defaults — one line of error each."""

from __future__ import annotations

from ..errors import InputError
from ..units import to_si

MIN_FEATURE = 1e-6  # m: no machined flexure feature is smaller; far above OpenCASCADE's tolerance


class Params:
    """Typed access to a kind's raw parameter table; reports unknown keys at :meth:`done`."""

    def __init__(self, kind: str, raw: dict):
        self.kind = kind
        self.raw = dict(raw)
        self.used: set[str] = set()

    def _get(self, name, default):
        self.used.add(name)
        if name not in self.raw:
            if default is _REQUIRED:
                raise InputError(f"{self.kind}.{name}: missing (required parameter of kind {self.kind!r})")
            return default
        return self.raw[name]

    def length(self, name, default=None, *, minimum=0.0, maximum=None, inclusive=False):
        """A length in m; must exceed ``minimum`` (or equal it when ``inclusive``)."""
        value = self._get(name, _REQUIRED if default is None else default)
        v = to_si(value, "length", f"{self.kind}.{name}")
        v = self._range(name, value, v, minimum, maximum, inclusive, "m")
        if v < MIN_FEATURE:
            raise InputError(f"{self.kind}.{name}: must be >= {MIN_FEATURE:g} m (1 um), got {value!r}")
        return v

    def signed_lengths(self, name, count: int, limit: float) -> tuple:
        """``count`` lengths in m, each of either sign with |value| <= ``limit`` (manufacturing errors);
        zeros when absent."""
        value = self._get(name, None)
        if value is None:
            return (0.0,) * count
        if not isinstance(value, list) or len(value) != count:
            raise InputError(f"{self.kind}.{name}: expected a list of {count} lengths, got {value!r}")
        out = tuple(to_si(v, "length", f"{self.kind}.{name}[{k}]") for k, v in enumerate(value))
        for k, v in enumerate(out):
            if abs(v) > limit:
                raise InputError(f"{self.kind}.{name}[{k}]: must be within +-{limit:g} m, got {value[k]!r}")
        return out

    def quantity(self, name, dimension: str, default=None, *, minimum=0.0, inclusive=False):
        """Any other physical quantity (``"mass"``, ``"stiffness"``, ...) in SI; must exceed ``minimum``."""
        from ..units import DIMENSIONS

        value = self._get(name, _REQUIRED if default is None else default)
        v = to_si(value, dimension, f"{self.kind}.{name}")
        return self._range(name, value, v, minimum, None, inclusive, DIMENSIONS[dimension][1])

    def angle(self, name, default=None, *, minimum=None, maximum=None):
        value = self._get(name, _REQUIRED if default is None else default)
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            value = f"{value} deg"  # bare numbers for angles are degrees, as in every CAD tool
        v = to_si(value, "angle", f"{self.kind}.{name}")
        return self._range(name, value, v, minimum, maximum, False, "rad")

    def integer(self, name, default=None, *, minimum=None, maximum=None):
        value = self._get(name, _REQUIRED if default is None else default)
        if not isinstance(value, int) or isinstance(value, bool):
            raise InputError(f"{self.kind}.{name}: expected a whole number, got {value!r}")
        return self._range(name, value, value, minimum, maximum, True, "")

    def choice(self, name, allowed, default=None):
        value = self._get(name, _REQUIRED if default is None else default)
        if value not in allowed:
            raise InputError(f"{self.kind}.{name}: must be one of {list(allowed)}, got {value!r}")
        return value

    def string(self, name, default=None):
        value = self._get(name, _REQUIRED if default is None else default)
        if not isinstance(value, str):
            raise InputError(f"{self.kind}.{name}: expected a string, got {value!r}")
        return value

    def raw_value(self, name, default=None):
        return self._get(name, default)

    def _range(self, name, value, v, minimum, maximum, inclusive, unit):
        if minimum is not None and (v < minimum or (v == minimum and not inclusive)):
            op = ">=" if inclusive else ">"
            raise InputError(f"{self.kind}.{name}: must be {op} {minimum:g} {unit}, got {value!r}")
        if maximum is not None and v > maximum:
            raise InputError(f"{self.kind}.{name}: must be <= {maximum:g} {unit}, got {value!r}")
        return v

    def done(self):
        unknown = set(self.raw) - self.used
        if unknown:
            raise InputError(f"{self.kind}: unknown parameter(s) {sorted(unknown)}; "
                             f"parameters of this kind are {sorted(self.used)}")


_REQUIRED = object()

GUIDER_STROKE = ["80 um", "120 urad", "120 urad"]  # the Li et al. stage's working range (+- z, theta_x, theta_y)


def guide(raw: dict, kind: str, reference: str = "boss") -> tuple[dict, dict]:
    """A guider's ``stroke`` (its working range, default the Li stage's) taken out of its parameter table ->
    (the other parameters, ``Model.guide``): z, theta_x, theta_y free, x, y, theta_z constrained."""
    from ..units import pose_to_si

    raw = dict(raw)
    stroke = pose_to_si(raw.pop("stroke", GUIDER_STROKE), f"{kind}.stroke")
    if any(v <= 0 for v in stroke):
        raise InputError(f"{kind}.stroke: every entry must be > 0 (the +- working range), got {stroke}")
    return raw, {"reference": reference, "working": (2, 3, 4), "constraint": (0, 1, 5), "stroke": stroke}
