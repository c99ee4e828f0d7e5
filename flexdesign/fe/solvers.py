"""Sparse direct factorisation (factorise once, solve many) and the shift-invert modal solve.

Backend: Intel MKL PARDISO through pypardiso for the symmetric positive-definite reduced stiffness
(``mtype = 2``, Cholesky on the upper triangle) — about 12x faster than SuperLU on a 100 k-DOF
quadratic-tet model on two cores.  Where pypardiso is not installed (it ships for x86-64 only) or
``FLEXDESIGN_SOLVER=superlu`` is set, scipy's SuperLU is used.  Which one ran is reported in
``results.json`` (``timing.solver``).
"""

from __future__ import annotations

import os
import time

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..errors import InputError
from ..memory import check_memory
from .symmetric import full_from_upper, symmetric_product, upper_triangle


def _locate_mkl():
    """Point pypardiso at MKL's runtime when it is beside this Python: without the path, pypardiso walks
    the whole of site-packages for it at every solver it makes (0.6 s each, measured)."""
    if "PYPARDISO_MKL_RT" not in os.environ:
        import glob
        import sys

        found = sorted(glob.glob(os.path.join(sys.prefix, "lib", "libmkl_rt.so*")), key=len)
        if found:
            os.environ["PYPARDISO_MKL_RT"] = found[0]


def available_backend() -> str:
    choice = os.environ.get("FLEXDESIGN_SOLVER", "").lower()
    if choice in ("superlu", "scipy"):
        return "superlu"
    try:
        _locate_mkl()
        import pypardiso  # noqa: F401
        return "pardiso"
    except Exception:  # ImportError, or MKL missing
        if choice == "pardiso":
            raise InputError("FLEXDESIGN_SOLVER=pardiso, but pypardiso/MKL cannot be loaded; unset it to use SuperLU")
        return "superlu"


# MKL PARDISO's iparm (0-based) for SPD matrices.  pypardiso leaves iparm[0] = 0, "all defaults", which
# also runs two steps of iterative refinement in every solve: set explicitly, each solve is one forward and
# one backward substitution (measured 0.047 s instead of 0.128 s at 100 k DOFs, same residual), and
# iparm[24] = 2 runs them on both cores (0.042 s; six right-hand sides 0.086 s instead of 0.375 s)
PARDISO_IPARM = np.zeros(64, dtype=np.int32)
PARDISO_IPARM[[0, 1, 9, 17, 20, 24, 34]] = [1,  # the values below, not the defaults
                                            3,  # nested dissection, METIS's parallel (OpenMP) one: the same factor,
                                            # its ordering in 2.6 s instead of 3.7 s at 254 k DOFs (2 cores)
                                            8,  # pivot perturbation 1e-8 (MKL's default for symmetric)
                                            -1,  # report the factor's non-zeros (iparm[17])
                                            1,  # Bunch-Kaufman pivoting (MKL's default; unused for SPD)
                                            2,  # parallel forward / backward substitution
                                            1]  # zero-based indices: scipy's own arrays, no copy per call


# for SPD matrices also: the two-level parallel factorisation (iparm[23] = 1) on PARDISO's variable-block (VBSR)
# copy of the matrix (iparm[36] = -90: rows whose patterns agree to 90 % are one block - a solid's three DOFs
# per node).  Measured on two cores: the Li lever (254 k DOFs) analysis + numeric factorisation 6.9 -> 5.5 s,
# its factor 1.98 -> 1.67 GB; the Li guider (524 k) 39.6 -> 32.4 s, 5.39 -> 4.69 GB, solves 20 % faster
SPD_IPARM = [1, -90]


def pardiso_factor_bytes(iparm) -> int:
    """Peak memory of PARDISO's factorisation and solve from its analysis phase (iparm 15-17, kB):
    max(symbolic peak, permanent + numerical)."""
    peak_symbolic, permanent, numerical = (int(iparm[i]) for i in (14, 15, 16))  # int32 in MKL: overflow in bytes
    return max(peak_symbolic, permanent + numerical) * 1024


def _call_pardiso(solver, upper: sp.csr_matrix, b: np.ndarray) -> np.ndarray:
    """One PARDISO phase on ``upper`` (pypardiso's own call copies both index arrays, one-based, at every
    call: at 100 k DOFs 24 MB and ~10 % of a solve; with iparm[34] = 1 MKL reads scipy's arrays as they are)."""
    import ctypes

    import pypardiso

    b = np.asfortranarray(b, dtype=float)
    x = np.zeros_like(b)
    error = ctypes.c_int32(0)
    i32, f64 = ctypes.POINTER(ctypes.c_int32), ctypes.POINTER(ctypes.c_double)
    solver._mkl_pardiso(solver.pt.ctypes.data_as(ctypes.POINTER(solver._pt_type[0])),
                        ctypes.byref(ctypes.c_int32(1)), ctypes.byref(ctypes.c_int32(1)),  # maxfct, mnum
                        ctypes.byref(ctypes.c_int32(solver.mtype)), ctypes.byref(ctypes.c_int32(solver.phase)),
                        ctypes.byref(ctypes.c_int32(upper.shape[0])), upper.data.ctypes.data_as(f64),
                        upper.indptr.ctypes.data_as(i32), upper.indices.ctypes.data_as(i32),
                        solver.perm.ctypes.data_as(i32), ctypes.byref(ctypes.c_int32(1 if b.ndim == 1 else b.shape[1])),
                        solver.iparm.ctypes.data_as(i32), ctypes.byref(ctypes.c_int32(solver.msglvl)),
                        b.ctypes.data_as(f64), x.ctypes.data_as(f64), ctypes.byref(error))
    if error.value != 0:
        raise pypardiso.pardiso_wrapper.PyPardisoError(error.value)
    return np.ascontiguousarray(x)


def _pardiso_analysis(upper: sp.csr_matrix, mtype: int = 2):
    """PARDISO's analysis phase (ordering, symbolic factorisation, no numerical work) on the upper
    triangle of an SPD (``mtype`` 2) or symmetric indefinite (-2) matrix: (solver, predicted factor memory in
    bytes)."""
    import pypardiso

    solver = pypardiso.PyPardisoSolver(mtype=mtype)
    solver.iparm[:] = PARDISO_IPARM
    if mtype == 2:
        solver.iparm[[23, 36]] = SPD_IPARM
    solver.set_phase(11)
    _call_pardiso(solver, upper, np.zeros((upper.shape[0], 1)))
    return solver, pardiso_factor_bytes(solver.iparm)


def predicted_factor_bytes(A: sp.spmatrix) -> int:
    """PARDISO's memory estimate for factorising ``A`` - how a benchmark sizes a model before building it."""
    solver, needed = _pardiso_analysis(upper_triangle(A))
    solver.free_memory(everything=True)
    return needed


class Factorization:
    """A factorised SPD matrix ``A``; :meth:`solve` takes one or many right-hand sides.

    Keeps A's upper triangle only (PARDISO's input, and the residuals of iterative refinement), so the
    caller can drop A itself: at 100 k DOFs that is 94 MB of a 1 GB job."""

    def __init__(self, A: sp.spmatrix, backend: str | None = None, upper: bool = False, progress=None,
                 indefinite: bool = False):
        """``upper``: ``A`` is already the upper triangle (:func:`upper_triangle`), so that the caller never
        holds the full matrix and the factor at once.  ``progress``: a callable given a line before the
        (long) numerical factorisation.  ``indefinite``: a symmetric matrix that need not be positive definite
        (a tangent stiffness past a buckling load): PARDISO's Bunch-Kaufman LDL^T, whose :attr:`inertia`
        (positive, negative eigenvalue counts) it reports; SuperLU's LU solves it and reports none."""
        self.backend = backend or available_backend()
        self.n = A.shape[0]
        if self.n == 0:
            raise InputError("model: every DOF is fixed; nothing to solve")
        self.predicted_bytes = None
        self.inertia = None  # (positive, negative) eigenvalues, where the factorisation tells
        self.seconds = {}  # PARDISO's phases: "analysis" (ordering, symbolic) and "numeric"
        diag = A.diagonal()
        if not indefinite and np.any(diag <= 0):
            i = int(np.argmax(diag <= 0))
            raise InputError(f"model: DOF {i} of the reduced system has no stiffness (a node that no element holds, "
                             "or a reference point with nothing attached)")
        self.upper = A if upper else upper_triangle(A)
        if self.backend == "pardiso":
            import pypardiso

            try:
                # analysis first: PARDISO's own prediction of the factor's memory, checked against what the
                # machine has free before the numerical factorisation
                t0 = time.perf_counter()
                self._mtype = -2 if indefinite else 2
                self._solver, self.predicted_bytes = _pardiso_analysis(self.upper, self._mtype)
                self.seconds["analysis"] = time.perf_counter() - t0
                check_memory(self.predicted_bytes, f"factorising {self.n} DOFs", "PARDISO's estimate")
                if progress:
                    progress(f"factorising {self.n} DOFs (PARDISO predicts {self.predicted_bytes / 1e9:.2f} GB)")
                t0 = time.perf_counter()
                self._solver.set_phase(22)
                _call_pardiso(self._solver, self.upper, np.zeros((self.n, 1)))
                self.seconds["numeric"] = time.perf_counter() - t0  # a reduction's floor (benchmarks/superelements.py)
                if indefinite:  # iparm(22), iparm(23): the numbers of positive and negative eigenvalues
                    self.inertia = (int(self._solver.iparm[21]), int(self._solver.iparm[22]))
            except pypardiso.pardiso_wrapper.PyPardisoError as exc:
                raise InputError(f"model: the stiffness matrix is not positive definite (PARDISO error {exc}); "
                                 "a mechanism or an unconstrained part is left") from None
        else:
            try:
                full = full_from_upper(self.upper) if upper else A
                self._lu = spla.splu(sp.csc_matrix(full), permc_spec="MMD_AT_PLUS_A")
            except RuntimeError as exc:
                raise InputError(f"model: the stiffness matrix is singular ({exc}); a mechanism or an "
                                 "unconstrained part is left") from None

    def matvec(self, x: np.ndarray) -> np.ndarray:
        """A @ x (from the upper triangle, its diagonal kept while the triangle is the same)."""
        if getattr(self, "_diagonal", (None, None))[0] is not self.upper:
            self._diagonal = (self.upper, self.upper.diagonal())
        return symmetric_product(self.upper, x, self._diagonal[1])

    def same_pattern(self, upper: sp.csr_matrix) -> bool:
        return (self.backend == "pardiso" and getattr(self, "_solver", None) is not None
                and upper.shape == self.upper.shape and upper.nnz == self.upper.nnz
                and np.array_equal(upper.indptr, self.upper.indptr) and np.array_equal(upper.indices, self.upper.indices))

    def refactor(self, upper: sp.csr_matrix):
        """Factorise new values on the same pattern (:meth:`same_pattern`), keeping the analysis phase's ordering
        and symbolic factorisation: a Newton tangent's numbers change, its pattern does not (the ordering was
        ~2/3 of each factorisation of the elastica's 12 k DOFs).  InputError where it is not positive definite
        (an SPD factor)."""
        import pypardiso

        self.upper = upper
        self._solver.set_phase(22)
        self._numbers_dropped = False
        try:
            _call_pardiso(self._solver, self.upper, np.zeros((self.n, 1)))
        except pypardiso.pardiso_wrapper.PyPardisoError as exc:
            raise InputError(f"model: the stiffness matrix is not positive definite (PARDISO error {exc})") from None
        if self._solver.mtype == -2:
            self.inertia = (int(self._solver.iparm[21]), int(self._solver.iparm[22]))

    def solve(self, b: np.ndarray, refine: int = 0) -> np.ndarray:
        """x = A^-1 b; ``refine`` steps of iterative refinement (x += A^-1 (b - A x)) for answers that
        must be exact to the last digits (a reduced model's static gain): a thin plate's K has a condition
        number near 1e9, so one direct solve keeps only ~8 digits."""
        x = self._solve(b)
        for _ in range(refine):
            x = x + self._solve(np.asarray(b, dtype=float) - self.matvec(x))
        return x

    def unload(self, rebuild=None):
        """Release the factor's memory but keep what makes it: the next solve factorises again.  The nonlinear
        statics unload the linear factor while a tangent's factor is in use, so that a job holds one factor at a
        time (the notch guider: 0.5 GB of its peak), and lose nothing if it is asked for.  ``rebuild``: a
        function that makes the upper triangle again (from the model's K): the triangle is dropped too (the
        notch guider's two unloaded factors: 0.18 GB) and remade on the next use."""
        if self.backend == "pardiso" and getattr(self, "_solver", None) is not None:
            self.free()
            self._unloaded = True
            if rebuild is not None:
                self._rebuild, self._upper, self._diagonal = rebuild, None, (None, None)

    def drop_numbers(self):
        """Free the factor's numbers (L and U) but keep its ordering and symbolic analysis: for a factor about to
        be refactorised (:meth:`refactor`), whose numbers the new matrix's assembly would otherwise sit beside
        (the notch guider's tangent: 0.1-0.2 GB of its peak).  Solving before the refactorisation is an error."""
        if self.backend == "pardiso" and getattr(self, "_solver", None) is not None:
            self._solver.free_memory(everything=False)
            self._numbers_dropped = True

    @property
    def upper(self) -> sp.csr_matrix:
        if self._upper is None:
            self._upper = self._rebuild()
        return self._upper

    @upper.setter
    def upper(self, value: sp.csr_matrix):
        self._upper = value

    def _reload(self):
        if getattr(self, "_unloaded", False):
            self._solver, self.predicted_bytes = _pardiso_analysis(self.upper, self._mtype)
            self._solver.set_phase(22)
            _call_pardiso(self._solver, self.upper, np.zeros((self.n, 1)))
            self._unloaded = False

    def _solve(self, b: np.ndarray) -> np.ndarray:
        b = np.asarray(b, dtype=float)
        if self.backend == "pardiso":
            self._reload()
            if getattr(self, "_numbers_dropped", False):
                raise RuntimeError("a factor whose numbers were dropped was solved with before its refactorisation")
            self._solver.set_phase(33)  # solve with the stored factor, no re-factorisation check
            x = _call_pardiso(self._solver, self.upper, b)
        else:
            x = self._lu.solve(b)
        if not np.all(np.isfinite(x)):
            raise InputError("model: the solve produced non-finite values; the model is singular (a mechanism?)")
        return x

    def free(self):
        """Release the factor now.  pypardiso keeps MKL's memory until told (it has no finaliser):
        without this every factorised model stays resident - 15 GB after the test suite's models."""
        solver = getattr(self, "_solver", None)
        if solver is not None:
            try:
                solver.free_memory(everything=True)
            except Exception:  # interpreter shutdown: MKL may already be gone
                pass
            self._solver = None

    def __del__(self):
        self.free()

    def operator(self) -> spla.LinearOperator:
        """A^-1 as an operator (shift-invert's OPinv)."""
        return spla.LinearOperator((self.n, self.n), matvec=self.solve, matmat=self.solve, dtype=float)

    def matrix_operator(self) -> spla.LinearOperator:
        """A itself as an operator, from the upper triangle."""
        return spla.LinearOperator((self.n, self.n), matvec=self.matvec, matmat=self.matvec, dtype=float)


class NearbyFactorization:
    """A matrix A' near an already factorised A (a design perturbation of the same mesh): A'^-1 b by conjugate
    gradients preconditioned with A's factor, to ``tol`` of the answer's energy.  Each step gains at least the
    digits of 1 / |A^-1 (A' - A)|: ~4 for a 1e-4 design step, so three or four back-substitutions replace a
    factorisation.  It answers what :class:`Factorization` does (``solve``, ``matvec``, operators);
    ``free`` leaves the nominal factor to its owner."""

    def __init__(self, upper: sp.spmatrix, nominal: Factorization, tol: float = 1e-12, max_steps: int = 40):
        if upper.shape != (nominal.n, nominal.n):
            raise InputError(f"sensitivity: the perturbed model has {upper.shape[0]} DOFs, the nominal {nominal.n}")
        self.upper, self.nominal, self.tol, self.max_steps = upper, nominal, tol, max_steps
        self.n, self.backend, self.predicted_bytes = nominal.n, nominal.backend + " (nominal factor, refined)", None
        self.steps = 0  # refinement steps taken, all solves

    matvec = Factorization.matvec  # A' @ x from its upper triangle, the diagonal kept

    def solve(self, b: np.ndarray, refine: int = 0) -> np.ndarray:
        """Conjugate gradients on A' preconditioned by A's factor, every column at once: where refinement
        alone would crawl (a limb angle moves a hinge's nodes by a few % of its elements), CG on the nearby
        matrix still converges in a handful of steps; stopped at ``tol`` of the preconditioned residual, or
        where it stops falling (the digits the conditioning allows)."""
        b = np.asarray(b, dtype=float)
        vector = b.ndim == 1
        B = b.reshape(len(b), -1)
        X = self.nominal._solve(B).reshape(B.shape)
        R = B - self.matvec(X).reshape(B.shape)
        Z = self.nominal._solve(R).reshape(B.shape)
        P = Z.copy()
        rz = np.einsum("ij,ij->j", R, Z)
        size = np.maximum(np.einsum("ij,ij->j", B, X), 1e-300)  # b^T A^-1 b: the energy of the answer
        best = np.sqrt(np.abs(rz) / size)
        for _ in range(self.max_steps):
            if np.all(np.sqrt(np.abs(rz) / size) <= self.tol):
                break
            AP = self.matvec(P).reshape(B.shape)
            alpha = rz / np.where(np.einsum("ij,ij->j", P, AP) != 0, np.einsum("ij,ij->j", P, AP), 1.0)
            X += P * alpha
            R -= AP * alpha
            Z = self.nominal._solve(R).reshape(B.shape)
            rz_new = np.einsum("ij,ij->j", R, Z)
            P = Z + P * (rz_new / np.where(rz != 0, rz, 1.0))
            rz = rz_new
            self.steps += 1
            now = np.sqrt(np.abs(rz) / size)
            if np.all(now <= self.tol) or np.all(now > 0.9 * best):  # converged, or at the conditioning's floor
                break
            best = np.minimum(best, now)
        reached = float(np.sqrt(np.abs(rz) / size).max())
        if reached > 1e-7:
            raise InputError(f"sensitivity: conjugate gradients on the nominal factor reached only {reached:.2g} "
                             "(the perturbed model is not near the nominal one: a smaller step)")
        return X[:, 0] if vector else X.reshape(b.shape)

    def free(self):
        pass

    def operator(self) -> spla.LinearOperator:
        return spla.LinearOperator((self.n, self.n), matvec=self.solve, matmat=self.solve, dtype=float)

    def matrix_operator(self) -> spla.LinearOperator:
        return spla.LinearOperator((self.n, self.n), matvec=self.matvec, matmat=self.matvec, dtype=float)


def ritz(K, M, basis: np.ndarray):
    """Rayleigh-Ritz on ``basis`` (n x m): (omega^2 ascending, M-normalised vectors in its span).  With the
    nominal modes as the basis, a perturbed model's eigenvalues are exact to second order in the step (the
    Rayleigh quotient is stationary at an eigenvector): a central difference of them is the eigenvalue
    derivative phi^T (K' - omega^2 M') phi, to second order."""
    import scipy.linalg as sla

    KV, MV = np.asarray(K @ basis), np.asarray(M @ basis)
    Kb, Mb = basis.T @ KV, basis.T @ MV
    w2, Y = sla.eigh(0.5 * (Kb + Kb.T), 0.5 * (Mb + Mb.T))
    V = basis @ Y
    k = np.argmax(np.abs(V), axis=0)  # sign convention: each vector's largest entry positive
    return w2, V * np.sign(V[k, np.arange(V.shape[1])])


def modes(K, M, n_modes: int, factor, massive: int | None = None):
    """The ``n_modes`` lowest eigenpairs of K phi = w^2 M phi by shift-invert Lanczos (ARPACK).

    ``factor``: the factorisation of K (shift 0), reused, or any operator applying K^-1; K and M may be
    operators (shift-invert applies only K^-1 and M), then ``massive``, the number of DOFs with mass, is given.
    Returns (omega^2 ascending, M-normalised vectors).
    """
    n = K.shape[0]
    massive = np.count_nonzero(M.diagonal() > 0) if massive is None else massive
    if n_modes >= massive:
        raise InputError(f"analysis.modes: the model has {massive} DOFs with mass; ask for fewer than {massive} modes")
    ncv = min(n, max(2 * n_modes + 1, 24))
    # a fixed start vector: ARPACK's default is random, which changes the last digits from run to run
    # (a study must give the same numbers bit for bit in any process)
    v0 = np.random.default_rng(12345).standard_normal(n)
    inverse = factor.operator() if isinstance(factor, Factorization) else factor
    vals, vecs = spla.eigsh(K, k=n_modes, M=M, sigma=0.0, which="LM", OPinv=inverse, ncv=ncv, tol=1e-9, v0=v0)
    order = np.argsort(vals)
    vals, vecs = vals[order], vecs[:, order]
    norms = np.sqrt(np.einsum("ij,ij->j", vecs, M @ vecs))
    vecs = vecs / norms
    return vals, vecs


def _grown(X: np.ndarray, m: int, capacity: int) -> np.ndarray:
    """X's first m columns in a column-major array of ``capacity`` columns."""
    out = np.empty((X.shape[0], capacity), order="F")
    out[:, :m] = X[:, :m]
    return out


def block_lanczos(apply_inverse, M, n: int, n_modes: int, block: int = 8, tol: float = 1e-9, seed: int = 12345,
                  project=None):
    """The ``n_modes`` lowest eigenpairs of K phi = w^2 M phi by shift-invert block Lanczos: blocks of
    ``block`` vectors through ``apply_inverse`` (K^-1 on an (n, block) array: one PARDISO call per block
    reads the factor once for all of them: at 550 k DOFs eight right-hand sides cost 0.15 s each against
    0.35 s alone), fully re-orthogonalised in the M inner product (no spurious copies), Ritz pairs checked
    after every block by the Lanczos residual ||B_j s_last||.  ``project`` (x -> x on a constrained
    subspace, e.g. a held interface) follows every solve.  Returns (omega^2 ascending, M-normalised
    vectors), as :func:`modes` does.
    """
    # long: one recurrence - its preallocated basis, re-orthogonalisation and Ritz checks share the arrays
    rng = np.random.default_rng(seed)
    proj = (lambda x: x) if project is None else project
    max_basis = n - 1 - block  # converged blocks stop it long before (about 3 n_modes vectors)

    def orthonormal(W, V, MV):
        """W, already once against V (the recurrence's own projection), against V again (classical Gram-Schmidt
        twice is enough), then an M-orthonormal basis of what is left (Cholesky QR by eigendecomposition:
        columns it cannot extend are dropped); returns (Q, M Q, coefficients C with W - V (V^T M W) = Q C)."""
        if V.shape[1]:
            W = W - V @ (MV.T @ W)
        MW = np.asarray(M @ W)
        G = W.T @ MW
        w, Z = np.linalg.eigh(0.5 * (G + G.T))
        keep = w > 1e-12 * max(w.max(), 1e-300)
        scale = Z[:, keep] / np.sqrt(w[keep])
        return W @ scale, MW @ scale, (Z[:, keep] * np.sqrt(w[keep])).T

    V, MV, _ = orthonormal(proj(rng.standard_normal((n, block))), np.zeros((n, 0)), np.zeros((n, 0)))
    # the basis and M times it (keeping M V saves a product with M per pass: 7 s of a 550 k-DOF part's modes,
    # for 0.7 GB), in arrays grown by doubling when full (stacking them anew each block copied the whole
    # basis every time: 14 s of that part's 46 s)
    # column-major: a column is contiguous, so only the columns written are ever touched (row-major, the first
    # block touched every page of both: 1.1 GB at once on the Li stage's 524 k-DOF guider, which used 80 of 136)
    capacity = 6 * n_modes + 4 * block
    basis, Mbasis = np.empty((n, capacity), order="F"), np.empty((n, capacity), order="F")
    m = V.shape[1]
    basis[:, :m], Mbasis[:, :m] = V, MV
    H = np.zeros((0, 0))
    while True:
        W = proj(np.asarray(apply_inverse(MV)).reshape(n, -1))  # K^-1 M of the newest block
        m_old, k = H.shape[0], W.shape[1]
        column = Mbasis[:, :m].T @ W  # V^T M K^-1 M V_new: the projection's new columns (rows by symmetry)
        H = np.block([[H, column[:m_old]], [column[:m_old].T, 0.5 * (column[m_old:] + column[m_old:].T)]]) \
            if m_old else 0.5 * (column + column.T)
        theta, S = np.linalg.eigh(H)
        order = np.argsort(theta)[::-1]  # largest theta = lowest omega^2
        theta, S = theta[order], S[:, order]
        V, MV, B = orthonormal(W - basis[:, :m] @ column, basis[:, :m], Mbasis[:, :m])
        if len(theta) >= n_modes:
            residual = np.linalg.norm(B @ S[m_old:m_old + k, :n_modes], axis=0) if V.shape[1] else np.zeros(n_modes)
            if np.all(residual <= tol * np.abs(theta[:n_modes])) or m > max_basis:
                break
        if V.shape[1] == 0:
            break
        if m + V.shape[1] > capacity:
            capacity = 2 * capacity + V.shape[1]
            basis, Mbasis = (_grown(X, m, capacity) for X in (basis, Mbasis))
        basis[:, m:m + V.shape[1]], Mbasis[:, m:m + V.shape[1]] = V, MV
        m += V.shape[1]
    basis = basis[:, :m]
    if len(theta) < n_modes or np.any(theta[:n_modes] <= 0):
        raise InputError(f"analysis.modes: the model has too few independent DOFs with mass for {n_modes} modes")
    vecs = basis @ S[:, :n_modes]
    vecs = vecs / np.sqrt(np.einsum("ij,ij->j", vecs, np.asarray(M @ vecs)))
    return 1.0 / theta[:n_modes], vecs
