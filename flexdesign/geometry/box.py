"""``kind = "box"``: a block from the origin, the simplest verification part.

Parameters: ``length`` (x), ``width`` (y), ``height`` (z).  Regions: faces ``xmin xmax ymin ymax
zmin zmax`` and the volume ``body``.  With ``[mesh] element = "hex"`` the block is meshed with
structured hex20 elements (transfinite), otherwise tet10.
"""

from __future__ import annotations

import math

from ..inputs.schema import Table
from . import gmsh_mesh
from .params import Params, length

MM = gmsh_mesh.MM
PARAMETERS = Table("box", "a block from the origin (the verification part)", [
    length("length", doc="along x"), length("width", doc="along y"), length("height", doc="along z")])


def default_size(length, width, height):
    """Two quadratic elements through the smallest dimension: converged to ~1 % in bending."""
    return min(length, width, height) / 2


def build(raw: dict, mesh_settings, source_dir):
    p = Params(PARAMETERS, raw)
    L, W, H = p.get("length"), p.get("width"), p.get("height")
    p.done()
    size = mesh_settings.size or default_size(L, W, H)
    dims = [L / MM, W / MM, H / MM]
    with gmsh_mesh.session("box") as gmsh:
        gmsh.model.occ.addBox(0, 0, 0, *dims)
        gmsh.model.occ.synchronize()
        faces = {}
        for axis, name in enumerate("xyz"):
            lo = [0.0, 0.0, 0.0]
            hi = list(dims)
            hi[axis] = 0.0
            faces[f"{name}min"] = (*lo, *hi)
            lo2 = [0.0, 0.0, 0.0]
            lo2[axis] = dims[axis]
            faces[f"{name}max"] = (*lo2, *dims)
        gmsh_mesh.name_surfaces_by_box(gmsh, faces)
        gmsh_mesh.name_all_volumes(gmsh)
        if mesh_settings.element == "hex":
            _transfinite(gmsh, dims, size / MM)
        gmsh_mesh.generate(gmsh, size / MM, mesh_settings.order, mesh_settings.element or "tet",
                           optimize_high_order=mesh_settings.optimize_high_order)
        model = gmsh_mesh.extract_valid(gmsh, description=f"box {L * 1e3:g} x {W * 1e3:g} x {H * 1e3:g} mm")
    model.mesh_info |= {"size_m": size, "default_size_m": default_size(L, W, H)}
    return model


def _transfinite(gmsh, dims, size):
    for dim, tag in gmsh.model.getEntities(1):
        x0, y0, z0, x1, y1, z1 = gmsh.model.getBoundingBox(dim, tag)
        extent = max(x1 - x0, y1 - y0, z1 - z0)
        gmsh.model.mesh.setTransfiniteCurve(tag, max(2, math.ceil(extent / size) + 1))
    for dim, tag in gmsh.model.getEntities(2):
        gmsh.model.mesh.setTransfiniteSurface(tag)
        gmsh.model.mesh.setRecombine(2, tag)
    for dim, tag in gmsh.model.getEntities(3):
        gmsh.model.mesh.setTransfiniteVolume(tag)
        gmsh.model.mesh.setRecombine(3, tag)
