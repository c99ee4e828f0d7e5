"""Writing a meshed part: VTU (ParaView), gmsh MSH (named groups round-trip through kind = "mesh"),
STL (boundary triangles through trimesh, checked watertight), and the mesh-quality line."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import InputError
from ..fe.elements import HEX_EDGES, TET_EDGES
from ..fe.quality import POOR_ELEMENT, check_elements, jacobian_ratio
from .output import MESHIO_CELL

FACE_CELL = {"tri6": "triangle6", "tri3": "triangle", "quad8": "quad8"}


def quality(model) -> dict:
    """Element count, worst scaled Jacobian (raises on an invalid element) and edge aspect ratios."""
    mesh = model.mesh
    edges = HEX_EDGES if mesh.element_type == "hex20" else TET_EDGES
    corners = mesh.points[mesh.elements[:, : mesh.etype.n_corners]]
    lengths = np.stack([np.linalg.norm(corners[:, a] - corners[:, b], axis=1) for a, b in edges], axis=1)
    aspect = lengths.max(axis=1) / lengths.min(axis=1)
    ratios = jacobian_ratio(mesh)
    poor = np.flatnonzero(ratios < POOR_ELEMENT)
    return {"elements": int(len(mesh.elements)), "nodes": int(mesh.n_nodes), "element": mesh.element_type,
            "worst_scaled_jacobian": check_elements(mesh, ratios), "max_aspect_ratio": float(aspect.max()),
            "median_aspect_ratio": float(np.median(aspect)), "poor_elements": int(len(poor)),
            "worst_element_centre_m": mesh.points[mesh.elements[int(np.argmin(ratios))]].mean(axis=0).tolist()}


def quality_line(q: dict) -> str:
    line = (f"mesh quality: {q['elements']} {q['element']} elements, {q['nodes']} nodes, worst scaled Jacobian "
            f"{q['worst_scaled_jacobian']:.3f}, aspect ratio max {q['max_aspect_ratio']:.2f} "
            f"(median {q['median_aspect_ratio']:.2f})")
    if q.get("poor_elements"):
        where = [round(v * 1e3, 3) for v in q["worst_element_centre_m"]]
        line += (f"\nnote: {q['poor_elements']} element(s) below a scaled Jacobian of {POOR_ELEMENT} (the worst near "
                 f"{where} mm): valid, but their stresses are left out of the reported peaks (analyze says where)")
    return line


def boundary_triangles(mesh) -> np.ndarray:
    faces, _ = mesh.boundary_faces()
    if mesh.etype.face_type.startswith("tri"):
        return faces[:, :3]
    return np.vstack([faces[:, [0, 1, 2]], faces[:, [0, 2, 3]]])


def write(model, path, spec=None):
    """Write the model's mesh; the format by the suffix (:data:`WRITERS`; ``.inp`` with the description's
    material, if given)."""
    path = Path(path)
    writer = WRITERS.get(path.suffix.lower())
    if writer is None:
        raise InputError(f"mesh.out: unknown mesh format {path.suffix!r} (allowed {', '.join(FORMATS)})")
    return writer(model, path, spec)


def _inp(model, path, spec) -> dict:
    from ..fe.calculix import write_mesh

    write_mesh(path, model.mesh, model.regions, spec.material if spec is not None else None)
    return {}


def _vtu(model, path, spec) -> dict:
    """The mesh with each named region as a 0/1 point field (ParaView: threshold on it)."""
    import meshio

    mesh = model.mesh
    point_data = {}
    for name, region in model.regions.items():
        flag = np.zeros(mesh.n_nodes, dtype=np.int8)
        flag[region.nodes] = 1
        point_data[name] = flag
    meshio.write(path, meshio.Mesh(mesh.points, [(MESHIO_CELL[mesh.element_type], mesh.elements)],
                                   point_data=point_data), binary=True)
    return {}


def _stl(model, path, spec=None) -> dict:
    """The boundary triangles (in mm: STL has no units), checked watertight."""
    import trimesh

    mesh = model.mesh
    tri = boundary_triangles(mesh)
    used = np.unique(tri)
    index = np.full(mesh.n_nodes, -1)
    index[used] = np.arange(len(used))
    surface = trimesh.Trimesh(vertices=mesh.points[used] * 1e3, faces=index[tri], process=True)
    if not surface.is_watertight:
        raise InputError("mesh: the boundary surface is not watertight (the mesh has holes or "
                         "non-manifold edges); the STL was not written")
    surface.export(path)  # STL has no units: written in millimetres, the CAD convention
    return {"watertight": True, "triangles": int(len(surface.faces)), "stl_unit": "mm"}


def _msh(model, path, spec=None) -> dict:
    """gmsh .msh: volume cells tagged 1 ("body" unless volume regions partition the part), faces per region."""
    import meshio

    mesh = model.mesh
    cells, physical, field_data = [], [], {}
    tag = 1
    volume_regions = {n: r for n, r in model.regions.items() if r.elements is not None and len(r.elements)}
    owner = np.zeros(len(mesh.elements), dtype=int)
    if volume_regions and sum(len(r.elements) for r in volume_regions.values()) == len(mesh.elements):
        for name, r in volume_regions.items():
            owner[r.elements] = tag
            field_data[name] = np.array([tag, 3])
            tag += 1
    else:
        owner[:] = tag
        field_data["body"] = np.array([tag, 3])
        tag += 1
    for t in np.unique(owner):
        cells.append((MESHIO_CELL[mesh.element_type], mesh.elements[owner == t]))
        physical.append(np.full(np.count_nonzero(owner == t), t))
    for name, region in model.regions.items():
        if name in field_data:
            continue
        faces = region.faces(mesh)
        if len(faces):
            cells.append((FACE_CELL[mesh.etype.face_type], faces))
            physical.append(np.full(len(faces), tag))
            field_data[name] = np.array([tag, 2])
            tag += 1
    meshio.write(path, meshio.Mesh(mesh.points, cells, cell_data={"gmsh:physical": physical,
                                                                 "gmsh:geometrical": physical},
                                   field_data=field_data), file_format="gmsh22", binary=False)
    return {}


# a mesh format: its suffix -> its writer (model, path, spec) -> what it adds to the printout; one entry each
WRITERS = {".vtu": _vtu, ".msh": _msh, ".inp": _inp, ".stl": _stl}
FORMATS = tuple(WRITERS)
