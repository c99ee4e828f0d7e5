"""Stiffness and consistent-mass matrices of isotropic linear elasticity.

A vectorised isoparametric kernel over all elements at once (chunked to bound memory).  It is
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


def lame(youngs_modulus: float, poisson_ratio: float) -> tuple[float, float]:
    lam = youngs_modulus * poisson_ratio / ((1 + poisson_ratio) * (1 - 2 * poisson_ratio))
    mu = youngs_modulus / (2 * (1 + poisson_ratio))
    return lam, mu


def jacobians(points, elements, element_type, xi):
    """Jacobian matrices (ne, nq, 3, 3) [dx_i/dxi_j] and shape gradients dN/dx (ne, nq, nn, 3)."""
    et = ELEMENTS[element_type]
    _, dN = et.shape(xi)  # (nq, nn, 3)
    X = points[elements]  # (ne, nn, 3)
    J = np.einsum("eni,qnj->eqij", X, dN)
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
    G = np.einsum("qnj,eqji->eqni", dN, invJ)
    return G, det


def elasticity_matrix(lam, mu) -> np.ndarray:
    """Isotropic D (6x6), Voigt order xx yy zz yz xz xy with engineering shear strains."""
    D = np.zeros((6, 6))
    D[:3, :3] = lam
    D[np.arange(3), np.arange(3)] += 2 * mu
    D[np.arange(3, 6), np.arange(3, 6)] = mu
    return D


def strain_displacement(G):
    """B (ne, nq, 6, 3nn) from shape gradients G (ne, nq, nn, 3); DOFs node-interleaved."""
    ne, nq, nn, _ = G.shape
    B = np.zeros((ne, nq, 6, nn, 3))
    gx, gy, gz = G[..., 0], G[..., 1], G[..., 2]
    B[:, :, 0, :, 0] = gx
    B[:, :, 1, :, 1] = gy
    B[:, :, 2, :, 2] = gz
    B[:, :, 3, :, 1] = gz
    B[:, :, 3, :, 2] = gy
    B[:, :, 4, :, 0] = gz
    B[:, :, 4, :, 2] = gx
    B[:, :, 5, :, 0] = gy
    B[:, :, 5, :, 1] = gx
    return B.reshape(ne, nq, 6, 3 * nn)


def _element_stiffness(G, wdet, lam, mu):
    """Ke (ne, 3nn, 3nn) = sum_q w_q detJ_q B_q^T D B_q, as one batched matrix product."""
    ne, nq, nn, _ = G.shape
    B = strain_displacement(G)  # (ne, nq, 6, 3nn)
    DB = np.matmul(elasticity_matrix(lam, mu), B) * wdet[:, :, None, None]
    Bt = B.reshape(ne, nq * 6, 3 * nn).transpose(0, 2, 1)
    return np.matmul(Bt, DB.reshape(ne, nq * 6, 3 * nn))


def _element_mass(N, wdet, density):
    """Me (ne, 3nn, 3nn): rho * int N_a N_b * delta_ij."""
    ne = wdet.shape[0]
    nn = N.shape[1]
    scalar = np.einsum("eq,qa,qb->eab", wdet, N, N) * density
    Me = np.zeros((ne, nn, 3, nn, 3))
    for i in range(3):
        Me[:, :, i, :, i] = scalar
    return Me.reshape(ne, 3 * nn, 3 * nn)


def element_dofs(elements: np.ndarray) -> np.ndarray:
    """(ne, 3nn) global DOFs of each element, node-interleaved."""
    return (3 * elements[:, :, None] + np.arange(3)).reshape(len(elements), -1)


def assemble(mesh, material, mass: bool = True):
    """Global stiffness K and (optionally) consistent mass M, CSR, in SI units."""
    check_memory(assembly_bytes(*mesh.elements.shape), f"assembling {len(mesh.elements)} {mesh.etype.name} elements "
                 f"({mesh.n_dofs} DOFs)", "the element matrices' entries")
    et = mesh.etype
    lam, mu = lame(material.youngs_modulus, material.poisson_ratio)
    xk, wk = et.quadrature(et.stiffness_order)
    xm, wm = et.quadrature(et.mass_order)
    Nm, _ = et.shape(xm)
    n = mesh.n_dofs
    rows, cols, kdata, mdata = [], [], [], []
    for start in range(0, len(mesh.elements), CHUNK_ELEMENTS):
        elems = mesh.elements[start:start + CHUNK_ELEMENTS]
        G, det = gradients(mesh.points, elems, et.name, xk)
        Ke = _element_stiffness(G, det * wk, lam, mu)
        dofs = element_dofs(elems).astype(np.int32)
        rows.append(np.repeat(dofs, dofs.shape[1], axis=1).ravel())
        cols.append(np.tile(dofs, (1, dofs.shape[1])).ravel())
        kdata.append(Ke.ravel())
        if mass:
            _, detm, _ = jacobians(mesh.points, elems, et.name, xm)
            mdata.append(_element_mass(Nm, detm * wm, material.density).ravel())
    rows = np.concatenate(rows)
    cols = np.concatenate(cols)
    K = sp.csr_matrix((np.concatenate(kdata), (rows, cols)), shape=(n, n))
    M = sp.csr_matrix((np.concatenate(mdata), (rows, cols)), shape=(n, n)) if mass else None
    return K, M


def volume(mesh) -> float:
    et = mesh.etype
    x, w = et.quadrature(et.mass_order)
    _, det, _ = jacobians(mesh.points, mesh.elements, et.name, x)
    return float((det * w).sum())
