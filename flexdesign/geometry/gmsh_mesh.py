"""gmsh (OpenCASCADE) session handling and mesh extraction into a :class:`Model`.

Geometry is built in millimetres (OpenCASCADE's fixed tolerances, ~1e-7 model units, are made for
that scale) and scaled to metres on extraction.

gmsh's node order differs from VTK / CalculiX for tet10 (last two midside nodes swapped) and hex20
(edge order); ``_GMSH_TO_VTK`` permutes.  ``gmsh.model.mesh.getElements`` returns gmsh's order.
"""

from __future__ import annotations

import contextlib

import numpy as np

from ..errors import InputError
from ..memory import assembly_bytes, check_memory, release_freed_memory
from . import watchdog
from .model import Mesh, Model, Region

MM = 1e-3  # metres per model unit

# gmsh element type -> (our name, permutation from gmsh's node order to VTK's)
_GMSH_TO_VTK = {
    4: ("tet4", [0, 1, 2, 3]),
    11: ("tet10", [0, 1, 2, 3, 4, 5, 6, 7, 9, 8]),
    17: ("hex20", [0, 1, 2, 3, 4, 5, 6, 7, 8, 11, 13, 9, 16, 18, 19, 17, 10, 12, 14, 15]),
}


@contextlib.contextmanager
def session(name: str = "flexdesign"):
    """An initialised gmsh with terminal output off; always finalised."""
    import gmsh

    if gmsh.isInitialized():
        gmsh.finalize()
    # interruptible=False: gmsh must not install a SIGINT handler (breaks worker processes); no config files
    # read; the FLTK layer compiled into gmsh writes ~/.fltk/fltk.org/fltk.prefs at initialisation, so HOME
    # points at a scratch folder meanwhile (FLTK's system file, /etc/fltk, is written only where the user may)
    with _scratch_home():
        gmsh.initialize(readConfigFiles=False, interruptible=False)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.option.setNumber("General.Verbosity", 1)
        gmsh.model.add(name)
        yield gmsh
    finally:
        gmsh.finalize()
        release_freed_memory()  # gmsh's freed model and mesh would otherwise stay resident beside the FE


@contextlib.contextmanager
def _scratch_home():
    import os
    import shutil
    import tempfile

    scratch = tempfile.mkdtemp(prefix="flexdesign-gmsh-home-")
    before = os.environ.get("HOME")
    os.environ["HOME"] = scratch
    try:
        yield
    finally:
        if before is None:
            os.environ.pop("HOME", None)
        else:
            os.environ["HOME"] = before
        shutil.rmtree(scratch, ignore_errors=True)


def generate(gmsh, size_mm: float, order: int, element: str = "tet", size_min_mm: float | None = None,
             optimize_high_order: bool = False, elements_at_least: float = 0.0, size_from: str = "mesh.size"):
    """Mesh the current OCC model: 3-D tetrahedra (or recombined hexahedra), then raise the order.

    Refused before meshing when even a lower bound of the element count could not be assembled in the
    memory free: the model's volume at ``size_mm`` (six tetrahedra a cube), or the caller's
    ``elements_at_least`` (e.g. the material of its necks at their size), the size named by ``size_from``.
    A design perturbation's geometry is not meshed: the nominal mesh is moved onto it (:mod:`.morph`)."""
    from . import morph

    if morph.active():
        return
    volume = sum(gmsh.model.occ.getMass(3, t) for _, t in gmsh.model.occ.getEntities(3))
    count = max(6 * volume / size_mm**3, elements_at_least)
    nodes = {("tet", 1): 4, ("tet", 2): 10, ("hex", 1): 8, ("hex", 2): 20}[(element, order)]
    check_memory(assembly_bytes(int(count), nodes), f"meshing into at least ~{count:.3g} elements (sizes set by "
                 f"{size_from})", "a lower bound from the volumes and sizes")
    watchdog.allow(count)
    gmsh.option.setNumber("Mesh.MeshSizeMax", size_mm)
    gmsh.option.setNumber("Mesh.MeshSizeMin", size_min_mm if size_min_mm else size_mm / 100)
    gmsh.option.setNumber("Mesh.MeshSizeFromCurvature", 12)  # elements per 2*pi of curvature
    gmsh.option.setNumber("Mesh.MeshSizeExtendFromBoundary", 1)
    if element == "hex":
        gmsh.option.setNumber("Mesh.SecondOrderIncomplete", 1)  # hex20 (serendipity), not hex27
    try:
        gmsh.model.mesh.generate(3)
        gmsh.model.mesh.setOrder(order)
        if optimize_high_order and order > 1:
            gmsh.model.mesh.optimize("HighOrder")
    except Exception as exc:  # gmsh raises bare Exceptions with its log text
        raise InputError(f"mesh: gmsh could not mesh the geometry at size {size_mm:g} mm ({exc}); "
                         "try a smaller [mesh] size or check the parameters") from None


def extract_valid(gmsh, description: str = "", scale: float = MM) -> Model:
    """:func:`extract`, untangling folded curved elements with gmsh's high-order optimiser if needed.

    Curved quadratic tetrahedra can fold (negative Jacobian at a midside node) where a fine mesh meets
    a curved face; CalculiX refuses such meshes and an FE code that does not check computes garbage.
    """
    from ..fe.quality import jacobian_ratio
    from . import morph

    if morph.active():  # a design perturbation: the nominal mesh moved onto this geometry, not this mesh
        return morph.solid(gmsh, None, None, scale)
    model = extract(gmsh, description, scale)
    ratios = jacobian_ratio(model.mesh)
    folded = int(np.count_nonzero(ratios <= 1e-6))
    if folded:
        gmsh.model.mesh.optimize("HighOrder")
        model = extract(gmsh, description, scale)
        model.mesh_info["high_order_optimised"] = f"{folded} folded curved elements untangled by gmsh"
    from . import cad

    cad.capture_solid(gmsh, model)  # its OpenCASCADE shape, for CAD out (only while cad.capturing)
    return morph.solid(gmsh, model, model.node_tags, scale)


def extract(gmsh, description: str = "", scale: float = MM) -> Model:
    """The current gmsh mesh as a Model: volume elements, and every physical group as a Region."""
    node_tags, coords, _ = gmsh.model.mesh.getNodes()
    coords = coords.reshape(-1, 3) * scale
    types, _, conn = gmsh.model.mesh.getElements(3)
    types = list(types)
    if len(types) != 1 or types[0] not in _GMSH_TO_VTK:
        names = [gmsh.model.mesh.getElementProperties(t)[0] for t in types]
        raise InputError(f"mesh: expected one volume element type (tet4, tet10 or hex20), got {names or 'none'}")
    name, perm = _GMSH_TO_VTK[types[0]]
    nn = len(perm)
    elements_tags = np.asarray(conn[0], dtype=np.int64).reshape(-1, nn)[:, perm]

    # renumber: only nodes used by volume elements, contiguous from 0
    used = np.unique(elements_tags)
    index = np.full(int(node_tags.max()) + 1, -1, dtype=np.int64)
    index[used] = np.arange(len(used))
    tag_to_row = np.full(int(node_tags.max()) + 1, -1, dtype=np.int64)
    tag_to_row[node_tags.astype(np.int64)] = np.arange(len(node_tags))
    points = coords[tag_to_row[used]]
    elements = index[elements_tags]
    mesh = Mesh(points=points, elements=elements, element_type=name)

    # element tags of volume entities, for volume regions
    regions: dict[str, Region] = {}
    for dim, tag in gmsh.model.getPhysicalGroups():
        group_name = gmsh.model.getPhysicalName(dim, tag) or f"group_{dim}_{tag}"
        tags, _ = gmsh.model.mesh.getNodesForPhysicalGroup(dim, tag)
        tags = np.asarray(tags, dtype=np.int64)
        nodes = index[tags[tags < len(index)]]
        nodes = np.unique(nodes[nodes >= 0])
        element_ids = None
        if dim == 3:
            element_ids = _volume_group_elements(gmsh, tag, elements_tags)
        regions[group_name] = Region(group_name, nodes, element_ids)
    model = Model(mesh=mesh, regions=regions, description=description)
    model.node_tags = used  # gmsh's tag of each node (a design sensitivity's morph records them)
    return model


def _volume_group_elements(gmsh, tag, elements_tags):
    all_types, all_elem_tags, _ = gmsh.model.mesh.getElements(3)
    order = {int(t): i for i, t in enumerate(all_elem_tags[0])}
    ids = []
    for entity in gmsh.model.getEntitiesForPhysicalGroup(3, tag):
        _, etags, _ = gmsh.model.mesh.getElements(3, int(entity))
        if len(etags):
            ids.extend(order[int(t)] for t in etags[0])
    return np.array(sorted(ids), dtype=np.int64)


def name_surfaces_by_box(gmsh, boxes: dict[str, tuple], tol: float = 1e-6):
    """Physical surface groups from bounding boxes (model units): surfaces lying inside each box."""
    for name, (x0, y0, z0, x1, y1, z1) in boxes.items():
        entities = gmsh.model.getEntitiesInBoundingBox(x0 - tol, y0 - tol, z0 - tol, x1 + tol, y1 + tol, z1 + tol, 2)
        tags = [t for d, t in entities]
        if not tags:
            raise InputError(f"region {name!r}: no surface lies inside the box {[x0, y0, z0, x1, y1, z1]} (mm)")
        gmsh.model.addPhysicalGroup(2, tags, name=name)


def name_all_volumes(gmsh, name: str = "body"):
    vols = [t for d, t in gmsh.model.getEntities(3)]
    gmsh.model.addPhysicalGroup(3, vols, name=name)
