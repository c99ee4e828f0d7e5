"""Study files (TOML) -> :class:`StudySpec` (a sweep, sample or optimisation over one description) or
:class:`ComparisonSpec` (designs matched on one output and compared), each table declared once.

The outputs' expressions and the constraints are checked by :mod:`flexdesign.studies.outputs` when the
study is loaded (:func:`flexdesign.studies.run.load`), before any point runs.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from pathlib import Path

from .files import read_description, read_toml
from .rom import ROM, RomOptions
from .rom import options as rom_options
from .schema import (REQUIRED, Anything, Boolean, Choice, Field, Integer, ListOf, Mapping, Nested, Number, Quantity,
                     Table, Text, refuse)

SAMPLERS = ("grid", "list", "lhs", "sobol")
OPTIMIZERS = ("COBYLA", "COBYQA", "Nelder-Mead", "Powell", "SLSQP", "trust-constr",  # scipy.optimize with bounds
              "SAO")  # flexdesign.studies.sao: sequential approximate optimisation
GRADIENT_OPTIMIZERS = ("SLSQP", "trust-constr", "SAO")  # these take each point's design sensitivities as gradients

SAMPLE = Table("sample", "how the points are chosen", [
    Field("method", Choice(SAMPLERS), "grid", "every combination of the lists (grid), the lists zipped (list), "
          "or n points of the ranges (lhs, sobol)"),
    Field("n", Integer(), 8, "lhs, sobol: the number of points", minimum=1, maximum=100000),
    Field("seed", Integer(), 1, "lhs, sobol: the random seed"),
    Field("labels", ListOf(Text("a name")), None, "list: a short name per point, for the report's columns"),
])

ANALYSIS = Table("analysis", "what each point computes", [
    Field("modes", Integer(), 6, "modes per point", minimum=0, maximum=500),
    Field("convergence", Boolean(), False, "every point's mesh-convergence check (two further meshes, a stage's "
          "from superelements two per group of parts, run as points of their own)"),
    Field("threads", Integer(), 1, "threads per point (a study of one big point: the machine's cores)", minimum=1,
          maximum=256),
    Field("method", Choice(("superelements", "full")), None, "a stage's: from superelements, or monolithic",
          default_doc="the description's [analysis] method"),
])

REPORT = Table("report", "what the report adds", [
    Field("paper", Mapping(Number(), "output", identifiers=False), None, "output = a published value to print beside"),
    Field("paper_note", Text(), None, "a paragraph under that table"),
    Field("note", Text(), None, "a paragraph under the verdict (comparisons)"),
    Field("mode_shapes", Integer(), None, "draw the best point's first n modes (1 .. min(6, analysis.modes))",
          minimum=1, maximum=6),
    Field("points_in_full", Integer(), 1, "points whose analysis, ROM and simulations are printed in full",
          minimum=0, maximum=100),
    Field("pictures", Boolean(), False, "each point draws its pictures (plan, first modes, the full stroke's "
          "stress field; points/<key>/pictures/), shown with the points printed in full"),
    Field("pareto", ListOf(Text(), min_items=2), None, "two outputs (both minimised) to plot as a Pareto front"),
])

OPTIMIZE = Table("optimize", "minimise or maximise one output over the range parameters (scipy.optimize)", [
    Field("minimize", Text("an output"), None, "the output to minimise (or maximize)"),
    Field("maximize", Text("an output"), None, "the output to maximise"),
    Field("method", Choice(OPTIMIZERS), "COBYLA", "the scipy.optimize.minimize method, or SAO (sequential "
          "approximate optimisation: one point a step, each step a quadratic program on the point's sensitivities "
          "within a move limit, SOL 200's way); SLSQP, trust-constr and SAO use every point's design sensitivities "
          "as the gradients of the objective and the constraints (an output without one: finite differences, said "
          "in the report)"),
    Field("max_evaluations", Integer(), 30, "the evaluation budget", minimum=2, maximum=100000),
    Field("start", Mapping(Anything("a value in the range's unit"), "parameter", identifiers=False), None,
          "where the search starts", default_doc="the middle of every range"),
    Field("starts", Integer(), 1, "independent searches from spread start points (the first from start)",
          minimum=1, maximum=64),
    Field("initial_step", Number(), 0.25, "the first step as a fraction of each range: COBYLA's rhobeg, COBYQA's and "
          "trust-constr's initial trust radius in the unit cube, SLSQP's largest first move (its objective scaled "
          "so), SAO's first move limit; small to refine a design already near its optimum",
          minimum=0.001, maximum=1.0),
])

EXTENDS = Field("extends", Text("a study file"), None, "another study file in the same folder whose keys this one's "
                "are laid over (tables merged key by key, anything else replaced): the same problem with another "
                "[optimize] method, say")

STUDY = Table("study", "a study: design points of one description, their outputs, constraints, optionally an "
              "optimisation, ROMs and simulations", [
    EXTENDS,
    Field("base", Text("a description file"), None, "the description every point starts from (relative to the "
          "study file)", default_doc="required unless bases"),
    Field("bases", ListOf(Text("a description file")), None, "a list sample: each point's own description file "
          "(relative to the study file), in the points' order, its [parameters] and [set] laid over it (a "
          "param.base column names it)"),
    Field("description", Text(), None, "a line for the report"),
    Field("parameters", Mapping(Anything("a list of values, or {low, high}"), "parameter", identifiers=False), None,
          "a dotted key of the description (lever.limb_angle, mesh.size) -> a list of values or a range"),
    Field("set", Mapping(Anything("a value"), "parameter", identifiers=False), None,
          "a dotted key -> the value every point takes (the base's changes held fixed through the study)"),
    Field("sample", Nested(SAMPLE), None, "how the points are chosen"),
    Field("outputs", Mapping(Text("a results.json key path or an expression"), "output"), REQUIRED,
          "name -> a key path of results.json (modes.0.frequency_hz) or an expression over earlier outputs"),
    Field("constraints", ListOf(Text("e.g. \"f1 >= 150\"")), None, "each point marked feasible when all hold"),
    Field("optimize", Nested(OPTIMIZE), None, "an optimisation instead of a sample"),
    Field("analysis", Nested(ANALYSIS), None, "what each point computes"),
    Field("rom", Nested(ROM), None, "each point's reduced model (flexdesign rom's options)"),
    Field("simulate", Mapping(Anything("a simulation file, or tune = true"), "simulation"), None,
          "name -> a simulation file run on each point's ROM (its plant replaced by the ROM); tune = true: each "
          "point's controller tuned for its ROM first (flexdesign tune: metrics are the tuned loop's, tune.* its "
          "gains, margins and the untuned metrics; tune_evaluations = its budget, default 150; tune_min_bandwidth = "
          "\"20 Hz\" holds the tuned loop's bandwidth on every corner)"),
    Field("report", Nested(REPORT), None, "what the report adds"),
    Field("tolerance", Mapping(Anything("a tolerance, e.g. \"10 um\", \"normal 3 um\" or 0.3"), "tolerance",
                               identifiers=False), None,
          "manufacturing scatter (flexdesign tolerance's names: hinge_thickness, limb_angle, membrane_thickness, "
          "slot_width, actuator_misalignment, drive_guidance): every output's p05, p95 and std at each point, from "
          "its linear error budget, for constraints and the objective (\"J_error.p95 <= 0.10\")"),
    Field("allow_missing", Boolean(), False, "a point whose outputs have no finite value (a division by zero, a "
          "key it lacks) is kept as ok with nan and its reason, not counted as failed"),
])

DESIGN = Table("design", "one design of a comparison", [
    Field("base", Text("a description file"), REQUIRED, "its description"),
    Field("set", Mapping(Anything("a value"), "parameter", identifiers=False), None,
          "a dotted key -> the value this design takes throughout (e.g. mesh.size)"),
])
RANGE = Table("range", "a search range", [
    Field("low", Anything("a number with an optional unit"), REQUIRED, "its low end"),
    Field("high", Anything("a number with an optional unit"), REQUIRED, "its high end"),
])
MATCH = Table("match", "every design but the first tuned until one output equals the first's", [
    Field("output", Text("an output"), REQUIRED, "the output matched"),
    Field("parameter", Mapping(Text("a dotted key"), "design"), None, "design -> the parameter tuned"),
    Field("range", Mapping(Nested(RANGE), "design"), None, "design -> its search range"),
    Field("exponent", Mapping(Number(), "design"), None, "design -> the first step's guess: output ~ parameter^p"),
    Field("tolerance", Number(), 0.005, "relative", minimum=0.0, maximum=0.5, exclusive=True),
])
SWEEP = Table("sweep", "the first design's parameter swept, the match redone at every value", [
    Field("parameter", Text("a dotted key"), REQUIRED, "the first design's parameter"),
    Field("values", ListOf(Anything("a value"), min_items=1), REQUIRED, "its values"),
    Field("nominal", Anything("one of values"), None, "the verdict's point", default_doc="the base's own value"),
])
SCATTER = Table("scatter", "a list parameter's manufacturing errors, each entry uniform within +-within", [
    Field("count", Integer(), REQUIRED, "entries", minimum=1, maximum=10000),
    Field("within", Quantity("length"), REQUIRED, "the tolerance", minimum=0.0),
])
TOLERANCE_METHODS = ("monte-carlo", "linear")
TOLERANCE = Table("tolerance", "manufacturing scatter on the nominal pair: samples, seed, outputs, differences, and "
                  "per design a table of its scattered list parameters", [
    Field("method", Choice(TOLERANCE_METHODS), "monte-carlo", "monte-carlo: `samples` scattered points per design; "
          "linear: each design's first-order budget from its sensitivities at its own point (a z_tilt_stage's `stage` "
          "scatter; no samples), its outputs' 5-95 % band and standard deviation"),
    Field("samples", Integer(), 0, "samples per design (0: none)", minimum=0, maximum=10000),
    Field("seed", Integer(), 1, "the random seed"),
    Field("outputs", ListOf(Text("an output")), None, "summarised over the samples"),
    Field("differences", ListOf(Text("an output")), None, "taken as the sample's change from the nominal part"),
], open=True)
COMPARISON = Table("comparison", "designs of different kinds, matched on one output, compared on the others", [
    EXTENDS,
    Field("description", Text(), None, "a line for the report"),
    Field("designs", Mapping(Nested(DESIGN), "design"), REQUIRED, "two or more designs; the first is the reference"),
    Field("match", Nested(MATCH), None, "the match"),
    Field("sweep", Nested(SWEEP), None, "a sweep of the first design"),
    Field("tolerance", Nested(TOLERANCE), None, "manufacturing scatter"),
    Field("outputs", Mapping(Text("a results.json key path or an expression"), "output"), REQUIRED,
          "as a study's, read from every design's results.json"),
    Field("verdict", Mapping(Choice(("higher", "lower")), "output"), None, "output -> which way is better"),
    Field("analysis", Nested(ANALYSIS), None, "what each point computes"),
    Field("report", Nested(REPORT), None, "what the report adds"),
    Field("rom", Nested(ROM), None, "each point's reduced model"),
    Field("simulate", Mapping(Text("a simulation file"), "simulation"), None, "simulations on each point's ROM"),
    Field("allow_missing", Boolean(), False, "a point whose outputs have no finite value is kept as ok with nan "
          "and its reason, not counted as failed"),
])


TUNE_EVALUATIONS = 150  # [simulate] tune's default budget (flexdesign tune --evaluations)


@dataclass(frozen=True)
class AnalysisOptions:
    modes: int = 6
    convergence: bool = False
    threads: int = 1
    method: str | None = None


@dataclass
class Pipeline:
    """What every point of a study computes after its analysis (hashed with the point)."""

    analysis: AnalysisOptions = AnalysisOptions()
    rom: RomOptions | None = None
    simulations: dict = field(default_factory=dict)  # name -> the simulation file's TOML
    tune: bool = False  # each point's controller tuned for its ROM before the simulations (flexdesign tune)
    tune_evaluations: int = 150  # the tuner's budget (simulations of every file)
    tune_min_bandwidth: float = 0.0  # Hz: the tuned loop's sensitivity bandwidth held at least this (0: none)
    mode_shapes: int = 0
    pictures: bool = False
    sensitivities: tuple = ()  # the outputs' sensitivities.<figure>.<parameter> key paths: each point computes them
    gradients: tuple = ()  # parameters every point differentiates by (a gradient optimiser's)
    scatter: tuple = ()  # the study's [tolerance] (name, value) pairs: each output's p05, p95, std at every point


@dataclass
class Optimisation:
    objective: str
    sense: float  # +1 minimise, -1 maximise
    method: str
    max_evaluations: int
    start: dict
    starts: int = 1
    initial_step: float = 0.25  # COBYLA's rhobeg / COBYQA's initial trust radius, in the unit cube


@dataclass
class StudySpec:
    path: Path
    base_path: Path
    base: dict  # the description file's TOML
    parameters: dict
    method: str
    n: int
    seed: int
    outputs: dict  # name -> key path or expression
    text: str
    pipeline: Pipeline = field(default_factory=Pipeline)
    report: dict = field(default_factory=dict)
    constraints: list = field(default_factory=list)  # the raw strings; parsed by studies.outputs
    optimize: Optimisation | None = None
    description: str = ""
    labels: list = field(default_factory=list)  # list samples: one name per point
    allow_missing: bool = False  # outputs without a finite value leave a point ok (nan, with the reason)
    held: dict = field(default_factory=dict)  # the study's `set` (already in base), for its keys' check
    bases: dict = field(default_factory=dict)  # a list sample's description files: as written -> (path, TOML)

    @property
    def modes(self) -> int:
        return self.pipeline.analysis.modes


@dataclass
class DesignSpec:
    name: str
    study: StudySpec  # this design's one-point study: base, outputs, pipeline
    match_parameter: str | None = None
    match_range: tuple | None = None  # (low, high, unit) in the written unit
    exponent: float = 1.0
    tolerance: dict = field(default_factory=dict)  # dotted parameter -> (count, within m)
    stage_scatter: dict = field(default_factory=dict)  # a stage's: `flexdesign tolerance` name -> value


@dataclass
class ComparisonSpec:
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
    differences: list
    pipeline: Pipeline
    report: dict = field(default_factory=dict)
    allow_missing: bool = False
    tolerance_method: str = "monte-carlo"  # [tolerance] method: samples, or each design's linear budget

    @property
    def modes(self) -> int:
        return self.pipeline.analysis.modes


def load(path) -> StudySpec | ComparisonSpec:
    path = Path(path)
    data, text = read_toml(path, "study file")
    data = _extended(path, data)
    if "designs" in data:
        return parse_comparison(data, path, text)
    return parse_study(data, path, text)


def _extended(path: Path, data: dict) -> dict:
    """``data`` laid over the study it ``extends`` (and that one over its own): one folder, so that every path in
    either file means the same file."""
    from .files import MAX_BASES, overlay

    chain = [path.resolve()]
    while "extends" in data:
        name = data.pop("extends")
        parent = (chain[-1].parent / name).resolve() if isinstance(name, str) and name else None
        if parent is None or parent.parent != chain[0].parent or not parent.is_file():
            refuse("extends", f"got {name!r} in {str(chain[-1])!r}", "a study file in the same folder")
        if parent in chain or len(chain) > MAX_BASES:
            refuse("extends", f"{str(parent)!r} extends itself", f"a chain without a cycle, at most {MAX_BASES} deep")
        below, _ = read_toml(parent, "study file")
        data = overlay(below, data)
        chain.append(parent)
    return data


def split_unit(value, where: str) -> tuple[float, str]:
    """A range bound as written: (number, its unit) - ``"0.5 mm"`` -> (0.5, "mm"), 3 -> (3.0, "")."""
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return float(value), ""
    if isinstance(value, str):
        parts = value.strip().split(None, 1)
        try:
            return float(parts[0]), (parts[1] if len(parts) > 1 else "")
        except (ValueError, IndexError):
            pass
    refuse(where, f"got {value!r}", "a number with an optional unit")


def join_unit(v: float, unit: str):
    """The inverse of :func:`split_unit`: a value as a description would hold it."""
    return f"{float(v):.12g} {unit}".strip() if unit else float(v)


def _base(path: Path, name: str, where: str) -> tuple[Path, dict]:
    base_path = (path.parent / name).resolve()
    if not base_path.is_file():
        refuse(where, f"{str(base_path)!r} does not exist", "a description file, relative to the study file")
    base, _ = read_description(base_path, where)
    return base_path, base


def pipeline(v: dict, folder: Path) -> Pipeline:
    """[analysis], [rom], [simulate], [report] mode_shapes -> the points' pipeline (simulation files read now,
    every key checked before any point runs)."""
    from . import simulation

    a = v["analysis"] or ANALYSIS.read({})
    analysis = AnalysisOptions(a["modes"], a["convergence"], a["threads"], a["method"])
    rom = rom_options(v["rom"]) if v["rom"] is not None else None
    sims = {}
    given = dict(v["simulate"] or {})
    tune, evaluations = given.pop("tune", False), given.pop("tune_evaluations", TUNE_EVALUATIONS)
    bandwidth = given.pop("tune_min_bandwidth", None)
    if bandwidth is not None:
        bandwidth = Field("tune_min_bandwidth", Quantity("frequency"), minimum=0.0, exclusive=True).read(
            bandwidth, "simulate.tune_min_bandwidth")
    if not isinstance(tune, bool):
        refuse("simulate.tune", f"got {tune!r}", "true or false")
    if isinstance(evaluations, bool) or not isinstance(evaluations, int) or not 3 <= evaluations <= 100000:
        refuse("simulate.tune_evaluations", f"got {evaluations!r}", "an integer 3 .. 100000")
    for name, file in given.items():
        if not isinstance(file, str):
            refuse(f"simulate.{name}", f"got {file!r}", "a simulation file (relative to the study file)")
        sim, _ = read_toml(folder / file, f"simulate.{name}")
        simulation.parse({**sim, "plant": "rom.npz"}, name=name)  # every key checked now
        sims[name] = sim
    if sims and rom is None:
        refuse("simulate", "the simulations run on each point's reduced model; add a [rom] table")
    if tune and not sims:
        refuse("simulate.tune", "there is nothing to tune against", "simulation files beside tune = true")
    shapes = (v["report"] or {}).get("mode_shapes") or 0
    if shapes and shapes > min(analysis.modes, 6):
        refuse("report.mode_shapes", f"got {shapes}", f"1 .. min(6, analysis.modes = {analysis.modes})")
    return Pipeline(analysis, rom, sims, tune, evaluations if tune else TUNE_EVALUATIONS,
                    (bandwidth or 0.0) if tune else 0.0, shapes, bool((v["report"] or {}).get("pictures")))


def with_parameters(base: dict, values: dict, where: str = "parameters") -> dict:
    """A copy of the description with dotted keys set (``lever.limb_angle``, ``mesh.size``)."""
    out = copy.deepcopy(base)
    for key, value in values.items():
        table = out
        parts = key.split(".")
        for part in parts[:-1]:
            table = table.setdefault(part, {})
            if not isinstance(table, dict):
                refuse(f"{where}.{key}", f"{part!r} is not a table of the description")
        table[parts[-1]] = value
    return out


def parse_study(data: dict, path: Path, text: str) -> StudySpec:
    v = STUDY.read(data, "")
    bases = _bases(v, path)
    if (v["base"] is None) == (not bases):
        refuse("base", "give base = \"part.toml\" (every point's description) or bases = [...] (a list sample's, "
               "one per point), not both or neither")
    base_path, base = next(iter(bases.values())) if bases else _base(path, v["base"], "study.base")
    if bases:
        v["parameters"] = {"base": list(v["bases"]), **(v["parameters"] or {})}
        bases = {name: (p, with_parameters(b, v["set"] or {}, "set")) for name, (p, b) in bases.items()}
    if v["set"]:
        both = sorted(set(v["set"]) & set(v["parameters"] or {}))
        if both:
            refuse("set", f"{both} also in [parameters]", "a key either held (set) or varied (parameters)")
        base = with_parameters(base, v["set"], "set")
    sample = v["sample"] or SAMPLE.read({})
    optimize = None
    parameters = v["parameters"] or {}
    if v["optimize"] is not None:
        if v["sample"] is not None:
            refuse("sample", "an [optimize] study chooses its own points", "[sample] or [optimize], not both")
        o = v["optimize"]
        if (o["minimize"] is None) == (o["maximize"] is None):
            refuse("optimize", "give one of minimize = \"output\" or maximize = \"output\"")
        objective = o["minimize"] or o["maximize"]
        statistic = objective.rsplit(".", 1)
        if v["tolerance"] and len(statistic) == 2 and statistic[1] in ("p05", "p95", "std"):
            statistic = statistic[0]  # an output's scatter statistic (the study's [tolerance])
        else:
            statistic = objective
        if statistic not in v["outputs"]:
            refuse("optimize.minimize" if o["minimize"] else "optimize.maximize", f"got {objective!r}",
                   f"one of the outputs {sorted(v['outputs'])}")
        for name, r in parameters.items():
            if not isinstance(r, dict) or set(r) != {"low", "high"}:
                refuse(f"parameters.{name}", "an optimisation needs a range {low = ..., high = ...} (its bounds)")
        unknown = set(o["start"] or {}) - set(parameters)
        if unknown:
            refuse("optimize.start", f"unknown parameter(s) {sorted(unknown)}", ", ".join(parameters))
        if o["method"] == "COBYLA" and o["max_evaluations"] < len(parameters) + 2:
            # scipy would raise it silently to n + 2 with a warning: the budget the file states is the one run
            refuse("optimize.max_evaluations", f"got {o['max_evaluations']} for {len(parameters)} parameters",
                   f">= {len(parameters) + 2} (COBYLA's first simplex: the parameters + 2)")
        optimize = Optimisation(objective, 1.0 if o["minimize"] else -1.0, o["method"], o["max_evaluations"],
                                o["start"] or {}, o["starts"], o["initial_step"])
    gradients = tuple(parameters) if optimize is not None and optimize.method in GRADIENT_OPTIMIZERS else ()
    scatter = tuple(sorted((str(k), str(val)) for k, val in (v["tolerance"] or {}).items()))
    return StudySpec(path=path, base_path=base_path, base=base, parameters=parameters, method=sample["method"],
                     n=sample["n"], seed=sample["seed"], outputs=v["outputs"], text=text,
                     pipeline=_with_sensitivities(pipeline(v, path.parent), v["outputs"], gradients, scatter),
                     report=v["report"] or {},
                     constraints=v["constraints"] or [],
                     optimize=optimize, description=v["description"] or "", labels=_labels(sample, parameters),
                     allow_missing=v["allow_missing"], held=v["set"] or {}, bases=bases)


def _with_sensitivities(p: Pipeline, outputs: dict, gradients: tuple = (), scatter: tuple = ()) -> Pipeline:
    """The pipeline with the outputs that read design sensitivities, the parameters a gradient optimiser
    differentiates by and the study's scatter (each point then computes what they need)."""
    from dataclasses import replace

    paths = tuple(v for v in (outputs or {}).values()
                  if isinstance(v, str) and v.strip().startswith(("sensitivities.", "elasticities.")))
    if not (paths or gradients or scatter):
        return p
    return replace(p, sensitivities=paths, gradients=tuple(gradients), scatter=tuple(scatter))


def _bases(v: dict, path: Path) -> dict:
    """A list sample's description files, as written -> (resolved path, TOML)."""
    if not v["bases"]:
        return {}
    method = (v["sample"] or {}).get("method")
    if method != "list":
        refuse("bases", f"a {method or 'grid'} sample", "bases with [sample] method = \"list\" (one file per point)")
    lengths = {len(x) for x in (v["parameters"] or {}).values() if isinstance(x, list)}
    if lengths - {len(v["bases"])}:
        refuse("bases", f"{len(v['bases'])} files beside lists of {sorted(lengths)} values",
               "one file per point: as many as each [parameters] list")
    return {name: _base(path, name, f"bases[{k}]") for k, name in enumerate(v["bases"])}


def _labels(sample: dict, parameters: dict) -> list:
    labels = sample["labels"] or []
    if labels:
        lengths = {len(v) for v in parameters.values() if isinstance(v, list)}
        if sample["method"] != "list" or lengths != {len(labels)}:
            refuse("sample.labels", f"got {len(labels)} labels", "a list sample's, one per point "
                   f"(its parameters' lists have {', '.join(map(str, sorted(lengths))) or 'no'} values)")
    return list(labels)


def parse_comparison(data: dict, path: Path, text: str) -> ComparisonSpec:
    v = COMPARISON.read(data, "")
    if len(v["designs"]) < 2:
        refuse("designs", f"got {len(v['designs'])}", "at least two [designs.<name>] tables with a base")
    outputs, pipe = v["outputs"], pipeline(v, path.parent)
    designs = []
    for name, table in v["designs"].items():
        base_path, base = _base(path, table["base"], f"designs.{name}.base")
        if table["set"]:
            base = with_parameters(base, table["set"], f"designs.{name}.set")
        study = StudySpec(path=path, base_path=base_path, base=base, parameters={}, method="list", n=1, seed=1,
                          outputs=outputs, text=text, pipeline=pipe, allow_missing=v["allow_missing"],
                          held=table["set"] or {})
        designs.append(DesignSpec(name=name, study=study))
    names = [d.name for d in designs]
    match_output, match_tolerance = None, 0.0
    if v["match"] is not None:
        _match(v["match"], designs, outputs)
        match_output, match_tolerance = v["match"]["output"], v["match"]["tolerance"]
    sweep = None
    if v["sweep"] is not None:
        s = v["sweep"]
        nominal = s["nominal"] if s["nominal"] is not None else _lookup(designs[0].study.base, s["parameter"])
        if nominal not in s["values"]:
            refuse("sweep.nominal", f"got {nominal!r}", f"one of sweep.values {s['values']}")
        sweep = {"parameter": s["parameter"], "values": s["values"], "nominal": nominal}
    tol = v["tolerance"] or TOLERANCE.read({})
    unknown = set(k for k in (data.get("tolerance") or {}) if k not in TOLERANCE.keys()) - set(names)
    if unknown:
        refuse("tolerance", f"unknown key(s) {sorted(unknown)}", f"samples, seed, outputs, differences and the "
               f"designs {names}")
    for d in designs:
        for key, entry in ((data.get("tolerance") or {}).get(d.name) or {}).items():
            if key == "stage":  # a stage's scatter, as `flexdesign tolerance` draws it (studies/tolerance.py)
                if not isinstance(entry, dict) or d.study.base.get("kind") != "z_tilt_stage":
                    refuse(f"tolerance.{d.name}.stage", f"got {entry!r}", "a table of `flexdesign tolerance` names "
                           "(hinge_thickness, limb_angle, membrane_thickness, slot_width, actuator_misalignment, "
                           "drive_guidance) for a z_tilt_stage design")
                d.stage_scatter = {k: str(v) for k, v in entry.items()}
                continue
            e = SCATTER.read(entry, f"tolerance.{d.name}.{key}")
            d.tolerance[key] = (e["count"], e["within"])
    if tol["samples"] == 1:
        refuse("tolerance.samples", "got 1", "0 (none) or >= 2 samples for a distribution")
    if tol["method"] == "linear":
        _linear_tolerance(tol, designs, outputs)
    for key in ("outputs", "differences"):
        for o in tol[key] or []:
            if o not in outputs:
                refuse(f"tolerance.{key}", f"{o!r} is not an output", ", ".join(sorted(outputs)))
    verdict = {}
    for name, sense in (v["verdict"] or {}).items():
        if name not in outputs:
            refuse(f"verdict.{name}", "not an output", ", ".join(sorted(outputs)))
        verdict[name] = 1.0 if sense == "higher" else -1.0
    return ComparisonSpec(path=path, text=text, description=v["description"] or "", designs=designs, outputs=outputs,
                          verdict=verdict, match_output=match_output, match_tolerance=match_tolerance, sweep=sweep,
                          samples=tol["samples"], seed=tol["seed"], tolerance_outputs=tol["outputs"] or [],
                          differences=tol["differences"] or [], pipeline=pipe, report=v["report"] or {},
                          allow_missing=v["allow_missing"], tolerance_method=tol["method"])


def _linear_tolerance(tol: dict, designs: list, outputs: dict):
    """[tolerance] method = "linear": each design with a `stage` scatter computes its linear budget at its own
    point (its pipeline's scatter, as a study's [tolerance]); samples and list-parameter scatter are Monte Carlo's."""
    if tol["samples"]:
        refuse("tolerance.samples", f"got {tol['samples']} with method = \"linear\"", "no samples (a linear budget "
               "draws none), or method = \"monte-carlo\"")
    if tol["differences"]:
        refuse("tolerance.differences", "given with method = \"linear\"", "none (a linear budget's band is already "
               "the change from the nominal), or method = \"monte-carlo\"")
    for d in designs:
        for key in d.tolerance:
            refuse(f"tolerance.{d.name}.{key}", "a list parameter's scatter with method = \"linear\"",
                   "a z_tilt_stage's `stage` scatter, or method = \"monte-carlo\"")
        if d.stage_scatter:
            d.study.pipeline = _with_sensitivities(d.study.pipeline, outputs, (),
                                                   tuple(sorted(d.stage_scatter.items())))
    if not any(d.stage_scatter for d in designs):
        refuse("tolerance", "method = \"linear\" without a design's `stage` scatter",
               "a [tolerance.<design>] stage = {...} table for at least one z_tilt_stage design")


def _match(m: dict, designs: list, outputs: dict):
    if m["output"] not in outputs:
        refuse("match.output", f"got {m['output']!r}", f"one of the outputs {sorted(outputs)}")
    for d in designs[1:]:
        parameter = (m["parameter"] or {}).get(d.name)
        r = (m["range"] or {}).get(d.name)
        if parameter is None or r is None:
            refuse("match", f"design {d.name!r} needs parameter = {{{d.name} = \"...\"}} and range = "
                   f"{{{d.name} = {{low = ..., high = ...}}}}")
        lo, unit = split_unit(r["low"], f"match.range.{d.name}.low")
        hi, unit_hi = split_unit(r["high"], f"match.range.{d.name}.high")
        if unit != unit_hi or not 0 < lo < hi:
            refuse(f"match.range.{d.name}", f"got {r['low']!r} .. {r['high']!r}", "0 < low < high in one unit")
        d.match_parameter, d.match_range = parameter, (lo, hi, unit)
        d.exponent = float((m["exponent"] or {}).get(d.name, 1.0))
        if d.exponent == 0:
            refuse(f"match.exponent.{d.name}", "got 0", "a non-zero number")


def _lookup(table: dict, dotted: str):
    node = table
    for part in dotted.split("."):
        if not isinstance(node, dict) or part not in node:
            return None
        node = node[part]
    return node


__all__ = ["ANALYSIS", "COMPARISON", "STUDY", "AnalysisOptions", "ComparisonSpec", "DesignSpec", "Optimisation",
           "Pipeline", "StudySpec", "join_unit", "load", "parse_comparison", "parse_study", "split_unit"]
