"""Symmetric sparse matrices kept as their upper triangle, as FE codes store stiffness and mass.

scipy has no symmetric storage: a CSR matrix holds both triangles.  K and M of a model are kept
once (:class:`SymmetricMatrix`: half the memory, products as ``U x + U^T x - diag(U) x``), and a
direct solver reads the same upper triangle (:func:`upper_triangle`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp


def upper_triangle(A: sp.spmatrix) -> sp.csr_matrix:
    """The upper triangle of a symmetric ``A`` (CSR, sorted, int32 indices): all a symmetric solver keeps.

    Masked straight out of A's CSR arrays (scipy's ``triu`` goes through COO and sorts again: 2 s of a
    550 k-DOF model's 20 s of assembly)."""
    A = sp.csr_matrix(A)
    A.sum_duplicates()  # canonical: sorted, no repeats
    n = A.shape[0]
    rows = np.repeat(np.arange(n, dtype=np.int64), np.diff(A.indptr))
    keep = A.indices >= rows
    indptr = np.zeros(n + 1, np.int64)
    np.cumsum(np.bincount(rows[keep], minlength=n), out=indptr[1:])
    index_type = np.int32 if indptr[-1] < 2**31 else np.int64  # MKL's 32-bit interface where it fits
    return sp.csr_matrix((A.data[keep], A.indices[keep].astype(index_type), indptr.astype(index_type)), shape=A.shape)


def full_from_upper(upper: sp.spmatrix) -> sp.csr_matrix:
    """The whole symmetric matrix from its upper triangle."""
    return (upper + sp.triu(upper, k=1).T).tocsr()


def symmetric_product(upper: sp.csr_matrix, x):
    """A @ x from A's upper triangle alone (x dense, one or many columns)."""
    x = np.asarray(x)
    return upper @ x + upper.T @ x - upper.diagonal().reshape((-1,) + (1,) * (x.ndim - 1)) * x


@dataclass
class SymmetricMatrix:
    """A symmetric sparse matrix as its upper triangle; ``A @ x`` for dense x, ``tocsr()`` for the full one.

    >>> A = SymmetricMatrix.from_full(sp.csr_matrix([[2.0, 1.0], [1.0, 3.0]]))
    >>> A @ np.array([1.0, 1.0])
    array([3., 4.])
    """

    upper: sp.csr_matrix

    @classmethod
    def from_full(cls, A: sp.spmatrix) -> "SymmetricMatrix":
        return cls(upper_triangle(A))

    @property
    def shape(self) -> tuple[int, int]:
        return self.upper.shape

    def __matmul__(self, x):
        return symmetric_product(self.upper, x)

    def diagonal(self) -> np.ndarray:
        return self.upper.diagonal()

    def tocsr(self) -> sp.csr_matrix:
        return full_from_upper(self.upper)
