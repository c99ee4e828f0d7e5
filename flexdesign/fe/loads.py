"""Consistent load vectors: pressure and distributed force on faces, force and moment on references."""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from .elements import ELEMENTS


def face_integrals(points, faces, face_type):
    """Per face: consistent nodal weights int N_a dA (nf, nfn) and int N_a n dA (nf, nfn, 3), outward n."""
    et = ELEMENTS[face_type]
    xi, w = et.quadrature(et.mass_order)
    N, dN = et.shape(xi)  # (nq, nfn), (nq, nfn, 2)
    X = points[faces]  # (nf, nfn, 3)
    t1 = np.einsum("fna,qn->fqa", X, dN[:, :, 0])
    t2 = np.einsum("fna,qn->fqa", X, dN[:, :, 1])
    ndA = np.cross(t1, t2)  # (nf, nq, 3): outward normal times area scale
    dA = np.linalg.norm(ndA, axis=2)
    area_weights = np.einsum("q,fq,qn->fn", w, dA, N)
    normal_weights = np.einsum("q,fqa,qn->fna", w, ndA, N)
    return area_weights, normal_weights


def pressure_load(n_dofs, points, faces, face_type, pressure):
    """Pressure (Pa, positive into the surface) -> nodal forces f = -p int N n dA."""
    _, nw = face_integrals(points, faces, face_type)
    f = np.zeros(n_dofs)
    for i in range(3):
        np.add.at(f, 3 * faces + i, -pressure * nw[:, :, i])
    return f


def distributed_force(n_dofs, points, faces, face_type, force, region):
    """A total force (N) spread as a uniform traction over the region's faces."""
    aw, _ = face_integrals(points, faces, face_type)
    area = aw.sum()
    if area <= 0:
        raise InputError(f"load: region {region!r} has no surface area to carry a force")
    f = np.zeros(n_dofs)
    for i in range(3):
        np.add.at(f, 3 * faces + i, force[i] * aw / area)
    return f


def tributary_weights(n_nodes, points, faces, face_type):
    """Consistent area per node (for averaging couplings); nodes not on a face get 0."""
    aw, _ = face_integrals(points, faces, face_type)
    weights = np.zeros(n_nodes)
    np.add.at(weights, faces, aw)
    return weights
