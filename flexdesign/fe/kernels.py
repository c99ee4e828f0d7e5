"""The element loops that numpy does badly, compiled with numba: the stiffness's 3x3 node-pair blocks summed
into the global pattern, and the nodal stresses of many displacement fields.

Vectorised numpy spent most of a part's assembly and stress recovery on temporaries (each element's 60 x 60
block built, transposed, scaled and scattered with ``np.add.at``: 2.8 s of the Li lever's 5 s assembly;
the stresses of its 22 basis fields 4.3 s).  The loops here keep each element's numbers in registers and
add them where they belong.  The shape gradients still come from :func:`flexdesign.fe.assembly.gradients`
(one batched numpy product), so the element formulation lives in one place and the kernels only sum.
Imported where they are used, so that a process that assembles nothing (a stage served from the cache)
never loads numba.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def add_stiffness_blocks(G, wdet, lam, mu, where, out):
    """out[9 p + 3 i + j] += Ke[a, b, i, j] for every element's node pair (a, b) at pattern position p =
    where[e, a nn + b]: Ke[a, b, i, j] = sum_q w (lam G_ai G_bj + mu G_aj G_bi + mu delta_ij G_a . G_b),
    G (ne, nq, nn, 3) the shape gradients, wdet (ne, nq) the weights times det J."""
    ne, nq, nn, _ = G.shape
    P = np.empty((3, 3))
    for e in range(ne):
        for a in range(nn):
            for b in range(nn):
                P[:, :] = 0.0
                for q in range(nq):
                    w = wdet[e, q]
                    for i in range(3):
                        gi = w * G[e, q, a, i]
                        for j in range(3):
                            P[i, j] += gi * G[e, q, b, j]
                trace = P[0, 0] + P[1, 1] + P[2, 2]
                base = 9 * where[e, a * nn + b]
                for i in range(3):
                    for j in range(3):
                        value = lam * P[i, j] + mu * P[j, i]
                        if i == j:
                            value += mu * trace
                        out[base + 3 * i + j] += value


@njit(cache=True)
def add_nodal_stresses(G, elements, fields, lam, mu, totals):
    """totals[n, f] += the linear-elastic stress (Voigt xx yy zz yz xz xy, Pa) of field f at each element's node
    n, from G (ne, nn, nn, 3): the shape gradients at the element's own nodes; fields (n_nodes, nf, 3) m.  Node
    first, then field: a node's fields are read together (field first was 1.5x slower at twelve fields)."""
    ne, nq, nn, _ = G.shape
    nf = fields.shape[1]
    H = np.empty((nf, 3, 3))
    for e in range(ne):
        for q in range(nq):
            node = elements[e, q]
            H[:, :, :] = 0.0
            for n in range(nn):
                m = elements[e, n]
                g0, g1, g2 = G[e, q, n, 0], G[e, q, n, 1], G[e, q, n, 2]
                for f in range(nf):
                    for j in range(3):
                        u = fields[m, f, j]
                        H[f, j, 0] += u * g0  # du_j / dx_i
                        H[f, j, 1] += u * g1
                        H[f, j, 2] += u * g2
            for f in range(nf):
                exx, eyy, ezz = H[f, 0, 0], H[f, 1, 1], H[f, 2, 2]
                tr = lam * (exx + eyy + ezz)
                totals[node, f, 0] += 2 * mu * exx + tr
                totals[node, f, 1] += 2 * mu * eyy + tr
                totals[node, f, 2] += 2 * mu * ezz + tr
                totals[node, f, 3] += mu * (H[f, 1, 2] + H[f, 2, 1])
                totals[node, f, 4] += mu * (H[f, 0, 2] + H[f, 2, 0])
                totals[node, f, 5] += mu * (H[f, 0, 1] + H[f, 1, 0])


@njit(cache=True)
def upper_entries(indptr, indices, upper_indptr):
    """Which entries of a CSR matrix lie on or above the diagonal (bool per entry), and, in ``upper_indptr``
    (n + 1), the row pointer of those entries alone: one pass, no per-entry row array (numpy's way needs an
    int64 row index per entry: 640 MB at 80 M entries)."""
    n = len(indptr) - 1
    keep = np.empty(len(indices), np.bool_)
    total = 0
    upper_indptr[0] = 0
    for i in range(n):
        for p in range(indptr[i], indptr[i + 1]):
            above = indices[p] >= i
            keep[p] = above
            total += above
        upper_indptr[i + 1] = total
    return keep


@njit(cache=True, nogil=True)
def add_tangent_blocks(PQ, X, geo, lam, mu, where, elements, node_indptr, out):
    """The total Lagrangian element tangents summed into a CSR matrix's data in place, from their three products
    (:meth:`flexdesign.fe.hyperelastic.StVenantKirchhoff.tangent`): K[e, a, i, b, k] = lam PQ[e, a, i, b, k] +
    mu PQ[e, a, k, b, i] + X[e, 3 i + k, a nn + b] + delta_ik geo[e, a, b].  Node pair (a, b) of element e sits at
    node-pattern position p = where[e, a nn + b] in row node n = elements[e, a], whose DOF row 3 n + i starts at
    9 indptr[n] + 3 i c_n (c_n the node's neighbours), the pair's entries at 3 (p - indptr[n]) + k.  One pass:
    numpy's transposed sums and its bincount into 3x3 blocks were two thirds of a tangent's time.  No GIL."""
    ne, nn = PQ.shape[0], PQ.shape[1]
    for e in range(ne):
        for a in range(nn):
            n = elements[e, a]
            first = node_indptr[n]
            width = 3 * (node_indptr[n + 1] - first)
            for b in range(nn):
                ab = a * nn + b
                base = 9 * first + 3 * (where[e, ab] - first)
                g = geo[e, a, b]
                for i in range(3):
                    row = base + i * width
                    for k in range(3):
                        value = lam * PQ[e, a, i, b, k] + mu * PQ[e, a, k, b, i] + X[e, 3 * i + k, ab]
                        if i == k:
                            value += g
                        out[row + k] += value


@njit(cache=True)
def scatter_onto(indptr, indices, sub_indptr, sub_indices, sub_data, out):
    """out (the pattern's data) = a CSR matrix's entries where they sit in a sorted CSR pattern (indptr,
    indices), zeros elsewhere; False (``out`` unfinished) where an entry is not in the pattern."""
    n = len(indptr) - 1
    for i in range(n):
        p, end = indptr[i], indptr[i + 1]
        for s in range(indptr[i], indptr[i + 1]):
            out[s] = 0.0
        for s in range(sub_indptr[i], sub_indptr[i + 1]):
            j = sub_indices[s]
            while p < end and indices[p] < j:
                p += 1
            if p == end or indices[p] != j:
                return False
            out[p] = sub_data[s]
    return True
