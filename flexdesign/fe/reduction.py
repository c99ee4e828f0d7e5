"""Guyan and Craig-Bampton reduction on an interface given as linear constraints ``r = C u``.

The interface coordinates r are any linear functions of the DOFs: a DOF itself (a rigid reference
point's x: a row of the identity) or a weighted fit (an averaging, RBE3, reference point: a row of
its least-squares weights).  Reduced coordinates: r (physical), then fixed-interface modal
amplitudes; ``u = Psi r + Phi eta`` with

* ``Psi = K^-1 C^T S^-1``, ``S = C K^-1 C^T`` (the interface compliance): the static constraint
  modes, the least-energy deformation with C u = r; for C = identity rows this is the classical
  ``[I; -K_ii^-1 K_ib]``;
* ``Phi``: the lowest M-normalised modes with the interface held (C u = 0), found by shift-invert
  Lanczos with the constrained inverse ``(I - Psi C) K^-1`` - the full model's one factorisation
  serves both, no interior factorisation is needed.

K_r = diag(S^-1, omega^2) exactly (C Phi = 0 decouples them), so the static gain at the interface
is the full model's compliance S; Guyan keeps no modes.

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
import scipy.sparse.linalg as spla

from ..errors import InputError
from ..inputs.rom import MAX_MODES as MAX_CUTOFF_MODES  # a cutoff of 1e12 Hz would ask for every interior DOF


@dataclass
class Reduction:
    K: np.ndarray  # (n_b + n_m) square
    M: np.ndarray
    T: np.ndarray  # (n, n_b + n_m): DOFs from reduced coordinates
    n_boundary: int
    mode_omega2: np.ndarray  # fixed-interface eigenvalues (rad/s)^2 of the kept modes


def craig_bampton(K, M, boundary, n_modes: int = 0, cutoff_omega2: float | None = None, solve=None,
                  KinvCt=None) -> Reduction:
    """Reduce on the interface ``boundary``: DOF indices, or a dense (n_b, n) constraint matrix C.

    ``K``, ``M``: dense arrays or sparse matrices (symmetric; K positive definite: the model is
    supported).  ``solve(B) -> K^-1 B`` (default: a dense or sparse LU of K), for the Lanczos iterations
    and, unless the caller gives ``KinvCt`` (K^-1 C^T, which a reduced model's static gain needs exact
    to the last digits), for the constraint modes.
    """
    n = K.shape[0]
    if np.ndim(boundary) == 1:
        idx = np.asarray(boundary, dtype=np.int64)
        if len(np.unique(idx)) != len(idx) or (len(idx) and (idx.min() < 0 or idx.max() >= n)):
            raise InputError("rom: interface DOFs must be distinct DOFs of the model")
        C = np.zeros((len(idx), n))
        C[np.arange(len(idx)), idx] = 1.0
    else:
        C = np.asarray(boundary, dtype=float)
    nb = C.shape[0]
    if nb == 0:
        raise InputError("rom: the interface is empty")
    dense = not sp.issparse(K)
    if solve is None:
        if dense:
            lu = sla.lu_factor(K)
            solve = lambda B: sla.lu_solve(lu, B)  # noqa: E731
        else:
            lu = spla.splu(sp.csc_matrix(K))
            solve = lu.solve
    KinvCt = np.asarray(solve(C.T) if KinvCt is None else KinvCt).reshape(n, nb)
    S = C @ KinvCt
    S = 0.5 * (S + S.T)
    if np.linalg.cond(S) > 1e14:
        raise InputError("rom: the interface constraints are dependent (two interface points tie the same motion)")
    Psi = KinvCt @ np.linalg.inv(S)

    omega2, Phi = np.zeros(0), np.zeros((n, 0))
    if n_modes or cutoff_omega2 is not None:
        omega2, Phi = _fixed_interface_modes(K, M, C, Psi, solve, n_modes, cutoff_omega2, dense)
    T = np.hstack([Psi, Phi])
    K_r = np.zeros((nb + len(omega2),) * 2)
    K_r[:nb, :nb] = np.linalg.inv(S)
    K_r[nb:, nb:] = np.diag(omega2)
    M_r = T.T @ (M @ T)
    K_r, M_r = 0.5 * (K_r + K_r.T), 0.5 * (M_r + M_r.T)
    return Reduction(K=K_r, M=np.asarray(M_r), T=T, n_boundary=nb, mode_omega2=omega2)



def _fixed_interface_modes(K, M, C, Psi, solve, n_modes, cutoff_omega2, dense):
    n, nb = K.shape[0], C.shape[0]
    free = n - nb
    if dense:
        N = sla.null_space(C)
        w, v = sla.eigh(N.T @ K @ N, N.T @ M @ N)
        vecs = N @ v
    else:
        def op(x):
            y = np.asarray(solve(x)).ravel()
            return y - Psi @ (C @ y)  # the inverse of K on the constrained space C u = 0

        operator = spla.LinearOperator((n, n), matvec=op, dtype=float)
        count = max(n_modes, 6 if cutoff_omega2 is None else 12)  # a cutoff usually needs more than 6
        rng = np.random.default_rng(12345)
        while True:
            if count >= free - 1:
                raise InputError(f"rom.modes: the interior has only {free} DOFs; ask for fewer modes")
            v0 = rng.standard_normal(n)
            v0 -= Psi @ (C @ v0)
            w, vecs = spla.eigsh(K, k=count, M=M, sigma=0.0, which="LM", OPinv=operator, v0=v0, tol=1e-9,
                                 ncv=min(n, max(2 * count + 1, 24)))
            order = np.argsort(w)
            w, vecs = w[order], vecs[:, order]
            if cutoff_omega2 is None or w[-1] > cutoff_omega2:
                break
            # a cutoff far above the model's band would double on to every DOF.  Mode counts grow at least as
            # the square root of frequency (a beam's bending; plates grow as f, solids as f^1.5), so
            # count x (f_cutoff / f_last)^0.5 / 2 is a safe lower bound of the modes the cutoff needs.
            needed = count * (cutoff_omega2 / max(w[-1], 1e-30)) ** 0.25 / 2
            if count >= MAX_CUTOFF_MODES or needed > MAX_CUTOFF_MODES:
                top = float(np.sqrt(max(w[-1], 0.0)) / (2 * np.pi))
                raise InputError(f"rom.cutoff: the cutoff would keep more than the {MAX_CUTOFF_MODES} fixed-interface "
                                 f"modes a ROM may hold (mode {count} is at {top:.6g} Hz, far below it); allowed a "
                                 f"lower cutoff, or --modes N (N at most {MAX_CUTOFF_MODES})")
            count = min(2 * count, MAX_CUTOFF_MODES)
    wanted = n_modes if cutoff_omega2 is None else int(np.count_nonzero(w <= cutoff_omega2))
    if wanted > len(w):
        raise InputError(f"rom.modes: the interior has only {len(w)} modes; asked for {wanted}")
    Phi = vecs[:, :wanted]
    Phi = Phi - Psi @ (C @ Phi)  # exactly on the constrained space
    k = np.argmax(np.abs(Phi), axis=0)  # sign convention: each mode's largest entry positive
    Phi = Phi * np.sign(Phi[k, np.arange(Phi.shape[1])])
    Phi = Phi / np.sqrt(np.einsum("ij,ij->j", Phi, M @ Phi))
    return w[:wanted], Phi


def guyan(K, M, boundary, solve=None) -> Reduction:
    return craig_bampton(K, M, boundary, n_modes=0, solve=solve)
