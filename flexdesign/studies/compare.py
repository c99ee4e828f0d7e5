"""A comparison study: designs of different kinds, matched on one output, compared on the others.

    description = "diaphragm guider vs notch-hinge guider"
    [designs.diaphragm]                      # the first design is the reference of the match
    base = "../geometry/diaphragm_arc.toml"
    [designs.notch]
    base = "../geometry/notch_guider.toml"
    [match]                                  # each other design tuned until output = the first's
    output = "k_z_n_per_m"
    parameter = {notch = "hinge_thickness"}
    range = {notch = {low = "0.2 mm", high = "1.5 mm"}}
    exponent = {notch = 2.5}                 # first step's guess: output ~ parameter^exponent
    tolerance = 0.005                        # relative
    [sweep]                                  # optional: the first design's parameter, the match redone
    parameter = "thickness"                  # at every value
    values = ["0.6 mm", "1 mm", "1.4 mm"]
    nominal = "1 mm"                         # the verdict's point (default: the base's own value)
    [tolerance]                              # optional: manufacturing scatter on the nominal pair
    samples = 6
    seed = 1
    outputs = ["tilt_per_z"]                 # summarised over the samples
    differences = ["rx_per_z", "ry_per_z"]   # taken as the sample's change from the nominal part
    diaphragm = {thickness_wedge = {count = 2, within = "10 um"}}   # each entry uniform within +-
    notch = {hinge_thickness_errors = {count = 8, within = "10 um"}}
    [outputs]                                # as a study's, read from every design's results.json
    [verdict]                                # output -> "higher" or "lower" is better
    [analysis]                               # modes, convergence (on every final point), threads

The match is a secant search in log-log coordinates (output ~ parameter^p, p re-estimated from the
last two points), run in rounds: every sweep value's search advances one step per round, all in one
batch of independent points (process pool or dask).  Every evaluation is an ordinary design point
(hashed, written atomically under ``points/``), so a re-run or ``--resume`` replays the searches from
disk.  Rows come back with ``design``, ``role`` (``match``, ``final``, ``tolerance``) and ``sweep``; the
verdict (:func:`verdict`) is computed here, for the report to print.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..inputs.study import join_unit, split_unit
from . import outputs as outs
from .jobs import Job, attach_convergence, finished, job, level_jobs, output_errors, prepare, row
from .sweep import Batch, run_batch

MAX_MATCH_STEPS = 8


@dataclass
class Search:
    """One design's secant search at one sweep value: the parameter values tried and their jobs."""

    x: list
    jobs: list
    done: bool = False
    error: str | None = None


@dataclass
class Chain:
    """One sweep value: the first design's point, every other design's search, the final points."""

    sweep: object
    final: dict  # design name -> Job
    search: dict = field(default_factory=dict)  # design name -> Search


@dataclass
class ComparisonResult:
    rows: list  # results.csv lines (plain dicts) with design, role, sweep
    pairs: list  # per sweep value: {"sweep", "rows": design -> row, "match_error": design -> error}
    nominal: object
    tolerance: dict  # design -> output -> statistics
    verdict: list = field(default_factory=list)  # :func:`verdict` lines
    scatter_warnings: dict = field(default_factory=dict)  # design -> where its linear band stretches first order

    @property
    def failed(self) -> int:
        return sum(r["status"] != "ok" or bool(r.get("error")) for r in self.rows)


def run(comp, out, executor, resume: bool, cache: str | None, progress=None) -> ComparisonResult:
    """Every sweep value's matched pair, their convergence levels and the nominal pair's tolerance samples."""
    out = Path(out)
    first = comp.designs[0]
    chains = [_chain(comp, v, out, cache) for v in (comp.sweep["values"] if comp.sweep else [None])]
    prepare(first.study, out, [], resume)
    if not resume and any(finished(c.final[first.name].folder) for c in chains):
        raise InputError(f"study.out: {str(out)!r} already holds points of a study; use --resume to continue it "
                         "or choose another folder")

    def run_round(jobs: list[Job]):
        unique = list({j.key: j for j in jobs}.values())  # the searches of several sweep values may meet
        run_batch(executor, Batch(unique), progress)

    # round 0: every design's own point (the first's, and the others' not matched) and every search's start;
    # then one secant step per round
    run_round([j for c in chains for j in c.final.values()] + [s.jobs[-1] for c in chains for s in c.search.values()])
    for _ in range(MAX_MATCH_STEPS):
        pending = _advance(comp, chains, out, cache)
        if not pending:
            break
        run_round(pending)
    for c in chains:
        for name, s in c.search.items():
            if not s.done:
                s.done, s.error = True, f"no match within {MAX_MATCH_STEPS} steps"
                c.final[name] = s.jobs[-1]
    levels = {}
    if comp.pipeline.analysis.convergence:
        for c in chains:
            for d in comp.designs:
                levels[c.final[d.name].key] = level_jobs(c.final[d.name], out)
    nominal = next(c for c in chains if c.sweep == (comp.sweep["nominal"] if comp.sweep else None))
    samples = _tolerance_jobs(comp, nominal, out, cache) if comp.samples else []
    run_batch(executor, Batch([lj for ljs in levels.values() for lj in ljs] + [j for _, j in samples]), progress)
    for c in chains:
        for d in comp.designs:
            j = c.final[d.name]
            if j.key in levels:
                attach_convergence(j, levels[j.key])
    result = _collect(comp, chains, nominal, samples, levels)
    result.verdict = verdict(comp, result)
    return result


def _chain(comp, value, out: Path, cache) -> Chain:
    first, others = comp.designs[0], comp.designs[1:]
    c = Chain(value, {first.name: job(first.study, {comp.sweep["parameter"]: value} if comp.sweep else {}, out, cache)})
    for d in others:
        if d.match_parameter:
            lo, hi, unit = d.match_range
            start = split_unit(outs.lookup(d.study.base, d.match_parameter), d.match_parameter) \
                if outs.lookup(d.study.base, d.match_parameter) is not None else (None, None)
            x0 = start[0] if start[1] == unit and lo <= start[0] <= hi else math.sqrt(lo * hi)
            c.search[d.name] = Search([x0], [_at(d, x0, out, cache)])
        else:
            c.final[d.name] = job(d.study, {}, out, cache)
    return c


def _advance(comp, chains: list[Chain], out, cache) -> list[Job]:
    """One secant step of every unfinished search; the jobs to run next."""
    first, pending = comp.designs[0], []
    constraints: list = []
    for c in chains:
        target = row(first.study, c.final[first.name], constraints).get(comp.match_output) if comp.match_output else None
        for d in comp.designs[1:]:
            s = c.search.get(d.name)
            if s is None or s.done:
                continue
            nxt = _next(d, s, target, comp)
            if nxt is None:
                s.done = True
                c.final[d.name] = s.jobs[-1]
                continue
            s.x.append(nxt)
            s.jobs.append(_at(d, nxt, out, cache))
            pending.append(s.jobs[-1])
    return pending


def _at(d, x: float, out, cache) -> Job:
    return job(d.study, {d.match_parameter: join_unit(x, d.match_range[2])}, out, cache)


def _next(d, s: Search, target, comp):
    """The search's next parameter value, or None when it has matched (or cannot: ``s.error`` says why)."""
    values = [row(d.study, j, []).get(comp.match_output) for j in s.jobs]
    y = values[-1]
    if not isinstance(target, (int, float)) or target <= 0:
        s.error = f"the first design's {comp.match_output} is {target!r}: nothing to match"
        return None
    if not isinstance(y, (int, float)) or y <= 0:
        s.error = f"{comp.match_output} = {y!r} at {d.match_parameter} = {s.x[-1]:g} {d.match_range[2]}"
        return None
    if abs(y / target - 1) <= comp.match_tolerance:
        return None
    p = d.exponent
    if len(values) >= 2 and isinstance(values[-2], (int, float)) and values[-2] > 0 and s.x[-1] != s.x[-2]:
        slope = math.log(y / values[-2]) / math.log(s.x[-1] / s.x[-2])
        if np.isfinite(slope) and slope != 0:
            p = slope
    lo, hi, unit = d.match_range
    x = float(np.clip(s.x[-1] * (target / y) ** (1 / p), lo, hi))
    if x == s.x[-1]:  # pinned at a bound
        s.error = (f"{comp.match_output} = {target:.4g} needs {d.match_parameter} outside {lo:g} .. {hi:g} {unit} "
                   f"(at {x:g} {unit}: {y:.4g})")
        return None
    return x


def _tolerance_jobs(comp, nominal: Chain, out, cache) -> list:
    rng = np.random.default_rng(comp.seed)
    jobs = []
    for d in comp.designs:
        base_values = dict(nominal.final[d.name].values)
        if d.stage_scatter:
            from .tolerance import perturbations, tolerances

            drawn = perturbations(d.study.base, tolerances(d.stage_scatter), comp.samples, comp.seed)
            for k in range(comp.samples):
                jobs.append((d, job(d.study, {**base_values, **{key: v[k] for key, v in drawn.items()}}, out, cache)))
            continue
        if not d.tolerance:
            continue
        for _ in range(comp.samples):
            values = dict(base_values)
            for key, (count, within) in d.tolerance.items():
                values[key] = [f"{v:.6g} m" for v in rng.uniform(-within, within, count)]
            jobs.append((d, job(d.study, values, out, cache)))
    return jobs


def _collect(comp, chains: list[Chain], nominal: Chain, samples: list, levels: dict) -> ComparisonResult:
    """``levels``: final point key -> its convergence level points (none where the comparison has no check)."""
    from .tolerance import summarise

    rows, pairs = [], []
    for c in chains:
        pair = {"sweep": c.sweep, "rows": {}, "match_error": {}}
        for d in comp.designs:
            s = c.search.get(d.name)
            if s is not None:
                rows += [_row(d, j, "match", c.sweep) for j in s.jobs[:-1]]
                pair["match_error"][d.name] = s.error
            r = _row(d, c.final[d.name], "final", c.sweep)
            r.update(output_errors(d.study.outputs, c.final[d.name], levels.get(c.final[d.name].key, [])))
            if s is not None and s.error:
                r["error"] = (r.get("error") or "") + f" (match: {s.error})"
            rows.append(r)
            pair["rows"][d.name] = r
        pairs.append(pair)
    tolerance_rows = {d.name: [] for d in comp.designs}
    nominal_pair = next(p for p in pairs if p["sweep"] == nominal.sweep)
    for d, j in samples:
        r = _row(d, j, "tolerance", nominal.sweep)
        if comp.differences and r["status"] == "ok":
            _relative_to(comp, r, nominal_pair["rows"][d.name])
        rows.append(r)
        tolerance_rows[d.name].append(r)
    if comp.tolerance_method == "linear":
        from .budget import first_order_warning

        scattered = [d for d in comp.designs if d.study.pipeline.scatter]
        warnings = {d.name: first_order_warning(d.study.base, d.study.pipeline.scatter) for d in scattered}
        return ComparisonResult(rows, pairs, nominal.sweep, {d.name: linear_statistics(nominal_pair["rows"][d.name],
                                                                                        comp.outputs)
                                                             for d in scattered},
                                scatter_warnings={k: v for k, v in warnings.items() if v})
    # every output is summarised over the samples (a verdict figure's worst sample is the one to see: a safety
    # factor below 1 hides in a band of the others), the verdict giving each its sense
    senses = dict(comp.verdict)
    return ComparisonResult(rows, pairs, nominal.sweep, {name: summarise(rs, list(comp.outputs), senses)
                                                         for name, rs in tolerance_rows.items() if rs})


def linear_statistics(nominal_row: dict, outputs) -> dict:
    """A design's tolerance statistics from its nominal point's linear budget (its row's ``name.p05``, ``.p95``,
    ``.std``: :func:`.budget.output_statistics`), in :func:`.tolerance.summarise`'s keys: the median is the
    nominal (first order), no sample, no worst one; an output without a band (nan: no sensitivity) is left out.

    >>> linear_statistics({"status": "ok", "f": 10.0, "f.p05": 9.0, "f.p95": 11.0, "f.std": 0.6, "r": 2.0,
    ...                    "r.p05": float("nan")}, ["f", "r"])["f"]["p95"]
    11.0
    """
    if nominal_row.get("status") != "ok":
        return {}
    out = {}
    for name in outputs:
        band = [nominal_row.get(f"{name}.{s}") for s in ("p05", "p95", "std")]
        value = nominal_row.get(name)
        if not all(isinstance(x, (int, float)) and math.isfinite(x) for x in band + [value]):
            continue
        out[name] = {"median": float(value), "std": band[2], "p5": band[0], "p95": band[1], "min": None, "max": None,
                     "worst": None, "worst_key": None, "samples": 0, "not_finite": 0, "method": "linear"}
    return out


def _row(d, j: Job, role: str, sweep) -> dict:
    r = row(d.study, j, [])
    r.update({"design": d.name, "role": role, "sweep": sweep})
    return r


def _relative_to(comp, r: dict, nominal: dict):
    """``differences`` outputs as the sample's change from the nominal part (same mesh topology: the
    nominal's meshing-noise share cancels), and every expression re-evaluated over them."""
    values = {}
    for name, what in comp.outputs.items():
        if name in comp.differences:
            a, b = r.get(name), nominal.get(name)
            values[name] = a - b if isinstance(a, (int, float)) and isinstance(b, (int, float)) else None
        elif outs.is_expression(what):
            values[name] = outs.evaluate(what, values, f"outputs.{name}")
        else:
            values[name] = r.get(name)
    r.update(values)


def verdict(comp, result: ComparisonResult) -> list[dict]:
    """At the nominal point: per verdict output each design's value, the better design and by how much
    (the ratio of the better value to the worse); tolerance outputs also by their median over the samples."""
    pair = next(p for p in result.pairs if p["sweep"] == result.nominal)
    lines = []
    for name, sense in comp.verdict.items():
        judged = name in comp.tolerance_outputs and result.tolerance
        entries = [("nominal" + (" (not judged)" if judged else ""), {d: pair["rows"][d].get(name) for d in pair["rows"]})]
        if judged and comp.tolerance_method == "linear":  # first order: the band's worse side, 5 % of builds beyond
            side = "p5" if sense > 0 else "p95"
            entries.append((f"tolerance {'5' if sense > 0 else '95'} % (linear budget)",
                            {d: result.tolerance.get(d, {}).get(name, {}).get(side) for d in pair["rows"]}))
        elif judged:  # a symmetric drawing's parasitic motion is meshing noise: judge the scatter's median
            entries.append(("tolerance median", {d: result.tolerance.get(d, {}).get(name, {}).get("median")
                                                 for d in pair["rows"]}))
        for what, values in entries:
            # a nan or inf value judges nothing: the line names no winner (the value itself is shown as it is)
            known = {d: v for d, v in values.items() if isinstance(v, (int, float)) and math.isfinite(v)}
            line = {"output": name, "what": what, "better_is": "higher" if sense > 0 else "lower", "values": values,
                    "errors": {d: pair["rows"][d].get(f"{name}_error") for d in pair["rows"]}
                    if what.startswith("nominal") else {}, "winner": None, "by": None}
            if len(known) == len(values) and len(known) >= 2 and "not judged" not in what:
                order = sorted(known, key=lambda d: sense * known[d], reverse=True)
                best, worst = known[order[0]], known[order[-1]]
                line["winner"] = order[0]
                line["by"] = max(best / worst, worst / best) if best * worst > 0 else None
            lines.append(line)
    return lines
