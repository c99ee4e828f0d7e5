"""Stiffness and consistent-mass matrices of isotropic linear elasticity.

An isoparametric kernel over blocks of elements: the shape gradients batched in numpy, each element's 3x3
node-pair blocks summed into the global pattern by a compiled loop (:mod:`.kernels`).  It is
tested equal to scikit-fem's generic ``asm`` of ``linear_elasticity`` and ``mass`` to 1e-12; it
exists because the generic assembly dominates the run time of large models (issue 8).

DOF numbering: node-interleaved, ``3 * node + component``.
"""

from __future__ import annotations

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
    """Jacobian matrices (ne, nq, 3, 3) [dx_i/dxi_j] and shape gradients dN/dx (ne, nq, nn, 3)."""
    et = ELEMENTS[element_type]
    _, dN = et.shape(xi)  # (nq, nn, 3)
    X = points[elements]  # (ne, nn, 3)
    J = np.matmul(X.transpose(0, 2, 1)[:, None], dN[None])  # batched products: einsum's generic loop was 5x slower
    det = np.linalg.det(J)
    return J, det, dN


def gradients(points, elements, element_type, xi):
    """dN/dx (ne, nq, nn, 3) and det J (ne, nq)."""
    J, det, dN = jacobians(points, elements, element_type, xi)
    if np.any(det <= 0):
        bad = int(np.argwhere(det <= 0)[0, 0])
        raise InputError(f"mesh: element {bad} is inverted or degenerate (Jacobian determinant "
                         f"{det.min():.3g} <= 0); remesh, or turn on high-order optimisation")
    invJ = np.linalg.inv(J)  # dxi_j/dx_i
    G = np.matmul(dN[None], invJ)
    return G, det


def node_pattern(elements: np.ndarray, n_nodes: int):
    """The node-to-node sparsity (CSR indptr, indices, sorted) and, for every element's (a, b) node
    pair, its position in it (ne, nn * nn)."""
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
            m = np.einsum("eq,qa,qb->eab", detm * wm, Nm, Nm) * material.density
            np.add.at(m_pairs, where, m.ravel())
    shape = (mesh.n_dofs, mesh.n_dofs)
    K = sp.bsr_matrix((k_blocks.reshape(-1, 3, 3), indices, indptr), shape=shape).tocsr()
    del k_blocks
    M = None
    if mass:
        scalar = sp.csr_matrix((m_pairs, indices, indptr), shape=(n_nodes, n_nodes))
        M = sp.kron(scalar, sp.identity(3), format="csr")
    return K, M


def volume(mesh) -> float:
    et = mesh.etype
    x, w = et.quadrature(et.mass_order)
    _, det, _ = jacobians(mesh.points, mesh.elements, et.name, x)
    return float((det * w).sum())
