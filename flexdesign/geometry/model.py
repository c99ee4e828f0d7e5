"""What every geometry kind produces: a volume mesh with named regions, in metres."""

from __future__ import annotations

from dataclasses import dataclass, field


from ..errors import InputError
from ..fe.mesh import Mesh, Region


@dataclass(frozen=True)
class Motion:
    """Which of a reference's six DOFs (x y z rx ry rz = 0..5) a mechanism lets move (``working``: the
    pose it is driven in) and which it must hold (``constraint``)."""

    working: tuple
    constraint: tuple


Z_TILT = Motion(working=(2, 3, 4), constraint=(0, 1, 5))  # z, theta_x, theta_y free; x, y, theta_z held
XYZ = Motion(working=(0, 1, 2), constraint=(3, 4, 5))  # a translational stage


@dataclass(frozen=True)
class Stage:
    """A stage's characterisation (:mod:`flexdesign.analysis.stage`): its platform reference, the
    motion, the pose range (+- per working DOF, SI) and the published numbers to set beside the FE
    (:data:`flexdesign.reference_data.PAPERS`), or None."""

    platform: str
    motion: Motion
    pose_range: tuple
    paper: dict | None = None


@dataclass(frozen=True)
class Guide:
    """A guider's characterisation (:mod:`flexdesign.analysis.guidance`): the guided reference, its
    working range (+- z m, theta_x, theta_y rad)."""

    reference: str
    stroke: tuple
    motion: Motion = Z_TILT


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
    stage: Stage | None = None  # a stage's characterisation; None for a part
    guide: Guide | None = None  # a guider's; None for anything else
    # closed-form values for the same part, printed beside the FE: name -> {value, unit, source}
    analytic: dict = field(default_factory=dict)
    cad: list = field(default_factory=list)  # its solids for CAD out (geometry.cad.Piece), while cad.capturing

    def region(self, name: str, purpose: str) -> Region:
        if name not in self.regions:
            raise InputError(f"{purpose}: region {name!r} is not in the model; regions are "
                             f"{', '.join(sorted(self.regions)) or '(none)'}")
        region = self.regions[name]
        if len(region.nodes) == 0:
            raise InputError(f"{purpose}: region {name!r} has no nodes")
        return region
