"""Reference elements: shape functions, faces and quadrature, in VTK / CalculiX node order.

Node orders (0-based) are those of VTK, Abaqus and CalculiX (C3D10, C3D20), which is also
scikit-fem's order for P2 tetrahedra.  gmsh's native order differs for tet10 and hex20; the
gmsh reader permutes (see :mod:`flexdesign.geometry.gmsh_mesh`).

Quadrature rules come from scikit-fem (``skfem.quadrature.get_quadrature``), mapped where the
reference domain differs.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

TET_EDGES = [(0, 1), (1, 2), (0, 2), (0, 3), (1, 3), (2, 3)]
HEX_EDGES = [(0, 1), (1, 2), (2, 3), (3, 0), (4, 5), (5, 6), (6, 7), (7, 4), (0, 4), (1, 5), (2, 6), (3, 7)]
# Faces with outward normals for a positively oriented element (right-hand rule on the corners).
TET_FACES = [(0, 2, 1), (0, 1, 3), (1, 2, 3), (0, 3, 2)]
HEX_FACES = [(0, 3, 2, 1), (4, 5, 6, 7), (0, 1, 5, 4), (1, 2, 6, 5), (2, 3, 7, 6), (3, 0, 4, 7)]


@dataclass(frozen=True)
class ElementType:
    name: str  # "tet10", "tet4", "hex20", "tri6", ...
    dim: int
    n_nodes: int
    n_corners: int
    refdom: str  # scikit-fem's reference domain (skfem.refdom), for quadrature: imported when first needed
    to_natural: tuple  # (scale, shift): natural coordinate = scale * skfem coordinate + shift
    stiffness_order: int  # quadrature degree for K
    mass_order: int  # quadrature degree for M (exact for the consistent mass of straight elements)
    faces: tuple = field(default=())  # local node indices of each boundary face (outward)
    face_type: str = ""

    def shape(self, xi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Shape functions N (nq, nn) and derivatives dN/dxi (nq, nn, dim) at natural points xi (nq, dim)."""
        return _SHAPES[self.name](np.atleast_2d(xi))

    def quadrature(self, order: int) -> tuple[np.ndarray, np.ndarray]:
        """Points (nq, dim) in natural coordinates and weights (nq,)."""
        return _quadrature(self.name, order)

    @property
    def natural_nodes(self) -> np.ndarray:
        return _NATURAL_NODES[self.name]


@lru_cache(maxsize=None)
def _quadrature(name: str, order: int):
    import skfem.refdom  # not at import: a rerun from cached superelements integrates nothing (0.5 s of start-up)
    from skfem.quadrature import get_quadrature

    et = ELEMENTS[name]
    X, W = get_quadrature(getattr(skfem.refdom, et.refdom), order)
    scale, shift = et.to_natural
    return X.T * scale + shift, W * scale**et.dim


# -- shape functions ---------------------------------------------------------------------------

def _tet4(xi):
    x, y, z = xi.T
    N = np.stack([1 - x - y - z, x, y, z], axis=1)
    dN = np.tile(np.array([[-1.0, -1, -1], [1, 0, 0], [0, 1, 0], [0, 0, 1]]), (len(xi), 1, 1))
    return N, dN


def _quadratic_simplex(linear, edges, xi):
    """Quadratic Lagrange functions on a simplex from its barycentric coordinates (vertices, then edges)."""
    L, dL = linear(xi)
    nq, nv = L.shape
    N = np.empty((nq, nv + len(edges)))
    dN = np.empty((nq, nv + len(edges), dL.shape[2]))
    for i in range(nv):
        N[:, i] = L[:, i] * (2 * L[:, i] - 1)
        dN[:, i] = (4 * L[:, i] - 1)[:, None] * dL[:, i]
    for k, (a, b) in enumerate(edges):
        N[:, nv + k] = 4 * L[:, a] * L[:, b]
        dN[:, nv + k] = 4 * (L[:, a, None] * dL[:, b] + L[:, b, None] * dL[:, a])
    return N, dN


def _tet10(xi):
    return _quadratic_simplex(_tet4, TET_EDGES, xi)


def _tri3(xi):
    x, y = xi.T
    N = np.stack([1 - x - y, x, y], axis=1)
    dN = np.tile(np.array([[-1.0, -1], [1, 0], [0, 1]]), (len(xi), 1, 1))
    return N, dN


def _tri6(xi):
    return _quadratic_simplex(_tri3, [(0, 1), (1, 2), (2, 0)], xi)


HEX_CORNERS = np.array([[-1, -1, -1], [1, -1, -1], [1, 1, -1], [-1, 1, -1],
                        [-1, -1, 1], [1, -1, 1], [1, 1, 1], [-1, 1, 1]], dtype=float)
QUAD_CORNERS = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], dtype=float)


def _serendipity(xi, corners, edges):
    """20-node hexahedron / 8-node quadrilateral serendipity functions on [-1, 1]^d."""
    nq, d = xi.shape
    nc = len(corners)
    nodes = np.vstack([corners, [(corners[a] + corners[b]) / 2 for a, b in edges]])
    N = np.empty((nq, len(nodes)))
    dN = np.empty((nq, len(nodes), d))
    for i, c in enumerate(nodes):
        f = 1 + xi * c  # (nq, d); for a zero coordinate of c this is 1
        if i < nc:
            prod = np.prod(f, axis=1)
            s = (xi * c).sum(axis=1) - (d - 1)
            N[:, i] = prod * s / 2**d
            for k in range(d):
                others = np.prod(np.delete(f, k, axis=1), axis=1)
                dN[:, i, k] = c[k] * others * (s + f[:, k]) / 2**d
        else:
            zero = int(np.flatnonzero(c == 0)[0])
            g = 1 - xi[:, zero] ** 2
            fo = np.delete(f, zero, axis=1)
            prod = np.prod(fo, axis=1)
            N[:, i] = g * prod / 2 ** (d - 1)
            for k in range(d):
                if k == zero:
                    dN[:, i, k] = -2 * xi[:, zero] * prod / 2 ** (d - 1)
                else:
                    others = np.prod(np.delete(f, [k, zero], axis=1), axis=1)
                    dN[:, i, k] = g * c[k] * others / 2 ** (d - 1)
    return N, dN


def _hex20(xi):
    return _serendipity(xi, HEX_CORNERS, HEX_EDGES)


def _quad8(xi):
    return _serendipity(xi, QUAD_CORNERS, [(0, 1), (1, 2), (2, 3), (3, 0)])


_SHAPES = {"tet4": _tet4, "tet10": _tet10, "tri3": _tri3, "tri6": _tri6, "hex20": _hex20, "quad8": _quad8}

_TET_NODES = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype=float)
_TRI_NODES = np.array([[0, 0], [1, 0], [0, 1]], dtype=float)
_NATURAL_NODES = {
    "tet4": _TET_NODES,
    "tet10": np.vstack([_TET_NODES, [(_TET_NODES[a] + _TET_NODES[b]) / 2 for a, b in TET_EDGES]]),
    "tri3": _TRI_NODES,
    "tri6": np.vstack([_TRI_NODES, [(_TRI_NODES[a] + _TRI_NODES[b]) / 2 for a, b in [(0, 1), (1, 2), (2, 0)]]]),
    "hex20": np.vstack([HEX_CORNERS, [(HEX_CORNERS[a] + HEX_CORNERS[b]) / 2 for a, b in HEX_EDGES]]),
    "quad8": np.vstack([QUAD_CORNERS, [(QUAD_CORNERS[a] + QUAD_CORNERS[b]) / 2
                                       for a, b in [(0, 1), (1, 2), (2, 3), (3, 0)]]]),
}


def _quadratic_faces(corner_faces, edges, n_corners):
    """Face node lists (corners, then midsides in face-edge order) for quadratic elements."""
    index = {frozenset(e): n_corners + k for k, e in enumerate(edges)}
    faces = []
    for f in corner_faces:
        mids = [index[frozenset((f[i], f[(i + 1) % len(f)]))] for i in range(len(f))]
        faces.append(tuple(f) + tuple(mids))
    return tuple(faces)


ELEMENTS: dict[str, ElementType] = {
    "tet4": ElementType("tet4", 3, 4, 4, "RefTet", (1.0, 0.0), 1, 2, tuple(TET_FACES), "tri3"),
    # 4-point stiffness rule as CalculiX C3D10; degree-4 rule makes the consistent mass exact.
    "tet10": ElementType("tet10", 3, 10, 4, "RefTet", (1.0, 0.0), 2, 4,
                         _quadratic_faces(TET_FACES, TET_EDGES, 4), "tri6"),
    # 2x2x2 Gauss for stiffness (reduced integration, as ANSYS SOLID186's default and CalculiX C3D20R: no
    # locking in bending, no communicable hourglass modes in hex20 meshes); 3x3x3 for the consistent mass.
    "hex20": ElementType("hex20", 3, 20, 8, "RefHex", (2.0, -1.0), 3, 5,
                         _quadratic_faces(HEX_FACES, HEX_EDGES, 8), "quad8"),
    "tri3": ElementType("tri3", 2, 3, 3, "RefTri", (1.0, 0.0), 2, 2),
    "tri6": ElementType("tri6", 2, 6, 3, "RefTri", (1.0, 0.0), 4, 4),
    "quad8": ElementType("quad8", 2, 8, 4, "RefQuad", (2.0, -1.0), 5, 5),
}
