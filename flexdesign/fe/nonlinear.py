"""Geometrically nonlinear statics of a :class:`~flexdesign.fe.problem.Problem`: its mesh as a total Lagrangian
St Venant-Kirchhoff solid (:mod:`flexdesign.fe.hyperelastic`), its fixes, references, springs and loads as the
linear model has them.

The state is the linear model's free coordinates q: two drivers scale what is applied - ``lambda`` the file's
loads and prescribed values (dead loads, in the undeformed configuration), ``s`` a stroke (:class:`Drive`:
prescribed values and/or loads per unit).  Springs and lumped springs stay linear.

Reference couplings are finite (:mod:`flexdesign.fe.rotations`): a rigid reference's nodes follow its finite
rotation, with the constraint's consistent linearisation (its Jacobian and second-derivative stiffness); an
averaging reference reports its region's finite rigid fit.  Where a load is still carried approximately (a
moment spread by an averaging reference as a dead couple; a moment on a rigid reference whose rotation has
turned off the moment's axis) the path stops once that error passes :data:`LIMITATION`, saying so.

Each step: Newton-Raphson on (du/dq)^T (f_int(u) - lambda f - s f_s) from the last converged state, first on
the kept factor (**modified Newton** while it contracts fast: at a flexure's strokes the linear factor alone
converges in 2-4 iterations), then a fresh tangent at every iterate - the first, where the kept factor's step
made the error grow, with the last converged state's stress (the iterate of a bent slender member is stretched,
its stress spurious), the rest consistent.  A step that fails - too many iterations, or an iterate whose tangent
is not positive definite - is cut back (halved) up to :data:`CUTBACKS` times.  Stability: the linear buckling
load factors (K + mu K_sigma singular) are estimated once per driver; near them every converged state's tangent
inertia is read (PARDISO's LDL^T), and a critical point is claimed only between two converged states, the first
positive definite and the second not, bracketed by bisection.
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
from .rotations import FiniteCouplings
from .symmetric import Congruence, on_pattern, upper_triangle

TOLERANCE = 1e-7  # residual / force scale (the reactions included), and correction / displacement
MAX_ITERATIONS = 25
CUTBACKS = 5  # halvings of a failed step before the path stops
SLOW = 0.25  # a residual contraction worse than this per iteration: take a fresh tangent
LIMITATION = 1e-3  # a load carried approximately (a dead couple, a moment off its axis) stops the path past this
NEAR = 0.5  # of a linear buckling estimate: from here every converged state's tangent inertia is read
REFINE = 6  # halvings of the interval that brackets a critical point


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
    u: np.ndarray  # full DOFs, an averaging reference's its nodes' finite rigid fit
    residual: np.ndarray  # full-DOF f_int - f_ext: the reactions at prescribed DOFs
    iterations: int
    refreshes: int  # fresh tangents in this step
    bases: list | None = None  # rotations.Base per rigid reference (None: the undeformed state's)
    rotations: list | None = None  # (dtheta, R) per rigid reference at this state


@dataclass
class Evaluation:
    """One state of the Newton iteration: the linear state v, the full state u = v + the finite rotations'
    correction, the full residual r, its projection R = (du/dq)^T r and the force scale."""

    q: np.ndarray
    load_factor: float
    stroke: float
    u: np.ndarray
    r: np.ndarray
    R: np.ndarray
    scale: float
    rotations: list
    correction: sp.csr_matrix | None = None  # du/dq - T at this state (the finite rotations'), None without them


@dataclass
class Path:
    steps: list[Step] = field(default_factory=list)
    converged: bool = True
    message: str = ""
    buckling: dict | None = None
    seconds: float = 0.0
    first_stroke: int | None = None  # index of the first step of a stroke sweep (the load ramp's come before)
    limitation: dict | None = None  # a load the couplings carry only approximately past its limit: where, how far


class NonlinearModel:
    """The nonlinear residual and tangent of a linear :class:`Problem` (which it borrows: mesh, DOF map, loads,
    springs, and its factorisation as the tangent at u = 0), its rigid couplings turned finite
    (:class:`~flexdesign.fe.rotations.FiniteCouplings`)."""

    def __init__(self, problem, stroke: Drive | None = None):
        self.problem = problem
        dm = problem.dofmap
        self.nd, self.n_full = dm.n_node_dofs, dm.n_full
        self.T = dm.T.tocsr()
        self.Tt = self.T.T.tocsr()
        self.kernel = StVenantKirchhoff(problem.mesh, problem.material)
        self.couplings = FiniteCouplings(problem)
        self.bases = self.couplings.initial()
        self.loads = Drive(dm.g * dm.prescribed, np.asarray(problem.f, float))
        zero = np.zeros(self.n_full)
        self.stroke = stroke or Drive(zero, zero)
        self.factor = problem.factor  # K: the consistent tangent at u = 0
        # the free DOFs' linear response per unit of each driver's prescribed values: a step's predictor spreads
        # its prescribed increment through the part instead of shearing the elements next to it
        self.spread = [self._spread(self.loads.prescribed), self._spread(self.stroke.prescribed)]
        self._factors = {}  # "spd", "ldlt": the tangent's factors, refactorised on its pattern
        self._congruence = None  # T^T Kt T on the tangent's node pattern (built at the first tangent)
        self.fresh = True  # the factor is the tangent at the current state
        self.negative = 0  # the factor's negative eigenvalues (None: not known)
        self.force_evaluations = 0
        self.tangents = 0

    def _spread(self, prescribed: np.ndarray) -> np.ndarray | None:
        if not np.any(prescribed):
            return None
        return -self.problem.factor.solve(self.Tt @ (self.problem.K @ prescribed))

    def predict(self, previous: Step, lam, s) -> np.ndarray:
        """The start of a step from ``previous``: its state with the prescribed increment spread linearly (the
        loads' increment is the first Newton iteration's: on the kept tangent)."""
        q = previous.q
        for spread, change in zip(self.spread, (lam - previous.load_factor, s - previous.stroke)):
            if spread is not None and change:
                q = q + change * spread
        return q

    def linear_state(self, q, lam, s) -> np.ndarray:
        return self.T @ q + lam * self.loads.prescribed + s * self.stroke.prescribed

    def external(self, lam, s) -> np.ndarray:
        return lam * self.loads.force + s * self.stroke.force

    def evaluate(self, q, lam, s) -> Evaluation:
        """The state and residual r = f_int(u) + K_springs u - lambda f - s f_s at q."""
        v = self.linear_state(q, lam, s)
        rotations = self.couplings.rotations(v, self.bases)
        u = v + self.couplings.state(v, rotations) if rotations else v
        f = np.zeros(self.n_full)
        f[: self.nd] = self.kernel.internal_force(u[: self.nd].reshape(-1, 3))
        if self.problem.attached is not None:
            f += self.problem.attached @ u
        external = self.external(lam, s)
        self.force_evaluations += 1
        r = f - external
        R = self.Tt @ r
        D = self.couplings.jacobian_correction(rotations) if rotations else None
        if D is not None:
            R = R + D.T @ r
        return Evaluation(q, lam, s, u, r, R, np.linalg.norm(f) + np.linalg.norm(external), rotations, D)

    def step(self, ev: Evaluation, iterations: int, refreshes: int, previous: Step | None) -> Step:
        """A converged state as a recorded step: the averaging references fitted, the bases moved on."""
        u = self.couplings.fitted(ev.u, previous.u if previous is not None else None)
        bases = self.couplings.rebased(self.linear_state(ev.q, ev.load_factor, ev.stroke), self.bases, ev.rotations)
        return Step(ev.load_factor, ev.stroke, ev.q, u, ev.r, iterations, refreshes, bases, ev.rotations)

    def restore(self, step: Step):
        """Measure rotations from ``step``'s bases again (a path resumed, or cut back, from it)."""
        self.bases = step.bases if step.bases is not None else self.couplings.initial()

    def refresh(self, ev: Evaluation, indefinite: bool = False, stress: Step | None = None):
        """Factorise the consistent tangent at ``ev`` (records its negative eigenvalues where the factorisation
        tells); :class:`Unstable` when it is not positive definite, unless ``indefinite``.  ``stress``: a converged
        state whose stress the solids' geometric stiffness and whose forces the rigid couplings' second-derivative
        stiffness take instead of ev's (see :meth:`converge`)."""
        if self.factor is self.problem.factor:
            self.problem.unload_factor()  # one factor at a time: the linear one comes back if it is asked for
        elif any(self.factor is f for f in self._factors.values()):
            self.factor.drop_numbers()  # refactorised below: its numbers need not sit beside the tangent's assembly
        Kt = self.kernel.tangent(ev.u[: self.nd].reshape(-1, 3),
                                 None if stress is None else stress.u[: self.nd].reshape(-1, 3))
        Kt = sp.csr_matrix((Kt.data, Kt.indices, np.concatenate([Kt.indptr, np.full(self.n_full - self.nd,
                            Kt.indptr[-1])])), shape=(self.n_full, self.n_full))
        if self._congruence is None or not self._congruence.fits(Kt):
            self._congruence = Congruence(Kt, self.T)
        upper = self._congruence(Kt.data)  # T^T Kt T, the solids' share
        # the rest on the few DOFs it touches: the finite rotations' Jacobian correction D (J = T + D: J^T Kt J =
        # T^T Kt T + Y T + (Y T)^T + Y D with Y = D^T Kt), the springs, the constraint's own stiffness
        D = ev.correction  # built with the residual: the tangent's Jacobian is the same one
        rest = []
        if D is not None:
            Y = D.T.tocsr() @ Kt
            YT = Y @ self.T
            forces = ev.r if stress is None else stress.residual
            rest += [YT, YT.T, Y @ D, self.couplings.constraint_stiffness(ev.rotations, self.bases, forces)]
        del Kt  # the full-DOF tangent goes before the factorisation: its peak is the job's
        if self.problem.attached is not None:
            J = self.T if D is None else (self.T + D).tocsr()
            rest.append(J.T.tocsr() @ (self.problem.attached @ J))
        if rest:
            upper = upper + upper_triangle(sum(rest[1:], rest[0]).tocsr())
        self.tangents += 1
        handed = [upper]  # handed over, not shared: _factorise drops it once it is on the kept pattern
        del upper
        factor, negative = self._factorise(handed)
        if negative is None and not indefinite:
            negative = 0 if _positive_definite(factor) else 1
        if negative and not indefinite:
            raise Unstable()
        self.factor, self.fresh, self.negative = factor, True, negative

    def _factorise(self, handed: list) -> tuple:
        """(factor, negative eigenvalues or None where unknown) of the tangent's upper triangle, ``handed`` over
        in a list (it is dropped once copied onto a kept factor's pattern: one copy fewer at the refactorisation,
        the job's peak): Cholesky where it succeeds (positive definite: 0), else PARDISO's LDL^T with its inertia.
        Cholesky first because the LDL^T's pivot perturbation (1e-8) costs Newton digits; each kind's factor kept
        and refactorised on the union of the tangents' patterns (:func:`~flexdesign.fe.symmetric.on_pattern`:
        ordered once or twice a path, not at every tangent)."""
        upper = handed.pop()
        for kind in ("spd", "ldlt"):
            old = self._factors.get(kind)
            try:
                # the old factor's matrix takes the new values: it is refactorised with them next, or freed
                kept = on_pattern(old.upper, upper, reuse=True) if old is not None else upper
                upper = kept  # the tangent from here on (the same values on the kept pattern): one copy of it
                if old is not None and old.same_pattern(kept):
                    old.refactor(kept)
                    factor = old
                else:
                    if old is not None:
                        old.free()
                    factor = self._factors[kind] = solvers.Factorization(kept, upper=True,
                                                                         indefinite=kind == "ldlt")
            except InputError:
                bad = self._factors.pop(kind, None)
                if bad is not None:  # its numbers are gone: never solve with it again
                    if bad is self.factor:
                        self.factor = self.problem.factor
                    bad.free()
                if kind == "spd":
                    continue
                raise Unstable() from None
            if kind == "spd":
                return factor, (0 if factor.backend == "pardiso" else None)
            return factor, (factor.inertia[1] if factor.inertia is not None else None)

    def stable(self, ev: Evaluation) -> bool:
        """Whether the tangent at a converged state is positive definite (its factor kept for the next step)."""
        try:
            self.refresh(ev, indefinite=True)
        except Unstable:  # singular: exactly at the critical point
            return False
        if self.negative is None:
            self.negative = 0 if _positive_definite(self.factor) else 1
        return self.negative == 0

    def reaction(self, step: Step, dof: int) -> float:
        """The reaction at prescribed DOF ``dof`` (N, or N m conjugate to a rotation DOF): the residual's work
        on that DOF's unit field at the state."""
        rotations = step.rotations
        if rotations is None:
            rotations = self.couplings.rotations(np.zeros(self.n_full), self.couplings.initial())
        return float(self.couplings.prescribed_field(dof, rotations) @ step.residual)

    def release(self):
        for factor in self._factors.values():
            factor.free()
        self._factors = {}
        self.factor, self.negative = self.problem.factor, 0

    # -- one load level ------------------------------------------------------------------------------------
    def converge(self, q, lam, s, indefinite: bool = False, converged: Step | None = None
                 ) -> tuple[Evaluation, int, int]:
        """Newton from ``q`` at (lambda, s): (the converged state, iterations, fresh tangents); raises
        :class:`_NoConvergence` (an iterate's tangent not positive definite among the reasons, unless
        ``indefinite``: then Newton steps on whatever tangent, an equilibrium past a critical point).

        The kept factor first (modified Newton: a flexure's strokes converge on the linear one in 2-4 iterations,
        no factorisation); once it contracts the error by less than SLOW^2 in an iteration, a fresh tangent at
        every iterate for the rest of the step (Newton, quadratic).  Where the kept factor's step made the error
        grow, the first of them takes its stress (and the rigid couplings their forces) from ``converged``, the last
        converged state, its geometry from the iterate: the step from a bent slender member moved its nodes along
        straight lines and stretched it, and that iterate's membrane stress - as large as the load's effect, and
        spurious - stiffened the consistent tangent so that the next correction did little (the elastica at
        PL^2/EI = 6 in 20 steps: 4-7 iterations a step with it, 4-5 with the converged stress; measured).  Every
        later tangent is the consistent one (the notch guider's strokes, whose error never grows, use only those:
        the converged stress cost them two tangents)."""
        refreshes, newton = 0, False
        ev = self.evaluate(q, lam, s)
        energy = None  # |dq . R| of the last iteration: Newton's error measure, quadratic in the error
        for iteration in range(1, MAX_ITERATIONS + 1):
            if newton and not self.fresh:
                refreshes += self._refresh_at(ev, indefinite)
            dq = -self.factor.solve(ev.R)
            e = abs(float(dq @ ev.R))
            if not newton and energy is not None and e > SLOW**2 * energy:
                newton = True  # the kept factor contracts too slowly: Newton from here
                # the kept factor's step made the error grow: a stretched iterate, whose stress is not to be trusted
                refreshes += self._refresh_at(ev, indefinite, converged if e > energy else None)
                dq = -self.factor.solve(ev.R)
                e = abs(float(dq @ ev.R))
            new = self._search(ev, dq, indefinite or bool(self.negative))
            if new is None:  # not a descent direction with the kept factor
                if self.fresh:
                    raise _NoConvergence("the tangent gives no descent direction")
                newton = True
                continue
            ev, energy, self.fresh = new, e, False
            small_force = np.linalg.norm(ev.R) <= TOLERANCE * max(ev.scale, 1e-300)
            small_step = np.linalg.norm(dq) <= TOLERANCE * max(np.linalg.norm(ev.q), 1e-300)
            if small_force or (small_step and np.linalg.norm(ev.R) <= 1e3 * TOLERANCE * ev.scale):
                return ev, iteration, refreshes
        raise _NoConvergence(f"{MAX_ITERATIONS} iterations")

    def _refresh_at(self, ev, indefinite, stress=None) -> int:
        try:
            self.refresh(ev, indefinite, stress)
        except Unstable:
            raise _NoConvergence("an iterate's tangent is not positive definite", indefinite=True) from None
        return 1

    def _search(self, ev: Evaluation, dq, indefinite: bool) -> Evaluation | None:
        """The full Newton step (halved only where it leaves the finite numbers); None where dq is no descent
        direction of the energy with a positive definite factor.  No energy line search: a slender member's
        first Newton step stretches it (the energy along dq rises three orders of magnitude) and the next
        three converge; a search cut the elastica's steps to eta ~ 0.1 and 20 iterations (measured), where
        full steps take 5-7.  A step that does not converge is cut back instead."""
        if not float(dq @ ev.R) < 0 and not indefinite:
            return None
        eta = 1.0
        for _ in range(8):
            trial = self.evaluate(ev.q + eta * dq, ev.load_factor, ev.stroke)
            if np.all(np.isfinite(trial.R)):
                return trial
            eta *= 0.5
        return None

    # -- stability ---------------------------------------------------------------------------------------
    def buckling_mode(self, drive_u: np.ndarray) -> tuple[float, np.ndarray] | None:
        """The smallest positive linear buckling factor along a driver whose linear response is ``drive_u`` and
        its mode (full DOFs), or None where there is none."""
        A, K = self._stress_operator(drive_u)
        if A is None:
            return None
        try:
            theta, vectors = spla.eigsh(A, k=1, M=K.matrix_operator(), Minv=K.operator(), which="LA", tol=1e-6,
                                        maxiter=max(300, A.shape[0] // 10))
        except (spla.ArpackNoConvergence, spla.ArpackError):
            return None
        if not theta[0] > 1e-12:
            return None
        return float(1 / theta[0]), self.T @ vectors[:, 0]

    def _stress_operator(self, drive_u):
        """-T^T K_sigma(drive_u) T and the linear factor (None where the driver stresses nothing)."""
        Ks = self.kernel.stress_stiffness(drive_u[: self.nd].reshape(-1, 3))
        Ks = sp.csr_matrix((Ks.data, Ks.indices, np.concatenate([Ks.indptr, np.full(self.n_full - self.nd,
                            Ks.indptr[-1])])), shape=(self.n_full, self.n_full))
        A = -(self.Tt @ Ks @ self.T)
        if A.shape[0] < 4 or abs(A).max() == 0:
            return None, None
        return A, self.problem.factor

    def buckling_factors(self, drive_u: np.ndarray) -> tuple[float | None, float | None]:
        """Linear buckling estimate along a driver whose linear response is ``drive_u`` (full DOFs): the
        smallest positive and negative mu with K + mu K_sigma(drive_u) singular (None where none is found)."""
        A, K = self._stress_operator(drive_u)
        if A is None:
            return None, None
        n = A.shape[0]
        try:
            # tol 1e-3: the factors to ~1e-6 here (the notch guider: 1e-4 took 13 s, 1e-3 8.5 s; 1e-2 was 0.4 % off)
            theta = spla.eigsh(A, k=2, M=K.matrix_operator(), Minv=K.operator(), which="BE", tol=1e-3,
                               return_eigenvectors=False, maxiter=max(300, n // 10))
        except (spla.ArpackNoConvergence, spla.ArpackError):
            return None, None
        up = [1 / t for t in theta if t > 1e-12]
        down = [1 / t for t in theta if t < -1e-12]
        return (min(up) if up else None), (max(down) if down else None)


class _NoConvergence(Exception):
    def __init__(self, message: str, indefinite: bool = False):
        super().__init__(message)
        self.indefinite = indefinite  # an iterate met a tangent that is not positive definite


def _positive_definite(factor) -> bool:
    """SuperLU has no inertia: the eigenvalue nearest zero must be positive (shift-invert with the factor)."""
    try:
        nearest = spla.eigsh(factor.matrix_operator(), k=1, sigma=0.0, OPinv=factor.operator(), which="LM",
                             return_eigenvectors=False, tol=1e-6)
    except (spla.ArpackNoConvergence, spla.ArpackError):
        return True
    return bool(nearest[0] > 0)


def rest(model: NonlinearModel) -> Step:
    """The unloaded state."""
    n = model.T.shape[1]
    return Step(0.0, 0.0, np.zeros(n), np.zeros(model.n_full), np.zeros(model.n_full), 0, 0)


def follow(model: NonlinearModel, targets: list[tuple[float, float]], start: Step | None = None,
           limits: dict | None = None, progress=None) -> Path:
    """Converge at each (lambda, s) of ``targets`` in turn from ``start`` (or the unloaded state), cutting a
    failed increment back; ``limits``: {"lambda": mu, "stroke": mu} linear buckling estimates, near which every
    converged state's tangent is checked (a critical point is claimed only between two converged states)."""
    t0 = time.perf_counter()
    path = Path()
    previous = start or rest(model)
    for lam_target, s_target in targets:
        lam0, s0 = previous.load_factor, previous.stroke
        fraction, done, cuts, indefinite = 1.0, 0.0, 0, False
        while done < 1.0 - 1e-12:
            f = min(1.0, done + fraction)
            lam, s = lam0 + f * (lam_target - lam0), s0 + f * (s_target - s0)
            model.restore(previous)
            try:
                ev, iterations, refreshes = model.converge(model.predict(previous, lam, s), lam, s, indefinite,
                                                           previous)
            except _NoConvergence as exc:
                cuts += 1
                if cuts > CUTBACKS and exc.indefinite and not indefinite:
                    indefinite = True  # every cut step meets an indefinite iterate: seek the equilibrium beyond
                    continue
                if cuts > CUTBACKS:
                    return _stop(path, f"no convergence beyond load factor {_factor(previous, targets):.4g} "
                                       f"({exc}, after {CUTBACKS} cutbacks)", t0)
                fraction *= 0.5
                try:
                    model.refresh(model.evaluate(previous.q, previous.load_factor, previous.stroke), indefinite=True)
                except Unstable:
                    pass  # a singular tangent at the last state: the next attempt refreshes at its own iterates
                continue
            step = model.step(ev, iterations, refreshes, previous)
            limitation = _limitation(model, ev)
            if limitation:
                path.limitation = limitation
                return _stop(path, limitation["message"], t0)
            if (indefinite or _near_limit(limits, step)) and not model.stable(ev):
                return _critical(model, path, previous, step, targets, t0)
            previous, done, indefinite = step, f, False
        path.steps.append(previous)
        if progress:
            progress.advance(note=f"load factor {lam_target:.3g}, stroke {s_target:.3g}")
    path.seconds = time.perf_counter() - t0
    return path


def _stop(path: Path, message: str, t0) -> Path:
    path.converged, path.message, path.seconds = False, message, time.perf_counter() - t0
    return path


def _limitation(model: NonlinearModel, ev: Evaluation) -> dict | None:
    """The worst load the couplings carry only approximately at this state, where it is off by more than
    :data:`LIMITATION`."""
    found = model.couplings.limitations(ev.u, ev.rotations, model.external(ev.load_factor, ev.stroke))
    worst = max(found, key=lambda x: x[2], default=None)
    if worst is None or worst[2] <= LIMITATION:
        return None
    name, coupling, error, angle = worst
    if coupling == "rigid":
        why = ("its moment is conjugate to its rotation vector (CalculiX's convention), which has turned off the "
               f"moment's axis: at {angle:.4g} rad it is {error:.2%} off a dead moment")
    else:
        why = (f"its load is spread over its region as dead nodal forces, whose moment is {error:.2%} off at the "
               f"region's rotation of {angle:.4g} rad; carry it through coupling = \"rigid\"")
    return {"reference": name, "coupling": coupling, "relative_error": error, "rotation_rad": angle,
            "load_factor": ev.load_factor, "stroke": ev.stroke,
            "message": f"reference {name!r}: {why} (allowed {LIMITATION:.1%}); the path stops at load factor "
                       f"{ev.load_factor:.4g}, stroke {ev.stroke:.4g}"}


def _critical(model: NonlinearModel, path: Path, stable: Step, unstable: Step, targets, t0) -> Path:
    """A critical point between two converged states, the first with a positive definite tangent, the second
    not: bracketed by bisection (each midpoint converged, its tangent's inertia read) to :data:`REFINE` halvings."""
    negative = model.negative
    for _ in range(REFINE):
        lam = 0.5 * (stable.load_factor + unstable.load_factor)
        s = 0.5 * (stable.stroke + unstable.stroke)
        model.restore(stable)
        try:
            ev, iterations, refreshes = model.converge(stable.q, lam, s, indefinite=True, converged=stable)
        except _NoConvergence:
            break
        mid = model.step(ev, iterations, refreshes, stable)
        if model.stable(ev):
            stable = mid
        else:
            unstable, negative = mid, model.negative
    between = [_factor(stable, targets), _factor(unstable, targets)]
    path.buckling = {"between_load_factors": between, "load_factor": [stable.load_factor, unstable.load_factor],
                     "stroke": [stable.stroke, unstable.stroke], "negative_eigenvalues": negative}
    counted = f"{negative} negative eigenvalue(s)" if negative and negative > 0 else "a negative eigenvalue"
    return _stop(path, f"a buckling (or limit) point between load factors {between[0]:.4g} and {between[1]:.4g}: "
                       f"the tangent stiffness is positive definite at the converged state at {between[0]:.4g} and "
                       f"has {counted} at the converged state at {between[1]:.4g}", t0)


def _near_limit(limits, step: Step) -> bool:
    """Is this state past half a linear buckling estimate (where the tangent's inertia is worth a factorisation)?"""
    if not limits:
        return False
    for key, value in (("lambda", step.load_factor), ("stroke", step.stroke)):
        for mu in limits.get(key, ()):
            if mu is not None and abs(value) >= NEAR * abs(mu) and np.sign(value) == np.sign(mu):
                return True
    return False


def _factor(step: Step, targets) -> float:
    """The load factor a report names: lambda, or for a stroke path the stroke's fraction of its largest target."""
    span = max((abs(s) for _, s in targets), default=0.0)
    return step.stroke / span if span and step.stroke else step.load_factor
