"""Total Lagrangian St Venant-Kirchhoff solid: internal forces and the consistent tangent stiffness.

Green-Lagrange strain E = (H + H^T + H^T H) / 2 of the displacement gradient H = du/dX, second Piola-Kirchhoff
stress S = lambda tr(E) I + 2 mu E (the linear material of :mod:`flexdesign.fe.assembly`, on the exact strain
measure: what CalculiX's ``*ELASTIC`` is under ``NLGEOM``), first Piola-Kirchhoff P = F S with F = I + H.

    internal force  f_ai = int P_iJ dN_a/dX_J dV
    tangent         K_aibk = int lambda (F G_a)_i (F G_b)_k + mu [(F F^T)_ik G_a.G_b + (F G_b)_i (F G_a)_k]
                             + delta_ik G_a.S.G_b dV                     (G_a = dN_a/dX)

At u = 0 the tangent is :func:`flexdesign.fe.assembly.assemble`'s K (tested to 1e-12).  The same vectorised,
chunked kernel style: all elements of a chunk at once, summed into the node-pair pattern.
"""

from __future__ import annotations

import threading
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import scipy.sparse as sp

from ..memory import assembly_bytes, available_cores, check_memory
from .assembly import CHUNK_PAIRS, gradients, lame, node_pattern

GRADIENT_CACHE_BYTES = 1.5e9  # shape gradients kept between evaluations up to this size (the Li guider's: 0.6 GB)


class StVenantKirchhoff:
    """A mesh's TL kernel: shape gradients recomputed per chunk (they would be 0.5 GB on the Li guider), the
    node-pair pattern made once."""

    def __init__(self, mesh, material):
        self.mesh, self.material = mesh, material
        self.lam, self.mu = lame(material.youngs_modulus, material.poisson_ratio)
        et = mesh.etype
        self.xi, self.w = et.quadrature(et.stiffness_order)
        ne, nn = mesh.elements.shape
        check_memory(assembly_bytes(ne, nn), f"the nonlinear tangent of {ne} {et.name} elements",
                     "the node pattern and the element blocks")
        self.indptr, self.indices, self.position = node_pattern(mesh.elements, mesh.n_nodes)
        self._dof_pattern = None  # the tangent's CSR indptr and indices (DOF rows), made at the first tangent
        # one chunk per thread at least (the tangent's threads share the chunks), each chunk's tangent a few tens
        # of MB (its temporaries are several times that, on each thread)
        self.chunk = max(1, min(CHUNK_PAIRS // (8 * nn**2), -(-ne // available_cores())))
        # the shape gradients are the same at every evaluation: kept when they fit (a third of a residual's time)
        nq = len(self.w)
        self._gradients = {} if ne * nq * (3 * nn + 1) * 8 <= GRADIENT_CACHE_BYTES else None

    def gradients(self, start: int, elems):
        """dN/dX (ne, nq, nn, 3) and det J * w (ne, nq) of the chunk at ``start``."""
        if self._gradients is not None and start in self._gradients:
            return self._gradients[start]
        G, det = gradients(self.mesh.points, elems, self.mesh.etype.name, self.xi)
        out = (G, det * self.w)
        if self._gradients is not None:
            self._gradients[start] = out
        return out

    def _chunk_starts(self):
        return range(0, len(self.mesh.elements), self.chunk)

    def _chunks(self, u_nodes, starts=None, stress_nodes=None):
        """(start, elements, G, w det J, F, S) per chunk; S of ``stress_nodes`` where given, else of ``u_nodes``."""
        mesh = self.mesh
        for start in self._chunk_starts() if starts is None else starts:
            elems = mesh.elements[start:start + self.chunk]
            G, wdet = self.gradients(start, elems)  # (ne, nq, nn, 3), dN/dX
            H = np.einsum("eni,eqnj->eqij", u_nodes[elems], G, optimize=True)  # du_i/dX_j
            F = H + np.eye(3)
            if stress_nodes is not None:
                H = np.einsum("eni,eqnj->eqij", stress_nodes[elems], G, optimize=True)
            E = 0.5 * (H + H.transpose(0, 1, 3, 2) + np.matmul(H.transpose(0, 1, 3, 2), H))
            S = 2 * self.mu * E
            S += (self.lam * np.trace(E, axis1=2, axis2=3))[..., None, None] * np.eye(3)
            yield start, elems, G, wdet, F, S

    def internal_force(self, u_nodes: np.ndarray) -> np.ndarray:
        """f_int (3 n_nodes,) N of nodal displacements (n_nodes, 3) m."""
        f = np.zeros(self.mesh.n_dofs)
        for _, elems, G, wdet, F, S in self._chunks(u_nodes):
            P = np.matmul(F, S) * wdet[..., None, None]
            fe = np.matmul(G.transpose(0, 2, 1, 3).reshape(len(elems), -1, 3 * len(self.w)),
                           P.transpose(0, 1, 3, 2).reshape(len(elems), 3 * len(self.w), 3))  # sum_qJ G_aJ P_iJ
            f += np.bincount((3 * elems[..., None] + np.arange(3)).ravel(), fe.ravel(), minlength=len(f))
        return f

    def tangent(self, u_nodes: np.ndarray, stress_nodes: np.ndarray | None = None) -> sp.csr_matrix:
        """The consistent tangent (3 n_nodes square, CSR) N/m at nodal displacements (n_nodes, 3) m;
        ``stress_nodes``: other displacements whose stress S enters it instead of u's own (not then consistent:
        the Newton iteration's first tangent after a predictor that stretched a slender member, see
        :meth:`flexdesign.fe.nonlinear.NonlinearModel.converge`).

        The chunks are shared by :func:`~flexdesign.memory.available_cores` threads (numpy's batched products
        and the compiled sum release the GIL), which sum into the one result in turn: 1.6x on two cores at 12 k
        DOFs (measured)."""
        from .kernels import add_tangent_blocks

        chunks = list(self._chunk_starts())
        threads = min(available_cores(), len(chunks))
        data = np.zeros(9 * len(self.indices))
        summing = threading.Lock()  # the sum is 1/6 of a chunk's time: one shared result, not one per thread

        def work(k):
            for start, elems, G, wdet, F, S in self._chunks(u_nodes, chunks[k::threads], stress_nodes):
                PQ, X, geo = self._products(G, wdet, F, S)
                with summing:
                    add_tangent_blocks(PQ, X, geo, self.lam, self.mu, self.position[start:start + len(elems)],
                                       elems, self.indptr, data)

        if threads > 1:
            with ThreadPoolExecutor(threads) as pool:
                list(pool.map(work, range(threads)))
        else:
            work(0)
        if self._dof_pattern is None:
            n = self.mesh.n_dofs
            ones = sp.bsr_matrix((np.ones((len(self.indices), 3, 3)), self.indices, self.indptr), shape=(n, n))
            csr = ones.tocsr()  # the same rows and sorted columns add_tangent_blocks writes
            self._dof_pattern = (csr.indices, csr.indptr)
        n = self.mesh.n_dofs
        return sp.csr_matrix((data, *self._dof_pattern), shape=(n, n))

    def stress_stiffness(self, u_nodes: np.ndarray) -> sp.csr_matrix:
        """The geometric (initial-stress) stiffness of the linear stress state of ``u_nodes``: K_sigma_ab =
        delta_ik int G_a.sigma.G_b dV with sigma = C : eps(u) - what a linear buckling analysis scales
        (K + mu K_sigma singular at the buckling load factor mu)."""
        blocks = np.zeros(9 * len(self.indices))
        mesh = self.mesh
        for start in range(0, len(mesh.elements), self.chunk):
            elems = mesh.elements[start:start + self.chunk]
            G, wdet = self.gradients(start, elems)
            H = np.einsum("eni,eqnj->eqij", u_nodes[elems], G, optimize=True)
            eps = 0.5 * (H + H.transpose(0, 1, 3, 2))
            sigma = 2 * self.mu * eps + (self.lam * np.trace(eps, axis1=2, axis2=3))[..., None, None] * np.eye(3)
            geo = _geometric(G, np.sqrt(wdet)[..., None, None], sigma)
            where = self.position[start:start + len(elems)].ravel()
            blocks += np.bincount((9 * where[:, None] + np.arange(9)).ravel(), (geo[..., None, None] * np.eye(3)).ravel(),
                                  minlength=len(blocks))
        n = mesh.n_dofs
        return sp.bsr_matrix((blocks.reshape(-1, 3, 3), self.indices, self.indptr), shape=(n, n)).tocsr()

    def _products(self, G, wdet, F, S):
        """The element tangents' three sums over the quadrature points, each a batched matrix product
        (:func:`~flexdesign.fe.kernels.add_tangent_blocks` combines them): PQ[e, a, i, b, k] = sum_q (F G_a)_i
        (F G_b)_k w, X[e, 3 i + k, a nn + b] = sum_q mu (F F^T)_ik G_a.G_b w, geo[e, a, b] = sum_q G_a.S.G_b w."""
        ne, nq, nn, _ = G.shape
        root = np.sqrt(wdet)[..., None, None]
        Qf = (np.matmul(G, F.transpose(0, 1, 3, 2)) * root).reshape(ne, nq, 3 * nn)  # (F G_a)_i sqrt(w): [e, q, ai]
        PQ = np.matmul(Qf.transpose(0, 2, 1), Qf).reshape(ne, nn, 3, nn, 3)
        Gw = G * root
        GG = np.matmul(Gw, Gw.transpose(0, 1, 3, 2)).reshape(ne, nq, nn * nn)  # [e, q, ab]
        C = np.matmul(F, F.transpose(0, 1, 3, 2)).reshape(ne, nq, 9) * self.mu
        return PQ, np.matmul(C.transpose(0, 2, 1), GG), _geometric(G, root, S)


def _geometric(G, root, S):
    """int G_a.S.G_b dV per element (ne, nn, nn): summed over the points and S's second index in one product."""
    ne, nq, nn, _ = G.shape
    Gw = G * root
    GS = np.matmul(Gw, S).transpose(0, 2, 1, 3).reshape(ne, nn, 3 * nq)  # [e, a, (q, L)]
    return np.matmul(GS, Gw.transpose(0, 2, 1, 3).reshape(ne, nn, 3 * nq).transpose(0, 2, 1))
