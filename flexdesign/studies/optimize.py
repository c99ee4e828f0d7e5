"""``[optimize]``: minimise or maximise one output over the range parameters with scipy.optimize.

    [parameters]
    limb_angle = {low = "5 deg", high = "30 deg"}        # bounds of the search
    [optimize]
    maximize = "R"                                       # or minimize = "peak_stress"
    method = "COBYLA"                                    # COBYLA | COBYQA | Nelder-Mead | Powell | SLSQP | trust-constr
                                                         # | SAO (flexdesign's: .sao)
    max_evaluations = 20                                 # per start
    starts = 4                                           # independent searches (the first from start)
    initial_step = 0.25                                  # COBYLA's/COBYQA's first step, a fraction of each range
    constraints = ...                                    # the study's top-level constraints = ["f1 >= 2000"]

The search runs in the unit cube (each range scaled to [0, 1]) from ``start`` (default: the middle); further
starts from a scrambled Sobol spread of the cube (seeded by ``[sample] seed``), run side by side on the
workers.  Every evaluation is an ordinary design point - hashed, written atomically under ``points/`` - so a
re-run or ``--resume`` replays the (deterministic) searches from the finished points without solving them
again.  A failed point (infeasible geometry) counts as a bad objective, not as an error.  The rows come back
in evaluation order per start, with ``start``, ``evaluation`` and the best feasible point marked.

SLSQP, trust-constr and SAO take gradients: every point then computes its design sensitivities by the study's
parameters (:mod:`flexdesign.analysis.sensitivity`, about one analysis more), and the objective's and each
constraint's gradient follow from them (:mod:`.gradients`); one without a sensitivity is differenced over the
unit cube, each step a point, and the summary says which.  They see each constraint as its smooth pieces (a max
one constraint per argument, an abs two sides: :func:`.gradients.smooth_pieces`), each divided by its bound; the
rows, the feasibility and the report judge the study's own constraints.
"""

from __future__ import annotations

import math
import threading
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from ..errors import InputError
from ..inputs.study import GRADIENT_OPTIMIZERS, split_unit
from . import outputs as outs
from . import plan
from .gradients import smooth_pieces
from .jobs import prepare, row
from .sweep import StudyResult, batch, run_batch

PENALTY = 1e3  # per unit of constraint violation, in units of the objective's first value (COBYLA takes
# the constraints itself; Nelder-Mead and Powell see them only through this penalty)


FD_STEP = 1e-3  # unit-cube step of a finite-difference gradient (an output without a sensitivity)


class _Search:
    """One start's search: its evaluations (rows), a memo of the points it has seen, the objective's scale;
    for a gradient method each point's gradients (from its design sensitivities: :mod:`.gradients`)."""

    def __init__(self, study, constraints, out, executor, cache, index, x0, progress, lock, spans=None):
        self.study, self.constraints, self.out, self.executor, self.cache = study, constraints, out, executor, cache
        self.index, self.x0, self.progress, self.lock = index, x0, progress, lock
        self.spans = spans  # each range's span in SI (a gradient method's unit-cube scaling)
        self.evaluations: list[dict] = []
        self.memo: dict[tuple, dict] = {}
        self.scale = None
        self.message = ""
        self.differenced: set = set()  # what had no sensitivity and was differenced instead
        # a gradient method's constraints: the study's, split into smooth pieces, each scaled by its bound
        self.pieces = smooth_pieces(constraints, study.outputs) if spans is not None else []
        self.piece_constraints = [p[:3] for p in self.pieces]  # (left, op, right) as constraint_margins reads them
        self.piece_scales = None  # from the first point that computes (1 until then)

    def evaluate(self, x) -> dict:
        x = np.clip(np.asarray(x, float), 0.0, 1.0)
        key = tuple(np.round(x, 12))
        if key in self.memo:
            return self.memo[key]
        b = batch(self.study, [plan.values_at(self.study, x)], self.out, self.cache)
        run_batch(self.executor, b, None)
        r = row(self.study, b.jobs[0], self.constraints)
        r["start"], r["evaluation"] = self.index + 1, len(self.evaluations) + 1
        opt = self.study.optimize
        value = r.get(opt.objective)
        # a nan or inf objective (an output that could not be computed here, allowed by allow_missing) is a
        # failed point to the search, never a number COBYLA compares
        ok = r["status"] == "ok" and isinstance(value, (int, float)) and math.isfinite(value)
        margins = outs.constraint_margins(self.constraints, r) if ok else [None] * len(self.constraints)
        r["_objective"], r["_margins"] = (opt.sense * value if ok else None), margins
        if self.spans is not None:
            triples = self.piece_constraints
            r["_pieces"] = outs.constraint_margins(triples, r) if ok else [None] * len(triples)
            r["_gradients"] = self._gradients(b.jobs[0], triples, r) if ok else None
            if ok and self.piece_scales is None:
                self.piece_scales = [_bound_scale(t, r) for t in triples]
        if ok and self.scale is None:
            self.scale = max(abs(value), 1e-300)
            objective_gradient = (r.get("_gradients") or (None,))[0]
            if objective_gradient is not None and opt.method == "SLSQP":
                # SLSQP's first step is the scaled objective's negative gradient (its Hessian starts as the
                # identity): scaled so that no parameter moves further than initial_step of its range at once
                self.scale = max(self.scale, float(np.max(np.abs(objective_gradient))) / opt.initial_step)
        self.memo[key] = r
        self.evaluations.append(r)
        if self.progress:
            with self.lock:
                self.progress.advance(r["status"] != "ok", note=f"start {self.index + 1}")
        return r

    def _gradients(self, j, constraints, r: dict):
        """(objective gradient, [margin gradients of ``constraints``]) in the unit cube from the point's
        sensitivities; None where an output has none (differenced then).  ``r``: the point's row (its outputs'
        scatter statistics, where the study has a [tolerance])."""
        from . import gradients
        from .jobs import finished

        results = finished(j.folder)[1]
        keys = list(self.study.parameters)
        grads = gradients.output_gradients(self.study.outputs, results, keys)
        values = outs.collect(self.study.outputs, results)
        values.update({k: r[k] for k in outs.statistic_names(self.study.outputs) if k in r})
        objective = grads.get(self.study.optimize.objective)
        margins = gradients.margin_gradients(constraints, values, grads, len(keys))
        return (gradients.to_unit_cube(objective, self.spans),
                [gradients.to_unit_cube(g, self.spans) for g in margins])

    def _differenced(self, x, f, what: str):
        """A forward difference of ``f`` over the unit cube (each step a whole point), for what has no sensitivity."""
        self.differenced.add(what)
        x = np.clip(np.asarray(x, float), 0.0, 1.0)
        f0 = f(x)
        out = np.zeros(len(x))
        for i in range(len(x)):
            step = FD_STEP if x[i] + FD_STEP <= 1.0 else -FD_STEP
            e = x.copy()
            e[i] += step
            out[i] = (f(e) - f0) / step
        return out

    def gradient(self, x) -> np.ndarray:
        r = self.evaluate(x)
        g = r.get("_gradients")
        if r["_objective"] is None or g is None:
            return np.zeros(len(x))
        if g[0] is None:
            return self._differenced(x, self.objective, self.study.optimize.objective)
        return self.study.optimize.sense * g[0] / (self.scale or 1.0)

    def piece_gradient(self, k):
        def dg(x):
            r = self.evaluate(x)
            g = r.get("_gradients")
            if r["_objective"] is None or g is None:
                return np.zeros(len(x))
            if g[1][k] is None:
                return self._differenced(x, self.piece(k), self.study.constraints[self.pieces[k][3]])
            return g[1][k] / self._piece_scale(k)
        return dg

    def objective(self, x) -> float:
        r = self.evaluate(x)
        ref = self.scale or 1.0
        if r["_objective"] is None:  # a failed point: worse than anything seen
            seen = [e["_objective"] for e in self.evaluations if e["_objective"] is not None]
            return (max(seen) / ref if seen else 0.0) + PENALTY
        f = r["_objective"] / ref
        if self.study.optimize.method in ("Nelder-Mead", "Powell"):
            f += PENALTY * sum(max(0.0, -(m or 0.0)) / ref if m is None or math.isfinite(m) else 1.0
                               for m in r["_margins"])
        return f

    def margin(self, k):
        def g(x):
            m = self.evaluate(x)["_margins"][k]
            return -1.0 if m is None or not math.isfinite(m) else m / (self.scale or 1.0)
        return g

    def piece(self, k):
        def g(x):
            m = self.evaluate(x)["_pieces"][k]
            return -1.0 if m is None or not math.isfinite(m) else m / self._piece_scale(k)
        return g

    def _piece_scale(self, k) -> float:
        return self.piece_scales[k] if self.piece_scales is not None else 1.0

    def linearised(self, x):
        """(objective, its gradient, the pieces, their gradients) at x as the search scales them; None where the
        point failed (the sequential approximate search's view: :mod:`.sao`)."""
        r = self.evaluate(x)
        if r["_objective"] is None or r.get("_gradients") is None:
            return None
        k_all = range(len(self.pieces))
        return (self.objective(x), self.gradient(x), np.array([self.piece(k)(x) for k in k_all]),
                np.array([self.piece_gradient(k)(x) for k in k_all]).reshape(len(self.pieces), len(x)))

    def run(self):
        from scipy.optimize import minimize

        opt = self.study.optimize
        if opt.method == "SAO":
            from . import sao

            _, message, _ = sao.minimise(self.linearised, self.x0, opt.max_evaluations, opt.initial_step)
            self.message = message
            return self
        k_all = range(len(self.constraints))
        if self.spans is not None:
            self.evaluate(self.x0)  # the pieces' and the objective's scales, before scipy reads any
        if opt.method in ("COBYLA", "COBYQA"):
            constraints = [{"type": "ineq", "fun": self.margin(k)} for k in k_all]
        elif opt.method == "SLSQP":
            constraints = [{"type": "ineq", "fun": self.piece(k), "jac": self.piece_gradient(k)}
                           for k in range(len(self.pieces))]
        elif opt.method == "trust-constr":
            from scipy.optimize import NonlinearConstraint

            constraints = [NonlinearConstraint(self.piece(k), 0.0, np.inf,
                                               jac=lambda x, k=k: self.piece_gradient(k)(x)[None, :])
                           for k in range(len(self.pieces))]
        else:
            constraints = []
        n = opt.max_evaluations  # each method's names for its evaluation budget and first step (unit cube)
        step = opt.initial_step
        options = {"COBYLA": {"maxiter": n, "rhobeg": step}, "COBYQA": {"maxfev": n, "initial_tr_radius": step},
                   "Nelder-Mead": {"maxfev": n}, "Powell": {"maxfev": n}, "SLSQP": {"maxiter": n},
                   "trust-constr": {"maxiter": n, "initial_tr_radius": step}}[opt.method]
        gradient = self.gradient if self.spans is not None else None
        result = minimize(self.objective, self.x0, method=opt.method, jac=gradient, bounds=[(0.0, 1.0)] * len(self.x0),
                          constraints=constraints, options=options)
        self.message = str(result.message)
        return self


def _bound_scale(constraint: tuple, values: dict) -> float:
    """A piece's margin is divided by its bound's size (the right side's value, else the left's, else 1), so
    that a force in newtons and a frequency error weigh alike in the search."""
    for side in (constraint[2], constraint[0]):
        v = outs.evaluate(side, values, "constraints")
        if v is not None and math.isfinite(v) and abs(v) > 1e-12:
            return abs(float(v))
    return 1.0


def _closest(constraints: list, evaluations: list, texts: list, n: int = 3) -> list[dict]:
    """With no feasible point: the n points whose largest relative shortfall is smallest, each with the
    constraints it misses and by how much (relative to the bound)."""
    ranked = []
    for r in evaluations:
        if r["status"] != "ok":
            continue
        v = outs.relative_violations(constraints, r)
        if any(x is None for x in v):
            continue
        ranked.append((max(v), r, v))
    ranked.sort(key=lambda t: t[0])
    return [{"key": r["key"], "start": r["start"], "evaluation": r["evaluation"], "worst": worst,
             "missed": {t: x for t, x in zip(texts, v) if x > 0}} for worst, r, v in ranked[:n]]


def optimise(study, constraints: list, out, executor, resume: bool, cache: str | None, progress=None) -> StudyResult:
    opt = study.optimize
    names = list(study.parameters)
    lows, highs, units = plan.ranges(study)
    first = np.array([_unit(opt.start.get(n), lo, hi, u, n) for n, lo, hi, u in zip(names, lows, highs, units)])
    starts = [first] + list(_spread(len(names), opt.starts - 1, study.seed))
    prepare(study, out, [], resume)
    if progress:
        progress.start(opt.max_evaluations * len(starts), 0, unit="evaluations")
    t0 = time.perf_counter()
    lock = threading.Lock()
    spans = _spans_si(study, lows, highs, units) if opt.method in GRADIENT_OPTIMIZERS else None
    searches = [_Search(study, constraints, out, executor, cache, k, x0, progress, lock, spans)
                for k, x0 in enumerate(starts)]
    with ThreadPoolExecutor(max_workers=max(1, min(len(searches), executor.workers))) as threads:
        searches = list(threads.map(lambda s: s.run(), searches))
    evaluations = [r for s in searches for r in s.evaluations]
    best = _best(evaluations)
    for r in evaluations:
        r["best"] = r is best
        r.pop("_objective"), r.pop("_margins"), r.pop("_gradients", None), r.pop("_pieces", None)
    summary = {"objective": opt.objective, "sense": "minimise" if opt.sense > 0 else "maximise", "method": opt.method,
               "evaluations": len(evaluations), "starts": len(searches),
               "scipy_message": "; ".join(f"start {s.index + 1}: {s.message}" for s in searches),
               "best_key": best["key"] if best else None, "seconds": time.perf_counter() - t0}
    if spans is not None:
        differenced = sorted({w for s in searches for w in s.differenced})
        summary["gradients"] = ("design sensitivities" + (f"; finite differences for {', '.join(differenced)} "
                                                          "(no sensitivity)" if differenced else ""))
        banded = sorted({s for text in [*study.constraints, opt.objective] for s in outs.statistics_in(text)
                         if not s.endswith(".std")})
        if banded:
            summary["gradients"] += (f"; {', '.join(banded)}: each its output's gradient (the scatter's band moved "
                                     "with its nominal, its width held over a step)")
    if best is None and constraints:
        summary["closest"] = _closest(constraints, evaluations, study.constraints)
    return StudyResult(evaluations, optimisation=summary)


def _spans_si(study, lows, highs, units) -> np.ndarray:
    """Each range's span (high - low) in SI: the unit cube's scale for the SI sensitivities."""
    import math as m

    from .. import inputs
    from ..analysis.sensitivity import available
    from ..units import quantity

    known = available(inputs.parse(study.base, source_dir=study.base_path.parent))
    spans = []
    for name, lo, hi, unit in zip(study.parameters, lows, highs, units):
        dimension = known[name].dimension
        if unit:
            factor = quantity(f"1 {unit}", dimension) if dimension else 1.0
        else:  # a bare number: SI, but a part's angle in degrees (as a description reads it)
            factor = m.pi / 180 if dimension == "angle" else 1.0
        spans.append((hi - lo) * factor)
    return np.array(spans)


def _spread(d: int, n: int, seed: int) -> np.ndarray:
    """n start points spread over the unit cube (scrambled Sobol), away from its faces."""
    if n <= 0:
        return np.zeros((0, d))
    from scipy.stats import qmc

    return 0.1 + 0.8 * qmc.Sobol(d=d, scramble=True, seed=seed).random(n)


def _best(evaluations):
    ok = [e for e in evaluations if e["_objective"] is not None and all(m is not None and m >= 0 for m in e["_margins"])]
    return min(ok, key=lambda e: e["_objective"]) if ok else None


def _unit(value, lo, hi, unit, name) -> float:
    if value is None:
        return 0.5
    v, u = split_unit(value, f"optimize.start.{name}")
    if u != unit:
        raise InputError(f"optimize.start.{name}: got {value!r} (allowed a value in the range's unit, {unit or 'none'})")
    if not lo <= v <= hi:
        raise InputError(f"optimize.start.{name}: got {value!r} (allowed {lo:g} .. {hi:g})")
    return (v - lo) / (hi - lo)
