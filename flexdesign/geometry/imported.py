"""Meshes and CAD that engineers bring: ``kind = "mesh"`` (a mesh file) and ``kind = "step"``.

``kind = "mesh"``: ``file`` (gmsh .msh with physical groups, Abaqus/CalculiX .inp with NSET/ELSET,
or .vtu with cell sets / 0-1 point-data arrays), ``length_unit`` of its coordinates.  Read by
meshio, which converts every format's node order to VTK's.

``kind = "step"``: ``file`` (.step/.stp; its own unit is honoured), and named regions picked by bounding
box: ``[[region]] name = "clamp", box = [x0, y0, z0, x1, y1, z1]`` (lengths) selects the CAD faces
lying inside the box.  Meshed by gmsh like every other kind.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import InputError
from ..inputs.schema import REQUIRED, Field, Nested, Quantity, Table, Text, Vector
from ..units import length_scale
from . import gmsh_mesh
from .model import Mesh, Model, Region
from .params import Params, text

MESH_FILE = Table("mesh", "a mesh file with named groups (gmsh .msh, Abaqus/CalculiX .inp, .vtu)", [
    text("file", doc="the mesh file, relative to the description"),
    text("length_unit", "m", "the unit of its coordinates (mm, m, in ...)"),
])
STEP_REGION = Table("region", "a named region: the CAD faces inside a box", [
    Field("name", Text(), REQUIRED, "its name"),
    Field("box", Vector(Quantity("length"), 6,
                        ("x0", "y0", "z0", "x1", "y1", "z1")), REQUIRED, "the box's corners"),
])
STEP_FILE = Table("step", "a STEP (CAD) file meshed by gmsh; regions picked by boxes", [
    text("file", doc="the .step / .stp file, relative to the description"),
    Field("region", Nested(STEP_REGION, many=True), None, "named face regions"),
])

# meshio cell type -> ours
_MESHIO_VOLUME = {"tetra10": "tet10", "tetra": "tet4", "hexahedron20": "hex20"}


def _file(p: Params, source_dir, suffixes):
    path = Path(p.get("file"))
    if not path.is_absolute():
        path = Path(source_dir) / path
    if not path.is_file():
        raise InputError(f"{p.kind}.file: {str(path)!r} does not exist")
    if path.suffix.lower() not in suffixes:
        raise InputError(f"{p.kind}.file: {path.name!r} has an unsupported extension; allowed {sorted(suffixes)}")
    return path


def build_mesh(raw: dict, mesh_settings, source_dir) -> Model:
    import meshio

    p = Params(MESH_FILE, raw)
    path = _file(p, source_dir, {".msh", ".inp", ".vtu"})
    scale = length_scale(p.get("length_unit"), "mesh.length_unit")
    p.done()
    if mesh_settings.size is not None:
        raise InputError("mesh.size: kind = \"mesh\" uses the file's mesh as it is; remove [mesh] size "
                         "(or describe the part with a kind that can remesh: box, step, flexure kinds)")
    try:
        m = meshio.read(path)
    except Exception as exc:
        raise InputError(f"mesh.file: cannot read {path.name!r} ({type(exc).__name__}: {exc})".splitlines()[0]) from None
    blocks = [(i, b) for i, b in enumerate(m.cells) if b.type in _MESHIO_VOLUME]
    types = {b.type for _, b in blocks}
    if len(types) != 1:
        found = sorted({b.type for b in m.cells})
        raise InputError(f"mesh.file: expected one volume element type of {sorted(_MESHIO_VOLUME)}, found {found}")
    etype = _MESHIO_VOLUME[types.pop()]
    elements = np.vstack([b.data for _, b in blocks]).astype(np.int64)
    block_offset = {}
    offset = 0
    for i, b in blocks:
        block_offset[i] = offset
        offset += len(b.data)

    used = np.unique(elements)
    index = np.full(len(m.points), -1, dtype=np.int64)
    index[used] = np.arange(len(used))
    mesh = Mesh(points=np.asarray(m.points, float)[used][:, :3] * scale, elements=index[elements], element_type=etype)

    regions: dict[str, Region] = {}
    for name, per_block in _cell_sets(m).items():
        nodes, elems = [], []
        for bi, ids in enumerate(per_block):
            if ids is None or len(ids) == 0:
                continue
            ids = np.asarray(ids, dtype=np.int64)
            nodes.append(np.asarray(m.cells[bi].data)[ids].ravel())
            if bi in block_offset:
                elems.append(ids + block_offset[bi])
        node_ids = index[np.unique(np.concatenate(nodes))] if nodes else np.zeros(0, np.int64)
        regions[name] = Region(name, np.unique(node_ids[node_ids >= 0]),
                               np.concatenate(elems) if elems else None)
    for name, ids in (m.point_sets or {}).items():
        node_ids = index[np.asarray(ids, dtype=np.int64)]
        regions[name] = Region(name, np.unique(node_ids[node_ids >= 0]))
    for name, values in (m.point_data or {}).items():
        values = np.asarray(values)
        if values.ndim == 1 and set(np.unique(values)) <= {0, 1} and name not in regions:
            node_ids = index[np.flatnonzero(values)]
            regions[name] = Region(name, np.unique(node_ids[node_ids >= 0]))
    return Model(mesh=mesh, regions=regions, description=f"mesh file {path.name}",
                 mesh_info={"file": str(path), "length_unit_m": scale})


def _cell_sets(m) -> dict:
    """Named cell sets, per block; gmsh physical groups through field_data when meshio gives no sets."""
    sets = {k: v for k, v in (m.cell_sets or {}).items() if not k.startswith("gmsh:")}
    if sets:
        return sets
    physical = (m.cell_data or {}).get("gmsh:physical")
    if physical is None:
        return {}
    for name, (tag, _dim) in (m.field_data or {}).items():
        sets[name] = [np.flatnonzero(np.asarray(block) == tag) for block in physical]
    return sets


def build_step(raw: dict, mesh_settings, source_dir) -> Model:
    p = Params(STEP_FILE, raw)
    path = _file(p, source_dir, {".step", ".stp"})
    regions = p.get("region") or []
    p.done()
    if mesh_settings.size is None:
        raise InputError("mesh.size: kind = \"step\" needs a [mesh] size (a length), since the CAD carries no "
                         "feature sizes flexdesign can trust")
    boxes = {}
    for r in regions:
        boxes[r["name"]] = tuple(v / gmsh_mesh.MM for v in r["box"])
    with gmsh_mesh.session("step") as gmsh:
        # OpenCASCADE converts the file's own unit to the target unit (our model unit, mm)
        gmsh.option.setString("Geometry.OCCTargetUnit", "MM")
        try:
            gmsh.model.occ.importShapes(str(path))
        except Exception:
            raise InputError(f"step.file: gmsh/OpenCASCADE cannot read {path.name!r} as STEP") from None
        gmsh.model.occ.synchronize()
        if not gmsh.model.getEntities(3):
            raise InputError(f"step.file: {path.name!r} contains no solid")
        gmsh_mesh.name_surfaces_by_box(gmsh, boxes)
        gmsh_mesh.name_all_volumes(gmsh)
        gmsh_mesh.generate(gmsh, mesh_settings.size / gmsh_mesh.MM, mesh_settings.order, "tet",
                           optimize_high_order=mesh_settings.optimize_high_order)
        model = gmsh_mesh.extract_valid(gmsh, description=f"STEP file {path.name}")
    model.mesh_info |= {"size_m": mesh_settings.size, "file": str(path)}
    return model
