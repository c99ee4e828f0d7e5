"""``kind = "notch_guider"``: the notch-hinge alternative to the flexure diaphragm, same footprint.

``struts`` radial struts (>= 3, equally spaced) from ``boss_radius`` to ``outer_radius``, each a bar
of ``strut_height`` (along z) and ``strut_width`` (tangential) with a circular notch pair (``hinge_radius``,
minimum ``hinge_thickness``, axis tangential) near each end.  Each strut is a two-hinge link: the
boss end moves along z with the strut swinging about its two hinges, while x, y (strut axial) and
rotation about z (strut bending in its wide direction) stay stiff; tilts twist the hinges.  That is
the layout designers use when they replace a diaphragm by notch hinges (e.g. the tripod and
3-strut Z-tilt guides of the nanopositioning literature): it keeps the diaphragm's freedoms (Z,
theta_x, theta_y free; x, y, theta_z constrained) with the fewest hinges, and each strut can be wire-cut.
Four struts (the default) make the two tilt axes equal, as the diaphragm's are.

The boss is rigid (a lumped rigid body of the boss disc's mass and inertia: ``boss_thickness``
[strut_height], the guider's own material) and the struts' outer ends are clamped: the rim and the
boss are blocks, not flexures.  Mid-plane z = strut_height / 2; reference ``boss`` at the boss's top
centre, as for ``diaphragm_guider``.  Optional ``hinge_offset`` [1.5 x hinge_radius]: notch centre
distance from each strut end.  Optional ``hinge_thickness_errors`` [zeros]: 2 x ``struts`` lengths,
each notch's deviation from ``hinge_thickness`` (inner then outer notch of strut 1, 2, ...), the
scatter of a wire-cut part for tolerance studies.  The nominal mesh is morphed (the neck scaled in
height, smoothly back to the drawing within one hinge radius), so a perturbed part has the same mesh
topology as the nominal one and its parasitic motions are not buried in meshing noise.  ``stroke``
[the Li stage's +- 80 um, 120 urad, 120 urad]: the working range of ``guidance.full_stroke``.

Regions: volume ``struts``; faces ``strut_inner_ends``, ``strut_outer_ends``.  Beside the FE:
k_z = n 2 K / l^2 (n two-hinge struts, hinge stiffness K from the exact 1-D integral of the notch,
l the hinge-centre distance; rigid bar between the hinges).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..formulas import ClosedForm
from ..formulas.hinges import Profile, compliance_exact
from ..inputs import FixSpec, ReferenceSpec
from . import gmsh_mesh, params, planar
from .compose import place, radial_frames
from .extrude import Segment, extrude, nodes_where
from .model import Model, Region
from .params import Params, integer, length, stroke_field
from ..inputs.schema import Field, ListOf, Quantity, Table


@dataclass(frozen=True)
class Guider:
    outer_radius: float
    boss_radius: float
    struts: int
    strut_width: float
    strut_height: float
    hinge_radius: float
    hinge_thickness: float
    hinge_offset: float
    boss_thickness: float
    hinge_thickness_errors: tuple = ()

    @property
    def hinge_distance(self) -> float:
        return self.outer_radius - self.boss_radius - 2 * self.hinge_offset


FIELDS = [
    length("outer_radius", doc="the struts' outer (clamped) ends"),
    length("boss_radius", doc="the struts' inner ends, on the rigid boss (<= 0.9 outer_radius)"),
    integer("struts", 4, "radial two-hinge struts, equally spaced", minimum=3, maximum=12),
    length("strut_width", doc="tangential"),
    length("strut_height", doc="along z"),
    length("hinge_radius", doc="the notches' radius"),
    length("hinge_thickness", doc="the notches' minimum thickness (<= 0.9 strut_height)"),
    length("hinge_offset", None, "notch centre from each strut end (>= 1.05 hinge_radius)",
           default_doc="1.5 hinge_radius"),
    length("boss_thickness", None, "the rigid boss disc's thickness (its lumped mass)", default_doc="strut_height"),
    Field("hinge_thickness_errors", ListOf(Quantity("length")), None,
          "2 x struts deviations from hinge_thickness (inner then outer notch of strut 1, 2, ...; within "
          "+-hinge_thickness / 2): a wire-cut part's scatter", default_doc="zeros"),
]
PARAMETERS = Table("notch_guider", "radial two-hinge struts around a rigid boss (the diaphragm's alternative)",
                   FIELDS + [stroke_field()])
GEOMETRY = Table("notch_guider", "the stage's notch guider: notch_guider's parameters", FIELDS)


def read(raw: dict, table: Table = GEOMETRY, p: Params | None = None) -> Guider:
    p = p or Params(table, raw)
    a = p.get("outer_radius")
    b = p.get("boss_radius", maximum=a * 0.9, because="0.9 outer_radius")
    n = p.get("struts")
    w = p.get("strut_width")
    H = p.get("strut_height", maximum=a - b, because="outer_radius - boss_radius: a strut no taller than it is long")
    R = p.get("hinge_radius")
    t = p.get("hinge_thickness", maximum=0.9 * H, because="0.9 strut_height")
    off = p.get("hinge_offset", 1.5 * R, minimum=R * 1.05, because="1.05 hinge_radius")
    T = p.get("boss_thickness", H)
    errors = p.signed_lengths("hinge_thickness_errors", 2 * n, limit=0.5 * t)
    if table is GEOMETRY:
        p.done()
    g = Guider(a, b, n, w, H, R, t, off, T, errors)
    if n * w > 0.8 * 2 * math.pi * b:
        raise InputError(f"notch_guider.strut_width / boss_radius: {n} struts of {w:g} m crowd a boss of radius "
                         f"{b:g} m; need strut_width <= {0.8 * 2 * math.pi * b / n:.4g} m or boss_radius >= "
                         f"{n * w / (0.8 * 2 * math.pi):.4g} m")
    if g.hinge_distance < 2 * R:
        raise InputError(f"notch_guider.hinge_radius: the two notches of a strut overlap; need outer_radius - "
                         f"boss_radius >= 2 hinge_offset + 2 hinge_radius ({2 * off + 2 * R:g} m), got {a - b:g} m")
    return g


def strut_model(g: Guider, mesh_size: float | None) -> Model:
    """One strut in its own frame: x radial (boss_radius .. outer_radius), y = z height, z tangential."""
    # four quadratic elements across the neck (as notch_hinge): k_z of geometry/notch_guider.toml 574.44,
    # 574.33, 574.32 kN/m at x1, x0.7, x0.5 of it, modes within 0.01 % (benchmarks/default_meshes.py; while
    # the midside nodes sat on the chords of the notch arcs, which thicken the neck, t/4 was 0.8 % stiff)
    fine = mesh_size or g.hinge_thickness / 4
    # a coarser (finer) size than the default coarsens (refines) the whole strut, not only the necks: the
    # bar and the layers across the width set most of the nodes, and a convergence check needs fewer
    refinement = fine / (g.hinge_thickness / 4)
    coarse = max(fine, g.strut_height / 3 * refinement)
    with gmsh_mesh.session("notch_guider") as gmsh:
        shapes = planar.Shapes(gmsh)
        a, b, H = g.outer_radius, g.boss_radius, g.strut_height
        bar = shapes.rect(b, a, 0.0, H)
        centres = [np.array([b + g.hinge_offset, H / 2]), np.array([a - g.hinge_offset, H / 2])]
        shapes.add("struts", shapes.notch(bar, centres, np.array([1.0, 0.0]), g.hinge_radius, g.hinge_thickness))
        layers = int(np.clip(math.ceil(g.strut_width / (2 * g.hinge_thickness) / refinement),
                             2 if refinement <= 1 else 1, 8))  # one layer only in a coarser-than-default level
        points2d, quads, names = shapes.mesh({}, coarse, fine, g.hinge_radius, g.hinge_thickness, "the strut profile",
                                             layers * g.struts,
                                             "mesh.size" if mesh_size else "notch_guider.hinge_thickness / 4")
    model = extrude(points2d, quads, names, [Segment(-g.strut_width / 2, g.strut_width / 2, layers, ("struts",))])
    eps = 1e-6 * g.outer_radius
    for name, x0 in (("strut_inner_ends", g.boss_radius), ("strut_outer_ends", g.outer_radius)):
        model.regions[name] = Region(name, nodes_where(model, lambda x, y, z: np.abs(x - x0) < eps))
    model.mesh_info |= {"size_m": fine, "neck_size_m": fine, "coarse_size_m": coarse, "width_layers": layers}
    return model


def build_guider(g: Guider, mesh_size: float | None, z0: float = 0.0) -> Model:
    """The guider's struts placed at their angles, bottom at ``z0``; faces named, boss lumped (not referenced)."""
    strut = strut_model(g, mesh_size)
    frames = radial_frames(g.struts)
    model = place(strut, frames, [np.array([0.0, 0.0, z0])] * g.struts)
    if any(g.hinge_thickness_errors):
        _morph_necks(model.mesh.points, strut.mesh.n_nodes, g, z0)
    model.description = (f"notch guider: {g.struts} radial struts {g.boss_radius * 1e3:g}-{g.outer_radius * 1e3:g} mm, "
                         f"{g.strut_width * 1e3:g} x {g.strut_height * 1e3:g} mm, notches R {g.hinge_radius * 1e3:g} mm "
                         f"t {g.hinge_thickness * 1e3:g} mm, rigid boss, hex20 extruded")
    return model


def _morph_necks(points: np.ndarray, per_strut: int, g: Guider, z0: float):
    """Scale each notch's neck by (t + error) / t about the strut's mid-height, with a cosine blend to
    the drawing at one hinge radius from the notch centre (in place; copy k of the strut is rows
    k n .. (k+1) n, as :func:`place` lays them out)."""
    centres = (g.boss_radius + g.hinge_offset, g.outer_radius - g.hinge_offset)
    mid = z0 + g.strut_height / 2
    for k in range(g.struts):
        rows = slice(k * per_strut, (k + 1) * per_strut)
        phi = 2 * math.pi * k / g.struts
        radial = points[rows, 0] * math.cos(phi) + points[rows, 1] * math.sin(phi)
        scale = np.ones(per_strut)
        for j, centre in enumerate(centres):
            s = np.abs(radial - centre) / g.hinge_radius
            blend = np.where(s < 1.0, 0.5 * (1 + np.cos(np.pi * np.minimum(s, 1.0))), 0.0)
            scale += blend * g.hinge_thickness_errors[2 * k + j] / g.hinge_thickness
        moved = np.flatnonzero(scale != 1.0) + k * per_strut  # the rest stay bit for bit
        points[moved, 2] = mid + (points[moved, 2] - mid) * scale[moved - k * per_strut]


def boss_mass(g: Guider, density: float) -> np.ndarray:
    """6x6 rigid-body mass of the boss disc about its top centre (kg, kg*m^2)."""
    from .rigid import disc_mass_matrix

    return disc_mass_matrix(density, g.boss_radius, g.boss_thickness, about_z=g.boss_thickness / 2)


def build(raw: dict, mesh_settings, source_dir):
    p = Params(PARAMETERS, raw)
    g = read(raw, PARAMETERS, p)
    guide = params.guide(p)
    p.done()
    if mesh_settings.element == "tet":
        raise InputError("mesh.element: notch_guider is meshed with extruded hex20 only; remove element = \"tet\"")
    model = build_guider(g, mesh_settings.size)
    top = g.strut_height / 2 + g.boss_thickness / 2
    model.default_fixes = [FixSpec(dofs=(0, 1, 2), region="strut_outer_ends")]
    model.default_references = [ReferenceSpec("boss", "strut_inner_ends", "rigid", (0.0, 0.0, top))]
    model.lumped_masses = {"boss": lambda material: boss_mass(g, material.density)}
    model.guide = guide
    model.analytic = {"z_stiffness_two_hinge_struts": ClosedForm(
        formula="k_z = n 2 K / l^2 (two-hinge struts, K exact 1-D notch integral, rigid bar, l hinge distance)",
        unit="N/m", compute=lambda m: g.struts * 2 * hinge_stiffness(g, m.youngs_modulus) / g.hinge_distance**2,
        fe_stiffness=("boss", 2))}
    return model


def hinge_stiffness(g: Guider, youngs_modulus: float) -> float:
    """Rotational stiffness (N*m/rad) of one notch from the exact 1-D beam integral."""
    profile = Profile("circular", g.hinge_radius, g.hinge_thickness)
    return 1 / compliance_exact(profile, g.strut_width, youngs_modulus)["rz_moment"]
