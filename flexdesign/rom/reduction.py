"""Guyan and Craig-Bampton reduction of K u'' + M ... on a set of boundary (interface) DOFs.

Coordinates of the reduced model: the boundary DOFs (physical), then the fixed-interface modal
amplitudes.  ``u = T r`` with ``T = [[I, 0], [Psi, Phi]]`` (rows: boundary, interior):
``Psi = -K_ii^-1 K_ib`` (static constraint modes), ``Phi`` the lowest M_ii-normalised modes of the
interior with the boundary held.  Guyan keeps no modes.  K_r = T^T K T is exact in statics: its
boundary block is the Schur complement, the full model's condensed stiffness.

The textbook chain (K tridiagonal 2, -1, last diagonal 1; M = diag(2, 2, 2, 1); boundary DOF 4):

>>> import numpy as np
>>> K = np.diag([2., 2., 2., 1.]) - np.diag([1., 1., 1.], 1) - np.diag([1., 1., 1.], -1)
>>> M = np.diag([2., 2., 2., 1.])
>>> r = craig_bampton(K, M, [3], n_modes=3)
>>> np.round(np.diag(r.K), 6).tolist()
[0.25, 0.292893, 1.0, 1.707107]
>>> np.round(np.abs(r.M[0]), 6).tolist()  # a mode's sign is a convention: its largest entry positive
[2.75, 1.207107, 0.5, 0.207107]
>>> [round(float(sla.eigh(red.K, red.M, eigvals_only=True)[0]), 6)
...  for red in (craig_bampton(K, M, [3], n_modes=k) for k in range(4))]
[0.090909, 0.076555, 0.076159, 0.07612]
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp

from ..errors import InputError


@dataclass
class Reduction:
    K: np.ndarray  # (n_b + n_m) square
    M: np.ndarray
    T: object  # (n, n_b + n_m): full DOFs from reduced coordinates (dense or sparse)
    boundary: np.ndarray  # indices of the boundary DOFs in the full system
    mode_omega2: np.ndarray  # fixed-interface eigenvalues (rad/s)^2 of the kept modes

    @property
    def n_boundary(self) -> int:
        return len(self.boundary)


def craig_bampton(K, M, boundary, n_modes: int = 0, cutoff_omega2: float | None = None, solver=None,
                  boundary_compliance: np.ndarray | None = None) -> Reduction:
    """Reduce on ``boundary`` keeping ``n_modes`` fixed-interface modes (or all below ``cutoff_omega2``).

    ``K``, ``M``: dense arrays or sparse matrices (symmetric).  ``solver(A) -> object with .solve(B)``
    factorises the interior stiffness (default: dense LU / SuperLU).  ``boundary_compliance``: the
    full model's compliance at the boundary, (K^-1)_bb, if known accurately; its inverse is then the
    condensed stiffness.  (K_bb + K_bi Psi cancels ~(h / L)^3 of its digits in a thin part: 1e-8
    relative error in the static gain of a 200 x 2 mm strip, 1e-11 through the compliance.)
    """
    boundary = np.asarray(boundary, dtype=np.int64)
    n = K.shape[0]
    if len(np.unique(boundary)) != len(boundary) or boundary.min() < 0 or boundary.max() >= n:
        raise InputError("rom: interface DOFs must be distinct DOFs of the model")
    interior = np.setdiff1d(np.arange(n), boundary)
    dense = not sp.issparse(K)
    Kc = K if dense else K.tocsr()
    Mc = M if dense else M.tocsr()

    def block(A, rows, cols):
        return A[np.ix_(rows, cols)] if dense else A[rows][:, cols]

    K_ii, K_ib = block(Kc, interior, interior), block(Kc, interior, boundary)
    M_ii = block(Mc, interior, interior)
    if dense:
        lu = sla.lu_factor(K_ii)
        solve = lambda B: sla.lu_solve(lu, B)  # noqa: E731
    else:
        if solver is None:
            from ..fe.solvers import Factorization
            solver = Factorization
        factor = solver(K_ii.tocsr())
        solve = lambda B: factor.solve(B, refine=2)  # noqa: E731
    K_ib_dense = K_ib if dense else K_ib.toarray()
    Psi = -np.asarray(solve(K_ib_dense)).reshape(len(interior), len(boundary))

    # fixed-interface modes
    omega2 = np.zeros(0)
    Phi = np.zeros((len(interior), 0))
    wanted = n_modes
    if cutoff_omega2 is not None or n_modes > 0:
        if dense:
            w, v = sla.eigh(K_ii, M_ii)
        else:
            from ..fe.solvers import modes as eig_modes
            count = max(n_modes, 6)
            while True:
                if count >= len(interior) - 1:
                    raise InputError(f"--modes: the interior has only {len(interior)} DOFs; ask for fewer modes")
                w, v = eig_modes(K_ii, M_ii, count, factor)
                if cutoff_omega2 is None or w[-1] > cutoff_omega2:
                    break
                count *= 2
        if cutoff_omega2 is not None:
            wanted = int(np.count_nonzero(w <= cutoff_omega2))
        if wanted > len(w):
            raise InputError(f"--modes: the interior has only {len(w)} modes; asked for {wanted}")
        omega2, Phi = w[:wanted], v[:, :wanted]
        # sign convention: each mode's largest entry positive (a reproducible export)
        k = np.argmax(np.abs(Phi), axis=0)
        Phi = Phi * np.sign(Phi[k, np.arange(Phi.shape[1])])
        Phi = Phi / np.sqrt(np.einsum("ij,ij->j", Phi, M_ii @ Phi))

    nb, nm = len(boundary), Phi.shape[1]
    T = np.zeros((n, nb + nm))
    T[boundary, np.arange(nb)] = 1.0
    T[np.ix_(interior, np.arange(nb))] = Psi
    T[np.ix_(interior, nb + np.arange(nm))] = Phi
    # K_r is block diagonal in exact arithmetic: the Schur complement K_bb + K_bi Psi (formed directly,
    # not as T^T K T, whose terms cancel: static exactness to ~1e-12 instead of ~1e-8) and the modes'
    # eigenvalues
    K_bb = block(Kc, boundary, boundary)
    K_bb = K_bb if dense else K_bb.toarray()
    K_r = np.zeros((nb + nm, nb + nm))
    if boundary_compliance is not None:
        C = 0.5 * (boundary_compliance + boundary_compliance.T)
        K_r[:nb, :nb] = np.linalg.inv(C)
    else:
        K_r[:nb, :nb] = K_bb + K_ib_dense.T @ Psi
    K_r[nb:, nb:] = np.diag(omega2)
    M_r = T.T @ (Mc @ T)
    K_r, M_r = 0.5 * (K_r + K_r.T), 0.5 * (M_r + M_r.T)
    return Reduction(K=np.asarray(K_r), M=np.asarray(M_r), T=T, boundary=boundary, mode_omega2=omega2)


def guyan(K, M, boundary, solver=None) -> Reduction:
    return craig_bampton(K, M, boundary, n_modes=0, solver=solver)
