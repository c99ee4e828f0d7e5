"""STUDY.toml -> a list of design points (plain dicts), the outputs to collect, safe expressions.

    base = "../geometry/bridge_lever.toml"     # the description every point starts from
    [parameters]                               # a dotted key of the description -> values
    limb_angle = ["5 deg", "10 deg", "20 deg"] # a list: every value (grid) ...
    limb_thickness = {low = "0.5 mm", high = "1.5 mm"}   # ... or a range, for lhs / sobol samples
    [sample]
    method = "grid"                            # grid | list (zipped lists) | lhs | sobol
    n = 16                                     # lhs / sobol: points
    seed = 1
    [outputs]                                  # name -> a results.json key path, or an expression
    R = "analytic.amplification_uniform_limbs.fe"
    f1 = "modes.0.frequency_hz"
    gap = "R / R_formula - 1"                  # over other outputs: + - * / **, abs min max sqrt log exp
    [analysis]
    modes = 3
    convergence = false                        # true: every point's mesh-convergence check (two coarser meshes)
    threads = 1                                # per point (a study of one big point: the machine's cores)
    [rom]                                      # optional: each point's reduced model (flexdesign rom's options)
    cutoff = "1000 Hz"                         # or modes = 10; method, damping, inputs, actuator_stiffness
    [simulate]                                 # optional: simulation files run on each point's ROM
    step = "../examples/li2021_step_1_fe.toml" # name -> file; outputs "metrics.step.settling_time_s.z"

Ranges are sampled in SI; a range's unit comes from its bounds (``low = "0.5 mm"``).  With no
``[parameters]`` the study is one point: the base description itself.  A point's ``results.json``
holds the ROM's summary under ``rom`` and each simulation's ``metrics.json`` under ``metrics.<name>``.
"""

from __future__ import annotations

import ast
import copy
import itertools
import math
import operator
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import InputError

SAMPLERS = ("grid", "list", "lhs", "sobol")


@dataclass
class Study:
    path: Path
    base_path: Path
    base: dict  # the description file's TOML
    parameters: dict
    method: str
    n: int
    seed: int
    outputs: dict  # name -> key path or expression
    modes: int
    text: str
    report: dict = field(default_factory=dict)
    pipeline: dict = field(default_factory=dict)  # convergence, rom options, simulations (name -> SIM data)
    constraints: list = field(default_factory=list)  # "f1 >= 150": (left expression, ">=" or "<=", right)
    optimize: dict | None = None  # {"objective", "sense" (+1 minimise, -1 maximise), "method", "max_evaluations", "start"}

    def ranges(self) -> tuple[list, list, list]:
        """(lows, highs, units) of range parameters, in the units they are written in."""
        return _ranges(self)

    def values_at(self, unit_point) -> dict:
        """Parameter values (strings with units) at a point of the unit cube [0, 1]^d."""
        lows, highs, units = self.ranges()
        return {n: _join(lo + float(x) * (hi - lo), u)
                for n, x, lo, hi, u in zip(self.parameters, unit_point, lows, highs, units)}

    def points(self) -> list[dict]:
        """Parameter values of every design point (as written in the description: strings with units)."""
        names = list(self.parameters)
        if not names:
            return [{}]
        if self.method in ("grid", "list"):
            for name, values in self.parameters.items():
                if not isinstance(values, list) or not values:
                    raise InputError(f"parameters.{name}: method {self.method!r} needs a list of values")
            if self.method == "grid":
                combos = itertools.product(*(self.parameters[n] for n in names))
            else:
                lengths = {len(v) for v in self.parameters.values()}
                if len(lengths) != 1:
                    raise InputError(f"parameters: method \"list\" zips the lists; they must be equally long, "
                                     f"got lengths {sorted(lengths)}")
                combos = zip(*(self.parameters[n] for n in names))
            return [dict(zip(names, c)) for c in combos]
        from scipy.stats import qmc

        lows, highs, units = self.ranges()
        sampler = (qmc.LatinHypercube(d=len(names), seed=self.seed) if self.method == "lhs"
                   else qmc.Sobol(d=len(names), scramble=True, seed=self.seed))
        return [self.values_at(row) for row in sampler.random(self.n)]


def _ranges(study) -> tuple[list, list, list]:
    lows, highs, units = [], [], []
    for name, r in study.parameters.items():
        if not isinstance(r, dict) or set(r) != {"low", "high"}:
            raise InputError(f"parameters.{name}: method {study.method!r} needs a range {{low = ..., high = ...}}")
        lo, unit = _split(r["low"], name)
        hi, unit_hi = _split(r["high"], name)
        if unit != unit_hi or not hi > lo:
            raise InputError(f"parameters.{name}: need low < high in one unit, got {r['low']!r} .. {r['high']!r}")
        lows.append(lo), highs.append(hi), units.append(unit)
    return lows, highs, units


def _split(value, name):
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return float(value), ""
    if isinstance(value, str):
        parts = value.strip().split(None, 1)
        try:
            return float(parts[0]), (parts[1] if len(parts) > 1 else "")
        except ValueError:
            pass
    raise InputError(f"parameters.{name}: a range bound must be a number with an optional unit, got {value!r}")


def _join(v, unit):
    return f"{float(v):.12g} {unit}".strip() if unit else float(v)


def load(path) -> Study:
    from ..spec import read_toml

    path = Path(path)
    data, text = read_toml(path, "study file")
    if "designs" in data:  # a comparison of designs (studies.compare)
        from .compare import parse as parse_comparison
        return parse_comparison(data, path, text)
    unknown = set(data) - {"base", "description", "parameters", "sample", "outputs", "analysis", "report", "rom",
                           "simulate", "constraints", "optimize"}
    if unknown:
        raise InputError(f"study: unknown key(s) {sorted(unknown)}")
    if "base" not in data:
        raise InputError("study.base: missing (the description file every point starts from)")
    base_path = (path.parent / data["base"]).resolve()
    if not base_path.is_file():
        raise InputError(f"study.base: {str(base_path)!r} does not exist")
    base, _ = read_toml(base_path, "study.base")
    parameters = data.get("parameters", {})
    if not isinstance(parameters, dict):
        raise InputError("study.parameters: expected a table of parameters to vary")
    sample = data.get("sample", {})
    method = _choice(sample, "method", "grid", SAMPLERS, "sample")
    n = _whole(sample, "n", 8, 1, "sample")
    outputs = data.get("outputs", {})
    if not outputs:
        raise InputError("study.outputs: name at least one output (a results.json key, e.g. \"modes.0.frequency_hz\")")
    settings = parse_outputs_and_analysis(data, outputs, path.parent)
    modes, pipeline = settings["modes"], settings["pipeline"]
    constraints = [parse_constraint(c, outputs) for c in data.get("constraints", [])]
    optimize = _optimize(data["optimize"], outputs, parameters) if "optimize" in data else None
    return Study(path=path, base_path=base_path, base=base, parameters=parameters, method=method, n=n,
                 seed=int(sample.get("seed", 1)), outputs=outputs, modes=modes, text=text,
                 report=data.get("report", {}), pipeline=pipeline, constraints=constraints, optimize=optimize)


def parse_outputs_and_analysis(data: dict, outputs: dict, folder: Path | None = None) -> dict:
    """Output names checked; ``[analysis]``, ``[rom]``, ``[simulate]`` -> {"modes", "pipeline"}."""
    for name in outputs:
        if not name.isidentifier():
            raise InputError(f"outputs.{name}: output names must be identifiers (letters, digits, _)")
    analysis = data.get("analysis", {})
    if not isinstance(analysis, dict) or set(analysis) - {"modes", "convergence", "threads"}:
        raise InputError("study.analysis: keys are modes (whole number), convergence (true/false) and threads "
                         "(per point, whole number >= 1)")
    threads = _whole(analysis, "threads", 1, 1, "analysis")
    modes = _whole(analysis, "modes", 6, 0, "analysis")
    pipeline = {"convergence": bool(analysis.get("convergence", False)), "threads": threads,
                "rom": _rom_options(data["rom"]) if "rom" in data else None,
                "simulations": _simulations(data.get("simulate", {}), folder or Path("."))}
    shapes = (data.get("report") or {}).get("mode_shapes", 0)  # the best point's first modes, pictured
    if shapes:
        if not isinstance(shapes, int) or isinstance(shapes, bool) or not 1 <= shapes <= min(modes, 6):
            raise InputError(f"report.mode_shapes: a whole number of modes to draw, 1 .. min(6, analysis.modes = "
                             f"{modes}); got {shapes!r}")
        pipeline["mode_shapes"] = shapes
    if pipeline["simulations"] and pipeline["rom"] is None:
        raise InputError("study.simulate: the simulations run on each point's reduced model; add a [rom] table")
    return {"modes": int(modes), "pipeline": pipeline}


def _choice(table: dict, key: str, default, allowed, where: str):
    value = table.get(key, default)
    if value not in allowed:
        raise InputError(f"{where}.{key}: must be one of {list(allowed)}, got {value!r}")
    return value


def _whole(table: dict, key: str, default: int, minimum: int, where: str) -> int:
    value = table.get(key, default)
    if not isinstance(value, int) or isinstance(value, bool) or value < minimum:
        raise InputError(f"{where}.{key}: expected a whole number >= {minimum}, got {value!r}")
    return value


def parse_constraint(text, outputs: dict) -> tuple:
    """``"f1 >= 150"`` -> ("f1", ">=", "150"); both sides are expressions over the outputs."""
    if not isinstance(text, str):
        raise InputError(f"constraints: expected strings like \"f1 >= 150\", got {text!r}")
    for op in (">=", "<="):
        if op in text:
            left, right = (part.strip() for part in text.split(op, 1))
            for side in (left, right):
                evaluate(side, {name: 1.0 for name in outputs})  # names and syntax checked now
            return left, op, right
    raise InputError(f"constraints: {text!r} needs >= or <= between two expressions over the outputs")


def constraint_margins(constraints: list, values: dict) -> list:
    """Each constraint as a margin that is >= 0 when it holds (None if an output is missing)."""
    out = []
    for left, op, right in constraints:
        a, b = evaluate(left, values), evaluate(right, values)
        if a is None or b is None or not all(isinstance(v, (int, float)) for v in (a, b)):
            out.append(None)
        else:
            out.append(float(a - b) if op == ">=" else float(b - a))
    return out


def feasible(constraints: list, values: dict) -> bool:
    return all(m is not None and m >= 0 for m in constraint_margins(constraints, values))


OPTIMIZERS = ("COBYLA", "COBYQA", "Nelder-Mead", "Powell")  # scipy.optimize.minimize methods with bounds


def _optimize(table, outputs: dict, parameters: dict) -> dict:
    if not isinstance(table, dict) or set(table) - {"minimize", "maximize", "method", "max_evaluations", "start"}:
        raise InputError("study.optimize: keys are minimize or maximize (an output), method, max_evaluations, start")
    if ("minimize" in table) == ("maximize" in table):
        raise InputError("study.optimize: give one of minimize = \"output\" or maximize = \"output\"")
    objective = table.get("minimize", table.get("maximize"))
    if objective not in outputs:
        raise InputError(f"optimize: {objective!r} is not one of the outputs {sorted(outputs)}")
    method = _choice(table, "method", "COBYLA", OPTIMIZERS, "optimize")
    n = _whole(table, "max_evaluations", 30, 2, "optimize")
    for name, r in parameters.items():
        if not isinstance(r, dict) or set(r) != {"low", "high"}:
            raise InputError(f"parameters.{name}: an optimisation needs a range {{low = ..., high = ...}} (its bounds)")
    start = table.get("start", {})
    if set(start) - set(parameters):
        raise InputError(f"optimize.start: unknown parameter(s) {sorted(set(start) - set(parameters))}")
    return {"objective": objective, "sense": 1.0 if "minimize" in table else -1.0, "method": method,
            "max_evaluations": n, "start": start}


ROM_KEYS = {"method", "modes", "cutoff", "damping", "inputs", "actuator_stiffness"}


def _rom_options(table) -> dict:
    """The [rom] table -> keyword arguments of :func:`flexdesign.rom.build.reduce_problem` (SI)."""
    from ..units import to_si

    if not isinstance(table, dict) or set(table) - ROM_KEYS:
        raise InputError(f"study.rom: allowed keys {sorted(ROM_KEYS)}")
    options = {"method": table.get("method", "cb"), "damping": float(table.get("damping", 0.02)),
               "inputs": table.get("inputs", "force")}
    if "modes" in table:
        options["n_modes"] = int(table["modes"])
    if "cutoff" in table:
        options["cutoff_hz"] = to_si(table["cutoff"], "frequency", "rom.cutoff")
    if "actuator_stiffness" in table:
        options["actuator_stiffness"] = to_si(table["actuator_stiffness"], "stiffness", "rom.actuator_stiffness")
    from ..rom.build import _checked_options
    _checked_options(options["method"], options.get("n_modes"), options.get("cutoff_hz"), options["damping"],
                     options["inputs"], options.get("actuator_stiffness"))
    return options


def _simulations(table, folder: Path) -> dict:
    """name -> the simulation file's TOML (its ``plant`` is replaced by each point's ROM), checked now."""
    from ..sim import spec as simspec
    from ..spec import read_toml

    if not isinstance(table, dict):
        raise InputError("study.simulate: expected a table name = \"simulation file\"")
    out = {}
    for name, file in table.items():
        if not name.isidentifier() or not isinstance(file, str):
            raise InputError(f"simulate.{name}: expected an identifier = \"path/to/sim.toml\"")
        sim, _ = read_toml(folder / file, f"simulate.{name}")
        simspec.parse({**sim, "plant": "li2021"}, name=name)  # every key checked before any point runs
        out[name] = sim
    return out


def with_parameters(base: dict, values: dict) -> dict:
    """A copy of the description with dotted keys set (``lever.limb_angle``, ``mesh.size``)."""
    out = copy.deepcopy(base)
    for key, value in values.items():
        table = out
        parts = key.split(".")
        for part in parts[:-1]:
            table = table.setdefault(part, {})
            if not isinstance(table, dict):
                raise InputError(f"parameters.{key}: {part!r} is not a table of the description")
        table[parts[-1]] = value
    return out


# -- outputs ------------------------------------------------------------------------------------
def lookup(results: dict, path: str):
    """``modes.0.frequency_hz`` -> results["modes"][0]["frequency_hz"] (None when absent)."""
    node = results
    for part in path.split("."):
        if isinstance(node, list):
            try:
                node = node[int(part)]
            except (ValueError, IndexError):
                return None
        elif isinstance(node, dict):
            if part not in node:
                return None
            node = node[part]
        else:
            return None
    return node


_BINARY = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul, ast.Div: operator.truediv,
           ast.Pow: operator.pow}
_FUNCTIONS = {"abs": abs, "min": min, "max": max, "sqrt": math.sqrt, "log": math.log, "exp": math.exp,
              "log10": math.log10}


def is_expression(text: str) -> bool:
    """Key paths are dotted names (``modes.0.frequency_hz``); anything with an operator is an expression."""
    return any(c in text for c in "+-*/() ")


def evaluate(expression: str, names: dict):
    """A small, safe arithmetic evaluator (never ``eval``): numbers, output names, + - * / **, calls of
    abs min max sqrt log log10 exp.  None if an operand is missing."""
    try:
        tree = ast.parse(expression, mode="eval")
    except SyntaxError:
        raise InputError(f"outputs: cannot parse the expression {expression!r}") from None

    def walk(node):
        if isinstance(node, ast.Expression):
            return walk(node.body)
        if isinstance(node, ast.Constant) and isinstance(node.value, (int, float)):
            return node.value
        if isinstance(node, ast.Name):
            if node.id not in names:
                raise InputError(f"outputs: {expression!r} uses {node.id!r}, which is not an output defined before it")
            return names[node.id]
        if isinstance(node, ast.BinOp) and type(node.op) in _BINARY:
            a, b = walk(node.left), walk(node.right)
            return None if a is None or b is None else _BINARY[type(node.op)](a, b)
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
            v = walk(node.operand)
            return None if v is None else (-v if isinstance(node.op, ast.USub) else v)
        if (isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id in _FUNCTIONS
                and not node.keywords):
            args = [walk(a) for a in node.args]
            return None if any(a is None for a in args) else _FUNCTIONS[node.func.id](*args)
        raise InputError(f"outputs: {expression!r}: only numbers, output names, + - * / ** and "
                         f"{sorted(_FUNCTIONS)} are allowed")

    try:
        return walk(tree)
    except InputError:
        raise
    except (ZeroDivisionError, ValueError, OverflowError):  # 1/0, sqrt(-1): no value for this point
        return None


def collect(outputs: dict, results: dict) -> dict:
    """Output values of one point, in the order the study defines them."""
    values = {}
    for name, what in outputs.items():
        if not isinstance(what, str):
            raise InputError(f"outputs.{name}: expected a key path or an expression string")
        if is_expression(what):
            values[name] = evaluate(what, values)
        else:
            v = lookup(results, what)
            values[name] = float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else v
    return values


