"""A study's outputs: key paths into ``results.json`` and safe arithmetic over earlier outputs (never
``eval``), and its constraints.  Everything here is checked when the study loads (:func:`check`), before any
point runs; a value an expression cannot give (1/0, sqrt(-1), an overflow) is None for that point.

>>> evaluate("a * 2 + max(b, 1)", {"a": 1.5, "b": 3.0})
6.0
>>> evaluate("9 ** 9 ** 9", {}) is None  # an overflow gives no value (and returns at once)
True
"""

from __future__ import annotations

import ast
import math
import operator

from ..errors import InputError

MAX_EXPRESSION = 2000  # characters
MAX_NODES = 400

_BINARY = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul, ast.Div: operator.truediv,
           ast.Pow: operator.pow}
_FUNCTIONS = {"abs": abs, "min": min, "max": max, "sqrt": math.sqrt, "log": math.log, "exp": math.exp,
              "log10": math.log10}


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


def is_expression(text: str) -> bool:
    """Key paths are dotted names (``modes.0.frequency_hz``); anything with an operator is an expression."""
    return any(c in text for c in "+-*/() ")


def parse(expression: str, names, where: str = "outputs") -> ast.Expression:
    """The checked tree of an expression over ``names``: numbers, names, + - * / **, calls of
    abs min max sqrt log log10 exp."""
    if len(expression) > MAX_EXPRESSION:
        raise InputError(f"{where}: an expression of {len(expression)} characters (allowed at most {MAX_EXPRESSION})")
    try:
        tree = ast.parse(expression, mode="eval")
    except SyntaxError:
        raise InputError(f"{where}: cannot parse the expression {expression!r}") from None
    nodes = list(ast.walk(tree))
    if len(nodes) > MAX_NODES:
        raise InputError(f"{where}: {expression!r} is too long (allowed at most {MAX_NODES} terms)")
    for node in nodes:
        if isinstance(node, ast.Name) and node.id not in names and node.id not in _FUNCTIONS:
            raise InputError(f"{where}: {expression!r} uses {node.id!r}, which is not an output defined before it "
                             f"(allowed {', '.join(sorted(names)) or 'none yet'})")
        if isinstance(node, ast.Constant):
            if not isinstance(node.value, (int, float)) or isinstance(node.value, bool):
                raise InputError(f"{where}: {expression!r}: only numbers, output names and operators are allowed")
            try:
                float(node.value)
            except OverflowError:
                raise InputError(f"{where}: {expression!r} has a number too large for a float") from None
        allowed = (ast.Expression, ast.BinOp, ast.UnaryOp, ast.Call, ast.Name, ast.Constant, ast.Load,
                   ast.USub, ast.UAdd, *_BINARY)
        if not isinstance(node, allowed) or (isinstance(node, ast.Call) and (
                not isinstance(node.func, ast.Name) or node.func.id not in _FUNCTIONS or node.keywords)):
            raise InputError(f"{where}: {expression!r}: only numbers, output names, + - * / ** and "
                             f"{sorted(_FUNCTIONS)} are allowed")
    return tree


def evaluate(expression: str, names: dict, where: str = "outputs"):
    """The value of an expression (floats throughout, so a power cannot grow without bound), or None when
    an operand is missing or the arithmetic has no finite value."""
    tree = parse(expression, names, where)

    def walk(node):
        if isinstance(node, ast.Expression):
            return walk(node.body)
        if isinstance(node, ast.Constant):
            return float(node.value)
        if isinstance(node, ast.Name):
            v = names[node.id]
            return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else None
        if isinstance(node, ast.BinOp):
            a, b = walk(node.left), walk(node.right)
            return None if a is None or b is None else _BINARY[type(node.op)](a, b)
        if isinstance(node, ast.UnaryOp):
            v = walk(node.operand)
            return None if v is None else (-v if isinstance(node.op, ast.USub) else v)
        args = [walk(a) for a in node.args]
        return None if any(a is None for a in args) else _FUNCTIONS[node.func.id](*args)

    try:
        value = walk(tree)
    except (ZeroDivisionError, ValueError, OverflowError, TypeError):  # 1/0, sqrt(-1), 9.0 ** 1e9
        return None
    if isinstance(value, complex) or value is None or not math.isfinite(value):
        return None
    return value


def check(outputs: dict, constraints: list, where: str = "outputs") -> list:
    """Check every output (names, syntax: each expression over outputs defined before it) and parse the
    constraints; returns the constraints as (left, ">=" or "<=", right)."""
    seen = []
    for name, what in outputs.items():
        if is_expression(what):
            parse(what, seen, f"{where}.{name}")
        seen.append(name)
    return [parse_constraint(c, outputs) for c in constraints]


def parse_constraint(text: str, outputs) -> tuple:
    """``"f1 >= 150"`` -> ("f1", ">=", "150"); both sides are expressions over the outputs."""
    for op in (">=", "<="):
        if op in text:
            left, right = (part.strip() for part in text.split(op, 1))
            for side in (left, right):
                parse(side, list(outputs), "constraints")
            return left, op, right
    raise InputError(f"constraints: {text!r} needs >= or <= between two expressions over the outputs")


def constraint_margins(constraints: list, values: dict) -> list:
    """Each constraint as a margin that is >= 0 when it holds (None if an output is missing)."""
    out = []
    for left, op, right in constraints:
        a, b = evaluate(left, values, "constraints"), evaluate(right, values, "constraints")
        out.append(None if a is None or b is None else float(a - b) if op == ">=" else float(b - a))
    return out


def relative_violations(constraints: list, values: dict) -> list:
    """Each constraint's shortfall relative to its bound (0 where it holds; None if an output is missing):
    how far a design is from feasible, comparable across constraints of different units."""
    out = []
    for (left, op, right), m in zip(constraints, constraint_margins(constraints, values)):
        if m is None:
            out.append(None)
            continue
        bound = evaluate(right, values, "constraints")
        out.append(max(0.0, -m) / max(abs(float(bound)), 1e-300))
    return out


def feasible(constraints: list, values: dict) -> bool:
    return all(m is not None and m >= 0 for m in constraint_margins(constraints, values))


def collect(outputs: dict, results: dict) -> dict:
    """Output values of one point, in the order the study defines them."""
    values = {}
    for name, what in outputs.items():
        if is_expression(what):
            values[name] = evaluate(what, values, f"outputs.{name}")
        else:
            v = lookup(results, what)
            if isinstance(v, (int, float)) and not isinstance(v, bool):
                v = float(v) if math.isfinite(float(v)) else None
            values[name] = v
    return values
