"""What every geometry kind produces: a volume mesh with named regions, in metres."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError
from ..fe.elements import ELEMENTS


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
            key = np.sort(faces[:, :n_face_corners], axis=1)
            _, inverse, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
            boundary = counts[inverse.ravel()] == 1
            self._boundary = (faces[boundary], owner[boundary])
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


@dataclass
class Model:
    """A meshed part: mesh, named regions, and where it came from (for reports)."""

    mesh: Mesh
    regions: dict[str, Region] = field(default_factory=dict)
    description: str = ""
    # characteristic sizes (m) the kind chose the mesh from; reported for traceability
    mesh_info: dict = field(default_factory=dict)
    # what the kind supplies when the file does not: fixes (used when the file has no [[fix]]) and
    # reference points (added unless the file defines one of the same name); spec dataclasses
    default_fixes: list = field(default_factory=list)
    default_references: list = field(default_factory=list)
    # lumped parts at reference points (6 x 6, in the point's DOFs): a rigid body's mass and inertia
    # about the point (kg, kg*m^2), springs to ground (N/m, N*m/rad); name -> matrix, or a function of
    # the material giving it (a rigid block of the part's own material)
    lumped_masses: dict = field(default_factory=dict)
    lumped_springs: dict = field(default_factory=dict)
    # sensors and actuator ports the kind lays out (spec dataclasses; a file's own of the same name wins)
    default_sensors: list = field(default_factory=list)
    default_ports: list = field(default_factory=list)
    # a stage's characterisation (flexdesign.analysis.stage): platform reference, working and
    # constraint DOFs, pose range, published reference numbers; None for a part
    stage: dict | None = None
    # a guider's characterisation (flexdesign.analysis.guidance): guided reference, working and
    # constraint DOFs, working range; None for anything else
    guide: dict | None = None
    # closed-form values for the same part, printed beside the FE: name -> {value, unit, source}
    analytic: dict = field(default_factory=dict)

    def region(self, name: str, purpose: str) -> Region:
        if name not in self.regions:
            raise InputError(f"{purpose}: region {name!r} is not in the model; regions are "
                             f"{', '.join(sorted(self.regions)) or '(none)'}")
        region = self.regions[name]
        if len(region.nodes) == 0:
            raise InputError(f"{purpose}: region {name!r} has no nodes")
        return region
