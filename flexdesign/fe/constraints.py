"""Boundary conditions and multipoint constraints as one linear DOF map ``u = T q + g``.

Full DOFs are the mesh nodes' translations (``3 * node + i``) followed by six DOFs per reference
point (``x y z rx ry rz``).  Every full DOF is one of

* independent — a column of ``T``;
* prescribed — a fixed value in ``g`` (Dirichlet fix; zero unless given);
* dependent — a linear combination of others:

  - rigid coupling (RBE2): each region node moves with the reference as a rigid body,
    ``u_s = u_r + theta x (x_s - x_r)``; the reference DOFs are independent;
  - averaging coupling (RBE3): the reference moves as the least-squares rigid fit of the region's
    nodes (weights = tributary area of the region's faces, or equal), so it adds no stiffness; its
    DOFs are dependent and a load on it is distributed over the nodes.

Reduced matrices are ``T^T K T`` etc.  Elimination keeps the system positive definite, so one
Cholesky-type factorisation serves static and modal solves.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from ..errors import InputError
from ..inputs import DOF_NAMES


@dataclass
class Reference:
    """A 6-DOF reference point tied to a set of nodes."""

    name: str
    position: np.ndarray  # (3,) m
    nodes: np.ndarray
    coupling: str  # "rigid" | "averaging"
    weights: np.ndarray  # (len(nodes),) for averaging
    index: int = 0  # position among the model's references
    # rows: the point's local x, y, z axes in global coordinates (its DOFs are along them, like a node
    # with its own coordinate system in ANSYS or Nastran); None = the global axes
    axes: np.ndarray | None = None

    def dofs(self, n_node_dofs: int) -> np.ndarray:
        return n_node_dofs + 6 * self.index + np.arange(6)

    @property
    def to_local(self) -> np.ndarray:
        """6 x 6: global [t, theta] at the point -> the point's DOFs."""
        return frame_matrix(self.axes)


def frame_matrix(axes: np.ndarray | None) -> np.ndarray:
    """6 x 6: global [t, theta] at a point -> its DOFs along ``axes`` (rows: the local x, y, z axes in global
    coordinates; None: the global axes).  A reference of a model and a stage point share it."""
    L = np.eye(6)
    if axes is not None:
        L[:3, :3] = L[3:, 3:] = axes
    return L


def skew(d: np.ndarray) -> np.ndarray:
    """(n, 3, 3) cross-product matrices [d]x, so that [d]x @ v = d x v."""
    d = np.atleast_2d(d)
    S = np.zeros((len(d), 3, 3))
    S[:, 0, 1], S[:, 0, 2] = -d[:, 2], d[:, 1]
    S[:, 1, 0], S[:, 1, 2] = d[:, 2], -d[:, 0]
    S[:, 2, 0], S[:, 2, 1] = -d[:, 1], d[:, 0]
    return S


def rigid_motion_rows(points: np.ndarray, about: np.ndarray) -> np.ndarray:
    """(n, 3, 6): translation of each point for unit rigid motions [tx ty tz rx ry rz] about ``about``.

    u = t + theta x d = t - [d]x theta.
    """
    d = points - about
    G = np.zeros((len(points), 3, 6))
    G[:, :, :3] = np.eye(3)
    G[:, :, 3:] = -skew(d)
    return G


def rigid_vectors(dofmap, points: np.ndarray, references: list, about: np.ndarray) -> np.ndarray:
    """(n_full, 6) unit rigid motions about ``about``, zero on prescribed DOFs (they do not move)."""
    nd = dofmap.n_node_dofs
    R = np.zeros((dofmap.n_full, 6))
    R[:nd] = rigid_motion_rows(points, about).reshape(-1, 6)
    for ref in references:
        rd = ref.dofs(nd)
        R[rd[:3]] = rigid_motion_rows(ref.position[None], about)[0]
        R[rd[3:], 3:] = np.eye(3)
        R[rd] = ref.to_local @ R[rd]
    R[dofmap.prescribed] = 0.0
    return R


def averaging_weights(ref_nodes, points, position, weights, name):
    """W (6, 3n): least-squares rigid fit of the nodes' displacements, as reference motion."""
    G = rigid_motion_rows(points[ref_nodes], position)  # (n, 3, 6)
    w = weights[:, None, None]
    A = np.einsum("nij,nik->jk", G * w, G)
    # scale rotations by a length so that the conditioning test compares like with like
    span = np.sqrt(np.mean(np.sum((points[ref_nodes] - position) ** 2, axis=1))) or 1.0
    S = np.diag([1, 1, 1, 1 / span, 1 / span, 1 / span])
    eig = np.linalg.eigvalsh(S @ A @ S)
    if eig.min() <= 1e-9 * eig.max():
        raise InputError(f"reference {name!r}: its averaging region's nodes are collinear or a single point, "
                         "so its rotation is undefined; use coupling = \"rigid\" or a larger region")
    W = np.linalg.solve(A, (G * w).reshape(-1, 6).T)  # (6, 3n)
    return W


@dataclass
class DofMap:
    """``u_full = T @ q + g``; ``T`` (n_full, n_free) sparse CSR."""

    T: sp.csr_matrix
    g: np.ndarray
    n_node_dofs: int
    prescribed: np.ndarray  # bool (n_full,)
    C: sp.csr_matrix | None = None  # dependency coefficients: dependent DOF <- the DOFs it follows

    def unit_prescribed(self, dof: int) -> np.ndarray:
        """The full field a unit value of prescribed DOF ``dof`` imposes (itself and what follows it)."""
        if not self.prescribed[dof]:
            raise ValueError(f"DOF {dof} is not prescribed")
        g = np.zeros(self.n_full)
        g[dof] = 1.0
        if self.C is not None:
            g0 = g.copy()
            for _ in range(8):
                g_new = g0 + self.C @ g
                if np.array_equal(g_new, g):
                    break
                g = g_new
        return g

    @property
    def n_full(self) -> int:
        return self.T.shape[0]

    @property
    def n_free(self) -> int:
        return self.T.shape[1]

    def expand(self, q: np.ndarray) -> np.ndarray:
        u = self.T @ q
        if u.ndim == 1:
            return u + self.g
        return u + self.g[:, None]

    def expand_homogeneous(self, q: np.ndarray) -> np.ndarray:
        """Like :meth:`expand` without the prescribed values (mode shapes, load cases)."""
        return self.T @ q

    @property
    def independent(self) -> np.ndarray:
        """The full DOFs that are the free ones themselves, in q's order (q = u[independent]): neither prescribed
        nor following others (a row of C with entries: rigid and averaging couplings)."""
        free = ~self.prescribed
        if self.C is not None:
            free[np.diff(self.C.tocsr().indptr) > 0] = False
        return np.flatnonzero(free)


def build_dofmap(n_nodes: int, points: np.ndarray, references: list[Reference],
                 # long: the map's passes (fixes, rigid then averaging couplings, the substitution) share their arrays
                 node_fixes: list[tuple[np.ndarray, tuple, tuple | None, str]],
                 reference_fixes: list[tuple[Reference, tuple, tuple | None]]) -> DofMap:
    """Assemble ``T`` and ``g`` from fixes and couplings.

    ``node_fixes``: (nodes, dofs 0..2, values or None, region name).
    ``reference_fixes``: (reference, dofs 0..5, values or None).
    """
    nd = 3 * n_nodes
    n_full = nd + 6 * len(references)
    status = np.zeros(n_full, np.int8)  # 0 independent, 1 prescribed, 2 dependent
    g = np.zeros(n_full)
    owner = {}  # dof -> what constrains it (for messages)

    for nodes, dofs, values, region in node_fixes:
        for k, d in enumerate(dofs):
            idx = 3 * nodes + d
            status[idx] = 1
            g[idx] = 0.0 if values is None else values[k]
            for i in idx[:1]:
                owner.setdefault(int(i), f"fix on region {region!r}")
    for ref, dofs, values in reference_fixes:
        if ref.coupling == "averaging":
            raise InputError(f"fix: reference {ref.name!r} is an averaging (RBE3) point, which has no stiffness "
                             "of its own to hold; fix its region, or use coupling = \"rigid\"")
        rd = ref.dofs(nd)
        for k, d in enumerate(dofs):
            status[rd[d]] = 1
            g[rd[d]] = 0.0 if values is None else values[k]

    rows, cols, vals = [], [], []  # dependency coefficients C[dependent, source]
    for ref in references:
        rd = ref.dofs(nd)
        if ref.coupling == "rigid":
            slave = 3 * ref.nodes[:, None] + np.arange(3)  # (n, 3)
            clash = status[slave.ravel()] != 0
            if clash.any():
                node = int(slave.ravel()[np.argmax(clash)] // 3)
                what = "fixed" if status[slave.ravel()][clash][0] == 1 else "tied by another reference"
                raise InputError(f"reference {ref.name!r}: node {node} of its rigid region is also {what}; "
                                 "a node cannot be both (shrink one of the regions)")
            G = rigid_motion_rows(points[ref.nodes], ref.position) @ ref.to_local.T  # (n, 3, 6)
            status[slave.ravel()] = 2
            rows.append(np.repeat(slave.ravel(), 6))
            cols.append(np.tile(rd, slave.size))
            vals.append(G.reshape(-1))
    for ref in references:
        if ref.coupling == "averaging":
            rd = ref.dofs(nd)
            W = ref.to_local @ averaging_weights(ref.nodes, points, ref.position, ref.weights, ref.name)  # (6, 3n)
            src = (3 * ref.nodes[:, None] + np.arange(3)).ravel()
            status[rd] = 2
            rows.append(np.repeat(rd, len(src)))
            cols.append(np.tile(src, 6))
            vals.append(W.ravel())

    independent = np.flatnonzero(status == 0)
    col_of = np.full(n_full, -1)
    col_of[independent] = np.arange(len(independent))
    B = sp.csr_matrix((np.ones(len(independent)), (independent, col_of[independent])),
                      shape=(n_full, len(independent)))
    if rows:
        C = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                          shape=(n_full, n_full))
        g0 = g * (status == 1)
        T, gg = B, g0
        for _ in range(8):  # substitution depth: a sensor (RBE3) on a rigid platform (RBE2) needs 2
            T_new = (B + C @ T).tocsr()
            g_new = g0 + C @ gg
            if (T_new - T).count_nonzero() == 0 and np.array_equal(g_new, gg):
                break
            T, gg = T_new, g_new
        else:
            raise InputError("reference: the couplings depend on each other in a loop; "
                             "a node cannot be tied to a reference that is tied to it")
        T.eliminate_zeros()
        g = gg
    else:
        T, C = B, None
    return DofMap(T=T.tocsr(), g=g, n_node_dofs=nd, prescribed=status == 1, C=C)


def check_constrained(points, elements, references: list[Reference], dofmap: DofMap,
                      grounded_reference_dofs: dict[int, list[int]]):
    """Refuse a model with free rigid-body motion, naming the motions (and the loose part).

    Every coupling preserves rigid motion exactly, so a rigid motion is free iff it vanishes on every
    prescribed DOF and every ground spring of its connected part.
    """
    n = len(points)
    nr = len(references)
    # graph: nodes 0..n-1, references n..n+nr-1
    ne, nn = elements.shape
    r = [np.repeat(elements[:, 0], nn)]
    c = [elements.ravel()]
    for ref in references:
        r.append(np.full(len(ref.nodes), n + ref.index))
        c.append(ref.nodes)
    r, c = np.concatenate(r), np.concatenate(c)
    graph = sp.coo_matrix((np.ones(len(r)), (r, c)), shape=(n + nr, n + nr))
    n_parts, labels = connected_components(graph, directed=False)

    nd = 3 * n
    positions = np.vstack([points] + [ref.position[None] for ref in references]) if nr else points
    for part in range(n_parts):
        members = np.flatnonzero(labels == part)
        node_members = members[members < n]
        if len(node_members) == 0:
            continue
        centre = positions[members].mean(axis=0)
        rows = []
        nodes_p = node_members
        pres = dofmap.prescribed[:nd].reshape(n, 3)[nodes_p]
        G = rigid_motion_rows(points[nodes_p], centre)  # (n, 3, 6)
        rows.append(G[pres])
        for ref in references:
            if labels[n + ref.index] != part:
                continue
            rd = ref.dofs(nd)
            Gr = np.zeros((6, 6))
            Gr[:3] = rigid_motion_rows(ref.position[None], centre)[0]
            Gr[3:, 3:] = np.eye(3)
            Gr = ref.to_local @ Gr
            mask = dofmap.prescribed[rd].copy()
            for d in grounded_reference_dofs.get(ref.index, []):
                mask[d] = True
            rows.append(Gr[mask])
        R = np.vstack(rows) if rows else np.zeros((0, 6))
        span = np.ptp(points[nodes_p], axis=0).max() or 1.0
        R = R / np.array([1, 1, 1, span, span, span])  # rotation columns carry a lever arm: scale to O(1)
        free = _null_space(R)
        if free.shape[1]:
            names = _name_motions(free, span)
            where = ""
            if n_parts > 1:
                lo, hi = points[nodes_p].min(axis=0), points[nodes_p].max(axis=0)
                where = (f" (part {part + 1} of {n_parts} disconnected parts, {len(nodes_p)} nodes in the box "
                         f"{np.round(lo, 6).tolist()}–{np.round(hi, 6).tolist()} m)")
            raise InputError(f"model is not constrained{where}: free rigid-body motion {names}; "
                             "add [[fix]] regions/DOFs or springs so that no rigid motion is left")


def _null_space(R, rtol=1e-8):
    if R.shape[0] == 0:
        return np.eye(6)
    # the 6 x 6 normal matrix has the same null space; its eigenvectors are cheap for any row count
    w, v = np.linalg.eigh(R.T @ R)
    return v[:, w <= (rtol**2) * max(w.max(), 1e-300)]


def _name_motions(basis, span=1.0):
    """Name the free motions: axis-aligned ones by name, the rest as combinations about the part's centre.

    ``basis`` is in scaled coordinates (rotations times ``span``).
    """
    axes = ["translation x", "translation y", "translation z",
            "rotation about x", "rotation about y", "rotation about z"]
    P = basis @ basis.T
    found = [k for k in range(6) if P[k, k] > 0.99]
    names = [axes[k] for k in found]
    if len(found) < basis.shape[1]:
        # the part of the null space orthogonal to the named axes
        E = np.eye(6)[:, found]
        rest = basis - E @ (E.T @ basis)
        u, sv, _ = np.linalg.svd(rest, full_matrices=False)
        for v in u[:, sv > 1e-6].T:
            a = v / np.array([1, 1, 1, span, span, span])  # back to m and rad
            rot, trans = a[3:], a[:3]
            if np.abs(rot).max() > 1e-9 * np.abs(trans).max():
                a = a / rot[np.argmax(np.abs(rot))]
                terms = [f"{DOF_NAMES[3 + i]} {c:+.3g} rad" for i, c in enumerate(a[3:]) if abs(c) > 1e-3]
                terms += [f"{DOF_NAMES[i]} {c:+.3g} m" for i, c in enumerate(a[:3]) if abs(c) > 1e-9]
            else:
                a = a / trans[np.argmax(np.abs(trans))]
                terms = [f"{DOF_NAMES[i]} {c:+.3g} m" for i, c in enumerate(a[:3]) if abs(c) > 1e-3]
            names.append("(" + " with ".join(terms) + ", about the part centre)")
    return f"{len(names)}: " + ", ".join(names)


def same_structure(a, b) -> bool:
    """Whether two DOF maps have the same free DOFs in the same order and the same prescribed DOFs (a design
    perturbation's model may then refine on the nominal one's factorisation).  The couplings' coefficients may
    differ, and with them which of them are exactly zero (a node moved off a reference's axis)."""
    return (a.T.shape == b.T.shape and np.array_equal(a.prescribed, b.prescribed)
            and np.array_equal(a.independent, b.independent))
