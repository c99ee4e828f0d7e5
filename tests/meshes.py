"""Benchmark geometries written as gmsh .msh files with physical groups (imported through
``kind = "mesh"``, so the tests exercise the mesh-file path as users use it)."""

from __future__ import annotations

import gmsh


def _start(name):
    if gmsh.isInitialized():
        gmsh.finalize()
    gmsh.initialize(interruptible=False)
    gmsh.option.setNumber("General.Terminal", 0)
    gmsh.model.add(name)


def _surfaces_where(predicate):
    out = []
    for dim, tag in gmsh.model.getEntities(2):
        bb = gmsh.model.getBoundingBox(dim, tag)
        if predicate(bb):
            out.append(tag)
    return out


def _finish(path, size, groups):
    gmsh.model.occ.synchronize()
    for name, tags in groups.items():
        gmsh.model.addPhysicalGroup(2, tags(), name=name)
    gmsh.model.addPhysicalGroup(3, [t for _, t in gmsh.model.getEntities(3)], name="body")
    gmsh.option.setNumber("Mesh.MeshSizeMax", size)
    gmsh.option.setNumber("Mesh.MeshSizeMin", size / 10)
    gmsh.option.setNumber("Mesh.MeshSizeFromCurvature", 24)
    gmsh.model.mesh.generate(3)
    gmsh.model.mesh.setOrder(2)
    gmsh.model.mesh.optimize("HighOrder")  # untangle curved tets that fold at fine sizes
    gmsh.write(str(path))
    gmsh.finalize()


def disc(path, outer_radius, thickness, size, inner_radius=0.0):
    """Disc (or annulus) in the xy plane, z from 0 to thickness (model units = mm).

    Groups: rim (outer cylinder), hole (inner cylinder), top, bottom, body.
    """
    _start("disc")
    occ = gmsh.model.occ
    d = occ.addCylinder(0, 0, 0, 0, 0, thickness, outer_radius)
    if inner_radius > 0:
        h = occ.addCylinder(0, 0, -1, 0, 0, thickness + 2, inner_radius)
        occ.cut([(3, d)], [(3, h)])
    occ.synchronize()
    eps = 1e-3 * thickness  # OCC pads bounding boxes by its tolerance
    _finish(path, size, {
        "rim": lambda: _surfaces_where(lambda b: b[3] - b[0] > 2 * outer_radius - eps and b[5] - b[2] > thickness - eps),
        "hole": lambda: _surfaces_where(lambda b: b[3] - b[0] < 2 * inner_radius + eps and b[5] - b[2] > thickness - eps),
        "top": lambda: _surfaces_where(lambda b: b[2] > thickness - eps),
        "bottom": lambda: _surfaces_where(lambda b: b[5] < eps),
    })


def nafems_le1(path, thickness, size):
    """NAFEMS LE1 elliptic membrane quarter (metres): between x²/2²+y²/1²=1 and x²/3.25²+y²/2.75²=1.

    Groups: outer, xsym (x = 0), ysym (y = 0), bottom, top, body.
    """
    _start("le1")
    occ = gmsh.model.occ
    outer = occ.addDisk(0, 0, 0, 3.25, 2.75)
    inner = occ.addDisk(0, 0, 0, 2.0, 1.0)
    quarter = occ.addRectangle(0, 0, 0, 4, 4)
    ring, _ = occ.cut([(2, outer)], [(2, inner)])
    face, _ = occ.intersect(ring, [(2, quarter)])
    occ.extrude(face, 0, 0, thickness)
    occ.synchronize()
    eps = 1e-4  # OCC pads bounding boxes by its tolerance
    _finish(path, size, {
        "outer": lambda: _surfaces_where(lambda b: b[3] > 3.25 - eps and b[4] > 2.75 - eps
                                         and b[5] - b[2] > thickness - eps),
        "xsym": lambda: _surfaces_where(lambda b: b[3] < eps),
        "ysym": lambda: _surfaces_where(lambda b: b[4] < eps),
        "bottom": lambda: _surfaces_where(lambda b: b[5] < eps),
        "top": lambda: _surfaces_where(lambda b: b[2] > thickness - eps),
    })


def annular_plate_spec(path, thickness_mm=1.0):
    """The a = 40 mm, b = 10 mm annular plate with a rigid (RBE2) boss and a 1 N axial load, as a spec."""
    from flexdesign import inputs

    return inputs.parse({"kind": "mesh", "material": "steel", "file": str(path), "length_unit": "mm",
                       "fix": [{"region": "rim"}],
                       "reference": [{"name": "boss", "region": "hole", "coupling": "rigid",
                                      "point": ["0 mm", "0 mm", f"{thickness_mm / 2} mm"]}],
                       "load": [{"reference": "boss", "force": ["0 N", "0 N", "1 N"]}]})
