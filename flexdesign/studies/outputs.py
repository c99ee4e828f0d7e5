"""A study's outputs: key paths into ``results.json`` and safe arithmetic over earlier outputs (never
``eval``), and its constraints.  Everything that can be checked is checked when the study loads
(:func:`check`), before any point runs: a key path that no results.json has (an unknown top-level key, a
mode past the study's ``[analysis] modes``), an expression the engine refuses, arithmetic on constants that
has no finite value.  A value that cannot be computed at a point (a division by zero, an overflow, a key the
point does not have) is ``nan`` (or ``inf``) with the reason (:func:`collect_with_reasons`); the study then
counts that point as failed unless it says ``allow_missing``.

>>> evaluate("a * 2 + max(b, 1)", {"a": 1.5, "b": 3.0})
6.0
>>> evaluate_with_reason("a / (b - b)", {"a": 1.0, "b": 2.0})
(nan, 'division by zero')
>>> check({"x": "9 ** 9 ** 9"}, [])
Traceback (most recent call last):
...
flexdesign.errors.InputError: outputs.x: '9 ** 9 ** 9' has no finite value (overflow)
"""

from __future__ import annotations

import ast
import math
import operator
import re

import numpy as np

from ..errors import InputError

MAX_EXPRESSION = 2000  # characters
MAX_NODES = 400

_BINARY = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul, ast.Div: operator.truediv,
           ast.Pow: operator.pow}
FUNCTIONS = {"abs": abs, "min": min, "max": max, "sqrt": math.sqrt, "log": math.log, "exp": math.exp,
              "log10": math.log10}


def lookup(results: dict, path: str):
    """``modes.0.frequency_hz`` -> results["modes"][0]["frequency_hz"] (None when absent)."""
    return lookup_with_reason(results, path)[0]


def lookup_with_reason(results: dict, path: str):
    """(value, "") or (None, why it is absent: the first part of the path this point does not have)."""
    node, walked = results, []
    parts = path.split(".")
    i = 0
    while i < len(parts):
        part = parts[i]
        i += 1
        if isinstance(node, dict) and part not in node:  # a key holding dots (sensitivities' figure and parameter)
            for j in range(len(parts), i, -1):
                if ".".join(parts[i - 1:j]) in node:
                    part, i = ".".join(parts[i - 1:j]), j
                    break
        if isinstance(node, list):
            try:
                node = node[int(part)]
            except ValueError:
                return None, f"{'.'.join(walked)} is a list; {part!r} is not an index"
            except IndexError:
                return None, f"{'.'.join(walked)} has {len(node)} entries at this point (no index {part})"
        elif isinstance(node, dict):
            if part not in node:
                return None, f"this point's results have no {'.'.join(walked + [part])}"
            node = node[part]
        else:
            return None, f"{'.'.join(walked)} is a value, not a table"
        walked.append(part)
    return node, ""


def check_key_path(path: str, top_level, modes: int | None, where: str):
    """Refuse a key path that no point's results.json can have: its first part not a results.json key (the
    allowed ones named), a private or malformed part, a mode index at or past the points' ``modes``."""
    parts = path.split(".")
    if any(not p or p.startswith("_") for p in parts):
        raise InputError(f"{where}: {path!r} is not a key path of results.json (allowed dotted names such as "
                         "modes.0.frequency_hz)")
    if top_level is not None and parts[0] not in top_level:
        import difflib

        near = difflib.get_close_matches(parts[0], sorted(top_level), n=1)
        raise InputError(f"{where}: {path!r}: results.json has no key {parts[0]!r}"
                         f"{f' (did you mean {near[0]!r}?)' if near else ''} (allowed {', '.join(sorted(top_level))})")
    if parts[0] == "modes" and modes is not None and len(parts) > 1 and parts[1].isdigit() and int(parts[1]) >= modes:
        raise InputError(f"{where}: {path!r} asks for mode index {parts[1]}, but each point computes {modes} modes "
                         f"(allowed modes.0 .. modes.{modes - 1}; or raise [analysis] modes)")


def is_expression(text: str) -> bool:
    """Key paths are dotted names (``modes.0.frequency_hz``); anything with an operator is an expression."""
    return any(c in text for c in "+-*/() ")


STATISTICS = ("p05", "p95", "std")  # an output's scatter under a study's [tolerance]: ``J_error.p95``
_STATISTIC = re.compile(r"\b([A-Za-z_]\w*)\.(" + "|".join(STATISTICS) + r")\b")


def plain(text: str) -> str:
    """``name.p95`` as the expression engine's name ``name__p95``."""
    return _STATISTIC.sub(r"\1__\2", text)


def per_sample(text: str, where: str) -> str:
    """A constraint on a statistic read on one sample as built: ``J_error.p95 <= 0.1`` -> ``J_error <= 0.1`` (the
    fraction of samples for which it holds is what the percentile promised); a standard deviation is refused."""
    if any(m.group(2) == "std" for m in _STATISTIC.finditer(text)):
        raise InputError(f"{where}: {text!r} bounds a standard deviation, which no single sample has")
    return _STATISTIC.sub(r"\1", text)


def statistics_in(text: str) -> list[str]:
    """The scatter statistics an expression reads (``J_error.p95``), as written."""
    return [m.group(0) for m in _STATISTIC.finditer(text)]


def statistic_names(outputs) -> list[str]:
    """Every output's scatter statistics, as constraints and objectives name them (``f1.p05``)."""
    return [f"{name}.{s}" for name in outputs for s in STATISTICS]


def parse(expression: str, names, where: str = "outputs") -> ast.Expression:
    """The checked tree of an expression over ``names``: numbers, names, + - * / **, calls of
    abs min max sqrt log log10 exp."""
    if len(expression) > MAX_EXPRESSION:
        raise InputError(f"{where}: an expression of {len(expression)} characters (allowed at most {MAX_EXPRESSION})")
    names = {plain(n) for n in names}
    try:
        tree = ast.parse(plain(expression), mode="eval")
    except SyntaxError:
        raise InputError(f"{where}: cannot parse the expression {expression!r}") from None
    nodes = list(ast.walk(tree))
    if len(nodes) > MAX_NODES:
        raise InputError(f"{where}: {expression!r} is too long (allowed at most {MAX_NODES} terms)")
    for node in nodes:
        if isinstance(node, ast.Name) and node.id not in names and node.id not in FUNCTIONS:
            name = _STATISTIC.sub(r"\1.\2", node.id.replace("__", ".")) if "__" in node.id else node.id
            if name != node.id:
                raise InputError(f"{where}: {expression!r} uses {name!r}, an output's scatter statistic: it needs "
                                 "the study's [tolerance] table (the scatter it is taken under)")
            raise InputError(f"{where}: {expression!r} uses {node.id!r}, which is not an output defined before it "
                             f"(allowed {', '.join(sorted(n.replace('__', '.') for n in names)) or 'none yet'})")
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
                not isinstance(node.func, ast.Name) or node.func.id not in FUNCTIONS or node.keywords)):
            raise InputError(f"{where}: {expression!r}: only numbers, output names, + - * / ** and "
                             f"{sorted(FUNCTIONS)} are allowed")
    return tree


def evaluate(expression: str, names: dict, where: str = "outputs"):
    """The value of an expression (floats throughout, so a power cannot grow without bound), or None when
    an operand is missing or the arithmetic has no finite value."""
    value, reason = evaluate_with_reason(expression, names, where)
    return None if reason or value is None else value


def evaluate_with_reason(expression: str, names: dict, where: str = "outputs"):
    """(value, "") for a finite value; (nan or inf, why) when the arithmetic has none (a division by zero, an
    overflow, a math domain error, an operand that is itself nan); (None, why) when an operand is missing."""
    names = {plain(k): v for k, v in names.items()}
    tree = parse(expression, names, where)
    missing = []

    def operand(name):
        v = names[name]
        if isinstance(v, (int, float)) and not isinstance(v, bool):
            if not math.isfinite(v):
                raise _NotFinite(f"{name} is {v}")
            return float(v)
        missing.append(name)
        return None

    try:
        value = _walk(tree, operand, FUNCTIONS)
    except ZeroDivisionError:
        return math.nan, "division by zero"
    except OverflowError:  # 9.0 ** 1e9: the float range
        return math.inf, "overflow"
    except ValueError as exc:  # sqrt(-1), log(0)
        return math.nan, f"math domain error ({exc})"
    except _NotFinite as exc:
        return math.nan, str(exc)
    if value is None:
        return None, f"no value for {', '.join(sorted(set(missing)))}"
    if isinstance(value, complex):  # (-8) ** (1/3)
        return math.nan, "a complex result"
    if not math.isfinite(value):
        return value, "overflow" if math.isinf(value) else "not a number"
    return value, ""


_ARRAY_FUNCTIONS = {"abs": np.abs, "min": lambda *a: np.minimum.reduce(np.broadcast_arrays(*a)),
                    "max": lambda *a: np.maximum.reduce(np.broadcast_arrays(*a)), "sqrt": np.sqrt, "log": np.log,
                    "exp": np.exp, "log10": np.log10}


def evaluate_samples(expression: str, names: dict):
    """An expression over arrays of samples, element by element (``max`` and ``min`` across their arguments for
    each sample), or None when an operand is missing: a figure's scatter pushed through the expression itself, so
    that ``max(abs(a - 1), abs(b - 1))`` takes whichever branch each sample is on.

    >>> evaluate_samples("max(abs(a - 1), b)", {"a": np.array([0.5, 1.2]), "b": np.array([0.1, 0.1])}).round(3).tolist()
    [0.5, 0.2]
    """
    names = {plain(k): v for k, v in names.items()}
    tree = parse(expression, names)

    def operand(name):
        v = names[name]
        return None if v is None or isinstance(v, (str, bool)) else np.asarray(v, float)

    with np.errstate(all="ignore"):  # a sample outside a function's domain is nan, and the statistics say so
        return _walk(tree, operand, _ARRAY_FUNCTIONS)


def _walk(node, operand, functions):
    """A checked tree's value (:func:`parse`): ``operand(name)`` gives each name's value (None: missing, and so
    the whole), ``functions`` the calls' (floats or arrays of samples)."""
    if isinstance(node, ast.Expression):
        return _walk(node.body, operand, functions)
    if isinstance(node, ast.Constant):
        return float(node.value)
    if isinstance(node, ast.Name):
        return operand(node.id)
    if isinstance(node, ast.BinOp):
        a, b = _walk(node.left, operand, functions), _walk(node.right, operand, functions)
        return None if a is None or b is None else _BINARY[type(node.op)](a, b)
    if isinstance(node, ast.UnaryOp):
        v = _walk(node.operand, operand, functions)
        return None if v is None else (-v if isinstance(node.op, ast.USub) else v)
    args = [_walk(a, operand, functions) for a in node.args]
    return None if any(a is None for a in args) else functions[node.func.id](*args)


class _NotFinite(ArithmeticError):
    """An operand that is itself nan or inf (a failed output earlier in the list)."""


def _constant_subexpressions(tree):
    """The largest subtrees that use no output name (evaluated when the study loads)."""
    def uses_names(node):
        return any(isinstance(n, ast.Name) and n.id not in FUNCTIONS for n in ast.walk(node))

    todo, found = [tree.body], []
    while todo:
        node = todo.pop()
        if not uses_names(node):
            found.append(node)
        else:
            todo.extend(ast.iter_child_nodes(node))
    return [n for n in found if isinstance(n, (ast.BinOp, ast.UnaryOp, ast.Call))]


def check(outputs: dict, constraints: list, where: str = "outputs", top_level=None, modes: int | None = None,
          statistics: bool = False) -> list:
    """Check every output (names, syntax: each expression over outputs defined before it; constant arithmetic
    that has no finite value; each key path against ``top_level``, the keys a results.json can have, and the
    points' ``modes``) and parse the constraints (over the outputs, and with ``statistics`` - a study's
    [tolerance] - their ``.p05``, ``.p95``, ``.std``); returns them as (left, ">=" or "<=", right)."""
    seen = []
    for name, what in outputs.items():
        if is_expression(what):
            _check_constants(parse(what, seen, f"{where}.{name}"), what, f"{where}.{name}")
        else:
            check_key_path(what, top_level, modes, f"{where}.{name}")
        seen.append(name)
    names = list(outputs) + (statistic_names(outputs) if statistics else [])
    return [parse_constraint(c, names) for c in constraints]


def _check_constants(tree, expression: str, where: str):
    """Arithmetic on constants alone is done now: one without a finite value, or a division by a constant
    zero, is refused when the study loads, not found at every point."""
    for node in _constant_subexpressions(tree):
        value, reason = evaluate_with_reason(ast.unparse(node), {}, where)
        if reason:
            whole = ast.unparse(node) == ast.unparse(tree.body)
            raise InputError(f"{where}: {expression!r} has no finite value ({reason})" if whole else
                             f"{where}: {ast.unparse(node)} in {expression!r} has no finite value ({reason})")
    for node in ast.walk(tree):
        if isinstance(node, ast.BinOp) and isinstance(node.op, ast.Div) and not any(
                isinstance(n, ast.Name) and n.id not in FUNCTIONS for n in ast.walk(node.right)):
            if evaluate_with_reason(ast.unparse(node.right), {}, where)[0] == 0:
                raise InputError(f"{where}: {expression!r} divides by {ast.unparse(node.right)}, which is zero")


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
    return collect_with_reasons(outputs, results)[0]


def collect_with_reasons(outputs: dict, results: dict) -> tuple[dict, dict]:
    """(output values of one point, in the order the study defines them; name -> why an output has no finite
    value).  A key path the point lacks is nan, as is an expression over it; a value of the wrong kind (a
    label where a number is used) is kept as it is."""
    values, reasons = {}, {}
    for name, what in outputs.items():
        if is_expression(what):
            v, reason = evaluate_with_reason(what, values, f"outputs.{name}")
            if v is None:
                v = math.nan
        else:
            v, reason = lookup_with_reason(results, what)
            if v is None and not reason:
                reason = f"{what} is null at this point"
            if v is None:
                v = math.nan
            elif isinstance(v, (int, float)) and not isinstance(v, bool):
                v = float(v)
                if not math.isfinite(v):
                    reason = f"{what} is {v}"
        values[name] = v
        if reason:
            reasons[name] = reason
    return values, reasons
