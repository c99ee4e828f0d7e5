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
    from .kernels import upper_entries

    A = sp.csr_matrix(A)
    A.sum_duplicates()  # canonical: sorted, no repeats
    n = A.shape[0]
    indptr = np.zeros(n + 1, np.int64)
    keep = upper_entries(A.indptr, A.indices, indptr)
    return _solver_csr(A.data[keep], A.indices[keep], indptr, A.shape)


def _solver_csr(data, indices, indptr, shape) -> sp.csr_matrix:
    """A CSR matrix of arrays already sorted and upper, with int32 indices where they fit (MKL's 32-bit
    interface)."""
    index_type = np.int32 if indptr[-1] < 2**31 else np.int64
    return sp.csr_matrix((data, indices.astype(index_type), indptr.astype(index_type)), shape=shape)


def congruence_upper(A: sp.spmatrix, T: sp.csr_matrix) -> sp.csr_matrix:
    """:func:`upper_triangle` of T^T A T for a symmetric ``A`` and a DOF map ``T`` whose rows are mostly unit rows
    (a free DOF is one coordinate), the few others (nodes tied to a reference) general.

    Two sparse products over the whole matrix and a sort of their unsorted result cost 3.2 s at 254 k DOFs; here
    the unit rows' block is A's upper triangle sliced and renamed (0.2 s), and only the tied rows go through
    products: T^T A T = Tp^T A Tp + Td^T A T + (Td^T A Tp)^T, T = Tp + Td split by rows.

    >>> A = sp.csr_matrix([[4.0, 1, 0], [1, 3, 1], [0, 1, 2]])
    >>> T = sp.csr_matrix([[1.0, 0], [0, 1], [0, 2]])  # DOF 2 follows coordinate 1, twice
    >>> bool(np.allclose(congruence_upper(A, T).toarray(), np.triu((T.T @ A @ T).toarray())))
    True
    """
    A, T = sp.csr_matrix(A), sp.csr_matrix(T)
    T.sum_duplicates()
    n_rows = np.diff(T.indptr)
    unit = n_rows == 1
    unit[unit] = T.data[T.indptr[:-1][unit]] == 1.0
    for _ in range(3):  # a unit row out of q's order (a reference's own node numbered late) goes with the tied ones
        rows = np.flatnonzero(unit)
        column = T.indices[T.indptr[rows]]
        step = np.diff(column) > 0
        in_order = np.concatenate([[True], step]) & np.concatenate([step, [True]])
        if in_order.all():
            break
        unit[rows[~in_order]] = False
    else:
        return upper_triangle(T.T @ A @ T)  # far from q's order: the general way
    n = T.shape[1]
    block = upper_triangle(A)[rows][:, rows]  # unit rows only, upper triangle, sorted
    lengths = np.zeros(n, np.int64)
    lengths[column] = np.diff(block.indptr)
    indptr = np.zeros(n + 1, np.int64)
    np.cumsum(lengths, out=indptr[1:])
    # renaming by the increasing ``column`` keeps the block sorted and upper: no second pass over it
    result = _solver_csr(block.data, column[block.indices], indptr, (n, n))
    tied = np.flatnonzero(~unit & (n_rows > 0))
    if not len(tied):
        return result
    Td = T[tied]  # (tied, n): their rows of T
    Tp = sp.csr_matrix((np.ones(len(rows)), (rows, column)), shape=T.shape)
    AT = A[tied] @ T  # rows of A T at the tied DOFs (A symmetric: A[:, tied]^T)
    ATp = A[tied] @ Tp
    total = result + upper_triangle(Td.T @ AT + (Td.T @ ATp).T)  # a sum of canonical upper matrices: canonical
    return _solver_csr(total.data, total.indices, total.indptr, (n, n))


def on_pattern(pattern: sp.csr_matrix, A: sp.csr_matrix, reuse: bool = False) -> sp.csr_matrix:
    """``A`` (sorted CSR) stored on ``pattern``'s sparsity, a superset of A's made the union of both where it is
    not one: scipy's sums and products drop exact zeros, so a Newton tangent's pattern changes from state to state
    (symmetry zeros, a correction that is zero at rest) and a direct solver would order it anew each time; on
    the kept pattern it refactorises.  ``reuse``: ``pattern``'s own data array receives the values (a factor's
    previous matrix, about to be refactorised with the result: one copy of the tangent fewer at the job's peak).

    >>> P = sp.csr_matrix(np.array([[1.0, 1], [0, 1]]))
    >>> on_pattern(P, sp.csr_matrix(np.array([[2.0, 0], [0, 3]]))).nnz
    3
    >>> on_pattern(P, sp.csr_matrix(np.array([[0.0, 0], [4, 0]]))).toarray().tolist()
    [[0.0, 0.0], [4.0, 0.0]]
    """
    from .kernels import scatter_onto

    A = sp.csr_matrix(A)
    A.sum_duplicates()
    data = pattern.data if reuse else np.empty(pattern.nnz)
    if not scatter_onto(pattern.indptr, pattern.indices, A.indptr, A.indices, A.data, data):
        ones = sp.csr_matrix((np.ones(pattern.nnz), pattern.indices, pattern.indptr), shape=pattern.shape)
        union = ones + sp.csr_matrix((np.ones(A.nnz), A.indices, A.indptr), shape=A.shape)  # >= 1 everywhere
        pattern = _solver_csr(union.data, union.indices, union.indptr, A.shape)
        data = np.empty(pattern.nnz)
        scatter_onto(pattern.indptr, pattern.indices, A.indptr, A.indices, A.data, data)
    return _solver_csr(data, pattern.indices, pattern.indptr, A.shape)


class Congruence:
    """:func:`upper_triangle` of T^T A T for many matrices A on one sparsity (a Newton tangent's, whose node
    pattern never changes) and a fixed T: every entry of the result is a fixed weighted sum of A's entries, found
    once as a sparse gather matrix, so each A costs one sparse product with its data (two sparse products, their
    sort and the triangle's mask were 30 ms of a 12 k-DOF tangent's 100).  For one matrix
    :func:`congruence_upper` is cheaper: the gather's build sorts every contribution.

    >>> A = sp.csr_matrix([[4.0, 1, 0], [1, 3, 1], [0, 1, 2]])
    >>> T = sp.csr_matrix([[1.0, 0], [0, 1], [0, 2]])
    >>> bool(np.allclose(Congruence(A, T)(A.data).toarray(), np.triu((T.T @ A @ T).toarray())))
    True
    """

    BLOCK = 250_000  # entries of A expanded at a time (the temporaries' peak: ~100 B an entry, 25 MB)

    def __init__(self, A: sp.csr_matrix, T: sp.csr_matrix):
        T = sp.csr_matrix(T)
        T.sum_duplicates()
        self.shape_in, self.nnz_in, n = A.shape, A.nnz, T.shape[1]
        rows = np.repeat(np.arange(A.shape[0], dtype=np.int32), np.diff(A.indptr))
        parts = []
        for start in range(0, A.nnz, self.BLOCK):
            entries = np.arange(start, min(start + self.BLOCK, A.nnz))
            first, i, wi = _row_entries(rows[entries], T)  # T[r, i] for each entry (r, c)
            second, j, wj = _row_entries(A.indices[entries[first]], T)  # and T[c, j]
            i, w = i[second], wi[second] * wj
            upper = i <= j  # the triangle kept: every contribution lands on its own (i, j)
            keys = i[upper].astype(np.int64) * n + j[upper]
            parts.append((keys, entries[first[second[upper]]].astype(np.int32), w[upper]))
            del first, second, i, j, w, wi, wj, upper, keys
        del rows
        keys, source, weights = (np.concatenate(x) for x in zip(*parts))
        del parts
        order = np.argsort(keys, kind="stable")  # the gather's rows are the result's entries, in its order
        keys = keys[order]
        new = np.concatenate([[True], keys[1:] != keys[:-1]])
        pattern = keys[new]
        del keys
        self.n = n
        index = np.int32 if len(pattern) < 2**31 and A.nnz < 2**31 else np.int64
        self.upper_indptr = np.concatenate([[0], np.cumsum(np.bincount(pattern // n, minlength=n))]).astype(index)
        self.upper_indices = (pattern % n).astype(index)
        starts = np.flatnonzero(new)
        del new, pattern
        weights, source = weights[order], source[order]
        del order
        # most entries are one of A's, unweighted (a free DOF is one coordinate): those are read straight from
        # A's data (an index each); the few sums (DOFs tied to a reference) go through a small gather matrix —
        # a gather over every entry was 0.19 GB of the notch guider's tangent
        counts = np.diff(np.append(starts, len(source)))
        single = (counts == 1) & (weights[starts] == 1.0)
        self.direct = np.where(single, source[starts], -1).astype(index)
        self.summed = np.flatnonzero(~single).astype(index)  # the result's entries that are sums
        lengths = counts[~single]
        take = _ranges(starts[~single], lengths)
        self.gather = sp.csr_matrix((weights[take], source[take], np.concatenate([[0], np.cumsum(lengths)]).astype(index)),
                                    shape=(len(lengths), A.nnz))

    def fits(self, A: sp.csr_matrix) -> bool:
        return A.shape == self.shape_in and A.nnz == self.nnz_in

    def __call__(self, data: np.ndarray) -> sp.csr_matrix:
        """The upper triangle of T^T A T for A's ``data`` on the pattern it was built for."""
        out = data[self.direct]  # the summed entries' -1 reads a placeholder, overwritten next
        out[self.summed] = self.gather @ data
        return _solver_csr(out, self.upper_indices, self.upper_indptr, (self.n, self.n))


def _row_entries(rows: np.ndarray, T: sp.csr_matrix):
    """For each of ``rows`` every entry of T's row: (which item, column, value)."""
    counts = np.diff(T.indptr)[rows]
    item = np.repeat(np.arange(len(rows), dtype=np.int64), counts)
    at = _ranges(T.indptr[rows], counts)
    return item, T.indices[at], T.data[at]


def _ranges(starts: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """The indices start .. start + length - 1 of every range, concatenated (no Python loop over the ranges)."""
    return np.repeat(starts, lengths) + np.arange(lengths.sum()) - np.repeat(np.cumsum(lengths) - lengths, lengths)


def full_from_upper(upper: sp.spmatrix) -> sp.csr_matrix:
    """The whole symmetric matrix from its upper triangle."""
    return (upper + sp.triu(upper, k=1).T).tocsr()


def symmetric_product(upper: sp.csr_matrix, x, diagonal: np.ndarray | None = None):
    """A @ x from A's upper triangle alone (x dense, one or many columns); ``diagonal``: the triangle's, where the
    caller keeps it (scipy finds it by a search through every row: 17 ms at 110 k DOFs, half the product)."""
    x = np.asarray(x)
    diagonal = upper.diagonal() if diagonal is None else diagonal
    return upper @ x + upper.T @ x - diagonal.reshape((-1,) + (1,) * (x.ndim - 1)) * x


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
        return symmetric_product(self.upper, x, self.diagonal())

    def diagonal(self) -> np.ndarray:
        """Kept once found (the triangle is not changed in place)."""
        if getattr(self, "_diagonal", None) is None:
            self._diagonal = self.upper.diagonal()
        return self._diagonal

    def tocsr(self) -> sp.csr_matrix:
        return full_from_upper(self.upper)
