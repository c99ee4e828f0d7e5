"""``flexdesign tolerance --method linear``: the error budget of a stage, first-order second moments from its
design sensitivities (one analysis and its derivatives, :mod:`flexdesign.analysis.sensitivity`) instead of one
analysis per Monte Carlo sample.

Each tolerance is a source: a parameter (``lever2.hinge_thickness``, ``actuator1.misalignment.0``), its
tolerance and distribution — uniform within +- a (sigma a / sqrt 3) or normal with sigma a.  A figure f's
budget: each source's contribution |df/dp| sigma_p (its 1-sigma share of the scatter), its worst case
|df/dp| a, and its share of the variance; the figure's standard deviation sqrt(sum of the squares) and its
5-95 % band, from the linearised figure under the stated distributions (sampled: a sum of uniform and normal
terms is not normal).  First order: right while each tolerance moves the figure linearly — a tolerance above
:data:`LINEAR_LIMIT` of its parameter (or an angle above 0.5 deg) is not, and makes Monte Carlo the default.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import InputError
from . import tolerance as scatter_model

LINEAR_LIMIT = 0.05  # a tolerance past this fraction of its parameter's value is no first-order question
ANGLE_LIMIT = math.radians(0.5)  # (for a parameter whose nominal is zero: an actuator's misalignment)
SIGMA_PER_TOLERANCE = {"uniform": 1 / math.sqrt(3), "normal": 1.0}
BAND_SAMPLES = 20_000  # draws of the linearised figures for the 5-95 % band


@dataclass
class Source:
    key: str  # the dotted description key
    name: str  # the tolerance it scatters by (hinge_thickness, actuator_misalignment, ...)
    nominal: float  # SI
    tolerance: float  # SI: +- a (uniform) or sigma (normal)
    distribution: str
    unit: str

    @property
    def sigma(self) -> float:
        return self.tolerance * SIGMA_PER_TOLERANCE[self.distribution]


@dataclass
class Budget:
    sources: list
    figures: dict  # figure -> {nominal, std, p05, p95, contributions: [...]} (largest share first)
    notes: list = field(default_factory=list)
    seconds: float = 0.0

    def as_json(self) -> dict:
        return {"method": "linear (first-order second moments from the design sensitivities)",
                "sources": [{"key": s.key, "tolerance_name": s.name, "nominal": s.nominal, "tolerance": s.tolerance,
                             "distribution": s.distribution, "sigma": s.sigma, "unit": s.unit} for s in self.sources],
                "figures": self.figures, "notes": self.notes, "seconds": self.seconds}


def sources(base: dict, tolerances: dict, shapes: dict, units: dict) -> list[Source]:
    """The scatter of ``flexdesign tolerance`` as budget sources (zero tolerances left out)."""
    return [Source(key, name, nominal, tol, shapes.get(name, "uniform"), units.get(key, ""))
            for key, (nominal, tol, name) in scatter_model.scatter(base, tolerances).items() if tol > 0]


def too_large(found: list[Source]) -> list[str]:
    """The sources a first-order answer cannot carry (said, and Monte Carlo the default then)."""
    out = []
    for s in found:
        if s.nominal and s.tolerance / abs(s.nominal) > LINEAR_LIMIT:
            out.append(f"{s.key} +-{100 * s.tolerance / abs(s.nominal):.3g} % of its value (first order holds to "
                       f"{100 * LINEAR_LIMIT:g} %)")
        elif not s.nominal and (s.unit == "rad" or scatter_model.KINDS.get(s.name) == "angle") and s.tolerance > ANGLE_LIMIT:
            out.append(f"{s.key} +-{math.degrees(s.tolerance):.3g} deg (first order holds to "
                       f"{math.degrees(ANGLE_LIMIT):g} deg)")
    return out


def linear(path, base: dict, tolerances: dict, shapes: dict, method: str | None = None, cache=None, progress=None,
           seed: int = 1):
    """(Budget, the nominal point's results.json with its sensitivities) of the description ``base`` (read from
    ``path``) under the tolerances (:func:`flexdesign.studies.tolerance.tolerances`, ``shapes`` their
    distributions)."""
    from .. import inputs, pipeline
    from ..analysis import sensitivity

    t0 = time.perf_counter()
    spec = inputs.parse(base, source_dir=Path(path).resolve().parent, name=Path(path).stem)
    units = {k: p.unit for k, p in sensitivity.available(spec).items()}
    found = sources(base, tolerances, shapes, units)
    if not found:
        raise InputError("tolerance.tolerances: every tolerance is zero; nothing to budget")
    point = pipeline.compute(spec, pipeline.Request(modes=6, method=method, sensitivities=tuple(s.key for s in found)),
                             cache, progress)
    results = pipeline.results(point)
    point.release()
    s = point.sensitivities
    large = too_large(found)  # asked for linear anyway (the command's default is Monte Carlo there): said in budget.md
    notes = ([f"a first-order band may not hold for: {'; '.join(large)} (check with --method monte-carlo)"]
             if large else []) + list(s.notes)
    budget = Budget(found, figures(s, found, seed, sensitivity.first_of_labels(results)), notes)
    for k in paired_modes(results):  # a pair splits at first order in |dp|: its band from its 2 x 2 problem
        f = f"modes.{k}.frequency_hz"
        if f in budget.figures:
            budget.figures[f]["pair"] = True
    budget.seconds = time.perf_counter() - t0
    return budget, results


def paired_modes(results: dict) -> set:
    """Indices of modes within 0.1 % of a neighbour (:func:`flexdesign.analysis.sensitivity.mode_pairs`)."""
    from ..analysis.sensitivity import mode_pairs

    return {i for k in mode_pairs(results) for i in (k - 1, k)}


def _draws(found: list[Source], seed: int) -> np.ndarray:
    """(sources, BAND_SAMPLES) deviations under each source's distribution: the linearised figures' band."""
    rng = np.random.default_rng(seed)
    return np.array([rng.normal(0, s.tolerance, BAND_SAMPLES) if s.distribution == "normal"
                     else rng.uniform(-s.tolerance, s.tolerance, BAND_SAMPLES) for s in found])


def pair_spreads(pairs: list, found: list[Source], draws: np.ndarray, labels: dict | None = None) -> dict:
    """figure -> its draws (Hz) for the modes of each pair (``Sensitivities.pairs``): per draw the eigenvalues of
    the pair's 2 x 2 problem (K0 + sum dp dK) v = w^2 (M0 + sum dp dM) v - a split first order in |dp|, which
    a linear band of the sorted frequencies cannot hold.  ``labels``: label -> the nominal index of its first
    mode (``modes_by_label.<label>`` follows its mode's place in the pair).  A pair some source has no
    derivative for (re-meshed) is left to the linear band."""
    out = {}
    for pr in pairs or []:
        if any(src.key not in pr["derivatives"] for src in found):
            continue
        K = np.array(pr["stiffness"])[:, :, None] + np.einsum(
            "sij,sn->ijn", np.array([pr["derivatives"][src.key]["stiffness"] for src in found]), draws)
        M = np.array(pr["mass"])[:, :, None] + np.einsum(
            "sij,sn->ijn", np.array([pr["derivatives"][src.key]["mass"] for src in found]), draws)
        # det(K - w2 M) = 0: a w2^2 - b w2 + c = 0, per draw
        a = M[0, 0] * M[1, 1] - M[0, 1] * M[1, 0]
        b = K[0, 0] * M[1, 1] + K[1, 1] * M[0, 0] - K[0, 1] * M[1, 0] - K[1, 0] * M[0, 1]
        c = K[0, 0] * K[1, 1] - K[0, 1] * K[1, 0]
        root = np.sqrt(np.clip(b * b - 4 * a * c, 0.0, None))
        w2 = ((b - root) / (2 * a), (b + root) / (2 * a))
        for index, value in zip(pr["modes"], w2):
            out[f"modes.{index}.frequency_hz"] = np.sqrt(np.clip(value, 0.0, None)) / (2 * np.pi)
    for label, index in (labels or {}).items():
        if f"modes.{index}.frequency_hz" in out:
            out[f"modes_by_label.{label}"] = out[f"modes.{index}.frequency_hz"]
    return out


def figures(s, found: list[Source], seed: int = 1, labels: dict | None = None) -> dict:
    """Every figure's budget (contributions largest first) and its band under the distributions; a mode pair's
    band (and standard deviation) from its 2 x 2 problem (:func:`pair_spreads`), marked ``pair_band``."""
    draws = _draws(found, seed)
    paired = pair_spreads(s.pairs, found, draws, labels)
    out = {}
    for f, row in s.derivatives.items():
        d = np.array([row.get(src.key, 0.0) for src in found])
        c = np.abs(d) * np.array([src.sigma for src in found])
        var = float(np.sum(c**2))
        spread = paired.get(f, s.nominal[f] + d @ draws)
        items = [{"source": src.key, "tolerance": src.tolerance, "distribution": src.distribution, "unit": src.unit,
                  "sensitivity": float(di), "contribution_1sigma": float(ci),
                  "worst_case": float(abs(di) * src.tolerance), "share": float(ci**2 / var) if var else 0.0}
                 for src, di, ci in zip(found, d, c)]
        items.sort(key=lambda it: -it["share"])
        out[f] = {"nominal": s.nominal[f], "std": float(np.std(spread)) if f in paired else math.sqrt(var),
                  "p05": float(np.percentile(spread, 5)), "p95": float(np.percentile(spread, 95)),
                  "worst_case": float(sum(it["worst_case"] for it in items)), "contributions": items}
        if f in paired:
            out[f]["pair_band"] = True
            out[f]["median"] = float(np.median(spread))  # a split pair's median is not its nominal
    return out


def scatter_sources(description: dict, scatter) -> list[Source]:
    """A study's [tolerance] ((name, value) pairs) on a point's description as budget sources."""
    given = dict(scatter)
    tolerances, shapes = scatter_model.tolerances(given), scatter_model.distributions(given)
    return sources(description, tolerances, shapes, {})


def first_order_warning(description: dict, scatter) -> str:
    """The sentence a study's or comparison's report gives its linear bands where a tolerance of its [tolerance] is
    past what a first-order answer carries (:func:`too_large`; ``flexdesign tolerance`` would run Monte Carlo
    there), "" where every one is within it."""
    large = too_large(scatter_sources(description, scatter))
    if not large:
        return ""
    return (f"A first-order band may not hold for: {'; '.join(large)} (`flexdesign tolerance` would run Monte Carlo "
            "here): check the chosen design with `flexdesign tolerance FILE --method monte-carlo`.")


def output_statistics(outputs: dict, results: dict, found: list[Source], seed: int = 1) -> dict:
    """``{name.p05, name.p95, name.std}`` of every output with a gradient (:mod:`.gradients`) under the sources:
    its linear budget at this point (nan where an output has none: a ratio, a simulation metric).  A key-path
    output's draws are its linearisation's; an expression's are its operands' draws pushed through the expression
    itself (:func:`.outputs.evaluate_samples`), so that a ``max`` of several errors takes, draw by draw, whichever
    is largest there - its linearisation at the nominal would follow only the branch largest at the nominal and
    understate the 95th percentile where two are close."""
    from ..analysis import sensitivity
    from . import gradients
    from . import outputs as outs

    keys = [s.key for s in found]
    values, _ = outs.collect_with_reasons(outputs, results)
    grads = gradients.output_gradients(outputs, results, keys)
    draws = _draws(found, seed)
    sigma = np.array([s.sigma for s in found])
    paired = pair_spreads((results.get("sensitivity") or {}).get("mode_pairs"), found, draws,
                          sensitivity.first_of_labels(results))
    spreads, out = {}, {}
    for name, what in outputs.items():
        g, v = grads.get(name), values.get(name)
        spread = None
        if what in paired and isinstance(v, (int, float)):  # a mode of a pair: its 2 x 2 problem's draws
            spread, g = paired[what], None
        elif g is not None and isinstance(v, (int, float)) and math.isfinite(v):
            spread = outs.evaluate_samples(what, spreads) if outs.is_expression(what) else v + np.asarray(g) @ draws
        if spread is not None and np.ndim(spread) == 0:  # an expression the scatter cannot move (a constant)
            spread = np.full(draws.shape[1], float(spread))
        spreads[name] = spread
        if spread is None or not np.all(np.isfinite(spread)):
            out.update({f"{name}.{s}": math.nan for s in ("p05", "p95", "std")})
            continue
        std = float(np.std(spread)) if g is None or outs.is_expression(what) else float(np.sqrt(np.sum((g * sigma) ** 2)))
        out.update({f"{name}.p05": float(np.percentile(spread, 5)), f"{name}.p95": float(np.percentile(spread, 95)),
                    f"{name}.std": std})
    return out


def statistics(budget: Budget) -> dict:
    """``tolerance.json``'s statistics, by the Monte Carlo outputs' names (median = the nominal: first order)."""
    out = {}
    for name, path in scatter_model.OUTPUTS.items():
        b = budget.figures.get(path)
        if b is not None:
            out[name] = {"median": b.get("median", b["nominal"]), "std": b["std"], "p5": b["p05"], "p95": b["p95"]}
            if b.get("pair_band"):
                out[name]["pair"] = "a mode of a pair: its band from the pair's 2 x 2 problem under the scatter"
            elif b.get("pair"):
                out[name]["pair"] = "a mode of a pair: its splitting (first order in |dp|) is not in this band"
    return out


__all__ = ["Budget", "LINEAR_LIMIT", "Source", "figures", "first_order_warning", "linear", "output_statistics",
           "pair_spreads", "scatter_sources", "sources", "statistics", "too_large"]
