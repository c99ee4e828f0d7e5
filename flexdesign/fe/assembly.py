"""Stiffness and consistent-mass matrices of isotropic linear elasticity.

An isoparametric kernel over blocks of elements: the shape gradients batched in numpy, each element's 3x3
node-pair blocks summed into the global pattern by a compiled loop (:mod:`.kernels`).  It is
tested equal to scikit-fem's generic ``asm`` of ``linear_elasticity`` and ``mass`` to 1e-12; it
exists because the generic assembly dominates the run time of large models (issue 8).

DOF numbering: node-interleaved, ``3 * node + component``.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from ..errors import InputError
from .elements import ELEMENTS
from ..memory import assembly_bytes, check_memory

CHUNK_ELEMENTS = 8000  # elements per vectorised block: ~60 MB of temporaries for tet10
CHUNK_PAIRS = 800_000  # element node pairs per assembly block: ~60 MB per 3x3-block temporary


def lame(youngs_modulus: float, poisson_ratio: float) -> tuple[float, float]:
    lam = youngs_modulus * poisson_ratio / ((1 + poisson_ratio) * (1 - 2 * poisson_ratio))
    mu = youngs_modulus / (2 * (1 + poisson_ratio))
    return lam, mu


def jacobians(points, elements, element_type, xi):
    """(J, det J, dN/dxi): the Jacobian matrices (ne, nq, 3, 3) [dx_i/dxi_j], their determinants (ne, nq) and the
    reference element's shape gradients dN/dxi (nq, nn, 3) - not dN/dx, which :func:`gradients` gives."""
    J, dN, _, det = _jacobian(points, elements, element_type, xi)
    return J, det, dN


def _jacobian(points, elements, element_type, xi):
    """(J, dN/dxi, J's first column of cofactors, det J): the cofactors kept for the inverse."""
    et = ELEMENTS[element_type]
    _, dN = et.shape(xi)  # (nq, nn, 3)
    X = points[elements]  # (ne, nn, 3)
    J = np.matmul(X.transpose(0, 2, 1)[:, None], dN[None])  # batched products: einsum's generic loop was 5x slower
    cofactors = _cofactors(J)
    return J, dN, cofactors, _det3(cofactors, J)


def _cofactors(J):
    """The first column of the 3 x 3 matrices' cofactors (..., 3): with the first row, the determinant."""
    return (J[..., 1, 1] * J[..., 2, 2] - J[..., 1, 2] * J[..., 2, 1],
            J[..., 1, 2] * J[..., 2, 0] - J[..., 1, 0] * J[..., 2, 2],
            J[..., 1, 0] * J[..., 2, 1] - J[..., 1, 1] * J[..., 2, 0])


def _det3(cofactors, J):
    """Batched 3 x 3 determinants from their first column of cofactors (LAPACK's batched LU was 3x slower for
    3 x 3 matrices)."""
    A, B, C = cofactors
    return J[..., 0, 0] * A + J[..., 0, 1] * B + J[..., 0, 2] * C


def _inv3(cofactors, J, det):
    """Batched 3 x 3 inverses: the adjugate over the determinant (agrees with LAPACK's to round-off)."""
    a, b, c = J[..., 0, 0], J[..., 0, 1], J[..., 0, 2]
    d, e, f = J[..., 1, 0], J[..., 1, 1], J[..., 1, 2]
    g, h, i = J[..., 2, 0], J[..., 2, 1], J[..., 2, 2]
    adj = np.empty_like(J)
    adj[..., 0, 0], adj[..., 1, 0], adj[..., 2, 0] = cofactors
    adj[..., 0, 1], adj[..., 1, 1], adj[..., 2, 1] = c * h - b * i, a * i - c * g, b * g - a * h
    adj[..., 0, 2], adj[..., 1, 2], adj[..., 2, 2] = b * f - c * e, c * d - a * f, a * e - b * d
    return adj / det[..., None, None]


def gradients(points, elements, element_type, xi):
    """dN/dx (ne, nq, nn, 3) and det J (ne, nq)."""
    J, dN, cofactors, det = _jacobian(points, elements, element_type, xi)
    if np.any(det <= 0):
        bad = int(np.argwhere(det <= 0)[0, 0])
        raise InputError(f"mesh: element {bad} is inverted or degenerate (Jacobian determinant "
                         f"{det.min():.3g} <= 0); remesh, or turn on high-order optimisation")
    invJ = _inv3(cofactors, J, det)  # dxi_j/dx_i
    G = np.matmul(dN[None], invJ)
    return G, det


class _KeptPattern:
    """The last node pattern assembled while :func:`reusing_patterns` is on (its connectivity's digest), and its
    DOF-level layout once asked for."""

    depth, key, pattern, dof_layout = 0, None, None, None

    @classmethod
    def layout(cls, indptr, indices) -> "_DofLayout | None":
        if cls.pattern is None or cls.pattern[0] is not indptr:
            return None
        if cls.dof_layout is None:
            cls.dof_layout = _DofLayout.of(indptr, indices)
        return cls.dof_layout


@contextlib.contextmanager
def reusing_patterns():
    """Inside: the node pattern of a mesh assembled again (a design perturbation's morphed mesh: the same
    elements, other coordinates) is kept from the last assembly, not sorted again (0.3 s a lever at 1.6 mm).
    Outside nothing is kept: a large model's pattern would stay in memory through its factorisation."""
    _KeptPattern.depth += 1
    try:
        yield
    finally:
        _KeptPattern.depth -= 1
        if not _KeptPattern.depth:
            _KeptPattern.key = _KeptPattern.pattern = _KeptPattern.dof_layout = None


def node_pattern(elements: np.ndarray, n_nodes: int):
    """The node-to-node sparsity (CSR indptr, indices, sorted) and, for every element's (a, b) node
    pair, its position in it (ne, nn * nn)."""
    if not _KeptPattern.depth:
        return _node_pattern(elements, n_nodes)
    import hashlib

    key = (n_nodes, elements.shape, hashlib.sha1(np.ascontiguousarray(elements)).hexdigest())
    if _KeptPattern.key != key:
        _KeptPattern.key, _KeptPattern.pattern = key, _node_pattern(elements, n_nodes)
        _KeptPattern.dof_layout = None
    return _KeptPattern.pattern


def _node_pattern(elements: np.ndarray, n_nodes: int):
    ne, nn = elements.shape
    keys = (elements.astype(np.int64)[:, :, None] * n_nodes + elements[:, None, :]).ravel()
    pairs, position = np.unique(keys, return_inverse=True)
    indptr = np.zeros(n_nodes + 1, np.int64)
    np.cumsum(np.bincount(pairs // n_nodes, minlength=n_nodes), out=indptr[1:])
    return indptr, (pairs % n_nodes).astype(np.int32), position.reshape(ne, nn * nn)


def assemble(mesh, material, mass: bool = True):
    """Global stiffness K and (optionally) consistent mass M, CSR, in SI units.

    Element matrices are summed straight into the node-pair pattern (3x3 blocks for K, one scalar
    per pair for M, whose blocks are scalar x identity), never as a list of every element entry:
    about 170 bytes per element node pair at the peak (flexdesign.memory), a third of that list."""
    from . import kernels

    et = mesh.etype
    ne, nn = mesh.elements.shape
    check_memory(assembly_bytes(ne, nn), f"assembling {ne} {et.name} elements ({mesh.n_dofs} DOFs)",
                 "the node pattern and the element blocks")
    lam, mu = lame(material.youngs_modulus, material.poisson_ratio)
    xk, wk = et.quadrature(et.stiffness_order)
    xm, wm = et.quadrature(et.mass_order)
    Nm, _ = et.shape(xm)
    NmNm = (Nm[:, :, None] * Nm[:, None, :]).reshape(len(Nm), -1)  # (quadrature point, node pair)
    n_nodes = mesh.n_nodes
    indptr, indices, position = node_pattern(mesh.elements, n_nodes)
    k_blocks = np.zeros(9 * len(indices))  # (pairs, 3, 3), flat: np.add.at's fast path is one-dimensional
    m_pairs = np.zeros(len(indices))
    chunk = max(1, CHUNK_PAIRS // nn**2)
    for start in range(0, ne, chunk):
        elems = mesh.elements[start:start + chunk]
        where = position[start:start + chunk].ravel()
        G, det = gradients(mesh.points, elems, et.name, xk)
        kernels.add_stiffness_blocks(G, det * wk, lam, mu, position[start:start + chunk], k_blocks)
        if mass:
            _, detm, _ = jacobians(mesh.points, elems, et.name, xm)
            m = (detm * wm) @ NmNm * material.density  # one product: einsum's three-operand loop was 16x slower
            np.add.at(m_pairs, where, m.ravel())
    shape = (mesh.n_dofs, mesh.n_dofs)
    layout = _KeptPattern.layout(indptr, indices)  # None outside reusing_patterns()
    if layout is None:
        K = sp.bsr_matrix((k_blocks.reshape(-1, 3, 3), indices, indptr), shape=shape).tocsr()
    else:  # the pattern's DOF-level layout kept: K's entries placed, not converted (bit-identical to tocsr)
        K = sp.csr_matrix((_placed(k_blocks, layout.k_dest), layout.k_indices, layout.k_indptr), shape=shape)
    del k_blocks
    M = None
    if mass:
        if layout is None:
            scalar = sp.csr_matrix((m_pairs, indices, indptr), shape=(n_nodes, n_nodes))
            M = sp.kron(scalar, sp.identity(3), format="csr")
        else:
            M = sp.csr_matrix((_placed(np.repeat(m_pairs, 3), layout.m_dest), layout.m_indices, layout.m_indptr),
                              shape=shape)
    return K, M


def _placed(values: np.ndarray, dest: np.ndarray) -> np.ndarray:
    out = np.empty(len(values))
    out[dest] = values
    return out


@dataclass
class _DofLayout:
    """A node pattern's DOF-level CSR: where each 3 x 3 block entry (pair, i, j) and each mass pair's diagonal
    entry (pair, i) go, and the CSR's indices and row pointers (K's as bsr_matrix.tocsr() orders them, M's as
    kron(scalar, I3))."""

    k_dest: np.ndarray
    k_indices: np.ndarray
    k_indptr: np.ndarray
    m_dest: np.ndarray
    m_indices: np.ndarray
    m_indptr: np.ndarray

    @classmethod
    def of(cls, indptr: np.ndarray, indices: np.ndarray) -> "_DofLayout":
        n_nodes, i = len(indptr) - 1, np.arange(3)
        degree = np.diff(indptr)
        row = np.repeat(np.arange(n_nodes), degree)  # each pair's node row
        local = np.arange(len(indices)) - indptr[row]  # its place in that row
        k_dest = (9 * indptr[row] + 3 * local)[:, None, None] + 3 * degree[row][:, None, None] * i[:, None] + i
        k_indices = np.empty(9 * len(indices), np.int32)
        k_indices[k_dest.ravel()] = np.broadcast_to(3 * indices[:, None, None] + i[None, None, :], k_dest.shape).ravel()
        m_dest = (3 * indptr[row] + local)[:, None] + degree[row][:, None] * i
        m_indices = np.empty(3 * len(indices), np.int32)
        m_indices[m_dest.ravel()] = (3 * indices[:, None] + i).ravel()

        def rows(width):  # each node row's three DOF rows start here
            return np.append((width * indptr[:-1, None] + (width // 3) * degree[:, None] * i).ravel(),
                             width * indptr[-1])

        small = np.int32 if 9 * len(indices) < 2**31 else np.int64  # the kept layout's memory halved
        return cls(k_dest.ravel().astype(small), k_indices, rows(9), m_dest.ravel().astype(small), m_indices, rows(3))


def volume(mesh) -> float:
    et = mesh.etype
    x, w = et.quadrature(et.mass_order)
    _, det, _ = jacobians(mesh.points, mesh.elements, et.name, x)
    return float((det * w).sum())
