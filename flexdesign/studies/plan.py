"""The design points of a study: its parameters' values at every point (grid, zipped lists, Latin hypercube
or Sobol samples of ranges), and a description with them set.

Ranges are sampled in the unit they are written in (``low = "0.5 mm"``: millimetres), and each point's
value is written back with it, as the description would hold it.
"""

from __future__ import annotations

import itertools
import math
import warnings

from ..errors import InputError
from ..inputs.study import join_unit, split_unit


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


MAX_POINTS = 100_000  # every sample, checked before any point is made: a study is a queue of real FE runs


def points(study, note=None) -> list[dict]:
    """Parameter values of every design point (as written in the description: strings with units).
    ``note``: a callable given the tool's own one-line remarks (a Sobol' sample of a size that is not a
    power of two)."""
    names = list(study.parameters)
    if not names:
        return [{}]
    if study.method in ("grid", "list"):
        for name, values in study.parameters.items():
            if isinstance(values, list) and not values:
                raise InputError(f"parameters.{name}: got an empty list (allowed a list of one or more values)")
            if not isinstance(values, list):
                raise InputError(f"parameters.{name}: method {study.method!r} needs a list of values, got {values!r}")
        count = math.prod(len(v) for v in study.parameters.values()) if study.method == "grid" else \
            len(next(iter(study.parameters.values())))
        if count > MAX_POINTS:
            raise InputError(f"parameters: the grid has {count} points (allowed at most {MAX_POINTS}; "
                             "use method = \"lhs\" or \"sobol\" with n points)")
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
    if study.method == "sobol" and study.n & (study.n - 1) and note:
        low = 1 << (study.n.bit_length() - 1)
        note(f"note: sample.n = {study.n}: Sobol' points are balanced at a power of two ({low} or {2 * low})")
    with warnings.catch_warnings():  # scipy's own words for what the note above says
        warnings.simplefilter("ignore", UserWarning)
        return [values_at(study, row) for row in sampler.random(study.n)]


