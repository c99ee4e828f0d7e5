"""``kind = "parallelogram"``: a leaf-spring parallelogram (two parallel leaves between two blocks).

Plan in the xy plane: leaves of ``length`` L along x, ``thickness`` t along y, ``leaf_spacing`` d
between their mid-planes; extruded over ``width`` b along z (hex20, fully structured).  Optional:
``block_length`` [L/3].  The moving block translates along y (the working direction).

Regions: volumes ``base``, ``leaves``, ``stage``; defaults: ``base`` clamped, reference ``stage``
rigid on the moving block (at its centre).  Beside the FE: the fixed-guided beam closed form
k_y = 2 E b t^3 / L^3 (two leaves, Euler-Bernoulli; FE differs by the leaves' shear, the blocks'
finite stiffness at the roots, and plane strain for wide leaves).

``links = "notch"``: four notch hinges instead — each leaf becomes a bar of ``thickness`` with a
circular notch pair (``hinge_radius``, minimum ``hinge_thickness``) near each end; beside the FE
k_y = 4 K / l^2 (rigid links, K the exact 1-D integral of one notch, l the hinge-centre distance).
Meshed as a graded quad plan (notch necks at a quarter of the hinge thickness) extruded into hex20.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import InputError
from ..formulas import ClosedForm
from ..inputs import FixSpec, ReferenceSpec
from ..inputs.schema import Table
from . import gmsh_mesh
from .extrude import Segment, extrude, mesh_structured_plan
from .params import Params, choice, length

MM = gmsh_mesh.MM
ACROSS = 2  # quadratic elements across each leaf's thickness
PARAMETERS = Table("parallelogram", "two parallel leaves (or four notch hinges) between two blocks", [
    length("length", doc="leaf length, along x"),
    length("thickness", doc="leaf (or link bar) thickness, along y (<= length / 5)"),
    length("leaf_spacing", doc="between the leaves' mid-planes (> 2 thickness)"),
    length("width", doc="along z"),
    length("block_length", None, "the blocks' length", default_doc="length / 3"),
    choice("links", ("leaf", "notch"), "leaf", "uniform leaves, or bars with two notch hinges each"),
    length("hinge_radius", None, "links = notch: notch radius"),
    length("hinge_thickness", None, "links = notch: notch minimum thickness (<= 0.9 thickness)"),
])


def read(raw):
    p = Params(PARAMETERS, raw)
    L = p.get("length")
    t = p.get("thickness", maximum=L / 5, because="length / 5")
    d = p.get("leaf_spacing")
    if d <= 2 * t:
        raise InputError(f"parallelogram.leaf_spacing: the leaves overlap; got {d:g} m (allowed > 2 x thickness "
                         f"= {2 * t:g} m)")
    b = p.get("width")
    block = p.get("block_length", L / 3)
    links = p.get("links")
    notch = None
    if links == "notch":
        for key in ("hinge_radius", "hinge_thickness"):
            if not p.given(key):
                raise InputError(f"parallelogram.{key}: missing (required by links = \"notch\")")
        R = p.get("hinge_radius")
        tn = p.get("hinge_thickness", maximum=0.9 * t, because="0.9 thickness")
        offset = 1.5 * R
        if L - 2 * offset < 2 * R:
            raise InputError(f"parallelogram.hinge_radius: the two notches of a link overlap; must be <= "
                             f"{L / 5:.4g} m for length {L:g} m, got {R:g} m")
        notch = (R, tn, offset)
    p.done()
    return L, t, d, b, block, notch


def build(raw: dict, mesh_settings, source_dir):
    L, t, d, b, block, notch = read(raw)
    if notch is not None:
        return _build_notched(L, t, d, b, block, notch, mesh_settings)
    if mesh_settings.element == "tet":
        raise InputError("mesh.element: parallelogram is meshed with extruded hex20 only; remove element = \"tet\"")
    size = mesh_settings.size or max(t / ACROSS * 4, L / 40)  # along the leaves: aspect <= 4 in the hex20
    s = 1 / MM
    # y bands: bottom leaf, gap, top leaf
    ys = [-d / 2 - t / 2, -d / 2 + t / 2, d / 2 - t / 2, d / 2 + t / 2]
    counts = [ACROSS, max(2, math.ceil((d - t) / max(size, t))), ACROSS]
    xs = [-block, 0.0, L, L + block]
    xcounts = [max(2, math.ceil(block / max(size, t))), max(4, math.ceil(L / size)),
               max(2, math.ceil(block / max(size, t)))]
    with gmsh_mesh.session("parallelogram") as gmsh:
        geo = gmsh.model.geo
        P = {(i, j): geo.addPoint(x * s, y * s, 0) for i, x in enumerate(xs) for j, y in enumerate(ys)}
        H, V = {}, {}
        for j in range(4):
            for i in range(3):
                H[i, j] = geo.addLine(P[i, j], P[i + 1, j])
                geo.mesh.setTransfiniteCurve(H[i, j], xcounts[i] + 1)
        for i in range(4):
            for j in range(3):
                V[i, j] = geo.addLine(P[i, j], P[i, j + 1])
                geo.mesh.setTransfiniteCurve(V[i, j], counts[j] + 1)
        groups = {"base": [], "leaves": [], "stage": []}
        for i in range(3):
            for j in range(3):
                if i == 1 and j == 1:
                    continue  # the gap between the leaves
                loop = geo.addCurveLoop([H[i, j], V[i + 1, j], -H[i, j + 1], -V[i, j]])
                groups[("base", "leaves", "stage")[i]].append(geo.addPlaneSurface([loop]))
        geo.synchronize()
        points2d, quads, names = mesh_structured_plan(gmsh, groups, "the parallelogram plan")
    layers = int(np.clip(math.ceil(b / max(size, t)), 2, 8))
    model = extrude(points2d, quads, names, [Segment(0.0, b, layers, ("base", "leaves", "stage"))],
                    description=f"leaf parallelogram: L {L * 1e3:g} mm, t {t * 1e3:g} mm, spacing {d * 1e3:g} mm, "
                                f"width {b * 1e3:g} mm, hex20 extruded")
    model.mesh_info |= {"size_m": size, "leaf_layers_across": ACROSS, "width_layers": layers}
    model.default_fixes = [FixSpec(dofs=(0, 1, 2), region="base")]
    model.default_references = [ReferenceSpec("stage", "stage", "rigid", (L + block / 2, 0.0, b / 2))]
    model.analytic = {"working_stiffness_two_leaves": ClosedForm(
        formula="k_y = 2 E b t^3 / L^3 (two fixed-guided Euler-Bernoulli leaves)", unit="N/m",
        compute=lambda m: 2 * m.youngs_modulus * b * t**3 / L**3, fe_stiffness=("stage", 1))}
    return model


def _build_notched(L, t, d, b, block, notch, mesh_settings):
    from ..formulas.hinges import Profile, compliance_exact
    from . import planar

    R, tn, offset = notch
    if mesh_settings.element == "tet":
        raise InputError("mesh.element: parallelogram is meshed with extruded hex20 only; remove element = \"tet\"")
    fine = mesh_settings.size or tn / 4  # four quadratic elements across each neck
    coarse = max(fine, t / 2)
    half = d / 2 + t / 2
    with gmsh_mesh.session("parallelogram") as gmsh:
        shapes = planar.Shapes(gmsh)
        shapes.add("base", shapes.rect(-block, 0.0, -half, half))
        shapes.add("stage", shapes.rect(L, L + block, -half, half))
        for y in (-d / 2, d / 2):
            bar = shapes.rect(0.0, L, y - t / 2, y + t / 2)
            centres = [np.array([offset, y]), np.array([L - offset, y])]
            shapes.add("links", shapes.notch(bar, centres, np.array([1.0, 0.0]), R, tn))
        layers = int(np.clip(math.ceil(b / (2 * tn)), 2, 8))
        points2d, quads, names = shapes.mesh({"links": max(fine, t / 3)}, coarse, fine, R, tn, "the parallelogram plan",
                                             layers, "mesh.size" if mesh_settings.size else "parallelogram.hinge_thickness / 4")
    model = extrude(points2d, quads, names, [Segment(0.0, b, layers, ("base", "links", "stage"))],
                    description=f"notch-hinge parallelogram: links {L * 1e3:g} mm, bar {t * 1e3:g} mm, notches R "
                                f"{R * 1e3:g} t {tn * 1e3:g} mm, spacing {d * 1e3:g} mm, width {b * 1e3:g} mm, hex20 extruded")
    model.mesh_info |= {"size_m": fine, "neck_size_m": fine, "coarse_size_m": coarse, "width_layers": layers}
    model.default_fixes = [FixSpec(dofs=(0, 1, 2), region="base")]
    model.default_references = [ReferenceSpec("stage", "stage", "rigid", (L + block / 2, 0.0, b / 2))]
    hinge_distance = L - 2 * offset
    model.analytic = {"working_stiffness_four_notches": ClosedForm(
        formula="k_y = 4 K / l^2 (rigid links, K exact 1-D integral of one circular notch, l hinge distance)",
        unit="N/m", fe_stiffness=("stage", 1),
        compute=lambda m: 4 / compliance_exact(Profile("circular", R, tn), b, m.youngs_modulus)["rz_moment"]
        / hinge_distance**2)}
    return model
