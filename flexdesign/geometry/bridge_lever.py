"""``kind = "bridge_lever"``: a bridge-type displacement amplifier (or, at steep limb angles, reducer).

Plan in the xy plane, extruded over ``width`` along z (hex20).  Two end blocks (the input, along x)
joined to two output blocks (top and bottom, moving along y) by four limbs of ``limb_length`` L at
``limb_angle`` theta to the x axis; the limb ends are cut by the blocks' vertical faces.

Parameters (lengths; angle in degrees or with a unit): ``limb_length``, ``limb_angle``,
``limb_thickness`` h (the limb measured square to its axis), ``width``, ``hinge`` = ``"leaf"`` (the
limb is a uniform leaf: distributed compliance) or ``"notch"`` (a bar of thickness h with a circular
notch of ``hinge_radius`` and minimum ``hinge_thickness`` at each end), ``drive`` = ``"both_ends"``
(a stack between the end blocks; the bottom output block is the mount) or ``"one_end"`` (one end
block against a fixed abutment, the other driven, as by a single walking piezo actuator), optional
``output_length`` [max(L/3, 3h)] and ``block_length`` [max(L/2, 3h)] (x extents of the output and
end blocks), ``output_leaf_length`` / ``output_leaf_thickness`` (a leaf on top of the output block
that passes on y motion but not x: the decoupler between a lever and what it drives; none by default).

Regions: volumes ``input_left``, ``input_right``, ``output_top``, ``output_bottom``, ``limbs`` (and
``output_leaf``); faces ``input_left_end``, ``input_right_end``, ``output_top_face``,
``output_bottom_face`` (and ``output_leaf_top``).  Reference ``output`` (rigid, top output block's
top face, or the decoupler's top), ports at the driven end faces, their axes pointing inwards.

The amplification ratio R is per side: output-block gap change over input gap change (both ends
moving in by d move each output block out by R d).  Driven at one end by d, each output block
moves R d / 2 (and sideways by d / 2).  Beside the FE: for uniform fixed-guided leaf limbs (axial
and bending compliance) R = sin(t) cos(t) (L^2 - h^2) / (L^2 sin^2(t) + h^2 cos^2(t)) (Ling et al.,
Rev. Sci. Instrum. 87, 2016; 4.940 at L 15 mm, h 1 mm, 10 deg), and the rigid-link limit cot(t).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..formulas import ClosedForm
from ..inputs import FixSpec, PortSpec, ReferenceSpec
from ..inputs.schema import Table
from . import gmsh_mesh
from . import planar
from .extrude import Segment, extrude
from .model import Region
from .params import Params, angle, choice, length


@dataclass(frozen=True)
class Bridge:
    limb_length: float
    limb_angle: float  # rad
    limb_thickness: float
    width: float
    hinge: str
    hinge_radius: float
    hinge_thickness: float
    drive: str
    output_length: float
    block_length: float
    output_leaf_length: float = 0.0
    output_leaf_thickness: float = 0.0

    @property
    def vertical_thickness(self) -> float:
        return self.limb_thickness / math.cos(self.limb_angle)

    @property
    def x_end(self) -> float:
        """x of the end blocks' inner faces (m)."""
        return self.output_length / 2 + self.limb_length * math.cos(self.limb_angle)

    @property
    def top(self) -> float:
        """y of the top output block's top face (m)."""
        return 2 * self.vertical_thickness + self.limb_length * math.sin(self.limb_angle)

    @property
    def height(self) -> float:
        """Top of the part: the output block, or the decoupling leaf's top (m)."""
        return self.top + self.output_leaf_length

    @property
    def half_span(self) -> float:
        return self.x_end + self.block_length

    @property
    def notch_offset(self) -> float:
        """Distance along the limb axis from a block face to a notch centre (m)."""
        R, t, th = self.hinge_radius, self.hinge_thickness, self.limb_angle
        return ((t / 2 + R) * math.sin(th) + 1.05 * R) / math.cos(th)

    @property
    def smallest_feature(self) -> float:
        return self.hinge_thickness if self.hinge == "notch" else self.limb_thickness


FIELDS = [
    length("limb_length", doc="L, each limb's length"),
    angle("limb_angle", doc="theta, the limbs' angle to the x axis", minimum=math.radians(1.0),
          maximum=math.radians(80.0)),
    length("limb_thickness", doc="h, measured square to the limb (<= limb_length / 3)"),
    length("width", doc="the extrusion, along z"),
    choice("hinge", ("leaf", "notch"), "leaf", "uniform leaf limbs, or bars with a circular notch at each end"),
    length("hinge_radius", None, "hinge = notch: the notch radius"),
    length("hinge_thickness", None, "hinge = notch: the notch's minimum thickness (<= 0.9 limb_thickness)"),
    choice("drive", ("both_ends", "one_end"), "both_ends",
           "a stack between the end blocks, or one end block against an abutment"),
    length("output_length", None, "the output blocks' x extent", default_doc="max(L/3, 3h)"),
    length("block_length", None, "the end blocks' x extent", default_doc="max(L/2, 3h)"),
    length("output_leaf_length", None, "a decoupling leaf on the top output block: its length",
           default_doc="no leaf"),
    length("output_leaf_thickness", None, "the decoupling leaf's thickness (<= output_length)"),
]
PARAMETERS = Table("bridge_lever", "a bridge-type displacement amplifier (hex20 extruded)", FIELDS)
STAGE_LEVER = Table("lever", "a stage's bridge lever: bridge_lever's parameters (driven at one end)", FIELDS)


def read(raw: dict, kind: str | None = None, table: Table = PARAMETERS) -> Bridge:
    p = Params(table, raw, kind)
    kind = p.kind
    L = p.get("limb_length")
    theta = p.get("limb_angle")
    h = p.get("limb_thickness", maximum=L / 3, because="limb_length / 3")
    b = p.get("width")
    hinge = p.get("hinge")
    R = t = 0.0
    if hinge == "notch":
        for key in ("hinge_radius", "hinge_thickness"):
            if not p.given(key):
                raise InputError(f"{kind}.{key}: missing (required by hinge = \"notch\")")
        R = p.get("hinge_radius")
        t = p.get("hinge_thickness", maximum=h * 0.9, because="0.9 limb_thickness")
    drive = p.get("drive")
    out_len = p.get("output_length", max(L / 3, 3 * h))
    block = p.get("block_length", max(L / 2, 3 * h))
    leaf_len = p.get("output_leaf_length") or 0.0
    leaf_t = 0.0
    if leaf_len:
        if not p.given("output_leaf_thickness"):
            raise InputError(f"{kind}.output_leaf_thickness: missing (required with output_leaf_length)")
        leaf_t = p.get("output_leaf_thickness", maximum=out_len, because="output_length")
    p.done()
    g = Bridge(L, theta, h, b, hinge, R, t, drive, out_len, block, leaf_len, leaf_t)
    if 2 * L * math.sin(theta) < h:
        raise InputError(f"{kind}.limb_angle: the output blocks would touch; need limb_length x sin(limb_angle) >= "
                         f"limb_thickness / 2 (>= {math.degrees(math.asin(min(1.0, h / (2 * L)))):.3g} deg here), "
                         f"got {math.degrees(theta):.4g} deg")
    if hinge == "notch" and 2 * g.notch_offset + 2 * R > 0.95 * L:
        tan, cos = math.tan(theta), math.cos(theta)
        r_max = (0.95 * L - t * tan) / (2 * tan + 2.1 / cos + 2)
        raise InputError(f"{kind}.hinge_radius: two notches of radius {R:g} m do not fit in a limb of "
                         f"limb_length {L:g} m at {math.degrees(theta):.3g} deg; must be <= {r_max:.3g} m "
                         "(or a longer limb)")
    return g


def closed_forms(g: Bridge) -> dict:
    th, L, h = g.limb_angle, g.limb_length, g.limb_thickness
    uniform = math.sin(th) * math.cos(th) * (L**2 - h**2) / (L**2 * math.sin(th) ** 2 + h**2 * math.cos(th) ** 2)
    out = {"amplification_rigid_link": ClosedForm(
        formula="R = cot(theta) (rigid limbs, ideal pivots at the limb ends; per side)", unit="m/m",
        compute=lambda m: 1 / math.tan(th), fe_value=fe_amplification)}
    if g.hinge == "leaf":
        out["amplification_uniform_limbs"] = ClosedForm(
            formula="R = sin cos (L^2 - h^2) / (L^2 sin^2 + h^2 cos^2) (fixed-guided uniform limbs, axial + "
                    "bending; per side)", unit="m/m", compute=lambda m: uniform, fe_value=fe_amplification)
    return out


def fe_amplification(results: dict) -> float | None:
    """R per side from the FE port responses: output gap change / input gap change (local y, x)."""
    ports = results.get("ports", {})
    if not ports:
        return None
    gap_out = gap_in = 0.0
    for port in ports.values():
        resp = port["response"]
        top = resp["output"][1] if "output" in resp else 0.0
        bottom = resp["output_bottom"][1] if "output_bottom" in resp else 0.0
        gap_out += top - bottom
        gap_in += 1.0  # every port closes the input gap by its unit stroke
    return gap_out / gap_in


def default_size(g: Bridge) -> float:
    """The finest element of the default mesh (m): a quarter of the notch thickness, or the leaf limb's
    thickness (hex20 in bending)."""
    return g.hinge_thickness / 4 if g.hinge == "notch" else g.limb_thickness


def plan(g: Bridge, mesh_size: float | None):
    """Mesh the lever's plan: (points2d (n, 2) m, quads (nq, 8), region per quad, sizes dict)."""
    hv, L, th = g.vertical_thickness, g.limb_length, g.limb_angle
    ao, xe, B = g.output_length / 2, g.x_end, g.block_length
    dy = L * math.sin(th)
    # notch necks: four quadratic elements across (as notch_hinge and notch_guider); uniform leaf limbs: one through the thickness is
    # within 0.2 % of converged in R (hex20 in bending; measured L 15, h 1 mm: 4.8170 at h, 4.8252 at h/4)
    default = default_size(g)
    fine = mesh_size or default
    # notched limbs are bars between the necks: a third of their thickness, the necks graded finer.  A
    # finer [mesh] size than the default refines every size alike (necks, limbs, blocks, width layers); a
    # coarser one (a convergence check's levels) only the flexures: the blocks stay resolved (as the
    # diaphragm's, diaphragm.HexSizes)
    finer = _finer(g, mesh_size)
    limb = max(fine, (g.limb_thickness / 3 if g.hinge == "notch" else default) * finer)
    coarse = max(limb, min(B, 4 * hv, g.output_length) / 3 * finer)
    layers = width_layers(g, mesh_size)
    with gmsh_mesh.session("bridge_lever") as gmsh:
        shapes = planar.Shapes(gmsh)
        shapes.add("input_right", shapes.rect(xe, xe + B, -2 * hv, 2 * hv))
        shapes.add("input_left", shapes.rect(-xe - B, -xe, -2 * hv, 2 * hv))
        shapes.add("output_top", shapes.rect(-ao, ao, dy, dy + 2 * hv))
        shapes.add("output_bottom", shapes.rect(-ao, ao, -dy - 2 * hv, -dy))
        for sx in (1, -1):
            for sy in (1, -1):
                pts = [(ao, hv + dy - hv / 2), (xe, hv / 2), (xe, 3 * hv / 2), (ao, hv + dy + hv / 2)]
                pts = [(sx * x, sy * y) for x, y in pts]
                bar = shapes.polygon(pts[::-1] if sx * sy < 0 else pts)  # counter-clockwise
                if g.hinge == "notch":
                    a = np.array([sx * xe, sy * hv])
                    u = np.array([-sx * math.cos(th), sy * math.sin(th)])  # end block -> output block
                    off = g.notch_offset
                    bar = shapes.notch(bar, [a + off * u, a + (L - off) * u], u, g.hinge_radius, g.hinge_thickness)
                shapes.add("limbs", bar)
        if g.output_leaf_length:
            tl = g.output_leaf_thickness
            shapes.add("output_leaf", shapes.rect(-tl / 2, tl / 2, g.top, g.height))
        size_from = "mesh.size" if mesh_size else (
            "bridge_lever.hinge_thickness / 4" if g.hinge == "notch" else "bridge_lever.limb_thickness")
        fine_pieces = {"limbs": limb, "output_leaf": limb}
        if g.output_leaf_length:
            # the leaf's root corners on the top output block are re-entrant (singular stress): meshed at the
            # block's size the block's share of the output's compliance scattered 3.3-3.9 % between meshes
            # (output k_x, k_y 1.2 % stiff at x0.7 alone); at the leaf's size it converges (x0.7 to x0.5: 0.06 %)
            fine_pieces["output_top"] = limb
        points2d, quads, names = shapes.mesh(fine_pieces, coarse, fine,
                                             g.hinge_radius, g.hinge_thickness, "the bridge lever plan",
                                             layers, size_from)
    return points2d, quads, names, {"size_m": fine, "limb_size_m": limb, "coarse_size_m": coarse, "width_layers": layers}


def _finer(g: Bridge, mesh_size: float | None) -> float:
    """[mesh] size / the default size, where below 1 (a finer mesh); 1 otherwise."""
    return min((mesh_size or default_size(g)) / default_size(g), 1.0)


def width_layers(g: Bridge, mesh_size: float | None = None) -> int:
    """hex20 layers across the width at the default size: none thicker than two limb thicknesses or three
    of the thinnest flexure's (notch neck, leaf limb, output leaf), 2 to 8; more in proportion at a finer
    size.  The flexure bound is for the output's twist about its axis (k_ry), which bends the thin output
    leaf and necks across the width: the notched 12 mm lever (4 mm limbs, 1 mm necks and leaf) at 2 / 3 / 4
    layers was 1.9 / 1.0 / 0.5 % stiff in k_ry against a x0.5 plan with 8 layers."""
    thinnest = min([g.limb_thickness] + ([g.hinge_thickness] if g.hinge == "notch" else [])
                   + ([g.output_leaf_thickness] if g.output_leaf_length else []))
    layers = int(np.clip(math.ceil(g.width / min(2 * g.limb_thickness, 3 * thinnest) - 1e-9), 2, 8))
    return math.ceil(layers / _finer(g, mesh_size) - 1e-9)


def extruded(g: Bridge, mesh_size: float | None, description: str):
    """The lever's hex20 model in its own frame, with its face regions."""
    points2d, quads, names, sizes = plan(g, mesh_size)
    layers = sizes["width_layers"]
    volumes = tuple(sorted(set(names.tolist())))
    model = extrude(points2d, quads, names, [Segment(0.0, g.width, layers, volumes)], description=description)
    eps = 1e-6 * g.limb_length
    p = model.mesh.points
    # face name: (volume it bounds, coordinate axis, value there)
    faces = {"input_left_end": ("input_left", 0, -g.half_span), "input_right_end": ("input_right", 0, g.half_span),
             "output_top_face": ("output_top", 1, g.top), "output_bottom_face": ("output_bottom", 1, -g.top),
             "output_leaf_top": ("output_leaf", 1, g.height)}
    for name, (volume, axis, value) in faces.items():
        if volume in model.regions:
            on_plane = np.flatnonzero(np.abs(p[:, axis] - value) < eps)
            model.regions[name] = Region(name, np.intersect1d(on_plane, model.regions[volume].nodes))
    model.mesh_info |= sizes | {"element_choice": "hex20 extruded (plan quad8 x width layers)"}
    return model


def build(raw: dict, mesh_settings, source_dir):
    g = read(raw)
    if mesh_settings.element == "tet":
        raise InputError("mesh.element: bridge_lever is meshed with extruded hex20 only; remove element = \"tet\"")
    model = extruded(g, mesh_settings.size, _describe(g))
    zc = g.width / 2
    out_face = "output_leaf_top" if g.output_leaf_length else "output_top_face"
    refs = [ReferenceSpec("output", out_face, "rigid", (0.0, g.height, zc))]
    right = ReferenceSpec("input_right", "input_right_end", "rigid", (g.half_span, 0.0, zc),
                          ((-1.0, 0.0, 0.0), (0.0, -1.0, 0.0), (0.0, 0.0, 1.0)))
    if g.drive == "both_ends":
        left = ReferenceSpec("input_left", "input_left_end", "rigid", (-g.half_span, 0.0, zc))
        refs += [left, right]
        model.default_fixes = [FixSpec(dofs=(0, 1, 2), region="output_bottom_face"),
                               FixSpec(dofs=(0,), reference="input_left"), FixSpec(dofs=(0,), reference="input_right")]
        model.default_ports = [PortSpec("input_left", "input_left"), PortSpec("input_right", "input_right")]
    else:
        refs += [right, ReferenceSpec("output_bottom", "output_bottom_face", "rigid", (0.0, -g.top, zc))]
        model.default_fixes = [FixSpec(dofs=(0, 1, 2), region="input_left_end"),
                               FixSpec(dofs=(0,), reference="input_right")]
        model.default_ports = [PortSpec("input_right", "input_right")]
    model.default_references = refs
    model.analytic = closed_forms(g)
    return model


def _describe(g: Bridge) -> str:
    hinge = (f"notch hinges R {g.hinge_radius * 1e3:g} mm, t {g.hinge_thickness * 1e3:g} mm" if g.hinge == "notch"
             else "leaf limbs")
    return (f"bridge lever: limbs {g.limb_length * 1e3:g} mm at {math.degrees(g.limb_angle):g} deg, "
            f"h {g.limb_thickness * 1e3:g} mm, {hinge}, width {g.width * 1e3:g} mm, drive {g.drive}, hex20 extruded")
