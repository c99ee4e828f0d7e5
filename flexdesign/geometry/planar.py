"""Plan views of planar flexure parts built from OpenCASCADE pieces: blocks, bars, notch cuts.

A part is a list of named 2-D pieces (polygons, polygons with circular notches cut in pairs) that
touch along edges; :meth:`Shapes.mesh` fragments them into one conforming plan, refines the named
flexure pieces and every notch neck, and meshes it with quadratic quadrilaterals for extrusion
(:mod:`flexdesign.geometry.extrude`).
"""

from __future__ import annotations

import numpy as np

from ..memory import assembly_bytes, check_memory
from . import morph, watchdog
from .extrude import mesh_plan_quads, plan_mesh, same_plan_mesh
from .gmsh_mesh import MM

# notched profiles are meshed by the quasi-structured mesher (it grades necks well; measured in
# notch_guider and bridge_lever), which splits its quads once: the size field asks for twice the size
QQS = 2.0


class Shapes:
    """Named plan pieces in the current gmsh model (coordinates in m; gmsh works in mm)."""

    def __init__(self, gmsh):
        self.gmsh = gmsh
        self.occ = gmsh.model.occ
        self.pieces: list[tuple[str, int]] = []
        self.necks: list[np.ndarray] = []
        self.s = 1 / MM

    def polygon(self, pts) -> int:
        tags = [self.occ.addPoint(x * self.s, y * self.s, 0) for x, y in pts]
        lines = [self.occ.addLine(tags[i], tags[(i + 1) % len(tags)]) for i in range(len(tags))]
        return self.occ.addPlaneSurface([self.occ.addCurveLoop(lines)])

    def rect(self, x0, x1, y0, y1) -> int:
        return self.polygon([(x0, y0), (x1, y0), (x1, y1), (x0, y1)])

    def notch(self, bar: int, centres, axis, radius, thickness) -> list[int]:
        """Cut a circular notch pair (radius, minimum thickness) across ``bar`` at each centre on its
        axis (unit vector ``axis``); returns the remaining surface tags.

        Where a disc's centre falls within microns of the bar's edge (thickness + 2 radius equal to the
        bar's thickness to a few microns, as a matching search lands on), the cut leaves an arc of a few
        microns between the edge and the disc's seam, which no mesh resolves (a folded quad next to the
        notch guider's clamp at hinge_thickness 0.996 mm): edges under 1 % of the radius are healed away."""
        n = np.array([-axis[1], axis[0]])
        discs = []
        for centre in centres:
            self.necks.append(np.asarray(centre, float))
            for side in (1, -1):
                c = centre + side * (thickness / 2 + radius) * n
                discs.append((2, self.occ.addDisk(c[0] * self.s, c[1] * self.s, 0, radius * self.s, radius * self.s)))
        cut, _ = self.occ.cut([(2, bar)], discs)
        small = 0.01 * radius * self.s
        if any(self.occ.getMass(1, int(c)) < small for _, t in cut for loop in self.occ.getCurveLoops(t)[1] for c in loop):
            healed = self.occ.healShapes(cut, tolerance=small, fixDegenerated=True, fixSmallEdges=True,
                                         fixSmallFaces=True, sewFaces=False, makeSolids=False)
            cut = [(dim, t) for dim, t in healed if dim == 2]
        return [t for _, t in cut]

    def add(self, name: str, tags):
        for tag in np.atleast_1d(tags):
            self.pieces.append((name, int(tag)))

    def mesh(self, fine_pieces: dict, coarse: float, neck_size: float, notch_radius: float, notch_thickness: float,
             what: str, hex_per_quad: int = 1, size_from: str = "mesh.size"):
        """Fragment, size (``fine_pieces``: name -> size in m; necks graded to ``neck_size``), and
        mesh with quad8.  Returns :func:`~flexdesign.geometry.extrude.plan_mesh`'s arrays.

        Before meshing, the plan's quads are estimated from its areas and sizes: when the model of
        ``hex_per_quad`` hex20 per quad (layers x copies) could not be assembled in the memory free,
        it is refused naming ``size_from``, the parameter that set the sizes (gmsh would otherwise
        mesh for minutes and the assembly be killed)."""
        gmsh, occ, s = self.gmsh, self.occ, self.s
        objects = [(2, t) for _, t in self.pieces]
        if len(objects) > 1:
            _, out_map = occ.fragment(objects[:1], objects[1:])
        else:
            out_map = [objects]
        occ.synchronize()
        groups: dict[str, list[int]] = {}
        for (name, _), produced in zip(self.pieces, out_map):
            groups.setdefault(name, []).extend(t for _, t in produced)
        for name, tags in groups.items():
            gmsh.model.addPhysicalGroup(2, tags, name=name)
        # the estimate is 0.3-1.6x gmsh's count (geometry/*.toml, benchmarks/meshes.py): halved, so that no model that fits is
        # refused here; the assembly's exact check follows the meshing
        quads = self.estimated_quads(groups, fine_pieces, coarse, neck_size, notch_radius, notch_thickness) / 2
        check_memory(assembly_bytes(int(quads * hex_per_quad), 20),
                     f"meshing {what} at {neck_size:.3g} m (set by {size_from}) into ~{quads * hex_per_quad:.3g} hex20",
                     "estimated from the plan's areas and sizes")
        watchdog.allow(2 * quads * hex_per_quad)
        self._size_fields(groups, fine_pieces, coarse, neck_size, notch_radius, notch_thickness)
        inputs = {"fine": fine_pieces, "coarse": coarse, "neck_size": neck_size, "notch_radius": notch_radius,
                  "notch_thickness": notch_thickness, "necks": [list(map(float, c)) for c in self.necks], "qqs": QQS}

        def generate():
            mesh_plan_quads(gmsh, QQS * coarse * s, min(neck_size, coarse) * s / 4, what, method="qqs")
            return plan_mesh(gmsh, MM)

        return morph.plan(gmsh, lambda: same_plan_mesh(gmsh, inputs, generate))

    def _size_fields(self, groups, fine_pieces, coarse, neck_size, notch_radius, notch_thickness):
        """The background size field: each fine piece at its size, the necks graded to ``neck_size``."""
        gmsh, occ, s = self.gmsh, self.occ, self.s
        f = gmsh.model.mesh.field
        fields = []
        for name, size in fine_pieces.items():
            if name not in groups:
                continue
            constant = f.add("Constant")
            f.setNumber(constant, "VIn", QQS * size * s)
            f.setNumber(constant, "VOut", QQS * coarse * s)
            f.setNumbers(constant, "SurfacesList", groups[name])
            f.setNumber(constant, "IncludeBoundary", 1)
            fields.append(constant)
        if self.necks:
            pts = [occ.addPoint(c[0] * s, c[1] * s, 0) for c in self.necks]
            occ.synchronize()
            dist = f.add("Distance")
            f.setNumbers(dist, "PointsList", pts)
            grade = f.add("Threshold")
            f.setNumber(grade, "InField", dist)
            f.setNumber(grade, "SizeMin", QQS * neck_size * s)
            f.setNumber(grade, "SizeMax", QQS * coarse * s)
            f.setNumber(grade, "DistMin", (notch_thickness / 2 + notch_radius / 2) * s)
            f.setNumber(grade, "DistMax", (2 * notch_radius + notch_thickness) * s)
            fields.append(grade)
        if fields:
            both = f.add("Min")
            f.setNumbers(both, "FieldsList", fields)
            f.setAsBackgroundMesh(both)

    def estimated_quads(self, groups, fine_pieces, coarse, neck_size, notch_radius, notch_thickness) -> float:
        """Quads the plan will have: each piece's area / its size^2, plus each neck's graded disc
        (constant ``neck_size`` to DistMin, then linear to ``coarse`` at DistMax, as the field),
        a neck's share at most its whole part at ``neck_size``."""
        area = {name: sum(self.occ.getMass(2, t) for t in tags) * MM**2 for name, tags in groups.items()}
        quads = sum(a / fine_pieces.get(name, coarse) ** 2 for name, a in area.items())
        if self.necks and neck_size < coarse:
            r0 = notch_thickness / 2 + notch_radius / 2
            r1 = 2 * notch_radius + notch_thickness
            r = np.linspace(r0, r1, 64)
            h = neck_size + (coarse - neck_size) * (r - r0) / (r1 - r0)
            disc = np.pi * r0**2 / neck_size**2 + np.trapezoid(2 * np.pi * r / h**2, r)
            quads += min(len(self.necks) * disc, sum(area.values()) / neck_size**2)
        return quads
