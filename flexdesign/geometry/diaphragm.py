"""``kind = "diaphragm_guider"``: the monolithic circular flexure diaphragm of the Li et al. stage.

A central boss (the movable part's seat), a thin membrane from ``boss_radius`` to ``outer_radius``
cut by through slots that leave compliant beams, and an outer rim (clamped).  All three are centred
on the membrane mid-plane (z = thickness / 2); z is the axis.

Parameters (lengths; defaults in brackets):

* ``outer_radius`` — the membrane's clamped edge (inner radius of the rim);
* ``boss_radius``; ``thickness`` — membrane;
* ``boss_thickness`` [10 x thickness], ``rim_thickness`` [10 x thickness], ``rim_width``
  [outer_radius / 8];
* ``pattern`` — ``"arc"`` (concentric rings of ``beams`` arc slots, each ring turned by half a pitch
  against the next, so that the strips between rings become curved beams joined by radial
  bridges), ``"spiral"`` (``beams`` Archimedean spiral slots sweeping ``spiral_sweep`` [270 deg]),
  or ``"none"`` (a plain annular plate: Kirchhoff's closed form is printed beside the FE);
* ``beams`` (>= 3), ``slot_width``; for ``arc``: ``rings`` [2] and ``bridge_width`` (the land
  between two slots of a ring, [the strip width]);
* ``thickness_wedge`` [["0 m", "0 m"]] — a machining error for tolerance studies: the membrane's
  thickness changes linearly across the part, by the two values at (outer_radius, 0) and (0,
  outer_radius) (a lapped or pocket-milled membrane whose floor is tilted).  The nominal mesh is
  morphed about the mid-plane, so the perturbed part keeps the nominal mesh topology and its
  parasitic motions are not buried in meshing noise;
* ``stroke`` [["80 um", "120 urad", "120 urad"]] — the working range (+- z, theta_x, theta_y) over
  which ``results.json`` ``guidance.full_stroke`` reports the peak stress (see
  :mod:`flexdesign.analysis.guidance`).

Regions: volumes ``boss``, ``membrane``, ``rim``; faces ``boss_top``, ``boss_bottom``,
``rim_outer``, ``rim_top``, ``rim_bottom``.  Defaults supplied: the rim's outer face is clamped
(unless the file has ``[[fix]]``), and the reference ``boss`` is rigidly tied to ``boss_top``.

Mesh (default ``element = "hex"``): the plan is meshed with quadrilaterals (curved onto the circles and
slot outlines) and extruded into hex20, four layers through the membrane graded towards its faces, boss and
rim layers growing x2 away from it, the plan graded to the membrane's junctions with boss and rim
(re-entrant corners, where the stiffness converges slowest) and to a quarter of the slot width at the
slots' rounded ends.  ``[mesh] size`` scales it (:class:`HexSizes`: all of it when finer than the default,
the plan when coarser).  Refined x0.8 and x0.65, the 40 mm arc diaphragm's default is within 0.55 % of
the extrapolated value in every stiffness and first mode (k_z 0.21 %, f1 0.16 %; benchmarks/default_meshes.py).
``element = "tet"``: tet10 no larger than the membrane thickness and two-thirds of the slot width: on
the 40 mm arc diaphragm (1 mm membrane) 299 k DOFs and k_z 1.4 % above the extrapolated value, where the
hex default has 152 k DOFs and 0.21 %.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..memory import assembly_bytes, check_memory
from ..inputs import FixSpec, ReferenceSpec
from ..inputs.schema import Field, Quantity, Table, Vector
from . import gmsh_mesh, params, watchdog
from .model import Region
from .params import Params, angle, choice, integer, length, stroke_field

MM = gmsh_mesh.MM
# layers through the membrane, graded towards both faces: the membrane's junctions with boss and rim are
# re-entrant corners at its faces (a singular stress), where the compliance converges slowest.  The face
# layers are thickness / FACE_LAYER_DIVISOR (so 1/6, 1/3, 1/3, 1/6 of it), the boss and rim layers grow
# x2 away from them.  Uniform halves (two layers, the boss and rim starting at the membrane thickness) left
# the 40 mm arc diaphragm's k_z 1.1 % stiff; this takes it to 0.36 % (x0.7 / x0.5 refinement) for 1.8x the
# DOFs, where refining the plan at the junctions as much cost 3-4x (the junction circles are long)
FACE_LAYER_DIVISOR = 6
# default plan: elements across the membrane's radial width and across each beam.  Finer plans (14 and 4)
# moved the 40 mm arc diaphragm's k_rz and first modes < 0.1 % (measured before the boundary nodes were
# put on the curves)
RADIAL_ELEMENTS = 10
BEAM_ELEMENTS = 2
# plan size at the slots' rounded ends / slot width: coarser, gmsh's full-quad mesher folded quads at the tips
# (extrude.mesh_plan_quads then meshes again another way, with more DOFs); at 0.5 the 40 mm arc diaphragm still
# folded at four plan sizes of ten between 0.7 and 1.5 mm, at 0.25 at none (the Li stage's guider neither)
TIP_SIZE_FRACTION = 0.25


@dataclass(frozen=True)
class Diaphragm:
    outer_radius: float
    boss_radius: float
    thickness: float
    boss_thickness: float
    rim_thickness: float
    rim_width: float
    pattern: str
    beams: int
    slot_width: float
    rings: int
    bridge_width: float
    spiral_sweep: float
    thickness_wedge: tuple = (0.0, 0.0)

    @property
    def ring_radii(self) -> list[float]:
        pitch = (self.outer_radius - self.boss_radius) / (self.rings + 1)
        return [self.boss_radius + pitch * (k + 1) for k in range(self.rings)]

    @property
    def strip_width(self) -> float:
        """Radial width of the beams between slot rings (arc pattern)."""
        return (self.outer_radius - self.boss_radius) / (self.rings + 1) - self.slot_width


FIELDS = [
    length("outer_radius", doc="the membrane's clamped edge (the rim's inner radius)"),
    length("boss_radius", doc="the central boss (< outer_radius)"),
    length("thickness", doc="the membrane's thickness (< outer_radius - boss_radius)"),
    length("boss_thickness", None, "the boss's thickness (>= thickness)", default_doc="10 thickness"),
    length("rim_thickness", None, "the rim's thickness (>= thickness)", default_doc="10 thickness"),
    length("rim_width", None, "the rim's radial width", default_doc="outer_radius / 8"),
    choice("pattern", ("arc", "spiral", "none"), "arc", "the slots: concentric arcs, spirals, or none (a plain plate)"),
    integer("beams", 3, "slots per ring (arc) or spirals", minimum=3, maximum=64),
    length("slot_width", None, "the slots' width", default_doc="(outer_radius - boss_radius) / 20"),
    integer("rings", 2, "arc: rings of slots", minimum=1, maximum=12),
    length("bridge_width", None, "arc: the land between two slots of a ring", default_doc="the strip width"),
    angle("spiral_sweep", 270.0, "spiral: the angle each slot sweeps", minimum=math.radians(30),
          maximum=math.radians(1080)),
    Field("thickness_wedge", Vector(Quantity("length"), 2), None,
          "a tilted membrane floor: the thickness change at (outer_radius, 0) and (0, outer_radius) (tolerance "
          "studies; within +-thickness / 4)", default_doc="no wedge"),
]
PARAMETERS = Table("diaphragm_guider", "boss + slotted membrane + clamped rim (the Li et al. guider)",
                   FIELDS + [stroke_field()])
GEOMETRY = Table("diaphragm", "the stage's diaphragm guider: diaphragm_guider's parameters", FIELDS)


def read(raw: dict, table: Table = GEOMETRY, p: Params | None = None) -> Diaphragm:
    p = p or Params(table, raw)
    a = p.get("outer_radius")
    b = p.get("boss_radius", maximum=a, because="outer_radius")
    if b >= a:
        raise InputError(f"{p.kind}.boss_radius: got {b:g} m (allowed < outer_radius = {a:g} m)")
    t = p.get("thickness", maximum=(a - b), because="outer_radius - boss_radius")
    pattern = p.get("pattern")
    beams = p.get("beams")
    slot = p.get("slot_width", (a - b) / 20 if pattern != "none" else 1.0)
    rings = p.get("rings")
    g0 = dict(outer_radius=a, boss_radius=b, thickness=t,
              boss_thickness=p.get("boss_thickness", 10 * t, minimum=t, because="thickness"),
              rim_thickness=p.get("rim_thickness", 10 * t, minimum=t, because="thickness"),
              rim_width=p.get("rim_width", a / 8), pattern=pattern, beams=beams, slot_width=slot,
              rings=rings, bridge_width=0.0, spiral_sweep=p.get("spiral_sweep"))
    strip = (a - b) / (rings + 1) - slot
    bridge = p.get("bridge_width", max(strip, slot)) if pattern == "arc" else 0.0
    wedge = p.signed_lengths("thickness_wedge", 2, limit=0.25 * t)
    if p.table is GEOMETRY:
        p.done()
    g = Diaphragm(**{**g0, "bridge_width": bridge, "thickness_wedge": wedge})
    validate(g)
    return g


def validate(g: Diaphragm):
    """Slots must stay inside the membrane, clear of the boss, the rim and each other."""
    kind = "diaphragm_guider"
    if g.pattern == "none":
        return
    if g.pattern == "arc":
        max_slot = (g.outer_radius - g.boss_radius) / (g.rings + 1)
        if g.strip_width <= 0.1 * max_slot:
            raise InputError(f"{kind}.slot_width: {g.slot_width:g} m leaves no beams between {g.rings} slot rings; "
                             f"must be < {0.9 * max_slot:g} m (or fewer rings)")
        r0 = g.ring_radii[0]
        # angular length of one slot (centre line, between its rounded ends) on the innermost ring
        span = 2 * math.pi * r0 / g.beams - g.bridge_width - g.slot_width
        if span <= g.slot_width:
            limit = 2 * math.pi * r0 / g.beams - 2 * g.slot_width
            raise InputError(f"{kind}.bridge_width: {g.bridge_width:g} m leaves no slot on the inner ring "
                             f"(radius {r0:g} m, {g.beams} beams); must be < {limit:g} m")
    else:  # spiral
        r_in, r_out = _spiral_radii(g)
        pitch = (r_out - r_in) * (2 * math.pi / g.beams) / g.spiral_sweep
        if pitch <= 2 * g.slot_width:
            max_sweep = (r_out - r_in) * (2 * math.pi / g.beams) / (2 * g.slot_width)
            raise InputError(f"{kind}.spiral_sweep: {math.degrees(g.spiral_sweep):.4g} deg makes neighbouring spiral "
                             f"slots overlap ({g.beams} beams, slot_width {g.slot_width:g} m); must be < "
                             f"{math.degrees(max_sweep):.4g} deg")


def _spiral_radii(g):
    margin = 1.5 * g.slot_width
    r_in, r_out = g.boss_radius + margin, g.outer_radius - margin
    if r_out - r_in <= 2 * g.slot_width:
        raise InputError(f"diaphragm_guider.slot_width: {g.slot_width:g} m is too wide for the membrane "
                         f"({g.outer_radius - g.boss_radius:g} m); must be < {(g.outer_radius - g.boss_radius) / 5:g} m")
    return r_in, r_out


def default_sizes(g: Diaphragm, requested: float | None) -> tuple[float, float, str]:
    """(membrane size, coarse size, note) in m."""
    fine = g.thickness
    if g.pattern != "none":
        fine = min(fine, g.slot_width / 1.5, (g.strip_width if g.pattern == "arc" else fine) / 1.5)
    note = ""
    if requested is not None:
        if requested > fine * 1.0001 and requested > g.thickness:
            note = (f"mesh size {requested:g} m refined to {min(requested, g.thickness):g} m in the membrane "
                    "(at least one quadratic element through its thickness)")
        fine = min(requested, max(fine, g.thickness)) if requested > g.thickness else requested
    coarse = max(fine, min(g.boss_thickness, g.rim_thickness, g.rim_width, g.boss_radius) / 3)
    return fine, coarse, note


def build(raw: dict, mesh_settings, source_dir):
    p = Params(PARAMETERS, raw)
    g = read(raw, PARAMETERS, p)
    guide = params.guide(p)
    p.done()
    element = mesh_settings.element or "hex"
    if element == "hex":
        model = build_hex(g, mesh_settings)
    else:
        model = _build_tet(g, mesh_settings)
        morph_wedge(model.mesh.points, g)
    zc = g.thickness / 2
    model.default_fixes = [FixSpec(dofs=(0, 1, 2), region="rim_outer")]
    model.default_references = [ReferenceSpec("boss", "boss_top", "rigid", (0.0, 0.0, zc + g.boss_thickness / 2))]
    model.analytic = analytic_values(g)
    model.guide = guide
    return model


@dataclass(frozen=True)
class HexSizes:
    """The extruded mesh's sizes (m), scaled by ratio = ``[mesh] size`` / the default plan size.

    Finer than the default (ratio < 1) every size shrinks (plan, boss and rim, the junctions, the layers
    through the membrane), so a refinement series sees every discretisation error.  Coarser (a
    convergence check's levels) only the plan grows: the blocks' size (already half their smallest
    dimension), the junctions' (already at most the membrane thickness) and the layers stay, because a
    level whose blocks are no longer resolved is outside the asymptotic range the estimate assumes
    (coarsened too, the Li stage's x1.5 and x2.25 levels moved its modes by 1 %, non-monotonically).
    """

    plan: float  # membrane plan size
    coarse: float  # boss and rim plan size, and their thickest layer
    junction: float  # plan size at the membrane's junctions with boss and rim
    first_layer: float  # the membrane's face layers, and the boss and rim layers next to the membrane

    def membrane_layer_bounds(self, thickness: float) -> list[tuple[float, float]]:
        """z bounds of the membrane's layers (m, from its bottom face): first_layer at each face, x2 inwards."""
        half = _graded(0.0, thickness / 2, self.first_layer, thickness, upwards=True)
        return half + [(thickness - hi, thickness - lo) for lo, hi in reversed(half)]


def hex_sizes(g: Diaphragm, requested: float | None) -> HexSizes:
    """Sizes of the extruded hex20 mesh; ``requested`` is the membrane's plan size (default below).

    Default plan size at most 2.5 membrane thicknesses (hex20 in bending tolerates that), with
    RADIAL_ELEMENTS across the membrane's radial width and BEAM_ELEMENTS across each beam;
    the membrane's face layers thickness / FACE_LAYER_DIVISOR, thinner in proportion at a finer size.
    """
    fine = min(2.5 * g.thickness, (g.outer_radius - g.boss_radius) / RADIAL_ELEMENTS)
    if g.pattern == "arc":
        fine = min(fine, g.strip_width / BEAM_ELEMENTS)
    if g.pattern == "spiral":
        r_in, r_out = _spiral_radii(g)
        pitch = (r_out - r_in) * (2 * math.pi / g.beams) / g.spiral_sweep
        fine = min(fine, (pitch - g.slot_width) / BEAM_ELEMENTS)
    ratio = 1.0 if requested is None else requested / fine
    finer = min(ratio, 1.0)
    coarse = max(fine, min(g.boss_radius, g.rim_width, g.boss_thickness, g.rim_thickness) / 2)
    return HexSizes(plan=fine * ratio, coarse=max(fine * ratio, coarse * finer), junction=min(fine, g.thickness) * finer,
                    first_layer=g.thickness / FACE_LAYER_DIVISOR * finer)


def build_hex(g: Diaphragm, mesh_settings):
    # long: one gmsh session: plan faces, size fields, the quad mesh, then the extrusion and its face regions
    from . import morph
    from .extrude import Segment, extrude, mesh_plan_quads, nodes_where, plan_mesh

    sizes = hex_sizes(g, mesh_settings.size)
    fine, coarse, junction = sizes.plan, sizes.coarse, sizes.junction
    s = 1 / MM
    a, b, wr = g.outer_radius * s, g.boss_radius * s, g.rim_width * s
    with gmsh_mesh.session("diaphragm_plan") as gmsh:
        occ = gmsh.model.occ
        disc = occ.addDisk(0, 0, 0, a + wr, a + wr)
        inner = occ.addDisk(0, 0, 0, a, a)
        boss = occ.addDisk(0, 0, 0, b, b)
        slots = _slot_faces(occ, g, s)
        _, out_map = occ.fragment([(2, disc)], [(2, inner), (2, boss)] + slots)
        occ.synchronize()
        plan = {"boss": [], "membrane": [], "rim": []}
        slot_tags = {t for m in out_map[3:] for _, t in m}
        for _, tag in gmsh.model.getEntities(2):
            if tag in slot_tags:
                continue  # the slots themselves are removed: they are not meshed
            x0, y0, _, x1, y1, _ = gmsh.model.getBoundingBox(2, tag)
            extent = max(abs(x0), abs(x1), abs(y0), abs(y1))
            if extent < b * (1 + 1e-6):
                plan["boss"].append(tag)
            elif extent > a * (1 + 1e-6) and _inner_radius_at_least(gmsh, tag, a):
                plan["rim"].append(tag)
            else:
                plan["membrane"].append(tag)
        removed = [(2, t) for t in slot_tags]
        if removed:
            gmsh.model.removeEntities(removed, recursive=True)
        for name, tags in plan.items():
            gmsh.model.addPhysicalGroup(2, tags, name=name)
        f = gmsh.model.mesh.field
        field = f.add("Constant")
        f.setNumber(field, "VIn", fine * s)
        f.setNumber(field, "VOut", coarse * s)
        f.setNumbers(field, "SurfacesList", plan["membrane"])
        f.setNumber(field, "IncludeBoundary", 1)
        # the membrane's junctions with boss and rim are re-entrant corners (singular stress): grade to
        # junction_size within a few thicknesses of them, where the compliance converges slowest
        junctions = [tag for _, tag in gmsh.model.getEntities(1)
                     if _on_circle(gmsh, tag, b) or _on_circle(gmsh, tag, a)]
        fields = [field, _graded_towards(f, junctions, junction * s, coarse * s, 2 * g.thickness * s + fine * s, sampling=400)]
        # the slots' rounded ends: small concave arcs where the full-quad mesher folds elements when a
        # tip is crossed by a few coarse ones (extrude.mesh_plan_quads); a quarter of the slot width there
        tips = [tag for _, tag in gmsh.model.getEntities(1) if gmsh.model.getType(1, tag) == "Circle"
                and max(np.ptp(np.reshape(gmsh.model.getBoundingBox(1, tag), (2, 3)), axis=0)) < g.slot_width * s]
        if tips:
            fields.append(_graded_towards(f, tips, min(fine, TIP_SIZE_FRACTION * g.slot_width) * s, coarse * s,
                                          2 * g.slot_width * s + fine * s))
        both = f.add("Min")
        f.setNumbers(both, "FieldsList", fields)
        f.setAsBackgroundMesh(both)
        # a lower bound of the plan's quads (membrane at the plan size, boss and rim at the coarse one, no
        # grading), two hex layers each: refused before gmsh meshes when even that cannot be assembled
        quads = (np.pi * (g.outer_radius**2 - g.boss_radius**2) / fine**2
                 + np.pi * (g.boss_radius**2 + (g.outer_radius + g.rim_width)**2 - g.outer_radius**2) / coarse**2)
        check_memory(assembly_bytes(int(2 * quads), 20), f"meshing the diaphragm plan at {fine:.3g} m (set by "
                     f"{'mesh.size' if mesh_settings.size else 'diaphragm_guider.thickness'}) into >= {2 * quads:.3g} hex20",
                     "a lower bound from the plan's areas and sizes", key="mesh.size" if mesh_settings.size else "model")
        watchdog.allow(2 * quads)
        meshers = ["nominal plan morphed (design sensitivity)"]

        def generate():
            meshers[0] = mesh_plan_quads(gmsh, coarse * s, fine * s / 4, "the diaphragm plan")
            return plan_mesh(gmsh, MM)

        points2d, quads, names = morph.plan(gmsh, generate)
        plan_mesher = meshers[0]
    t, zc = g.thickness, g.thickness / 2
    perturbed = {"membrane": (0.0, t), "boss": (zc - g.boss_thickness / 2, zc + g.boss_thickness / 2),
                 "rim": (zc - g.rim_thickness / 2, zc + g.rim_thickness / 2)}
    spans = morph.extrusion_spans(perturbed)  # the nominal ones while morphing: the same segments
    t = spans["membrane"][1]
    cuts = morph.cuts(spans)
    segments = []
    for z0, z1 in zip(cuts[:-1], cuts[1:]):
        active = tuple(n for n, (lo, hi) in spans.items() if lo <= z0 + 1e-12 and hi >= z1 - 1e-12)
        if not active:
            continue
        if (z0, z1) == (0.0, round(t, 12)):
            segments += [Segment(lo, hi, 1, active) for lo, hi in sizes.membrane_layer_bounds(t)]
            continue
        # boss and rim above/below the membrane: layers grow geometrically away from it (x2 per layer,
        # starting at the membrane's face layer), so the junction corners see elements of its size
        towards = z0 >= t - 1e-12  # segment above the membrane: grow upwards
        for lo, hi in _graded(z0, z1, sizes.first_layer, coarse, upwards=towards):
            segments.append(Segment(lo, hi, 1, active))
    model = extrude(points2d, quads, names, segments, description=_describe(g) + ", hex20 extruded")
    if spans is not perturbed:  # morphing: each column's levels onto the perturbed spans
        columns = {n: model.regions[n].nodes for n in ("boss", "rim")}
        model.mesh.points[:, 2] = morph.moved_levels(model.mesh.points[:, 2], columns, spans, perturbed, "membrane")
    eps = 1e-6 * g.outer_radius
    r = np.hypot(model.mesh.points[:, 0], model.mesh.points[:, 1])
    for name, region, z in (("boss_top", "boss", zc + g.boss_thickness / 2), ("boss_bottom", "boss", zc - g.boss_thickness / 2),
                            ("rim_top", "rim", zc + g.rim_thickness / 2), ("rim_bottom", "rim", zc - g.rim_thickness / 2)):
        nodes = np.intersect1d(model.regions[region].nodes, nodes_where(model, lambda x, y, zz: np.abs(zz - z) < eps))
        model.regions[name] = Region(name, nodes)
    # a midside node left on the chord of the outer circle (where curving its element would fold it:
    # extrude._snap_to_curves) sits up to edge^2 / 8 r inside it (20 um at 2 mm on a 24 mm circle) and must
    # be clamped with its corners (left free, the stiffness was mesh-dependent at the 1 % level).  The next
    # nodes inward are half an element away.
    outer = g.outer_radius + g.rim_width
    chord = max(eps, 0.1 * coarse)
    model.regions["rim_outer"] = Region("rim_outer", np.flatnonzero(r > outer - chord))
    model.mesh_info |= {"size_m": fine, "membrane_plan_size_m": fine, "coarse_size_m": coarse,
                        "membrane_layers": len(sizes.membrane_layer_bounds(t)), "plan_mesher": plan_mesher, "element_choice": "hex20 extruded (plan quad8 x z layers)"}
    morph_wedge(model.mesh.points, g)
    return model


def morph_wedge(points: np.ndarray, g: Diaphragm):
    """Apply ``thickness_wedge`` in place: the membrane (0 <= z <= t) scaled about its mid-plane to the
    local thickness t + (w_x x + w_y y) / outer_radius, boss and rim above / below it shifted with
    its faces."""
    wx, wy = g.thickness_wedge
    if not (wx or wy):
        return
    t, zc = g.thickness, g.thickness / 2
    change = (wx * points[:, 0] + wy * points[:, 1]) / g.outer_radius
    z = points[:, 2]
    inside = (z >= -1e-12 * t) & (z <= t * (1 + 1e-12))
    points[:, 2] = np.where(inside, zc + (z - zc) * (1 + change / t), z + np.sign(z - zc) * change / 2)


def _graded(z0, z1, first, largest, upwards):
    """Layer bounds from z0 to z1: the layer at the membrane side is ``first`` thick, each next x2 (<= largest)."""
    widths, total, w = [], 0.0, first
    while total + w < (z1 - z0) - 1e-12:
        widths.append(w)
        total += w
        w = min(2 * w, largest)
    widths.append((z1 - z0) - total)
    if not upwards:
        widths = widths[::-1]
    bounds = z0 + np.concatenate([[0.0], np.cumsum(widths)])
    bounds[-1] = z1
    return list(zip(bounds[:-1], bounds[1:]))


def _graded_towards(f, curves, size_min, size_max, dist_max, sampling=None) -> int:
    """A gmsh size field (``f``: gmsh.model.mesh.field): size_min on ``curves``, growing linearly to
    size_max at dist_max from them (model units); returns its tag."""
    dist = f.add("Distance")
    f.setNumbers(dist, "CurvesList", curves)
    if sampling:
        f.setNumber(dist, "Sampling", sampling)
    grade = f.add("Threshold")
    f.setNumber(grade, "InField", dist)
    f.setNumber(grade, "SizeMin", size_min)
    f.setNumber(grade, "SizeMax", size_max)
    f.setNumber(grade, "DistMin", 0.0)
    f.setNumber(grade, "DistMax", dist_max)
    return grade


def _on_circle(gmsh, curve, radius):
    lo, hi = gmsh.model.getParametrizationBounds(1, curve)
    pts = [gmsh.model.getValue(1, curve, [u]) for u in np.linspace(lo[0], hi[0], 3)]
    return all(abs(math.hypot(x, y) - radius) < 1e-6 * radius for x, y, _ in pts)


def _inner_radius_at_least(gmsh, tag, radius):
    """True if every boundary point of surface ``tag`` lies at radius >= ``radius`` (the rim annulus)."""
    for _, ctag in gmsh.model.getBoundary([(2, tag)], oriented=False):
        lo, hi = gmsh.model.getParametrizationBounds(1, abs(ctag))
        for u in np.linspace(lo[0], hi[0], 5):
            x, y, _ = gmsh.model.getValue(1, abs(ctag), [u])
            if math.hypot(x, y) < radius * (1 - 1e-6):
                return False
    return True


def _build_tet(g: Diaphragm, mesh_settings):
    fine, coarse, note = default_sizes(g, mesh_settings.size)
    s = 1 / MM
    a, b, t = g.outer_radius * s, g.boss_radius * s, g.thickness * s
    hb, hr, wr = g.boss_thickness * s, g.rim_thickness * s, g.rim_width * s
    zc = t / 2
    with gmsh_mesh.session("diaphragm") as gmsh:
        occ = gmsh.model.occ
        boss = occ.addCylinder(0, 0, zc - hb / 2, 0, 0, hb, b)
        membrane = occ.addCylinder(0, 0, 0, 0, 0, t, a)
        hole = occ.addCylinder(0, 0, -1, 0, 0, t + 2, b)
        membrane_cut, _ = occ.cut([(3, membrane)], [(3, hole)])
        rim_outer = occ.addCylinder(0, 0, zc - hr / 2, 0, 0, hr, a + wr)
        rim_inner = occ.addCylinder(0, 0, zc - hr / 2 - 1, 0, 0, hr + 2, a)
        rim, _ = occ.cut([(3, rim_outer)], [(3, rim_inner)])
        slots = []
        for face in _slot_faces(occ, g, s, z=-1.0):
            slots.extend(e for e in occ.extrude([face], 0, 0, t + 2) if e[0] == 3)
        if slots:
            membrane_cut, _ = occ.cut(membrane_cut, slots)
        n_membrane = len(membrane_cut)
        out, out_map = occ.fragment([(3, boss)], membrane_cut + rim)
        occ.synchronize()
        volumes = {"boss": [t_ for d, t_ in out_map[0]],
                   "membrane": [t_ for m in out_map[1:1 + n_membrane] for d, t_ in m],
                   "rim": [t_ for m in out_map[1 + n_membrane:] for d, t_ in m]}
        for name, tags in volumes.items():
            gmsh.model.addPhysicalGroup(3, tags, name=name)
        eps = 1e-3 * t
        faces = {name: [] for name in ("boss_top", "boss_bottom", "rim_top", "rim_bottom", "rim_outer")}
        for _, tag in gmsh.model.getEntities(2):
            x0, y0, z0_, x1, y1, z1_ = gmsh.model.getBoundingBox(2, tag)
            radius = max(abs(x0), abs(x1), abs(y0), abs(y1))
            flat = z1_ - z0_ < eps
            z = (z0_ + z1_) / 2
            if flat and radius < b + eps and abs(z - (zc + hb / 2)) < eps:
                faces["boss_top"].append(tag)
            elif flat and radius < b + eps and abs(z - (zc - hb / 2)) < eps:
                faces["boss_bottom"].append(tag)
            elif flat and radius > a + eps and abs(z - (zc + hr / 2)) < eps:
                faces["rim_top"].append(tag)
            elif flat and radius > a + eps and abs(z - (zc - hr / 2)) < eps:
                faces["rim_bottom"].append(tag)
            elif not flat and radius > a + wr - eps and z1_ - z0_ > hr - eps:
                faces["rim_outer"].append(tag)
        for name, tags in faces.items():
            gmsh.model.addPhysicalGroup(2, tags, name=name)
        _size_field(gmsh, volumes["membrane"], fine * s, coarse * s)
        gmsh_mesh.generate(gmsh, coarse * s, mesh_settings.order, "tet", size_min_mm=fine * s / 4,
                           optimize_high_order=mesh_settings.optimize_high_order)
        model = gmsh_mesh.extract_valid(gmsh, description=_describe(g))
    model.mesh_info |= {"size_m": fine, "membrane_size_m": fine, "coarse_size_m": coarse}
    if note:
        model.mesh_info["note"] = note
    return model


def analytic_values(g: Diaphragm) -> dict:
    """Kirchhoff's annular plate (pattern none): outer edge clamped, inner edge guided by the boss."""
    if g.pattern != "none":
        return {}
    from ..formulas import ClosedForm
    from ..formulas.elastic import annular_plate_guided_coefficient, annular_plate_guided_stiffness

    c = annular_plate_guided_coefficient(g.boss_radius / g.outer_radius)
    return {"annular_plate_z_stiffness": ClosedForm(
        formula=f"k = D / (c a^2), c = {c:.7f} (b/a = {g.boss_radius / g.outer_radius:.4g}), D = E t^3 / 12(1 - nu^2); "
                "Kirchhoff plate, outer edge clamped, inner edge guided",
        unit="N/m",
        compute=lambda m: annular_plate_guided_stiffness(g.outer_radius, g.boss_radius, g.thickness,
                                                          m.youngs_modulus, m.poisson_ratio),
        fe_stiffness=("boss", 2))}


def _describe(g: Diaphragm) -> str:
    text = (f"diaphragm guider: membrane {g.boss_radius * 1e3:g}-{g.outer_radius * 1e3:g} mm, "
            f"{g.thickness * 1e3:g} mm thick, boss {g.boss_thickness * 1e3:g} mm, rim {g.rim_width * 1e3:g} x "
            f"{g.rim_thickness * 1e3:g} mm, pattern {g.pattern}")
    if g.pattern != "none":
        text += f", {g.beams} beams, slots {g.slot_width * 1e3:g} mm"
        text += f", {g.rings} rings" if g.pattern == "arc" else f", sweep {math.degrees(g.spiral_sweep):.0f} deg"
    return text


def _size_field(gmsh, membrane_volumes, fine, coarse):
    f = gmsh.model.mesh.field
    field = f.add("Constant")
    f.setNumber(field, "VIn", fine)
    f.setNumber(field, "VOut", coarse)
    f.setNumbers(field, "VolumesList", membrane_volumes)
    f.setNumber(field, "IncludeBoundary", 1)
    f.setAsBackgroundMesh(field)
    gmsh.option.setNumber("Mesh.MeshSizeExtendFromBoundary", 0)
    gmsh.option.setNumber("Mesh.MeshSizeFromPoints", 0)


def _slot_faces(occ, g: Diaphragm, s: float, z: float = 0.0) -> list:
    """Plane slot outlines (model units) in the plane z, rounded ends: [(2, tag), ...]."""
    w = g.slot_width * s
    faces = []

    def closed(side_a, side_b, c_start, c_end):
        pa = [occ.addPoint(x, y, z) for x, y in side_a]
        pb = [occ.addPoint(x, y, z) for x, y in side_b]
        ce, cs = occ.addPoint(*c_end, z), occ.addPoint(*c_start, z)
        # end caps as two quarter arcs each (a half circle is ambiguous for a three-point arc)
        tip_e = occ.addPoint(*(c_end + _tangent_out(side_a, side_b, -1) * w / 2), z)
        tip_s = occ.addPoint(*(c_start + _tangent_out(side_a, side_b, 0) * w / 2), z)
        curves = [occ.addSpline(pa), occ.addCircleArc(pa[-1], ce, tip_e), occ.addCircleArc(tip_e, ce, pb[-1]),
                  occ.addSpline(pb[::-1]), occ.addCircleArc(pb[0], cs, tip_s), occ.addCircleArc(tip_s, cs, pa[0])]
        faces.append((2, occ.addPlaneSurface([occ.addCurveLoop(curves)])))

    if g.pattern == "arc":
        pitch = 2 * math.pi / g.beams
        for k, r in enumerate(np.array(g.ring_radii) * s):
            span = pitch - (g.bridge_width * s + w) / r
            offset = (pitch / 2) * (k % 2)
            for i in range(g.beams):
                start = offset + i * pitch + (g.bridge_width * s + w) / (2 * r)
                th = np.linspace(start, start + span, max(8, int(span / 0.1)))
                _add_band(closed, r * np.ones_like(th), th, w)
    elif g.pattern == "spiral":
        r_in, r_out = (v * s for v in _spiral_radii(g))
        for i in range(g.beams):
            th = np.linspace(0, g.spiral_sweep, 60)
            r = r_in + (r_out - r_in) * th / g.spiral_sweep
            _add_band(closed, r, th + 2 * math.pi * i / g.beams, w)
    return faces


def _add_band(closed, r, th, w):
    centre = np.column_stack([r * np.cos(th), r * np.sin(th)])
    tangent = np.gradient(centre, axis=0)
    normal = np.column_stack([tangent[:, 1], -tangent[:, 0]])
    normal /= np.linalg.norm(normal, axis=1)[:, None]
    closed(centre + normal * w / 2, centre - normal * w / 2, centre[0], centre[-1])


def _tangent_out(side_a, side_b, i):
    """Unit vector along the band, pointing out of it at its start (i = 0) or end (i = -1)."""
    mid = (side_a + side_b) / 2
    d = mid[-1] - mid[-2] if i == -1 else mid[0] - mid[1]
    return d / np.linalg.norm(d)
