"""Gradients of a study's outputs (and of anything written over them: an objective, a constraint's sides) by its
parameters, from a point's design sensitivities (``results.json`` ``sensitivities``), for the gradient
optimisers (``[optimize] method = "SLSQP"`` or ``"trust-constr"``).

A key-path output's gradient is its figure's row of sensitivities (SI per SI); an expression's follows by the
chain rule, its partial derivatives by central differences of the expression itself (cheap: no FE).  An output
without a sensitivity (a ratio, a ROM or simulation metric) has none: the optimiser then differences whole points
for it, and says so.  A percentile of an output's scatter (``J_error.p95``, a study's [tolerance]) takes its
output's gradient: the band moved with its nominal, its width held over a step (the width's own gradient would
need second derivatives; a search that evaluates every step sees the width's change at the next point); a
standard deviation has none.  :func:`to_unit_cube` scales SI gradients to the search's unit cube.

>>> values, grads = {"a": 2.0}, {"a": np.array([1.0, 0.0])}
>>> expression_gradient("a ** 2 + 1", values, grads).round(6).tolist()
[4.0, 0.0]
"""

from __future__ import annotations

import ast
import math

import numpy as np

from . import outputs as outs

STEP = 1e-6  # relative step of an expression's partial derivatives


def output_gradients(outputs: dict, results: dict, keys: list[str]) -> dict:
    """name -> d output / d parameter (an array over ``keys``, SI per SI), or None where there is none."""
    values, _ = outs.collect_with_reasons(outputs, results)
    sensitivities = results.get("sensitivities") or {}
    grads = {}
    for name, what in outputs.items():
        if outs.is_expression(what):
            grads[name] = expression_gradient(what, values, grads)
        else:
            row = sensitivities.get(what)
            grads[name] = (np.array([row[k] for k in keys], float) if row and all(k in row for k in keys)
                           else (np.zeros(len(keys)) if _constant(what, results) else None))
    for name in list(grads):  # a percentile of the scatter moves with its nominal (the band's width held)
        for statistic in ("p05", "p95"):
            grads[f"{name}.{statistic}"] = grads[name]
    return grads


def _constant(path: str, results: dict) -> bool:
    """A figure the parameters cannot move (the paper's numbers beside the FE): gradient zero."""
    return path.startswith("paper.")


def expression_gradient(expression: str, values: dict, grads: dict):
    """The gradient of an expression over outputs (None where one of them has none)."""
    # a statistic (``J_error.p95``) is the name J_error__p95 to the engine: its own gradient, not J_error's
    values = {outs.plain(k): v for k, v in values.items()}
    grads = {outs.plain(k): v for k, v in grads.items()}
    names = {n.id for n in ast.walk(ast.parse(outs.plain(expression), mode="eval")) if isinstance(n, ast.Name)}
    names -= set(outs.FUNCTIONS)
    if names - set(values):
        return None
    total = None
    for name in sorted(names):
        g = grads.get(name)
        if g is None:
            return None
        v = values[name]
        if not isinstance(v, (int, float)) or not math.isfinite(v):
            return None
        h = STEP * max(abs(v), 1e-30)
        up = outs.evaluate(expression, {**values, name: v + h})
        down = outs.evaluate(expression, {**values, name: v - h})
        if up is None or down is None:
            return None
        partial = (up - down) / (2 * h)
        total = partial * g if total is None else total + partial * g
    return total if total is not None else 0.0  # a constant (a bound): zero, whatever the parameters


def side_gradient(text: str, values: dict, grads: dict, n: int):
    """The gradient of one side of a constraint (an expression over the outputs; a constant: zero)."""
    if text.strip() in grads:
        return grads[text.strip()]
    g = expression_gradient(text, values, grads)
    return np.zeros(n) if g is not None and np.ndim(g) == 0 else g


def margin_gradients(constraints: list, values: dict, grads: dict, n: int) -> list:
    """d margin / d parameter of each constraint (>= 0 where it holds: :func:`outputs.constraint_margins`)."""
    out = []
    for left, op, right in constraints:
        a, b = side_gradient(left, values, grads, n), side_gradient(right, values, grads, n)
        out.append(None if a is None or b is None else (a - b if op == ">=" else b - a))
    return out


def smooth_pieces(constraints: list, outputs: dict) -> list[tuple]:
    """Each constraint as the smooth constraints it stands for, for a gradient optimiser: the study's
    expression outputs written out down to the key-path outputs they read, then a ``max`` on the small side
    (or a ``min`` on the large side) one constraint per argument, and ``abs(e) <= c`` as ``e <= c`` and
    ``-e <= c``.  A max's gradient jumps where its arguments cross; a linearisation of it (SLSQP's, each
    step) sees only the argument that is largest here, and steps past where another takes over.
    Returns (small side, op, large side, index of the constraint it came from), as expression texts.

    >>> smooth_pieces([("e", "<=", "0.1")], {"a": "x", "e": "max(abs(a - 1), b)", "b": "y"})
    [('a - 1', '<=', '0.1', 0), ('-(a - 1)', '<=', '0.1', 0), ('b', '<=', '0.1', 0)]
    """
    out = []
    for index, (left, op, right) in enumerate(constraints):
        small, large = (left, right) if op == "<=" else (right, left)
        for s in _upper_pieces(_inlined(small, outputs)):
            for g in _lower_pieces(_inlined(large, outputs)):
                s_text, g_text = ast.unparse(s), ast.unparse(g)
                out.append((s_text, "<=", g_text, index) if op == "<=" else (g_text, ">=", s_text, index))
    return out


def _inlined(text: str, outputs: dict) -> ast.AST:
    """The expression's tree with every expression output replaced by its own (inlined) tree."""
    class Inline(ast.NodeTransformer):
        def visit_Name(self, node):
            what = outputs.get(node.id)
            return _inlined(what, outputs) if isinstance(what, str) and outs.is_expression(what) else node

    return Inline().visit(ast.parse(outs.plain(text), mode="eval").body)


def _call(node, name: str) -> bool:
    return isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == name


def _upper_pieces(node) -> list:
    """Expressions whose largest is ``node``'s value, so that node <= c holds iff each of them does."""
    if _call(node, "max"):
        return [p for a in node.args for p in _upper_pieces(a)]
    if _call(node, "abs") and len(node.args) == 1:
        return [*_upper_pieces(node.args[0]), ast.UnaryOp(ast.USub(), node.args[0])]
    return [node]


def _lower_pieces(node) -> list:
    """Expressions whose smallest is ``node``'s value (c <= node iff c <= each of them)."""
    return [p for a in node.args for p in _lower_pieces(a)] if _call(node, "min") else [node]


def to_unit_cube(gradient, spans_si: np.ndarray):
    """d f / d x of the unit cube (x = (p - low) / (high - low)): d f / d p times each range's span in SI."""
    return None if gradient is None else np.asarray(gradient) * spans_si


__all__ = ["expression_gradient", "margin_gradients", "output_gradients", "smooth_pieces", "to_unit_cube"]
