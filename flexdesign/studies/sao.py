"""Sequential approximate optimisation, ``[optimize] method = "SAO"``: quadratic programs in a trust region from
each point's sensitivities.

The structural optimiser's way to spend one analysis per step (Nastran SOL 200's approximate optimisation with
move limits; Fletcher's Sl1QP): at the current design x the objective f and every smooth constraint piece c_i >= 0
are linearised from the point's design sensitivities, and the step d solves

    minimise   g . d + 1/2 d B d + penalty * sum(s)
    subject to c + A d + s >= inside,  s >= 0,  |d_j| <= radius,  0 <= x + d <= 1

-- a linear program on the first step (B = 0, solved by HiGHS), then the quadratic one from its answer, B the
Lagrangian's curvature gathered by damped BFGS over the steps (without it a curved active constraint is
approached by zig-zag).  The slacks s make it solvable from an infeasible design
(the l1 penalty's elastic mode); ``inside`` aims each step a little inside the bounds (1 % of each: an active
bound's curvature and the figures' noise would leave every step a hair outside).  The step is taken where the l1 merit f + penalty * sum(max(0, -c)) falls by at
least a tenth of what the model promised; the radius (the unit cube's move limit) halves where the point
disagrees with its model (less than a quarter of the promised fall) and doubles where it agrees (three quarters)
with the step on the limit, up to the first radius (a design's figures are re-meshed at every point: their noise
and their curvature both argue against long steps).  A step refused because it left a held bound violated (the bound's curvature)
is corrected once, back onto its bound from the step's own point and gradients (a second-order correction: one
point more, and only where the correction is at least 2 % of the step).  Where the gathered curvature promises
no fall (noisy gradients) the step is the linear one.  Each trial is one design point with its sensitivities: no line search, no finite
differences (where an output has no sensitivity the search differences it and says so).  It stops when the
model promises a fall below ``FTOL`` of the merit, when the radius is below ``min_radius`` or after
``max_evaluations`` points.

>>> f = lambda x: (x[0] + x[1], np.array([1.0, 1.0]), np.array([x[0] * x[1] - 0.16]), np.array([[x[1], x[0]]]))
>>> x, message, n = minimise(f, np.array([0.9, 0.9]), 40, 0.25)  # min x + y on x y >= 0.16: (0.4, 0.4),
>>> x.round(4).tolist(), message.split(":")[0], n  # aimed at x y >= 0.16 + 0.01 (INSIDE): 0.17 ** 0.5
([0.4123, 0.4123], 'converged', 5)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

ACCEPT, SHRINK, GROW = 0.1, 0.25, 0.75  # of the promised fall: take the step; halve the radius; double it
INSIDE = 0.01  # a step aims each piece this far inside its bound (1 % of a study's bound): an active bound's
# curvature and the re-meshed figures' noise otherwise leave every step a hair outside (a search that hovers at
# J error 10.01 %, tilt 3.01 % and never lands)
FTOL = 1e-4  # a promised fall of the merit below this fraction of it is convergence (a mesh's noise is larger)


@dataclass
class Linearised:
    """A design point as the search sees it: x, f(x) and its gradient, the pieces c(x) (>= 0 where they hold) and
    their gradients (rows); ``failed`` where the point could not be analysed."""

    x: np.ndarray
    f: float
    g: np.ndarray
    c: np.ndarray
    A: np.ndarray
    failed: bool = False
    inside: float = 0.0  # where a step aims the pieces: c >= inside (a margin against their curvature and noise)

    @property
    def aim(self) -> np.ndarray:
        return self.c - self.inside

    def merit(self, penalty: float) -> float:
        return float(self.f + penalty * np.maximum(0.0, -self.c).sum())


def step(p: Linearised, radius: float, penalty: float, B: np.ndarray | None = None) -> tuple:
    """(the step d, the fall of the merit its model promises, the pieces' multipliers at the step, the penalty):
    the linear program, then (``B``, the Lagrangian's curvature so far) the quadratic one from the linear one's
    answer.  The penalty is raised (tenfold, at most five times) while the linear program leaves more of the
    linearised pieces violated than the move limit must (steering: a penalty too small for the multipliers
    makes the l1 merit trade feasibility for objective)."""
    from scipy.optimize import minimize

    n, m = len(p.x), len(p.c)
    bounds = [(max(-radius, -x), min(radius, 1.0 - x)) for x in p.x] + [(0.0, None)] * m
    least = _elastic(p, bounds, np.zeros(n), 1.0)  # the least linearised violation the move limit allows
    if least is None:
        return np.zeros(n), 0.0, np.zeros(m), penalty
    floor = least[n:].sum()
    for _ in range(6):
        z = _elastic(p, bounds, p.g, penalty)
        if z is None:
            return np.zeros(n), 0.0, np.zeros(m), penalty
        if z[n:].sum() <= floor + 1e-6 * max(1.0, floor) or penalty >= 1e6:
            break
        penalty *= 10.0
    if B is not None:  # the quadratic model from the linear one's vertex (feasible for it: a safe start)
        qp = minimize(lambda z: p.g @ z[:n] + 0.5 * z[:n] @ B @ z[:n] + penalty * z[n:].sum(), z,
                      jac=lambda z: np.concatenate([p.g + B @ z[:n], np.full(m, penalty)]), method="SLSQP",
                      bounds=bounds, constraints=[{"type": "ineq", "fun": lambda z: p.aim + p.A @ z[:n] + z[n:],
                                                   "jac": lambda z: np.hstack([p.A, np.eye(m)])}] if m else [],
                      options={"maxiter": 200, "ftol": 1e-12})
        quadratic = _fall(p, qp.x[:n], penalty, B) if qp.success else -np.inf
        if quadratic > 0:
            return qp.x[:n], quadratic, _multipliers(p, qp.x[:n], B), penalty
    # the linear step: the first, or where the curvature gathered so far promises no fall (noisy gradients)
    return z[:n], _fall(p, z[:n], penalty), _multipliers(p, z[:n], None), penalty


def _elastic(p: Linearised, bounds: list, g: np.ndarray, penalty: float) -> np.ndarray | None:
    """(d, s) of the linear program  min g . d + penalty sum(s),  c + A d + s >= 0  within ``bounds`` (HiGHS)."""
    from scipy.optimize import linprog

    m = len(p.c)
    lp = linprog(np.concatenate([g, np.full(m, penalty)]), A_ub=np.hstack([-p.A, -np.eye(m)]) if m else None,
                 b_ub=p.aim if m else None, bounds=bounds, method="highs")
    return lp.x if lp.status == 0 else None


def _fall(p: Linearised, d: np.ndarray, penalty: float, B: np.ndarray | None = None) -> float:
    """The fall of the merit the model promises for the step d."""
    curvature = 0.0 if B is None else 0.5 * d @ B @ d
    return p.merit(penalty) - float(p.f + p.g @ d + curvature + penalty * np.maximum(0.0, -(p.c + p.A @ d)).sum())


def _multipliers(p: Linearised, d: np.ndarray, B) -> np.ndarray:
    """The pieces' multipliers at the step (>= 0, on the pieces the step holds at their linearised bound): the
    model's gradient there as their gradients' nonnegative combination (least squares)."""
    from scipy.optimize import nnls

    lam = np.zeros(len(p.c))
    active = np.flatnonzero(_on_bound(p, d))
    if len(active):
        gradient = p.g + (0.0 if B is None else B @ d)
        lam[active] = nnls(p.A[active].T, gradient)[0]
    return lam


def _agreement(p: Linearised, trial: Linearised, penalty: float, promised: float) -> float:
    """The fall of the merit the trial point gives, as a fraction of what the model promised (-inf: it failed)."""
    return -np.inf if trial.failed else (p.merit(penalty) - trial.merit(penalty)) / promised


def _on_bound(p: Linearised, d: np.ndarray) -> np.ndarray:
    """Which pieces the step d holds at their aimed bound (to the linear program's round-off)."""
    return np.abs(p.aim + p.A @ d) <= 1e-7 * max(1.0, np.abs(p.c).max(initial=0.0))


def _correction(p: Linearised, q: Linearised, d: np.ndarray, lam: np.ndarray) -> np.ndarray | None:
    """Where the step left pieces it meant to hold violated (the constraint's curvature: a step along a curved
    bound's tangent leaves it, and the merit refuses a step that would converge -- Maratos' effect): the least
    move from the step's point, on the pieces' gradients there, that brings them back to their bound (None where
    none is violated, or where the move is under 2 % of the step: the bound's curvature is not what refused it)."""
    held = np.flatnonzero((lam > 0) | _on_bound(p, d))
    held = held[q.c[held] < 0]
    if not len(held):
        return None
    free = (q.x > 1e-4) & (q.x < 1.0 - 1e-4)  # a parameter on its bound cannot take a share of the move
    move = np.zeros(len(q.x))
    if free.any():
        move[free] = np.linalg.lstsq(q.A[np.ix_(held, free)], -q.aim[held], rcond=None)[0]
    move = np.clip(q.x + move, 0.0, 1.0) - q.x
    longest = np.abs(move).max()
    return move if longest > 1e-4 and longest >= 0.02 * np.abs(d).max() else None


def _curvature(B, s: np.ndarray, y: np.ndarray) -> np.ndarray | None:
    """The Lagrangian's curvature after a step s that changed its gradient by y: damped BFGS (Powell's: it stays
    positive definite where s.y is small or negative), started from (y.y / s.y) I."""
    if not np.any(s):
        return B
    if B is None:
        sy = s @ y
        B = (y @ y / sy if sy > 1e-12 * (s @ s) * max(y @ y, 1e-300) ** 0.5 else 1.0) * np.eye(len(s))
    Bs = B @ s
    sBs, sy = s @ Bs, s @ y
    if sBs <= 0:
        return B
    if sy < 0.2 * sBs:
        theta = 0.8 * sBs / (sBs - sy)
        y = theta * y + (1 - theta) * Bs
        sy = s @ y
    return B - np.outer(Bs, Bs) / sBs + np.outer(y, y) / sy


def minimise(evaluate, x0: np.ndarray, max_evaluations: int, radius: float, penalty: float = 1.0,
             min_radius: float = 1e-3, inside: float = INSIDE) -> tuple[np.ndarray, str, int]:
    """(the best design seen by the merit, why the search stopped, how many points it evaluated).
    ``evaluate(x) -> (f, gradient, pieces, their gradients)`` or None for a failed point; ``radius`` the first
    move limit in the unit cube; ``inside``: each step aims the pieces this far inside their bounds (in the
    pieces' units: a study's are each divided by its bound, so 0.01 is 1 % of each bound)."""
    def at(x):
        got = evaluate(x)
        if got is None:
            return Linearised(x, np.inf, np.zeros(len(x)), np.zeros(0), np.zeros((0, len(x))), failed=True)
        f, g, c, A = got
        return Linearised(x, float(f), np.asarray(g, float), np.asarray(c, float),
                          np.asarray(A, float).reshape(len(c), len(x)), inside=inside)

    p, n, B, first = at(np.asarray(x0, float)), 1, None, radius
    if p.failed:
        return p.x, "the start could not be analysed", n
    while True:
        if n >= max_evaluations:
            return p.x, f"stopped: {n} evaluations (max_evaluations)", n
        d, promised, lam, penalty = step(p, radius, penalty, B)
        if promised <= FTOL * max(1.0, abs(p.merit(penalty))):
            return p.x, f"converged: the model's merit falls no further within a move limit of {radius:.3g}", n
        q, n = at(np.clip(p.x + d, 0.0, 1.0)), n + 1
        agreement = _agreement(p, q, penalty, promised)
        correction = None if q.failed or agreement >= ACCEPT or n >= max_evaluations else _correction(p, q, d, lam)
        if correction is not None:  # a second-order correction: the step's own curvature taken back
            r, n = at(q.x + correction), n + 1
            corrected = _agreement(p, r, penalty, promised)
            if corrected >= ACCEPT:
                q, agreement = r, corrected
        if not q.failed:
            B = _curvature(B, q.x - p.x, (q.g - q.A.T @ lam) - (p.g - p.A.T @ lam))
        longest = float(np.abs(d).max())
        if agreement >= ACCEPT:
            p = q
        penalty = max(penalty, 1.5 * lam.max(initial=0.0))  # an exact l1 penalty exceeds every multiplier
        if agreement < SHRINK:
            radius = 0.5 * longest
        elif agreement > GROW and longest >= 0.99 * radius:
            radius = min(2.0 * radius, first)
        if radius < min_radius:
            return p.x, f"converged: the move limit shrank below {min_radius:g} of the ranges", n


__all__ = ["Linearised", "minimise", "step"]
