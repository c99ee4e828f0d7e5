"""``[optimize]``: minimise or maximise one output over the range parameters with scipy.optimize.

    [parameters]
    limb_angle = {low = "5 deg", high = "30 deg"}        # bounds of the search
    [optimize]
    maximize = "R"                                       # or minimize = "peak_stress"
    method = "COBYLA"                                    # COBYLA | COBYQA | Nelder-Mead | Powell
    max_evaluations = 20
    constraints = ...                                    # the study's top-level constraints = ["f1 >= 2000"]

The search runs in the unit cube (each range scaled to [0, 1]) from ``start`` (default: the middle).
Every evaluation is an ordinary design point - hashed, written atomically under ``points/`` - so a
re-run or ``--resume`` replays the (deterministic) search from the finished points without solving
them again.  A failed point (infeasible geometry) counts as a bad objective, not as an error.  The
rows come back in evaluation order, with ``evaluation`` and the best feasible point marked.
"""

from __future__ import annotations

import sys
import time

import numpy as np

from ..errors import InputError
from . import spec as studyspec

PENALTY = 1e3  # per unit of constraint violation, in units of the objective's first value (COBYLA takes
# the constraints itself; Nelder-Mead and Powell see them only through this penalty)


def optimise(study, out, workers: int = 1, scheduler: str | None = None, resume: bool = False,
             progress: bool = True) -> list[dict]:
    from scipy.optimize import minimize

    from .run import Executor, attach_convergence, finished, job, level_jobs, prepare, row

    opt = study.optimize
    names = list(study.parameters)
    lows, highs, units = study.ranges()
    x0 = np.array([_unit(opt["start"].get(n), lo, hi, u, n) for n, lo, hi, u in zip(names, lows, highs, units)])
    prepare(study, out, [], resume)
    evaluations: list[dict] = []
    cache: dict[tuple, dict] = {}
    scale = {}
    t0 = time.perf_counter()

    def evaluate(x) -> dict:
        x = np.clip(np.asarray(x, float), 0.0, 1.0)
        key = tuple(np.round(x, 12))
        if key in cache:
            return cache[key]
        j = job(study, study.values_at(x), out)
        levels = level_jobs(study, j, out) if study.pipeline.get("convergence") else []
        todo = [k for k in [j] + levels if finished(k["folder"]) is None]
        for _ in executor.map(study, todo):
            pass
        if levels:
            attach_convergence(j, levels)
        r = row(study, j)
        r["evaluation"] = len(evaluations) + 1
        value = r.get(opt["objective"])
        ok = r["status"] == "ok" and isinstance(value, (int, float))
        if ok and not scale:
            scale["objective"] = max(abs(value), 1e-300)
        margins = studyspec.constraint_margins(study.constraints, r) if ok else [None] * len(study.constraints)
        r["_objective"] = opt["sense"] * value if ok else None
        r["_margins"] = margins
        cache[key] = r
        evaluations.append(r)
        if progress:
            best = _best(evaluations, opt)
            print(f"\revaluation {len(evaluations)}/{opt['max_evaluations']}, best {opt['objective']} = "
                  f"{best[opt['objective']] if best else '—'}, {time.perf_counter() - t0:.0f} s   ",
                  end="", file=sys.stderr, flush=True)
        return r

    def objective(x):
        r = evaluate(x)
        ref = scale.get("objective", 1.0)
        if r["_objective"] is None:  # a failed point: worse than anything seen
            seen = [e["_objective"] for e in evaluations if e["_objective"] is not None]
            return (max(seen) / ref if seen else 0.0) + PENALTY
        f = r["_objective"] / ref
        if opt["method"] in ("Nelder-Mead", "Powell"):
            f += PENALTY * sum(max(0.0, -(m or 0.0)) / ref for m in r["_margins"])
        return f

    def margin(k):
        def g(x):
            m = evaluate(x)["_margins"][k]
            return -1.0 if m is None else m / scale.get("objective", 1.0)
        return g

    constraints = ([{"type": "ineq", "fun": margin(k)} for k in range(len(study.constraints))]
                   if opt["method"] in ("COBYLA", "COBYQA") else [])
    n = opt["max_evaluations"]  # each method's names for its evaluation budget and first step (unit cube)
    options = {"COBYLA": {"maxiter": n, "rhobeg": 0.25}, "COBYQA": {"maxfev": n, "initial_tr_radius": 0.25},
               "Nelder-Mead": {"maxfev": n}, "Powell": {"maxfev": n}}[opt["method"]]
    with Executor(workers, scheduler, study.pipeline.get("threads", 1)) as executor:
        result = minimize(objective, x0, method=opt["method"], bounds=[(0.0, 1.0)] * len(names),
                          constraints=constraints, options=options)
    if progress:
        print(file=sys.stderr)
    best = _best(evaluations, opt)
    for r in evaluations:
        r["best"] = r is best
        r.pop("_objective"), r.pop("_margins")
    study.report = {**study.report, "optimisation": {
        "objective": opt["objective"], "sense": "minimise" if opt["sense"] > 0 else "maximise",
        "method": opt["method"], "evaluations": len(evaluations), "scipy_message": str(result.message),
        "best_key": best["key"] if best else None}}
    return evaluations


def _best(evaluations, opt):
    ok = [e for e in evaluations if e["_objective"] is not None and all(m is not None and m >= 0 for m in e["_margins"])]
    return min(ok, key=lambda e: e["_objective"]) if ok else None


def _unit(value, lo, hi, unit, name) -> float:
    if value is None:
        return 0.5
    v, u = studyspec._split(value, name)
    if u != unit:
        raise InputError(f"optimize.start.{name}: write it in the range's unit ({unit or 'none'}), got {value!r}")
    if not lo <= v <= hi:
        raise InputError(f"optimize.start.{name}: {value!r} is outside the range {lo:g} .. {hi:g}")
    return (v - lo) / (hi - lo)
