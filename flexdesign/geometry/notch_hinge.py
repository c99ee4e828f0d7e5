"""``kind = "notch_hinge"``: one flexure hinge between two blocks, bending about z.

Plan view in the xy plane (hinge axis along x, thickness along y, centred on y = 0), extruded over
``width`` along z into hex20 elements.  ``profile`` and its parameters (lengths):

* ``circular``: ``radius``, ``thickness`` (minimum), ``width`` — two circular cuts, hinge length 2R;
* ``corner_filleted``: ``length``, ``fillet_radius``, ``thickness``, ``width``;
* ``elliptical``: ``semi_axis_x``, ``semi_axis_y``, ``thickness``, ``width``;
* ``leaf``: ``length``, ``thickness``, ``width``.

Optional: ``block_length`` and ``block_height`` (defaults: the notch's end height, at least 4 x the
thickness).  Regions: volumes ``base``, ``hinge``, ``tip``; faces ``base_end``, ``tip_end``.
Defaults supplied: the ``base`` block is clamped (all of it: the hinge between rigid blocks of the
closed forms), and the reference ``tip`` is rigidly tied to the ``tip`` block, placed at the
hinge's end (x = L/2, y = 0, mid-width) where the 1-D integrals give the compliance.

Beside the FE, ``analyze`` prints the exact 1-D beam integral of the profile (rotation per moment,
the figure the Paros-Weisbord, Wu-Zhou and Lobontiu closed forms evaluate) and, for the circular
profile, the Paros-Weisbord simplified stiffness 2 E b t^(5/2) / (9 pi sqrt(R)).  The 1-D integral
ignores the stress field of a rapidly varying section and the width direction: measured for R 5,
t 0.5 mm, converged FE is 3.6 % softer at b = 0.5 mm (near plane stress) and 5.9 % stiffer at
b = 10 mm (plane strain in the neck).  The difference is reported per hinge, never tuned away.

Mesh: fully structured; at least two quadratic elements across each half of the minimum thickness
(a coarser [mesh] size is refined there automatically, and said so), graded geometrically from the
neck for circular and elliptical profiles, uniform along the flat of corner-filleted and leaf ones.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import InputError
from ..formulas import ClosedForm
from ..formulas.hinges import Profile, compliance_exact, paros_weisbord_simplified
from ..inputs import FixSpec, ReferenceSpec
from ..inputs.schema import Table
from . import gmsh_mesh
from .extrude import Segment, extrude, mesh_structured_plan, nodes_where
from .model import Region
from .params import Params, choice, length

MM = gmsh_mesh.MM
PROFILES = ("circular", "corner_filleted", "elliptical", "leaf")
PARAMETERS = Table("notch_hinge", "one flexure hinge between two blocks, bending about z", [
    choice("profile", PROFILES, doc="the notch's shape"),
    length("thickness", doc="minimum thickness (along y)"),
    length("width", doc="along z"),
    length("radius", None, "circular: the notch radius (>= thickness / 4)"),
    length("length", None, "corner_filleted, leaf: the hinge length"),
    length("fillet_radius", None, "corner_filleted: the fillet radius (<= length / 2)"),
    length("semi_axis_x", None, "elliptical: the semi-axis along the hinge"),
    length("semi_axis_y", None, "elliptical: the semi-axis across it"),
    length("block_length", None, "length of each end block", default_doc="block_height"),
    length("block_height", None, "height of the end blocks", default_doc="the notch's end height, >= 4 thickness"),
])


def read(raw: dict) -> tuple[Profile, float, float, float]:
    """(profile, width, block_length, block_height), validated."""
    p = Params(PARAMETERS, raw)
    kind = p.get("profile")
    t = p.get("thickness")
    b = p.get("width")
    needed = lambda key, **bounds: _required(p, key, kind, **bounds)  # noqa: E731
    if kind == "circular":
        profile = Profile("circular", needed("radius", minimum=t / 4, because="thickness / 4"), t)
    elif kind == "corner_filleted":
        L = needed("length")
        profile = Profile("corner_filleted", needed("fillet_radius", maximum=L / 2, because="length / 2"), t, L)
    elif kind == "elliptical":
        ax = needed("semi_axis_x")
        profile = Profile("elliptical", needed("semi_axis_y"), t, 2 * ax)
    else:
        profile = Profile("leaf", 0.0, t, needed("length", minimum=t, because="thickness"))
    end_height = float(profile.h(profile.half_length))
    block_height = p.get("block_height", max(end_height, 4 * t), minimum=end_height * (1 - 1e-9),
                         because="the notch's end height")
    block_length = p.get("block_length", block_height)
    p.done()
    return profile, b, block_length, block_height


def _required(p: Params, key: str, profile: str, **bounds) -> float:
    if not p.given(key):
        raise InputError(f"notch_hinge.{key}: missing (required by profile = {profile!r})")
    return p.get(key, **bounds)


def build(raw: dict, mesh_settings, source_dir):
    profile, width, block_length, block_height = read(raw)
    if mesh_settings.element == "tet":
        raise InputError("mesh.element: notch_hinge is meshed with extruded hex20 only; remove element = \"tet\"")
    t = profile.thickness
    L2 = profile.half_length
    neck = t / 2  # two quadratic elements across the minimum thickness
    coarse = max(neck, min(block_height, block_length) / 4)
    note = ""
    if mesh_settings.size is not None:
        if mesh_settings.size > neck:
            note = (f"mesh size {mesh_settings.size:g} m refined to {neck:g} m at the hinge's neck "
                    "(two quadratic elements across its thickness)")
            coarse = max(neck, mesh_settings.size)
        else:
            neck = mesh_settings.size
    layers = int(np.clip(math.ceil(width / (2 * t)), 2, 8))
    plan = _structured_plan(profile, block_length, block_height, neck, coarse)
    element_choice = "hex20 extruded (structured plan quad8 x width layers)"
    split = False
    if profile.kind == "circular" and _folded(plan):
        # where the notch's arc meets the blocks it is tangent to their faces: the hinge half's last quads
        # (a cusp) fold at some R/t; then the hinge half ends at the arc's 45-degree point and the blocks
        # take the steep rest of the arc (the regions still split at x = +-L/2, from the nodes' positions)
        plan = _structured_plan(profile, block_length, block_height, neck, coarse, split=True)
        element_choice = "hex20 extruded (structured plan quad8 x width layers, the arc's steep ends in the blocks)"
        split = True
    points2d, quads, names = plan
    model = extrude(points2d, quads, names, [Segment(0.0, width, layers, tuple(sorted(set(names))))],
                    description=_describe(profile, width))
    if split:
        _regions_by_x(model, profile.half_length)
    x0, x1 = -L2 - block_length, L2 + block_length
    eps = 1e-9 + 1e-6 * block_length
    model.regions["base_end"] = Region("base_end", nodes_where(model, lambda x, y, z: np.abs(x - x0) < eps))
    model.regions["tip_end"] = Region("tip_end", nodes_where(model, lambda x, y, z: np.abs(x - x1) < eps))
    model.mesh_info |= {"size_m": neck, "neck_size_m": neck, "coarse_size_m": coarse, "width_layers": layers,
                        "element_choice": element_choice}
    if note:
        model.mesh_info["note"] = note
    model.default_fixes = [FixSpec(dofs=(0, 1, 2), region="base")]
    model.default_references = [ReferenceSpec("tip", "tip", "rigid", (L2, 0.0, width / 2))]
    model.analytic = closed_forms(profile, width)
    return model


ACROSS = 4  # elements across the hinge at the default size: two quadratic elements per half-thickness
GROWTH = 1.25  # element growth per element along the hinge, away from the neck


def _structured_plan(profile: Profile, block_length, block_height, neck, coarse, split: bool = False):
    """Fully structured quad8 plan: hinge halves graded to the neck, blocks as stacked rectangles.  ``split``:
    each hinge half ends where the profile's slope is 45 degrees, the block beside it takes the rest of the
    arc as part of its top and bottom sides (a transfinite patch of six curves, four corners)."""
    # long: one gmsh session building the transfinite blocks in order
    s = 1 / MM
    L2 = profile.half_length
    t = profile.thickness
    x_e = _steep_point(profile) if split else L2  # where each hinge half ends
    # elements across the hinge (4 at the default neck size t/2), and per hinge half along it
    across = max(ACROSS, round(2 * t / neck))
    first = min(neck, t / 2)
    graded = profile.kind in ("circular", "elliptical")  # a point-like neck: grade towards it
    if graded:
        n_half = max(2, math.ceil(math.log(1 + x_e * (GROWTH - 1) / first) / math.log(GROWTH)))
    else:  # the neck is the whole flat: uniform, and fine enough to follow the fillets
        step = min(2 * t, 2 * neck, profile.size / 2 if profile.kind == "corner_filleted" else np.inf)
        n_half = max(4, math.ceil(L2 / max(step, first)))
    h_end = float(profile.h(L2))
    h_e = float(profile.h(x_e))
    n_arc = max(2, math.ceil(_arc_length(profile, x_e, L2) / (h_e / across))) if split else 0
    H = block_height / 2
    n_block = max(2, math.ceil(block_length / max(coarse, h_end / across)))
    extra = H - h_end / 2
    n_extra = max(1, math.ceil(extra / coarse)) if extra > 1e-9 * block_height else 0
    with gmsh_mesh.session("notch_hinge") as gmsh:
        geo = gmsh.model.geo  # built-in kernel: explicit, shared curves, transfinite everywhere
        def pt(x, y):
            return geo.addPoint(x * s, y * s, 0)

        groups = {"base": [], "hinge": [], "tip": []}
        corners = []  # (surface, its four corner points) of the split blocks' six-curve patches
        # corner points at the hinge ends and the neck
        ends, cuts = {}, {}  # the blocks' corners at x = +-L/2, and the hinge halves' ends (x_e; = ends unsplit)
        for side in (-1, 1):
            ends[side] = (pt(side * L2, -h_end / 2), pt(side * L2, h_end / 2))
            cuts[side] = (pt(side * x_e, -h_e / 2), pt(side * x_e, h_e / 2)) if split else ends[side]
        neck_b, neck_t = pt(0, -t / 2), pt(0, t / 2)
        neck_line = geo.addLine(neck_b, neck_t)
        end_lines = {side: geo.addLine(*cuts[side]) for side in (-1, 1)}
        for side in (-1, 1):
            xs = np.linspace(side * x_e, 0, 41)
            if profile.kind == "leaf":
                bottom = geo.addLine(cuts[side][0], neck_b)
                top = geo.addLine(cuts[side][1], neck_t)
            else:
                bottom_pts = [cuts[side][0]] + [pt(x, -float(profile.h(x)) / 2) for x in xs[1:-1]] + [neck_b]
                top_pts = [cuts[side][1]] + [pt(x, float(profile.h(x)) / 2) for x in xs[1:-1]] + [neck_t]
                bottom, top = geo.addSpline(bottom_pts), geo.addSpline(top_pts)
            for c in (bottom, top):  # oriented end -> neck: sizes shrink towards the neck
                geo.mesh.setTransfiniteCurve(c, n_half + 1, "Progression", 1 / GROWTH if graded else 1.0)
            loop = geo.addCurveLoop([end_lines[side], top, -neck_line, -bottom])
            groups["hinge"].append(geo.addPlaneSurface([loop]))
            # block: middle rectangle against the hinge end, plus caps above and below when taller
            xb = side * (L2 + block_length)
            m_b, m_t = pt(xb, -h_end / 2), pt(xb, h_end / 2)
            outer = geo.addLine(m_b, m_t)
            lb, lt = geo.addLine(ends[side][0], m_b), geo.addLine(ends[side][1], m_t)
            for c in (lb, lt):
                geo.mesh.setTransfiniteCurve(c, n_block + 1)
            geo.mesh.setTransfiniteCurve(outer, across + 1)
            name = "tip" if side > 0 else "base"
            if split:  # the steep rest of the arc on the block's top and bottom, the block's corners at x_e
                arcs = []
                for sign in (-1, 1):
                    xs_arc = _arc_points(profile, x_e, L2)
                    pts = [cuts[side][(sign + 1) // 2]] + [pt(side * x, sign * float(profile.h(x)) / 2)
                                                             for x in xs_arc[1:-1]] + [ends[side][(sign + 1) // 2]]
                    arc = geo.addSpline(pts)
                    geo.mesh.setTransfiniteCurve(arc, n_arc + 1)
                    arcs.append(arc)
                loop = geo.addCurveLoop([arcs[0], lb, outer, -lt, -arcs[1], -end_lines[side]])
                surface = geo.addPlaneSurface([loop])
                groups[name].append(surface)
                corners.append((surface, [cuts[side][0], m_b, m_t, cuts[side][1]]))
            else:
                groups[name].append(geo.addPlaneSurface([geo.addCurveLoop([lb, outer, -lt, -end_lines[side]])]))
            if n_extra:
                for sign, inner_pt, inner_line, outer_pt in ((1, ends[side][1], lt, m_t), (-1, ends[side][0], lb, m_b)):
                    a = pt(side * L2, sign * H)
                    c = pt(xb, sign * H)
                    v_in, v_out, h_far = geo.addLine(inner_pt, a), geo.addLine(outer_pt, c), geo.addLine(a, c)
                    for cv in (v_in, v_out):
                        geo.mesh.setTransfiniteCurve(cv, n_extra + 1)
                    geo.mesh.setTransfiniteCurve(h_far, n_block + 1)
                    groups[name].append(geo.addPlaneSurface([geo.addCurveLoop([inner_line, v_out, -h_far, -v_in])]))
        for c in (neck_line, *end_lines.values()):
            geo.mesh.setTransfiniteCurve(c, across + 1)
        geo.synchronize()
        return mesh_structured_plan(gmsh, groups, "the hinge plan", dict(corners))


def _steep_point(profile: Profile) -> float:
    """x > 0 where the notch's half-height first rises at 45 degrees (dh/dx = 2), or L/2."""
    L2 = profile.half_length
    x = np.linspace(0.0, L2, 2001)
    slope = np.gradient(np.asarray(profile.h(x), float) / 2, x)
    steep = np.flatnonzero(np.abs(slope) >= 1.0)
    return float(x[steep[0]]) if len(steep) else L2


def _arc_points(profile: Profile, x0: float, x1: float, n: int = 21) -> np.ndarray:
    """x of ``n`` points spaced evenly along the half-profile's arc from x0 to x1 (its steep end resolved)."""
    x = x0 + (x1 - x0) * (1 - np.cos(np.linspace(0, np.pi / 2, 400)))  # dense towards the vertical end
    y = np.asarray(profile.h(x), float) / 2
    s = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(x), np.diff(y)))])
    return np.interp(np.linspace(0, s[-1], n), s, x)


def _arc_length(profile: Profile, x0: float, x1: float) -> float:
    x = x0 + (x1 - x0) * (1 - np.cos(np.linspace(0, np.pi / 2, 400)))
    y = np.asarray(profile.h(x), float) / 2
    return float(np.hypot(np.diff(x), np.diff(y)).sum())


def _folded(plan) -> bool:
    """Does any quad8 of the plan have a non-positive Jacobian (at its nodes or its 3x3 Gauss points)?"""
    from ..fe.elements import ELEMENTS

    points2d, quads, _ = plan
    et = ELEMENTS["quad8"]
    xi = np.vstack([et.natural_nodes, et.quadrature(4)[0]])
    _, dN = et.shape(xi)  # (nq, 8, 2)
    J = np.einsum("eni,qnj->eqij", np.asarray(points2d)[np.asarray(quads)], dN)
    det = J[..., 0, 0] * J[..., 1, 1] - J[..., 0, 1] * J[..., 1, 0]
    return bool((det.min(axis=1) <= 1e-12 * np.abs(det).max()).any())


def _regions_by_x(model, L2: float):
    """base: x <= -L/2, tip: x >= L/2, hinge: between (nodes on x = +-L/2 in both): the split plan's mesh has a
    node line there (its transfinite blocks interpolate straight between the arcs' ends)."""
    eps = 1e-9 + 1e-9 * L2
    for name, test in (("base", lambda x, y, z: x <= -L2 + eps), ("tip", lambda x, y, z: x >= L2 - eps),
                       ("hinge", lambda x, y, z: np.abs(x) <= L2 + eps)):
        model.regions[name] = Region(name, nodes_where(model, test))


def closed_forms(profile: Profile, width: float) -> dict:
    out = {"rotational_stiffness_1d_exact": ClosedForm(
        formula="K = 1 / int dx / (E b h(x)^3 / 12) over the profile (exact 1-D beam integral)",
        unit="N*m/rad", compute=lambda m: 1 / compliance_exact(profile, width, m.youngs_modulus)["rz_moment"],
        fe_moment_stiffness=("tip", 5)),
        "axial_stiffness_1d_exact": ClosedForm(
        formula="k = 1 / int dx / (E b h(x))", unit="N/m",
        compute=lambda m: 1 / compliance_exact(profile, width, m.youngs_modulus)["x_force"],
        fe_moment_stiffness=("tip", 0))}
    if profile.kind == "circular":
        out["rotational_stiffness_paros_weisbord_simplified"] = ClosedForm(
            formula="K = 2 E b t^(5/2) / (9 pi sqrt(R)) (Paros & Weisbord 1965, t << R)", unit="N*m/rad",
            compute=lambda m: paros_weisbord_simplified(profile.size, profile.thickness, width, m.youngs_modulus),
            fe_moment_stiffness=("tip", 5))
    return out


def _describe(profile: Profile, width: float) -> str:
    if profile.kind == "circular":
        dims = f"R {profile.size * 1e3:g} mm"
    elif profile.kind == "corner_filleted":
        dims = f"L {profile.length * 1e3:g} mm, fillet {profile.size * 1e3:g} mm"
    elif profile.kind == "elliptical":
        dims = f"semi-axes {profile.half_length * 1e3:g} x {profile.size * 1e3:g} mm"
    else:
        dims = f"L {profile.length * 1e3:g} mm"
    return (f"notch hinge ({profile.kind}): {dims}, t {profile.thickness * 1e3:g} mm, width {width * 1e3:g} mm, "
            "hex20 extruded")
