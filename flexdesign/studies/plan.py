"""The design points of a study: its parameters' values at every point (grid, zipped lists, Latin hypercube
or Sobol samples of ranges), and a description with them set.

Ranges are sampled in the unit they are written in (``low = "0.5 mm"``: millimetres), and each point's
value is written back with it, as the description would hold it.
"""

from __future__ import annotations

import itertools

from ..errors import InputError
from ..spec.study import join_unit, split_unit


def ranges(study) -> tuple[list, list, list]:
    """(lows, highs, units) of the range parameters, in the units they are written in."""
    lows, highs, units = [], [], []
    for name, r in study.parameters.items():
        if not isinstance(r, dict) or set(r) != {"low", "high"}:
            raise InputError(f"parameters.{name}: method {study.method!r} needs a range {{low = ..., high = ...}}")
        lo, unit = split_unit(r["low"], f"parameters.{name}.low")
        hi, unit_hi = split_unit(r["high"], f"parameters.{name}.high")
        if unit != unit_hi or not hi > lo:
            raise InputError(f"parameters.{name}: got {r['low']!r} .. {r['high']!r} (allowed low < high in one unit)")
        lows.append(lo), highs.append(hi), units.append(unit)
    return lows, highs, units


def values_at(study, unit_point) -> dict:
    """Parameter values (strings with units) at a point of the unit cube [0, 1]^d."""
    lows, highs, units = ranges(study)
    return {n: join_unit(lo + float(x) * (hi - lo), u)
            for n, x, lo, hi, u in zip(study.parameters, unit_point, lows, highs, units)}


def points(study) -> list[dict]:
    """Parameter values of every design point (as written in the description: strings with units)."""
    names = list(study.parameters)
    if not names:
        return [{}]
    if study.method in ("grid", "list"):
        for name, values in study.parameters.items():
            if not isinstance(values, list) or not values:
                raise InputError(f"parameters.{name}: method {study.method!r} needs a list of values")
        if study.method == "grid":
            combos = itertools.product(*(study.parameters[n] for n in names))
        else:
            lengths = {len(v) for v in study.parameters.values()}
            if len(lengths) != 1:
                raise InputError(f"parameters: method \"list\" zips the lists; they must be equally long, got lengths "
                                 f"{sorted(lengths)}")
            combos = zip(*(study.parameters[n] for n in names))
        return [dict(zip(names, c)) for c in combos]
    from scipy.stats import qmc

    ranges(study)  # checked before sampling
    sampler = (qmc.LatinHypercube(d=len(names), seed=study.seed) if study.method == "lhs"
               else qmc.Sobol(d=len(names), scramble=True, seed=study.seed))
    return [values_at(study, row) for row in sampler.random(study.n)]


