"""``kind = "puu_limb"`` and ``kind = "puu3_stage"``: the Xiao & Li 3-PUU translational stage.

A limb (its own frame: x radial outwards, y tangential, z up, origin at the top of its base block):

* P — a prismatic flexure: two vertical leaves (``leaf_length``, ``leaf_thickness`` along x,
  ``leaf_width`` along y, ``leaf_spacing`` between their mid-planes) between the base block and the
  carriage (``block_height`` each, [leaf_spacing + leaf_thickness] long); the carriage translates
  along x, driven by the actuator port ``actuator`` (its local x = radial outwards);
* U U — a square rod (``rod_length``, ``rod_width``) rising from the carriage, inclined inwards by
  ``rod_angle`` from vertical, with a universal joint at each end: two circular notch pairs
  (``hinge_radius``, minimum ``hinge_thickness``), the first bending about y, the second about the
  rod-frame x axis, the pattern mirrored at the far end so that the two joints' axes are parallel
  (the condition for the platform to translate without rotating).

``puu_limb`` alone: base bottom clamped, the port held, reference ``tip`` rigid on the rod's far end.
``puu3_stage``: three limbs at 0, 120, 240 deg with their bases at ``base_radius``, the rods' far
ends tied to a rigid moving platform (``platform_mass`` kg, lumped; reference ``platform`` at the
centre of the rod ends), ports ``actuator1..3``, sensors ``X Y Z`` reading the platform's
translation at its centre.  The limb table is ``[limb]``.

Mesh: tet10 (the notch pairs are cut in two directions, which no extrusion gives), refined to half
the hinge thickness within a hinge radius of each neck and to the leaf thickness in the leaves.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import partial

import numpy as np

from ..errors import InputError
from ..inputs import FixSpec, PortSpec, ReferenceSpec, SensorSpec
from . import gmsh_mesh
from .layout import Part, StageLayout, merged
from ..reference_data import XIAO_HELIX
from .model import XYZ, Model, Region, Stage
from ..inputs.schema import REQUIRED, Field, Nested, Table
from .params import Params, angle, length, quantity
from .rigid import mass_matrix

MM = gmsh_mesh.MM


@dataclass(frozen=True)
class Limb:
    leaf_length: float
    leaf_thickness: float
    leaf_width: float
    leaf_spacing: float
    block_height: float
    rod_length: float
    rod_width: float
    rod_angle: float  # rad from vertical, inwards
    hinge_radius: float
    hinge_thickness: float

    @property
    def block_length(self) -> float:
        return self.leaf_spacing + self.leaf_thickness

    @property
    def rod_start(self) -> np.ndarray:
        return np.array([0.0, 0.0, self.leaf_length + self.block_height])

    @property
    def rod_axis(self) -> np.ndarray:
        return np.array([-math.sin(self.rod_angle), 0.0, math.cos(self.rod_angle)])

    @property
    def rod_end(self) -> np.ndarray:
        return self.rod_start + self.rod_length * self.rod_axis

    @property
    def notch_stations(self) -> list[float]:
        """Distances of the four notch pairs from the rod start along its axis (m)."""
        e = 1.5 * self.hinge_radius + self.rod_width / 2 * math.tan(self.rod_angle)
        gap = 2.5 * self.hinge_radius
        L = self.rod_length
        return [e, e + gap, L - 1.5 * self.hinge_radius - gap, L - 1.5 * self.hinge_radius]


LIMB_FIELDS = [
    length("leaf_length", doc="the prismatic joint's leaves (>= 2 leaf_thickness)"),
    length("leaf_thickness", doc="along x"),
    length("leaf_width", doc="along y"),
    length("leaf_spacing", doc="between the leaves' mid-planes (>= 3 leaf_thickness)"),
    length("block_height", doc="the base block and the carriage"),
    length("rod_length", doc="the U-U rod"),
    length("rod_width", doc="its square section"),
    angle("rod_angle", 45.0, "inclined inwards from vertical", minimum=0.0, maximum=math.radians(70)),
    length("hinge_radius", doc="the universal joints' notch radius"),
    length("hinge_thickness", doc="their minimum thickness (< 0.9 rod_width)"),
]
LIMB = Table("puu_limb", "a 3-PUU limb: leaf prismatic joint, rod with two notch universal joints", LIMB_FIELDS)
STAGE_LIMB = Table("limb", "the 3-PUU stage's limbs: puu_limb's parameters", LIMB_FIELDS)
STAGE = Table("puu3_stage", "the Xiao & Li 3-PUU stage: three puu limbs, a rigid platform", [
    length("base_radius", doc="the limbs' bases"),
    quantity("platform_mass", "mass", doc="the rigid platform (lumped)"),
    Field("limb", Nested(STAGE_LIMB), REQUIRED, "the limbs' parameters"),
])


def read_limb(raw: dict, kind: str | None = None, table: Table = LIMB) -> Limb:
    p = Params(table, raw, kind)
    kind = p.kind
    tp = p.get("leaf_thickness")
    limb = Limb(
        leaf_length=p.get("leaf_length", minimum=2 * tp, because="2 leaf_thickness"),
        leaf_thickness=tp,
        leaf_width=p.get("leaf_width"),
        leaf_spacing=p.get("leaf_spacing", minimum=3 * tp, because="3 leaf_thickness"),
        block_height=p.get("block_height"),
        rod_length=p.get("rod_length"),
        rod_width=p.get("rod_width"),
        rod_angle=p.get("rod_angle"),
        hinge_radius=p.get("hinge_radius"),
        hinge_thickness=p.get("hinge_thickness"),
    )
    p.done()
    if limb.hinge_thickness >= 0.9 * limb.rod_width:
        raise InputError(f"{kind}.hinge_thickness: must be < 0.9 x rod_width ({0.9 * limb.rod_width:g} m), "
                         f"got {limb.hinge_thickness:g} m")
    s = limb.notch_stations
    if s[2] - s[1] < 2.5 * limb.hinge_radius:
        need = s[1] + 2.5 * limb.hinge_radius + (limb.rod_length - s[2])
        raise InputError(f"{kind}.rod_length: the two universal joints overlap; must be >= {need:.4g} m "
                         f"for hinge_radius {limb.hinge_radius:g} m, got {limb.rod_length:g} m")
    if limb.rod_width / 2 * math.tan(limb.rod_angle) > limb.block_height:
        raise InputError(f"{kind}.block_height: the inclined rod's foot leaves the carriage; must be >= "
                         f"{limb.rod_width / 2 * math.tan(limb.rod_angle):.4g} m")
    return limb


# quadratic tetrahedra across each notch's minimum thickness and through each prismatic-joint leaf.
# Measured on geometry/puu_limb.toml (benchmarks/meshes.py), tip rotational stiffness k_rx at 2 / 3 / 4 / 6 across the neck:
# 27.814 / 27.540 / 27.479 / 27.445 N m/rad (90 k / 179 k / 316 k / 810 k DOFs; ~27.43 extrapolated, so
# 3 is within 0.4 %, 2 was 1.4 % stiff); two through the leaves changed nothing (27.813)
NECK_ELEMENTS = 3
LEAF_ELEMENTS = 1


def limb_model(limb: Limb, mesh_settings) -> Model:
    """One limb, tet10, in its own frame; regions ``base_bottom``, ``carriage``, ``rod_end``."""
    # long: one gmsh session: the OCC solid, its size fields, the mesh, the regions
    s = 1 / MM
    L, tp, w, d, hb = limb.leaf_length, limb.leaf_thickness, limb.leaf_width, limb.leaf_spacing, limb.block_height
    bl = limb.block_length
    neck = limb.hinge_thickness / NECK_ELEMENTS
    fine = mesh_settings.size or neck
    scale = fine / neck
    leaf_size = min(tp / LEAF_ELEMENTS, limb.hinge_thickness) * scale
    coarse = max(fine, min(limb.rod_width, hb, w) / 2 * scale)
    with gmsh_mesh.session("puu_limb") as gmsh:
        occ = gmsh.model.occ
        vols = [occ.addBox(-bl / 2 * s, -w / 2 * s, -hb * s, bl * s, w * s, hb * s),  # base
                occ.addBox(-bl / 2 * s, -w / 2 * s, L * s, bl * s, w * s, hb * s)]  # carriage
        for x in (-d / 2, d / 2):
            vols.append(occ.addBox((x - tp / 2) * s, -w / 2 * s, 0, tp * s, w * s, L * s))
        a, R, t = limb.rod_width, limb.hinge_radius, limb.hinge_thickness
        # the rod in its own frame (axis z, from below the carriage top so that it fuses), then tilted
        foot = a / 2 * math.tan(limb.rod_angle) + 1e-4
        rod = occ.addBox(-a / 2 * s, -a / 2 * s, -foot * s, a * s, a * s, (limb.rod_length + foot) * s)
        cutters = []
        for k, station in enumerate(limb.notch_stations):
            about_y = k in (0, 3)  # joints mirrored: axes y, x' at the foot; x', y at the top
            for side in (1, -1):
                off = side * (t / 2 + R)
                if about_y:
                    cutters.append((3, occ.addCylinder(off * s, -a * s, station * s, 0, 2 * a * s, 0, R * s)))
                else:
                    cutters.append((3, occ.addCylinder(-a * s, off * s, station * s, 2 * a * s, 0, 0, R * s)))
        rod_cut, _ = occ.cut([(3, rod)], cutters)
        occ.rotate(rod_cut, 0, 0, 0, 0, 1, 0, -limb.rod_angle)
        occ.translate(rod_cut, *(limb.rod_start * s))
        fused, _ = occ.fuse([(3, v) for v in vols[:1]], [(3, v) for v in vols[1:]] + rod_cut)
        occ.synchronize()
        gmsh.model.addPhysicalGroup(3, [t_ for _, t_ in fused], name="limb")
        f = gmsh.model.mesh.field
        centres = [limb.rod_start + st * limb.rod_axis for st in limb.notch_stations]
        pts = [occ.addPoint(*(c * s)) for c in centres]
        occ.synchronize()
        dist = f.add("Distance")
        f.setNumbers(dist, "PointsList", pts)
        grade = f.add("Threshold")
        f.setNumber(grade, "InField", dist)
        f.setNumber(grade, "SizeMin", fine * s)
        f.setNumber(grade, "SizeMax", coarse * s)
        f.setNumber(grade, "DistMin", (R + t / 2) * s)
        f.setNumber(grade, "DistMax", (3 * R + a) * s)
        leaves = f.add("Box")
        f.setNumber(leaves, "VIn", leaf_size * s)
        f.setNumber(leaves, "VOut", coarse * s)
        for key, v in (("XMin", -d / 2 - tp), ("XMax", d / 2 + tp), ("YMin", -w), ("YMax", w), ("ZMin", -tp),
                       ("ZMax", L + tp)):
            f.setNumber(leaves, key, v * s)
        both = f.add("Min")
        f.setNumbers(both, "FieldsList", [grade, leaves])
        f.setAsBackgroundMesh(both)
        gmsh.option.setNumber("Mesh.MeshSizeExtendFromBoundary", 0)
        gmsh.option.setNumber("Mesh.MeshSizeFromPoints", 0)
        # at least each neck's minimum-thickness slab (t x min(a, 2R) x 2R) at the neck size
        neck_tets = 4 * 6 * t * min(a, 2 * R) * 2 * R / fine**3
        leaf_tets = 2 * 6 * tp * w * L / leaf_size**3  # and both leaves at the leaf size (the Box field)
        gmsh_mesh.generate(gmsh, coarse * s, mesh_settings.order, "tet", size_min_mm=fine * s / 2,
                           optimize_high_order=mesh_settings.optimize_high_order,
                           elements_at_least=neck_tets + leaf_tets,
                           size_from="mesh.size" if mesh_settings.size else f"puu_limb.hinge_thickness / {NECK_ELEMENTS}")
        model = gmsh_mesh.extract_valid(gmsh)
    P = model.mesh.points
    eps = 1e-6 * limb.rod_length
    along = (P - limb.rod_start) @ limb.rod_axis
    in_carriage = (P[:, 2] >= L - eps) & (P[:, 2] <= L + hb + eps) & (np.abs(P[:, 0]) <= bl / 2 + eps)
    model.regions["base_bottom"] = Region("base_bottom", np.flatnonzero(np.abs(P[:, 2] + hb) < eps))
    model.regions["carriage"] = Region("carriage", np.flatnonzero(in_carriage))
    model.regions["rod_end"] = Region("rod_end", np.flatnonzero(np.abs(along - limb.rod_length) < eps))
    model.mesh_info |= {"size_m": fine, "neck_size_m": fine, "leaf_size_m": leaf_size, "coarse_size_m": coarse,
                        "element_choice": "tet10 (notches cut in two directions)"}
    return model


def build_limb(raw: dict, mesh_settings, source_dir):
    limb = read_limb(raw)
    if mesh_settings.element == "hex":
        raise InputError("mesh.element: puu_limb is meshed with tet10 only; remove element = \"hex\"")
    model = limb_model(limb, mesh_settings)
    model.description = _describe(limb, "3-PUU limb")
    model.default_references = [ReferenceSpec("actuator", "carriage", "rigid", _carriage_centre(limb)),
                                ReferenceSpec("tip", "rod_end", "rigid", tuple(limb.rod_end))]
    model.default_ports = [PortSpec("actuator", "actuator")]
    model.default_fixes = [FixSpec(dofs=(0, 1, 2), region="base_bottom"), FixSpec(dofs=(0,), reference="actuator")]
    return model


def stage_layout(raw: dict, mesh_settings, source_dir) -> StageLayout:
    """Three identical limbs (one reduction) at 0, 120, 240 deg, their rod ends tied to the platform,
    their carriages to the actuators."""
    p = Params(STAGE, raw)
    table = raw.get("limb")
    if not isinstance(table, dict):
        raise InputError("puu3_stage.limb: missing (allowed a [limb] table of puu_limb parameters)")
    p.used.add("limb")
    limb = read_limb(table, "puu3_stage.limb", STAGE_LIMB)
    base_radius = p.get("base_radius")
    mass = p.get("platform_mass")
    p.done()
    top_radius = base_radius - limb.rod_length * math.sin(limb.rod_angle)
    if top_radius < limb.rod_width:
        raise InputError(f"puu3_stage.base_radius: the rods would cross at the centre; got {base_radius:g} m "
                         f"(allowed >= {limb.rod_length * math.sin(limb.rod_angle) + limb.rod_width:.4g} m)")
    if mesh_settings.element == "hex":
        raise InputError("mesh.element: puu3_stage is meshed with tet10 only; remove element = \"hex\"")
    key = f"puu_limb {limb!r} at {mesh_settings.size!r} m, order {mesh_settings.order}"
    parts, ports, fixes = [], [], []
    centre = (0.0, 0.0, float(limb.rod_end[2]))
    references = [ReferenceSpec("platform", "", "rigid", centre)]
    for i in range(3):
        phi = 2 * math.pi * i / 3
        radial = np.array([math.cos(phi), math.sin(phi), 0.0])
        tangential = np.array([-math.sin(phi), math.cos(phi), 0.0])
        name = f"actuator{i + 1}"
        part = Part(f"limb{i + 1}", key, partial(_limb_part, limb, mesh_settings),
                    np.column_stack([radial, tangential, [0.0, 0.0, 1.0]]), base_radius * radial,
                    {"rod_end": "platform", "carriage": name})
        parts.append(part)
        references.append(ReferenceSpec(name, "", "rigid", tuple(part.placed_point(_carriage_centre(limb))),
                                        (tuple(radial), tuple(tangential), (0.0, 0.0, 1.0))))
        ports.append(PortSpec(name, name))
        fixes.append(FixSpec(dofs=(0,), reference=name))
    sensors = [SensorSpec(n, "platform", centre, tuple(np.eye(3)[k])) for k, n in enumerate("XYZ")]
    # the platform: a lumped rigid body (mass, and a disc's inertia at the rod ends' radius)
    r = top_radius
    masses = {"platform": mass_matrix(mass, np.diag([mass * r**2 / 4] * 2 + [mass * r**2 / 2]), np.zeros(3))}
    # the Xiao & Li helix: radius 500 um, height 400 um -> +-500 um in x and y, 400 um in z
    stage = Stage(platform="platform", motion=XYZ, pose_range=(XIAO_HELIX["radius_m"], XIAO_HELIX["radius_m"],
                                                               XIAO_HELIX["height_m"]))
    description = _describe(limb, f"3-PUU stage, bases at {base_radius * 1e3:g} mm, platform {mass:g} kg")
    size = mesh_settings.size or limb.hinge_thickness / NECK_ELEMENTS
    return StageLayout(parts, references, fixes, masses, {}, sensors, ports, stage, description,
                       {"size_m": size, "element_choice": "tet10 (notches cut in two directions); platform rigid"})


def build_stage(raw: dict, mesh_settings, source_dir):
    return merged(stage_layout(raw, mesh_settings, source_dir))


def _carriage_centre(limb: Limb) -> tuple:
    return (0.0, 0.0, limb.leaf_length + limb.block_height / 2)


def _limb_part(limb: Limb, mesh_settings) -> Model:
    """A stage limb in its own frame: interfaces ``carriage`` (the actuator's) and ``rod_end`` (the
    platform's), the base clamped."""
    model = limb_model(limb, mesh_settings)
    model.default_references = [ReferenceSpec("carriage", "carriage", "rigid", _carriage_centre(limb)),
                                ReferenceSpec("rod_end", "rod_end", "rigid", tuple(limb.rod_end))]
    model.default_fixes = [FixSpec(dofs=(0, 1, 2), region="base_bottom")]
    return model


def _describe(limb: Limb, what: str) -> str:
    return (f"{what}: P leaves {limb.leaf_length * 1e3:g} x {limb.leaf_thickness * 1e3:g} mm, rod "
            f"{limb.rod_length * 1e3:g} mm at {math.degrees(limb.rod_angle):.3g} deg, U notches R "
            f"{limb.hinge_radius * 1e3:g} t {limb.hinge_thickness * 1e3:g} mm, tet10")
