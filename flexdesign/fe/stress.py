"""Stress recovery: strains at element nodes, averaged to nodes (ANSYS' "nodal solution"), von Mises,
and point probes (displacement and stress interpolated inside the containing element)."""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from .assembly import CHUNK_ELEMENTS, gradients, lame
from .mesh import Mesh

# Voigt order of the 6-vectors: xx yy zz yz xz xy


def nodal_stress(mesh, material, u_nodes: np.ndarray) -> np.ndarray:
    """Averaged nodal stress (N, 6) in Pa from nodal displacements (N, 3) in m."""
    return nodal_stresses(mesh, material, [u_nodes])[0]


def nodal_stresses(mesh, material, fields: list, large: bool = False, nodes: np.ndarray | None = None) -> list:
    """:func:`nodal_stress` of several displacement fields on one mesh: the shape gradients at the element
    nodes (most of the work) computed once for all of them.  ``large``: the Cauchy stress of the St Venant-
    Kirchhoff solid (:mod:`flexdesign.fe.hyperelastic`) on the deformed configuration, not the linear one.
    ``nodes``: the stress at these nodes only (len(nodes), 6), from the elements around them: a node's average
    is over its own elements, so it is the whole mesh's to the last bit of its sums' order."""
    if nodes is not None:
        kept, elements, local = _around(mesh, np.asarray(nodes))
        return [s[local] for s in nodal_stresses(Mesh(mesh.points[kept], elements, mesh.element_type), material,
                                                 [np.asarray(u, float).reshape(-1, 3)[kept] for u in fields], large)]
    et = mesh.etype
    lam, mu = lame(material.youngs_modulus, material.poisson_ratio)
    xi = et.natural_nodes
    count = np.bincount(mesh.elements.ravel(), minlength=mesh.n_nodes).astype(float)
    if not large:
        from . import kernels  # compiled: the loop over fields without numpy's temporaries (5x faster)

        stacked = np.empty((mesh.n_nodes, len(fields), 3))  # node first: a node's fields side by side
        for f, u in enumerate(fields):
            stacked[:, f] = np.asarray(u, float).reshape(mesh.n_nodes, 3)
        totals = np.zeros((mesh.n_nodes, len(fields), 6))
        for start in range(0, len(mesh.elements), CHUNK_ELEMENTS):
            elems = mesh.elements[start:start + CHUNK_ELEMENTS]
            G, _ = gradients(mesh.points, elems, et.name, xi)  # (ne, nq=nn, nn, 3)
            kernels.add_nodal_stresses(G, elems, stacked, lam, mu, totals)
        per_field = np.ascontiguousarray(np.moveaxis(totals, 1, 0))  # each field's (n_nodes, 6) contiguous
        del totals
        per_field /= count[None, :, None]
        return list(per_field)
    totals = [np.zeros((mesh.n_nodes, 6)) for _ in fields]
    for start in range(0, len(mesh.elements), CHUNK_ELEMENTS):
        elems = mesh.elements[start:start + CHUNK_ELEMENTS]
        G, _ = gradients(mesh.points, elems, et.name, xi)  # (ne, nq=nn, nn, 3)
        Gt = G.transpose(0, 1, 3, 2)  # [e, q, i, n]
        for total, u_nodes in zip(totals, fields):
            grad = np.matmul(Gt, u_nodes[elems][:, None]).transpose(0, 1, 3, 2)  # du_j/dx_i -> [e, q, j, i]
            np.add.at(total, elems, _cauchy_from_gradient(grad, lam, mu))  # (ne, nn, 6)
    return [total / count[:, None] for total in totals]


def _around(mesh, nodes: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(the mesh's nodes that the elements touching ``nodes`` use, those elements numbered over them, where
    ``nodes`` are among them)."""
    touching = np.zeros(mesh.n_nodes, bool)
    touching[nodes] = True
    elements = mesh.elements[touching[mesh.elements].any(axis=1)]
    kept, renumbered = np.unique(elements, return_inverse=True)
    return kept, renumbered.reshape(elements.shape), np.searchsorted(kept, nodes)


def _stress_from_gradient(grad, lam, mu):
    eps = 0.5 * (grad + np.swapaxes(grad, -1, -2))
    tr = np.trace(eps, axis1=-2, axis2=-1)
    sig = 2 * mu * eps
    for i in range(3):
        sig[..., i, i] += lam * tr
    return np.stack([sig[..., 0, 0], sig[..., 1, 1], sig[..., 2, 2], sig[..., 1, 2], sig[..., 0, 2], sig[..., 0, 1]],
                    axis=-1)


def _cauchy_from_gradient(grad, lam, mu):
    """sigma = F S F^T / det F, S = lambda tr(E) I + 2 mu E, E the Green-Lagrange strain of H = du/dX."""
    H = grad
    F = H + np.eye(3)
    E = 0.5 * (H + np.swapaxes(H, -1, -2) + np.matmul(np.swapaxes(H, -1, -2), H))
    S = 2 * mu * E + (lam * np.trace(E, axis1=-2, axis2=-1))[..., None, None] * np.eye(3)
    sig = np.matmul(np.matmul(F, S), np.swapaxes(F, -1, -2)) / np.linalg.det(F)[..., None, None]
    return np.stack([sig[..., 0, 0], sig[..., 1, 1], sig[..., 2, 2], sig[..., 1, 2], sig[..., 0, 2], sig[..., 0, 1]],
                    axis=-1)


def von_mises(s: np.ndarray) -> np.ndarray:
    xx, yy, zz, yz, xz, xy = (s[..., i] for i in range(6))
    return np.sqrt(0.5 * ((xx - yy) ** 2 + (yy - zz) ** 2 + (zz - xx) ** 2) + 3 * (yz**2 + xz**2 + xy**2))


def peak_per_part(stresses: list) -> list[tuple[float, int]]:
    """Each part's largest nodal von Mises stress (Pa) and the node it is at."""
    out = []
    for s in stresses:
        vm = von_mises(s)
        i = int(np.argmax(vm))
        out.append((float(vm[i]), i))
    return out


def voigt_to_tensor(s: np.ndarray) -> np.ndarray:
    """Voigt (..., 6: xx yy zz yz xz xy) -> (..., 3, 3)."""
    s = np.asarray(s)
    xx, yy, zz, yz, xz, xy = (s[..., i] for i in range(6))
    return np.stack([np.stack([xx, xy, xz], -1), np.stack([xy, yy, yz], -1), np.stack([xz, yz, zz], -1)], -2)


def tensor_to_voigt(t: np.ndarray) -> np.ndarray:
    """(..., 3, 3) -> Voigt (..., 6: xx yy zz yz xz xy)."""
    return np.stack([t[..., 0, 0], t[..., 1, 1], t[..., 2, 2], t[..., 1, 2], t[..., 0, 2], t[..., 0, 1]], -1)


def rotated(s: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Voigt stresses (n, 6) in a frame whose axes are ``R``'s columns, in the global frame: R s R^T, as one
    product with the 6 x 6 matrix of that map (Bond's; built from the six unit stresses): a per-node tensor
    product was most of a stage's full-stroke stresses (21 of 48 s of a sensitivity run).

    >>> R = np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]])  # 90 degrees about z: local xx becomes global yy
    >>> rotated(np.array([[1.0, 0, 0, 0, 0, 0]]), R).round(12).tolist()
    [[0.0, 1.0, 0.0, 0.0, 0.0, 0.0]]
    """
    bond = tensor_to_voigt(R @ voigt_to_tensor(np.eye(6)) @ R.T)  # row j: unit stress j, rotated
    return np.asarray(s) @ bond


class PointLocator:
    """Find the element containing a point and its natural coordinates (Newton on the isoparametric map)."""

    def __init__(self, mesh):
        self.mesh = mesh
        self.centroids = mesh.points[mesh.elements[:, : mesh.etype.n_corners]].mean(axis=1)
        from scipy.spatial import cKDTree  # here: scipy.spatial is 0.2 s of a cached rerun's start-up

        self.tree = cKDTree(self.centroids)
        self.size = np.linalg.norm(np.ptp(mesh.points[mesh.elements[:, :2]], axis=1), axis=1).max()

    def locate(self, point, name) -> tuple[int, np.ndarray]:
        et = self.mesh.etype
        k = min(64, len(self.centroids))
        _, candidates = self.tree.query(point, k=k)
        best = (np.inf, None, None)
        start = et.natural_nodes.mean(axis=0)
        for e in np.atleast_1d(candidates):
            X = self.mesh.points[self.mesh.elements[e]]
            xi = start.copy()
            for _ in range(25):
                N, dN = et.shape(xi[None])
                r = N[0] @ X - point
                J = X.T @ dN[0]
                step = np.linalg.solve(J, r)
                xi -= step
                if np.abs(step).max() < 1e-13:
                    break
            outside = _outside(et.name, xi)
            if outside < best[0]:
                best = (outside, e, xi.copy())
            if outside <= 1e-9:
                break
        outside, e, xi = best
        if e is None or outside > 1e-6:
            dist = np.min(np.linalg.norm(self.mesh.points - point, axis=1))
            raise InputError(f"probe {name!r}: point {np.round(point, 9).tolist()} m is outside the mesh "
                             f"(nearest node {dist:.3g} m away)")
        return int(e), xi

    def interpolate(self, element, xi, nodal_values):
        N, _ = self.mesh.etype.shape(xi[None])
        return N[0] @ nodal_values[self.mesh.elements[element]]


def _outside(name, xi):
    """How far natural coordinates lie outside the reference element (0 inside)."""
    if name.startswith("tet"):
        bary = np.array([1 - xi.sum(), *xi])
        return float(max(0.0, -bary.min()))
    return float(max(0.0, np.abs(xi).max() - 1))
