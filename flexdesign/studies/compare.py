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
disk.  Rows come back with ``design``, ``role`` (``match``, ``final``, ``tolerance``) and ``sweep``.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import InputError
from . import spec as studyspec

MAX_MATCH_STEPS = 8
KEYS = {"description", "designs", "match", "sweep", "tolerance", "outputs", "verdict", "analysis", "report"}


@dataclass
class Design:
    name: str
    study: studyspec.Study  # this design's one-point study: base, outputs, modes, pipeline
    match_parameter: str | None = None
    match_range: tuple | None = None  # (low, high, unit) in the written unit
    exponent: float = 1.0
    tolerance: dict = field(default_factory=dict)  # dotted parameter -> (count, within m)


@dataclass
class Comparison:
    path: Path
    text: str
    description: str
    designs: list
    outputs: dict
    verdict: dict  # output -> +1 (higher is better) or -1
    match_output: str | None
    match_tolerance: float
    sweep: dict | None  # {"parameter", "values", "nominal"} of the first design
    samples: int
    seed: int
    tolerance_outputs: list
    modes: int
    differences: list
    pipeline: dict
    report: dict = field(default_factory=dict)


def parse(data: dict, path: Path, text: str) -> Comparison:
    from ..spec import read_toml

    unknown = set(data) - KEYS
    if unknown:
        raise InputError(f"study: unknown key(s) {sorted(unknown)} (a comparison has {sorted(KEYS)})")
    designs_table = data["designs"]
    if not isinstance(designs_table, dict) or len(designs_table) < 2:
        raise InputError("study.designs: a comparison needs at least two [designs.<name>] tables with a base")
    outputs = data.get("outputs", {})
    if not outputs:
        raise InputError("study.outputs: name at least one output (a results.json key)")
    template = studyspec.parse_outputs_and_analysis(data, outputs, path.parent)
    designs = []
    for name, table in designs_table.items():
        if not isinstance(table, dict) or set(table) != {"base"}:
            raise InputError(f"designs.{name}: expected base = \"description file\"")
        base_path = (path.parent / table["base"]).resolve()
        if not base_path.is_file():
            raise InputError(f"designs.{name}.base: {str(base_path)!r} does not exist")
        base, _ = read_toml(base_path, f"designs.{name}.base")
        study = studyspec.Study(path=path, base_path=base_path, base=base, parameters={}, method="list", n=1, seed=1,
                                outputs=outputs, modes=template["modes"], text=text, pipeline=template["pipeline"])
        designs.append(Design(name=name, study=study))
    names = [d.name for d in designs]
    by_name = {d.name: d for d in designs}

    match = data.get("match")
    match_output, match_tolerance = None, 0.0
    if match is not None:
        if not isinstance(match, dict) or set(match) - {"output", "parameter", "range", "exponent", "tolerance"}:
            raise InputError("study.match: keys are output, parameter, range, exponent, tolerance")
        match_output = match.get("output")
        if match_output not in outputs:
            raise InputError(f"match.output: {match_output!r} is not one of the outputs {sorted(outputs)}")
        match_tolerance = float(match.get("tolerance", 0.005))
        if not 0 < match_tolerance < 0.5:
            raise InputError(f"match.tolerance: must be in (0, 0.5) (relative), got {match_tolerance!r}")
        for d in designs[1:]:
            parameter = (match.get("parameter") or {}).get(d.name)
            r = (match.get("range") or {}).get(d.name)
            if parameter is None or not isinstance(r, dict) or set(r) != {"low", "high"}:
                raise InputError(f"match: design {d.name!r} needs parameter = {{{d.name} = \"...\"}} and range = "
                                 f"{{{d.name} = {{low = ..., high = ...}}}}")
            lo, unit = studyspec._split(r["low"], f"match.range.{d.name}")
            hi, unit_hi = studyspec._split(r["high"], f"match.range.{d.name}")
            if unit != unit_hi or not 0 < lo < hi:
                raise InputError(f"match.range.{d.name}: need 0 < low < high in one unit, got {r['low']!r} .. "
                                 f"{r['high']!r}")
            d.match_parameter, d.match_range = parameter, (lo, hi, unit)
            d.exponent = float((match.get("exponent") or {}).get(d.name, 1.0))
            if d.exponent == 0:
                raise InputError(f"match.exponent.{d.name}: must be non-zero")

    sweep = data.get("sweep")
    if sweep is not None:
        if not isinstance(sweep, dict) or set(sweep) - {"parameter", "values", "nominal"} or "parameter" not in sweep:
            raise InputError("study.sweep: keys are parameter (of the first design), values (a list), nominal")
        values = sweep.get("values")
        if not isinstance(values, list) or not values:
            raise InputError("sweep.values: expected a non-empty list")
        nominal = sweep.get("nominal", studyspec.lookup(designs[0].study.base, sweep["parameter"]))
        if nominal not in values:
            raise InputError(f"sweep.nominal: {nominal!r} must be one of sweep.values {values}")
        sweep = {"parameter": sweep["parameter"], "values": values, "nominal": nominal}

    tol = data.get("tolerance", {})
    if not isinstance(tol, dict) or set(tol) - {"samples", "seed", "outputs", "differences"} - set(names):
        raise InputError(f"study.tolerance: keys are samples, seed, outputs, differences and the designs {names}")
    differences = tol.get("differences", [])
    for o in differences:
        if o not in outputs or studyspec.is_expression(outputs[o]):
            raise InputError(f"tolerance.differences: {o!r} must be an output read from results.json (not an "
                             f"expression); outputs are {sorted(outputs)}")
    samples = studyspec._whole(tol, "samples", 0, 0, "tolerance") if tol else 0
    tolerance_outputs = tol.get("outputs", [])
    for o in tolerance_outputs:
        if o not in outputs:
            raise InputError(f"tolerance.outputs: {o!r} is not one of the outputs {sorted(outputs)}")
    from ..units import to_si
    for name in set(tol) & set(names):
        for key, entry in tol[name].items():
            if not isinstance(entry, dict) or set(entry) != {"count", "within"}:
                raise InputError(f"tolerance.{name}.{key}: expected {{count = n, within = \"10 um\"}}")
            within = to_si(entry["within"], "length", f"tolerance.{name}.{key}.within")
            if within < 0 or not isinstance(entry["count"], int) or entry["count"] < 1:
                raise InputError(f"tolerance.{name}.{key}: need count >= 1 and within >= 0")
            by_name[name].tolerance[key] = (entry["count"], within)
    if samples == 1:
        raise InputError("tolerance.samples: need at least 2 samples for a distribution (or 0 for none)")

    verdict = {}
    for name, sense in data.get("verdict", {}).items():
        if name not in outputs or sense not in ("higher", "lower"):
            raise InputError(f"verdict.{name}: must name an output and be \"higher\" or \"lower\" (is better)")
        verdict[name] = 1.0 if sense == "higher" else -1.0
    return Comparison(path=path, text=text, description=data.get("description", ""), designs=designs,
                      outputs=outputs, verdict=verdict, match_output=match_output, match_tolerance=match_tolerance,
                      sweep=sweep, samples=samples, seed=int(tol.get("seed", 1)), tolerance_outputs=tolerance_outputs,
                      modes=template["modes"], differences=differences, pipeline=template["pipeline"],
                      report=data.get("report", {}))


# -- running -----------------------------------------------------------------------------------
def run_comparison(comp: Comparison, out, workers: int = 1, scheduler: str | None = None, resume: bool = False,
                   progress: bool = True) -> dict:
    """Every sweep value's matched pair, their convergence levels and the nominal pair's tolerance
    samples; returns {"rows": [...], "pairs": [{sweep value, design -> row}], "tolerance": {...}}."""
    from ..analysis.tolerance import summarise
    from .run import Executor, attach_convergence, finished, job, level_jobs, prepare, row

    out = Path(out)
    first, others = comp.designs[0], comp.designs[1:]
    values = comp.sweep["values"] if comp.sweep else [None]
    chains = []
    for v in values:
        a = job(first.study, {comp.sweep["parameter"]: v} if comp.sweep else {}, out)
        chain = {"sweep": v, "final": {first.name: a}, "search": {}}
        for d in others:
            if d.match_parameter:
                lo, hi, unit = d.match_range
                start = studyspec._split(studyspec.lookup(d.study.base, d.match_parameter), d.match_parameter)
                x0 = start[0] if start[1] == unit and lo <= start[0] <= hi else math.sqrt(lo * hi)
                chain["search"][d.name] = {"x": [x0], "jobs": [_at(d, x0, out, job)], "done": False, "error": None}
            else:
                chain["final"][d.name] = job(d.study, {}, out)
        chains.append(chain)
    prepare(first.study, out, [], resume)
    if not resume and any(finished(c["final"][first.name]["folder"]) for c in chains):
        raise InputError(f"--out: {str(out)!r} already holds points of a study; use --resume to continue it "
                         "or choose another folder")
    rows: list[dict] = []
    t0 = time.perf_counter()
    with Executor(workers, scheduler, comp.pipeline.get("threads", 1)) as executor:
        def run(jobs, what):
            # once each: the searches of several sweep values start from the same point
            todo = list({j["key"]: j for j in jobs if finished(j["folder"]) is None}.values())
            if progress:
                print(f"\r{what}: {len(todo)} of {len(jobs)} points to solve, {time.perf_counter() - t0:.0f} s   ",
                      end="", file=sys.stderr, flush=True)
            for _ in executor.map(first.study, todo):
                pass

        # round 0: every first-design point and every search's start; then one secant step per round
        run([c["final"][first.name] for c in chains] + [s["jobs"][-1] for c in chains for s in c["search"].values()],
            "match round 1")
        for step in range(MAX_MATCH_STEPS):
            pending = []
            for c in chains:
                target = row(first.study, c["final"][first.name]).get(comp.match_output) if comp.match_output else None
                for d in others:
                    s = c["search"].get(d.name)
                    if s is None or s["done"]:
                        continue
                    nxt = _next(d, s, target, comp, row)
                    if nxt is None:
                        s["done"] = True
                        c["final"][d.name] = s["jobs"][-1]
                        continue
                    s["x"].append(nxt)
                    s["jobs"].append(_at(d, nxt, out, job))
                    pending.append(s["jobs"][-1])
            if not pending:
                break
            run(pending, f"match round {step + 2}")
        for c in chains:
            for d in others:
                s = c["search"].get(d.name)
                if s is not None and not s["done"]:
                    s["done"], s["error"] = True, f"no match within {MAX_MATCH_STEPS} steps"
                    c["final"][d.name] = s["jobs"][-1]

        # convergence levels of every final point, and the nominal pair's tolerance samples
        levels = {}
        if comp.pipeline.get("convergence"):
            for c in chains:
                for d in comp.designs:
                    levels[c["final"][d.name]["key"]] = (d, level_jobs(d.study, c["final"][d.name], out))
        nominal = next(c for c in chains if c["sweep"] == (comp.sweep["nominal"] if comp.sweep else None))
        samples = _tolerance_jobs(comp, nominal, out, job) if comp.samples else []
        run([lj for _, ljs in levels.values() for lj in ljs] + [j for _, j in samples], "convergence and tolerance")
    if progress:
        print(file=sys.stderr)
    for c in chains:
        for d in comp.designs:
            j = c["final"][d.name]
            if j["key"] in levels:
                attach_convergence(j, levels[j["key"]][1])

    pairs = []
    for c in chains:
        pair = {"sweep": c["sweep"], "rows": {}, "match_error": {}}
        for d in comp.designs:
            s = c["search"].get(d.name)
            if s is not None:
                for j in s["jobs"][:-1]:
                    rows.append(_row(row, d, j, "match", c["sweep"]))
                pair["match_error"][d.name] = s["error"]
            r = _row(row, d, c["final"][d.name], "final", c["sweep"])
            if s is not None and s["error"]:
                r["error"] = (r.get("error") or "") + f" (match: {s['error']})"
            rows.append(r)
            pair["rows"][d.name] = r
        pairs.append(pair)
    tolerance_rows = {d.name: [] for d in comp.designs}
    for d, j in samples:
        r = _row(row, d, j, "tolerance", nominal["sweep"])
        if comp.differences and r["status"] == "ok":
            _relative_to(comp, r, next(p for p in pairs if p["sweep"] == nominal["sweep"])["rows"][d.name])
        rows.append(r)
        tolerance_rows[d.name].append(r)
    return {"rows": rows, "pairs": pairs, "nominal": nominal["sweep"],
            "tolerance": {name: summarise(rs, comp.tolerance_outputs) for name, rs in tolerance_rows.items()
                          if rs}}


def _at(d: Design, x: float, out, job) -> dict:
    return job(d.study, {d.match_parameter: studyspec._join(x, d.match_range[2])}, out)


def _next(d: Design, s: dict, target, comp: Comparison, row):
    """The search's next parameter value, or None when it has matched (or cannot: s["error"] says why)."""
    values = [row(d.study, j).get(comp.match_output) for j in s["jobs"]]
    y = values[-1]
    if not isinstance(target, (int, float)) or target <= 0:
        s["error"] = f"the first design's {comp.match_output} is {target!r}: nothing to match"
        return None
    if not isinstance(y, (int, float)) or y <= 0:
        s["error"] = f"{comp.match_output} = {y!r} at {d.match_parameter} = {s['x'][-1]:g} {d.match_range[2]}"
        return None
    if abs(y / target - 1) <= comp.match_tolerance:
        return None
    p = d.exponent
    if len(values) >= 2 and isinstance(values[-2], (int, float)) and values[-2] > 0 and s["x"][-1] != s["x"][-2]:
        slope = math.log(y / values[-2]) / math.log(s["x"][-1] / s["x"][-2])
        if np.isfinite(slope) and slope != 0:
            p = slope
    lo, hi, unit = d.match_range
    x = float(np.clip(s["x"][-1] * (target / y) ** (1 / p), lo, hi))
    if x == s["x"][-1]:  # pinned at a bound
        s["error"] = (f"{comp.match_output} = {target:.4g} needs {d.match_parameter} outside {lo:g} .. {hi:g} {unit} "
                      f"(at {x:g} {unit}: {y:.4g})")
        return None
    return x


def _tolerance_jobs(comp: Comparison, nominal: dict, out, job) -> list:
    rng = np.random.default_rng(comp.seed)
    jobs = []
    for d in comp.designs:
        if not d.tolerance:
            continue
        base_values = dict(nominal["final"][d.name]["values"])
        for _ in range(comp.samples):
            values = dict(base_values)
            for key, (count, within) in d.tolerance.items():
                values[key] = [f"{v:.6g} m" for v in rng.uniform(-within, within, count)]
            jobs.append((d, job(d.study, values, out)))
    return jobs


def _row(row, d: Design, j: dict, role: str, sweep) -> dict:
    r = row(d.study, j)
    r.update({"design": d.name, "role": role, "sweep": sweep})
    return r


def _relative_to(comp: Comparison, r: dict, nominal: dict):
    """``differences`` outputs as the sample's change from the nominal part (same mesh topology: the
    nominal's meshing-noise share cancels), and every expression re-evaluated over them."""
    values = {}
    for name, what in comp.outputs.items():
        if name in comp.differences:
            a, b = r.get(name), nominal.get(name)
            values[name] = a - b if isinstance(a, float) and isinstance(b, float) else None
        elif studyspec.is_expression(what):
            values[name] = studyspec.evaluate(what, values)
        else:
            values[name] = r.get(name)
    r.update(values)


def verdict(comp: Comparison, result: dict) -> list[dict]:
    """At the nominal point: per verdict output each design's value, the better design and by how much
    (the ratio of the better value to the worse); tolerance outputs also by their median over the samples."""
    pair = next(p for p in result["pairs"] if p["sweep"] == result["nominal"])
    lines = []
    for name, sense in comp.verdict.items():
        judged = name in comp.tolerance_outputs and result["tolerance"]
        entries = [("nominal" + (" (not judged)" if judged else ""), {d: pair["rows"][d].get(name) for d in pair["rows"]})]
        if judged:  # a symmetric drawing's parasitic motion is meshing noise: judge the scatter's median
            entries.append(("tolerance median", {d: result["tolerance"].get(d, {}).get(name, {}).get("median")
                                                 for d in pair["rows"]}))
        for what, values in entries:
            known = {d: v for d, v in values.items() if isinstance(v, (int, float))}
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
