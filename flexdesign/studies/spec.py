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

Ranges are sampled in SI; a range's unit comes from its bounds (``low = "0.5 mm"``).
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

    def points(self) -> list[dict]:
        """Parameter values of every design point (as written in the description: strings with units)."""
        names = list(self.parameters)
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

        lows, highs, units = [], [], []
        for name, r in self.parameters.items():
            if not isinstance(r, dict) or set(r) != {"low", "high"}:
                raise InputError(f"parameters.{name}: method {self.method!r} needs a range {{low = ..., high = ...}}")
            lo, unit = _split(r["low"], name)
            hi, unit_hi = _split(r["high"], name)
            if unit != unit_hi or not hi > lo:
                raise InputError(f"parameters.{name}: need low < high in one unit, got {r['low']!r} .. {r['high']!r}")
            lows.append(lo), highs.append(hi), units.append(unit)
        sampler = (qmc.LatinHypercube(d=len(names), seed=self.seed) if self.method == "lhs"
                   else qmc.Sobol(d=len(names), scramble=True, seed=self.seed))
        unit_points = sampler.random(self.n)
        values = qmc.scale(unit_points, lows, highs)
        return [{n: _join(v, u) for n, v, u in zip(names, row, units)} for row in values]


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
    unknown = set(data) - {"base", "description", "parameters", "sample", "outputs", "analysis", "report"}
    if unknown:
        raise InputError(f"study: unknown key(s) {sorted(unknown)}")
    if "base" not in data:
        raise InputError("study.base: missing (the description file every point starts from)")
    base_path = (path.parent / data["base"]).resolve()
    if not base_path.is_file():
        raise InputError(f"study.base: {str(base_path)!r} does not exist")
    base, _ = read_toml(base_path, "study.base")
    parameters = data.get("parameters", {})
    if not isinstance(parameters, dict) or not parameters:
        raise InputError("study.parameters: give at least one parameter to vary")
    sample = data.get("sample", {})
    method = sample.get("method", "grid")
    if method not in SAMPLERS:
        raise InputError(f"sample.method: must be one of {list(SAMPLERS)}, got {method!r}")
    n = sample.get("n", 8)
    if not isinstance(n, int) or n < 1:
        raise InputError(f"sample.n: expected a whole number >= 1, got {n!r}")
    outputs = data.get("outputs", {})
    if not outputs:
        raise InputError("study.outputs: name at least one output (a results.json key, e.g. \"modes.0.frequency_hz\")")
    for name in outputs:
        if not name.isidentifier():
            raise InputError(f"outputs.{name}: output names must be identifiers (letters, digits, _)")
    modes = data.get("analysis", {}).get("modes", 6)
    return Study(path=path, base_path=base_path, base=base, parameters=parameters, method=method, n=n,
                 seed=int(sample.get("seed", 1)), outputs=outputs, modes=int(modes), text=text,
                 report=data.get("report", {}))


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


