"""Geometrically nonlinear statics of a :class:`~flexdesign.fe.problem.Problem`: its mesh as a total Lagrangian
St Venant-Kirchhoff solid (:mod:`flexdesign.fe.hyperelastic`), its fixes, references, springs and loads as the
linear model has them.

The state is the linear model's free coordinates q (u = T q + lambda g + s g_s): two drivers scale what is
applied - ``lambda`` the file's loads and prescribed values (dead loads, in the undeformed configuration), ``s``
a stroke (:class:`Drive`: prescribed values and/or loads per unit).  Springs and lumped springs stay linear.

Reference couplings keep the linear model's kinematics: a rigid reference's nodes follow u + theta x r (exact
for its translations, a relative error of order theta in a rotation theta: 1e-4 at the 1e-4 rad of a flexure
stage's tilts; the elastica's free tip is loaded through an averaging reference, whose forces are exact).

Each step: Newton-Raphson on ||T^T (f_int(u) - lambda f - s f_s)||, starting from a secant predictor, with a
backtracking line search, **modified Newton** while it contracts fast (the factor kept from step to step; at the
strokes of a flexure the linear factor alone converges in 2-4 iterations) and a fresh consistent tangent when
it does not.  A step that fails is cut back (halved) up to :data:`CUTBACKS` times.  Stability: the linear
buckling load factors (K + mu K_sigma singular) are estimated once per driver; a tangent that stops being
positive definite (a Cholesky factorisation fails) inside the path ends it as a buckling (or limit) load
between the last two converged steps.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..errors import InputError
from . import solvers
from .hyperelastic import StVenantKirchhoff
from .symmetric import upper_triangle

TOLERANCE = 1e-7  # residual / force scale (the reactions included), and correction / displacement
MAX_ITERATIONS = 25
CUTBACKS = 5  # halvings of a failed step before the path stops
SLOW = 0.25  # a residual contraction worse than this per iteration: take a fresh tangent
LINE_SEARCH = 0.5  # the energy line search's acceptance: |dq . R(q + eta dq)| <= this x |dq . R(q)|


class Unstable(Exception):
    """The tangent stiffness is not positive definite (a buckling or limit point has been passed)."""


@dataclass(frozen=True)
class Drive:
    """What one unit of a driver applies: ``prescribed`` values (full DOFs, at prescribed DOFs) and ``force``."""

    prescribed: np.ndarray
    force: np.ndarray


@dataclass
class Step:
    load_factor: float  # lambda: the file's loads and prescribed values
    stroke: float  # s: the stroke driver (its unit: m or rad)
    q: np.ndarray
    u: np.ndarray  # full DOFs
    residual: np.ndarray  # full-DOF f_int - f_ext: the reactions at prescribed DOFs
    iterations: int
    refreshes: int  # fresh tangents in this step


@dataclass
class Path:
    steps: list[Step] = field(default_factory=list)
    converged: bool = True
    message: str = ""
    buckling: dict | None = None
    seconds: float = 0.0
    first_stroke: int | None = None  # index of the first step of a stroke sweep (the load ramp's come before)


class NonlinearModel:
    """The nonlinear residual and tangent of a linear :class:`Problem` (which it borrows: mesh, DOF map, loads,
    springs, and its factorisation as the tangent at u = 0)."""

    def __init__(self, problem, stroke: Drive | None = None):
        self.problem = problem
        dm = problem.dofmap
        self.nd, self.n_full = dm.n_node_dofs, dm.n_full
        self.T = dm.T.tocsr()
        self.Tt = self.T.T.tocsr()
        self.kernel = StVenantKirchhoff(problem.mesh, problem.material)
        self.loads = Drive(dm.g * dm.prescribed, np.asarray(problem.f, float))
        zero = np.zeros(self.n_full)
        self.stroke = stroke or Drive(zero, zero)
        self.factor = problem.factor  # K: the consistent tangent at u = 0
        self.fresh = True  # the factor is the tangent at the current state
        self.force_evaluations = 0
        self.tangents = 0

    def full(self, q, lam, s) -> np.ndarray:
        return self.T @ q + lam * self.loads.prescribed + s * self.stroke.prescribed

    def residual(self, q, lam, s):
        """(T^T r, r full, u, force scale): r = f_int(u) + K_springs u - lambda f - s f_s."""
        u = self.full(q, lam, s)
        f = np.zeros(self.n_full)
        f[: self.nd] = self.kernel.internal_force(u[: self.nd].reshape(-1, 3))
        if self.problem.attached is not None:
            f += self.problem.attached @ u
        external = lam * self.loads.force + s * self.stroke.force
        self.force_evaluations += 1
        scale = np.linalg.norm(f) + np.linalg.norm(external)
        r = f - external
        return self.Tt @ r, r, u, scale

    def refresh(self, u):
        """Factorise the consistent tangent at ``u``; :class:`Unstable` when it is not positive definite."""
        Kt = self.kernel.tangent(u[: self.nd].reshape(-1, 3))
        Kt = sp.csr_matrix((Kt.data, Kt.indices, np.concatenate([Kt.indptr, np.full(self.n_full - self.nd,
                            Kt.indptr[-1])])), shape=(self.n_full, self.n_full))
        if self.problem.attached is not None:
            Kt = Kt + self.problem.attached
        upper = upper_triangle(self.Tt @ Kt @ self.T)
        self.tangents += 1
        try:
            factor = solvers.Factorization(upper, upper=True)
        except InputError:
            raise Unstable() from None
        if factor.backend != "pardiso" and not _positive_definite(factor):
            raise Unstable()
        if self.factor is not self.problem.factor:
            self.factor.free()
        self.factor, self.fresh = factor, True

    def release(self):
        if self.factor is not self.problem.factor:
            self.factor.free()
        self.factor = self.problem.factor

    # -- one load level ------------------------------------------------------------------------------------
    def converge(self, q, lam, s) -> tuple[np.ndarray, np.ndarray, np.ndarray, int, int]:
        """Newton from ``q`` at (lambda, s): (q, u, full residual, iterations, fresh tangents); raises
        :class:`_NoConvergence` (and :class:`Unstable`)."""
        refreshes = 0
        R, r, u, scale = self.residual(q, lam, s)
        energy = None  # |dq . R| of the last iteration: Newton's error measure, quadratic in the error
        for iteration in range(1, MAX_ITERATIONS + 1):
            dq = -self.factor.solve(R)
            e = abs(float(dq @ R))
            if energy is not None and not self.fresh and e > SLOW**2 * energy:
                self.refresh(u)  # the kept factor contracts too slowly: a consistent tangent from here
                refreshes += 1
                dq = -self.factor.solve(R)
                e = abs(float(dq @ R))
            q_new, R_new, r_new, u_new, scale_new = self._search(q, dq, lam, s, R)
            if q_new is None:  # not a descent direction with the kept factor
                if self.fresh:
                    raise _NoConvergence("the tangent gives no descent direction")
                self.refresh(u)
                refreshes += 1
                continue
            q, R, r, u, scale, energy = q_new, R_new, r_new, u_new, scale_new, e
            self.fresh = False
            small_force = np.linalg.norm(R) <= TOLERANCE * max(scale, 1e-300)
            small_step = np.linalg.norm(dq) <= TOLERANCE * max(np.linalg.norm(q), 1e-300)
            if small_force or (small_step and np.linalg.norm(R) <= 1e3 * TOLERANCE * scale):
                return q, u, r, iteration, refreshes
        raise _NoConvergence(f"{MAX_ITERATIONS} iterations")

    def _search(self, q, dq, lam, s, R):
        """An energy line search on the step: s(eta) = dq . R(q + eta dq), from s(0) < 0, accepted where
        |s(eta)| <= LINE_SEARCH |s(0)| or still descending; past the minimum (s changes sign) eta is cut by
        regula falsi (a slender member's membrane residual after a linear step is large but harmless, so
        the residual's norm is no merit here)."""
        s0 = float(dq @ R)
        if not s0 < 0:  # not a descent direction (an old factor far from the tangent)
            return None, None, None, None, None
        eta, lo, s_lo = 1.0, 0.0, s0
        for _ in range(6):
            q_try = q + eta * dq
            R_try, r_try, u_try, scale = self.residual(q_try, lam, s)
            if not np.all(np.isfinite(R_try)):
                eta *= 0.5
                continue
            s_eta = float(dq @ R_try)
            if abs(s_eta) <= LINE_SEARCH * abs(s0) or s_eta < 0 and eta == 1.0:
                return q_try, R_try, r_try, u_try, scale
            if s_eta < 0:  # still below the minimum at a cut eta: move out towards it
                lo, s_lo = eta, s_eta
                eta = min(1.0, 2 * eta)
                continue
            eta = max(0.05, lo + (eta - lo) * s_lo / (s_lo - s_eta))
        return q_try, R_try, r_try, u_try, scale

    # -- stability ---------------------------------------------------------------------------------------
    def buckling_factors(self, drive_u: np.ndarray) -> tuple[float | None, float | None]:
        """Linear buckling estimate along a driver whose linear response is ``drive_u`` (full DOFs): the
        smallest positive and negative mu with K + mu K_sigma(drive_u) singular (None where none is found)."""
        Ks = self.kernel.stress_stiffness(drive_u[: self.nd].reshape(-1, 3))
        Ks = sp.csr_matrix((Ks.data, Ks.indices, np.concatenate([Ks.indptr, np.full(self.n_full - self.nd,
                            Ks.indptr[-1])])), shape=(self.n_full, self.n_full))
        A = -(self.Tt @ Ks @ self.T)
        K = self.problem.factor
        n = A.shape[0]
        if n < 4 or abs(A).max() == 0:
            return None, None
        try:
            theta = spla.eigsh(A, k=2, M=K.matrix_operator(), Minv=K.operator(), which="BE", tol=1e-4,
                               return_eigenvectors=False, maxiter=max(300, n // 10))
        except (spla.ArpackNoConvergence, spla.ArpackError):
            return None, None
        up = [1 / t for t in theta if t > 1e-12]
        down = [1 / t for t in theta if t < -1e-12]
        return (min(up) if up else None), (max(down) if down else None)


class _NoConvergence(Exception):
    pass


def _positive_definite(factor) -> bool:
    """SuperLU has no inertia: the eigenvalue nearest zero must be positive (shift-invert with the factor)."""
    try:
        nearest = spla.eigsh(factor.matrix_operator(), k=1, sigma=0.0, OPinv=factor.operator(), which="LM",
                             return_eigenvectors=False, tol=1e-6)
    except (spla.ArpackNoConvergence, spla.ArpackError):
        return True
    return bool(nearest[0] > 0)


def follow(model: NonlinearModel, targets: list[tuple[float, float]], start: Step | None = None,
           limits: dict | None = None, progress=None) -> Path:
    """Converge at each (lambda, s) of ``targets`` in turn from ``start`` (or the unloaded state), cutting a
    failed increment back; ``limits``: {"lambda": mu, "stroke": mu} linear buckling estimates, past which the
    tangent is checked."""
    t0 = time.perf_counter()
    path = Path()
    n = model.T.shape[1]
    previous = start or Step(0.0, 0.0, np.zeros(n), model.full(np.zeros(n), 0.0, 0.0), np.zeros(model.n_full), 0, 0)
    before = None  # the step before ``previous`` (the secant predictor)
    for lam_target, s_target in targets:
        lam0, s0 = previous.load_factor, previous.stroke
        fraction, done, cuts = 1.0, 0.0, 0
        while done < 1.0 - 1e-12:
            f = min(1.0, done + fraction)
            lam, s = lam0 + f * (lam_target - lam0), s0 + f * (s_target - s0)
            q0 = _predict(previous, before, lam, s)
            try:
                q, u, r, iterations, refreshes = model.converge(q0, lam, s)
            except _NoConvergence as exc:
                cuts += 1
                if cuts > CUTBACKS:
                    path.converged = False
                    path.message = (f"no convergence beyond load factor {_factor(previous, targets):.4g} "
                                    f"({exc}, after {CUTBACKS} cutbacks)")
                    path.seconds = time.perf_counter() - t0
                    return path
                fraction *= 0.5
                model.refresh(previous.u)
                continue
            except Unstable:
                return _unstable(path, previous, lam, s, targets, t0)
            step = Step(lam, s, q, u, r, iterations, refreshes)
            before, previous, done = previous, step, f
            if _past_limit(limits, before, step):
                try:
                    model.refresh(u)
                except Unstable:
                    return _unstable(path, before, lam, s, targets, t0)
        path.steps.append(previous)
        if progress:
            progress.advance(note=f"load factor {lam_target:.3g}, stroke {s_target:.3g}")
    path.seconds = time.perf_counter() - t0
    return path


def _predict(previous: Step, before: Step | None, lam, s) -> np.ndarray:
    """The secant predictor from the last two converged states (the last state alone at the first step)."""
    if before is None:
        return previous.q
    span = np.hypot(previous.load_factor - before.load_factor, previous.stroke - before.stroke)
    ahead = np.hypot(lam - previous.load_factor, s - previous.stroke)
    if span <= 0:
        return previous.q
    return previous.q + (ahead / span) * (previous.q - before.q)


def _past_limit(limits, before: Step, step: Step) -> bool:
    """Has this increment crossed a linear buckling estimate (with a 20 % margin below it)?"""
    if not limits:
        return False
    for key, value in (("lambda", step.load_factor), ("stroke", step.stroke)):
        for mu in limits.get(key, ()):
            if mu is not None and abs(value) >= 0.8 * abs(mu) and np.sign(value) == np.sign(mu):
                return True
    return False


def _factor(step: Step, targets) -> float:
    """The load factor a report names: lambda, or for a stroke path the stroke's fraction of its largest target."""
    span = max((abs(s) for _, s in targets), default=0.0)
    return step.stroke / span if span and step.stroke else step.load_factor


def _unstable(path: Path, last: Step, lam, s, targets, t0) -> Path:
    path.converged = False
    path.buckling = {"between_load_factors": [_factor(last, targets), _factor(Step(lam, s, None, None, None, 0, 0),
                                                                                 targets)],
                     "load_factor": [last.load_factor, lam], "stroke": [last.stroke, s]}
    path.message = (f"the tangent stiffness stops being positive definite between load factors "
                    f"{path.buckling['between_load_factors'][0]:.4g} and {path.buckling['between_load_factors'][1]:.4g}"
                    ": a buckling (or limit) load inside the range")
    path.seconds = time.perf_counter() - t0
    return path
