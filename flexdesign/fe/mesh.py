"""The FE mesh: nodes in metres, elements in VTK node order, named node (and element) regions."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .elements import ELEMENTS


@dataclass
class Mesh:
    """Volume mesh. ``points`` (N, 3) in m; ``elements`` (ne, nn) node indices in VTK order."""

    points: np.ndarray
    elements: np.ndarray
    element_type: str  # key of flexdesign.fe.elements.ELEMENTS

    @property
    def etype(self):
        return ELEMENTS[self.element_type]

    @property
    def n_nodes(self) -> int:
        return len(self.points)

    @property
    def n_dofs(self) -> int:
        return 3 * len(self.points)

    def boundary_faces(self) -> tuple[np.ndarray, np.ndarray]:
        """All faces on the boundary, outward, as (faces (nf, nfn), owning element (nf,))."""
        if not hasattr(self, "_boundary"):
            et = self.etype
            local = np.array(et.faces)  # (nfe, nfn)
            ne = len(self.elements)
            faces = self.elements[:, local].reshape(-1, local.shape[1])  # (ne*nfe, nfn)
            owner = np.repeat(np.arange(ne), len(local))
            n_face_corners = 3 if et.face_type.startswith("tri") else 4
            key = np.sort(faces[:, :n_face_corners], axis=1).astype(np.int64)
            # a face is inside when another element has the same corners: the corners packed in two integers
            # and sorted (np.unique over rows sorts a structured view: 0.2 s a call on a 1 M-DOF stage)
            n = np.int64(max(self.n_nodes, 1))
            high = key[:, 0] * n + key[:, 1]
            low = key[:, 2] * n + key[:, 3] if n_face_corners == 4 else key[:, 2]
            order = np.lexsort((low, high))
            same = (high[order][1:] == high[order][:-1]) & (low[order][1:] == low[order][:-1])
            shared = np.zeros(len(key), bool)
            shared[order[1:][same]] = shared[order[:-1][same]] = True
            self._boundary = (faces[~shared], owner[~shared])
        return self._boundary


@dataclass
class Region:
    """A named set of nodes (and, for volume regions, elements)."""

    name: str
    nodes: np.ndarray
    elements: np.ndarray | None = None

    def face_mask(self, mesh: Mesh) -> np.ndarray:
        """Which of ``mesh.boundary_faces()`` have all their nodes in this region."""
        faces, _ = mesh.boundary_faces()
        inside = np.zeros(mesh.n_nodes, bool)
        inside[self.nodes] = True
        return inside[faces].all(axis=1)

    def faces(self, mesh: Mesh) -> np.ndarray:
        """Boundary faces whose nodes all lie in this region (outward orientation)."""
        return mesh.boundary_faces()[0][self.face_mask(mesh)]
