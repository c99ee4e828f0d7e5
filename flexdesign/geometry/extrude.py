"""Extruded hex20 meshes for planar flexure parts.

gmsh meshes the part's plan view (the xy plane) with quadratic quadrilaterals only (quad8, curved
edges on curved boundaries); this module stacks that one 2-D mesh into hex20 layers over z
segments.  Each 2-D region (a physical surface: ``boss``, ``membrane``, ...) is extruded over the
z segments it spans, so parts of different heights share the same plan mesh and conform.

Hexahedra need far fewer DOFs than tetrahedra in thin plates in bending (a plan size of a few
thicknesses, where tet10 needs elements no larger than the thickness; default meshes of a 40 mm arc
diaphragm, 1 mm membrane: hex20 152 k DOFs with k_z 0.21 % from converged, tet10 299 k and 1.4 %), though
per DOF their factorisation is denser.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from .gmsh_mesh import MM
from .model import Mesh, Model, Region

@dataclass(frozen=True)
class Segment:
    """Extrude the 2-D regions ``regions`` from z0 to z1 (m) in ``layers`` element layers; name the volume."""

    z0: float
    z1: float
    layers: int
    regions: tuple[str, ...]


# (Mesh.Algorithm, Mesh.RecombinationAlgorithm, Mesh.MeshSizeFactor) tried in turn: blossom full-quad on
# Frontal-Delaunay for quads, then on Frontal-Delaunay, then the quasi-structured mesher
FULL_QUAD_ATTEMPTS = ((8, 3, 1.0), (6, 3, 1.0), (11, 1, 2.0))
QQS_ATTEMPTS = ((11, 1, 1.0),)
_ALGORITHM_NAMES = {8: "full-quad (frontal-Delaunay for quads)", 6: "full-quad (frontal-Delaunay)", 11: "quasi-structured"}


def mesh_plan_quads(gmsh, size_max, size_min, what, method="full_quad") -> str:
    """Mesh the current 2-D model with quadratic quads only (sizes in model units, from the background
    field the caller set); return the name of the mesher that did it.

    ``full_quad``: blossom full-quad recombination, all quads at the size asked.  It fails where a
    surface's boundary has an odd number of edges, can leave triangles, and at some sizes leaves a few
    folded quads at small concave arcs (before its slot tips were refined, the arc diaphragm's at plan
    sizes 0.7, 0.85, 0.95 and 1 mm: 15-21 quads, 1-1.7 % too stiff); each such mesh is discarded for
    the next of FULL_QUAD_ATTEMPTS, the last being gmsh's quasi-structured mesher (QQS), asked for
    twice the size because it splits its quads once.  QQS over-refines large plain blocks about 4x (a
    45 mm boss at 1 mm where 7.5 mm was asked: 600 k DOFs instead of 125 k for the Li stage's
    diaphragm) but grades small notched profiles well; ``qqs`` expects the caller's field at twice the
    size.
    """
    for key, value in (("Mesh.MeshSizeExtendFromBoundary", 0), ("Mesh.MeshSizeFromPoints", 0),
                       ("Mesh.MeshSizeFromCurvature", 16), ("Mesh.MeshSizeMax", size_max),
                       ("Mesh.MeshSizeMin", size_min), ("Mesh.RecombineAll", 1),
                       ("Mesh.Smoothing", 5),
                       ("Mesh.SecondOrderIncomplete", 1),
                       # midside nodes at the chords' middles: gmsh curves them through parametric
                       # midpoints (wrong across a circle's seam); _snap_to_curves projects them
                       ("Mesh.SecondOrderLinear", 1)):
        gmsh.option.setNumber(key, value)
    rejected = []
    try:
        for algorithm, recombination, size_factor in FULL_QUAD_ATTEMPTS if method == "full_quad" else QQS_ATTEMPTS:
            gmsh.model.mesh.clear()
            gmsh.option.setNumber("Mesh.Algorithm", algorithm)
            gmsh.option.setNumber("Mesh.RecombinationAlgorithm", recombination)
            gmsh.option.setNumber("Mesh.MeshSizeFactor", size_factor)
            try:
                gmsh.model.mesh.generate(2)
            except Exception as exc:
                if recombination != 3 or "divided by 2" not in str(exc):
                    raise
                rejected.append("an odd number of boundary edges")
                continue
            folded = folded_elements(gmsh)
            if _all_quads(gmsh) and not folded:
                break
            rejected.append(f"{folded} folded elements" if folded else "triangles left")
        else:
            raise InputError(f"mesh: gmsh could not mesh {what} with unfolded quadrilaterals "
                             f"({'; '.join(rejected)}); try another [mesh] size")
        _snap_to_curves(gmsh)
        gmsh.model.mesh.setOrder(2)
        _snap_to_curves(gmsh)
    except InputError:
        raise
    except Exception as exc:
        raise InputError(f"mesh: gmsh could not mesh {what} ({exc}); try another [mesh] size") from None
    return _ALGORITHM_NAMES[algorithm]


def folded_elements(gmsh) -> int:
    """How many 2-D elements of the current mesh are turned over against the rest of their surface.

    A folded quad covers part of its neighbours (or of a hole) with positive area of its own, so no
    quality measure of it alone shows it; its corners run the other way round than its surface's."""
    tags, coords, _ = gmsh.model.mesh.getNodes()
    xy = np.zeros((int(tags.max()) + 1, 2))
    xy[tags.astype(np.int64)] = coords.reshape(-1, 3)[:, :2]
    folded = 0
    for _, surface in gmsh.model.getEntities(2):
        areas = []
        for etype, _, conn in zip(*gmsh.model.mesh.getElements(2, surface)):
            _, _, _, n_nodes, _, n_corners = gmsh.model.mesh.getElementProperties(int(etype))
            nodes = np.asarray(conn, dtype=np.int64).reshape(-1, n_nodes)
            areas.append(_signed_area2(xy[nodes[:, :n_corners]]))
        if areas:
            areas = np.concatenate(areas)
            folded += int(min((areas > 0).sum(), (areas < 0).sum()))
    return folded


def _signed_area2(p):
    """Twice the signed area of polygons p (n, corners, 2): positive counter-clockwise."""
    return np.sum(p[:, :, 0] * np.roll(p[:, :, 1], -1, axis=1) - np.roll(p[:, :, 0], -1, axis=1) * p[:, :, 1], axis=1)


def _snap_to_curves(gmsh, worst_allowed=0.2):
    """Move the mesh nodes classified on geometric curves onto them (closest point), except where that
    degrades an element (call once on the linear mesh, once after raising it to quad8).

    gmsh's full-quad recombination splits each element of a twice-coarser mesh and leaves the new
    boundary nodes on the chords: a 5 mm circle became a 16-gon (its area 2.5 % short) where the 1-D
    mesh had 32 nodes, and the midside nodes of quad8 sit on the chords too.  An element with two edges
    on one curve (left by the split) has a corner angle near 180 deg: bulging its edges out makes it
    degenerate, so every node of an element whose scaled Jacobian drops below ``worst_allowed`` (and
    below its value before) goes back, until no element does.
    """
    _, elem_tags, elem_nodes = gmsh.model.mesh.getElements(2)
    elem_tags = np.concatenate(elem_tags).astype(np.int64)
    elem_nodes = np.concatenate(elem_nodes).astype(np.int64).reshape(len(elem_tags), -1)
    before = np.asarray(gmsh.model.mesh.getElementQualities(elem_tags, "minSJ"))
    moved = {}  # node tag -> (xyz, parametric coordinate) before the move
    for _, curve in gmsh.model.getEntities(1):
        tags, coords, params = gmsh.model.mesh.getNodes(1, curve, includeBoundary=False)
        if len(tags) == 0:
            continue
        closest, closest_params = gmsh.model.getClosestPoint(1, curve, coords)
        closest, coords = np.reshape(closest, (-1, 3)), np.reshape(coords, (-1, 3))
        for i in np.flatnonzero(np.any(closest != coords, axis=1)):
            moved[int(tags[i])] = (coords[i].tolist(), [params[i]] if len(params) == len(tags) else [])
            gmsh.model.mesh.setNode(int(tags[i]), closest[i].tolist(), [closest_params[i]])
    while moved:
        after = np.asarray(gmsh.model.mesh.getElementQualities(elem_tags, "minSJ"))
        bad = (after < worst_allowed) & (after < before - 1e-12)
        back = [int(t) for t in np.unique(elem_nodes[bad]) if int(t) in moved]
        if not back:
            break
        for tag in back:
            gmsh.model.mesh.setNode(tag, *moved.pop(tag))


def _all_quads(gmsh) -> bool:
    types, _, _ = gmsh.model.mesh.getElements(2)
    return all(t == 3 for t in types)  # 4-node quadrangles only (before raising the order)


def mesh_structured_plan(gmsh, groups: dict, what: str, corners: dict | None = None):
    """Mesh transfinite plan surfaces (``groups``: name -> surface tags) as quad8 and return :func:`plan_mesh`;
    ``corners``: surface -> its four corner points, for a patch bounded by more than four curves."""
    from . import morph

    return morph.plan(gmsh, lambda: _mesh_transfinite(gmsh, groups, what, corners or {}))


def _mesh_transfinite(gmsh, groups: dict, what: str, corners: dict):
    for name, tags in groups.items():
        for tag in tags:
            gmsh.model.mesh.setTransfiniteSurface(tag, cornerTags=corners.get(tag, []))
            gmsh.model.mesh.setRecombine(2, tag)
        gmsh.model.addPhysicalGroup(2, tags, name=name)
    gmsh.option.setNumber("Mesh.SecondOrderIncomplete", 1)
    try:
        gmsh.model.mesh.generate(2)
        gmsh.model.mesh.setOrder(2)
    except Exception as exc:
        raise InputError(f"mesh: gmsh could not mesh {what} ({exc})") from None
    return plan_mesh(gmsh, MM)


def same_plan_mesh(gmsh, inputs: dict, generate):
    """``generate()``'s plan mesh (:func:`plan_mesh`'s arrays), the same one every time for the same plan.

    gmsh's quasi-structured mesher is not repeatable: it orders vertices by their addresses in memory, so
    the same plan meshes differently from run to run (the notch guider's nodes moved by up to 2e-8 m and its
    quads were numbered two ways; no option of gmsh 4.15 fixes it, fixed threads, seeds and address-space
    layout included).  The first mesh of a plan is therefore kept in flexdesign's cache, keyed by the plan's
    exact geometry (OpenCASCADE's BREP of it), the sizes in ``inputs``, gmsh's and flexdesign's versions: an
    ``analyze`` and a ``mesh`` of one file, and every rerun, see one mesh.  Without a writable cache the mesh
    is generated each time (and may differ by that much)."""
    import hashlib
    import json
    import tempfile
    from pathlib import Path

    from .. import __version__
    from ..io.cache import Cache

    with tempfile.TemporaryDirectory(prefix="flexdesign-plan-") as scratch:
        brep = Path(scratch) / "plan.brep"
        gmsh.write(str(brep))
        shape = brep.read_bytes()
    groups = sorted((gmsh.model.getPhysicalName(d, t), sorted(int(e) for e in gmsh.model.getEntitiesForPhysicalGroup(d, t)))
                    for d, t in gmsh.model.getPhysicalGroups(2))
    key = hashlib.sha256(shape + json.dumps({"inputs": inputs, "groups": groups, "gmsh": gmsh.__version__,
                                             "flexdesign": __version__}, sort_keys=True, default=str).encode()
                         ).hexdigest()[:32]
    cache = Cache()
    with cache.computing(key, "plan"):
        hit = cache.get(key, "plan")
        if hit is not None:
            arrays, _ = hit
            return arrays["points"], arrays["quads"], arrays["regions"]
        points, quads, regions = generate()
        cache.put(key, {"points": points, "quads": quads, "regions": regions}, {"what": "plan mesh"}, "plan")
    return points, quads, regions


def plan_mesh(gmsh, scale: float):
    """The current gmsh 2-D quad8 mesh: points (n, 2) m, quads (nq, 8) VTK order, region name per quad."""
    node_tags, coords, _ = gmsh.model.mesh.getNodes()
    coords = coords.reshape(-1, 3)[:, :2] * scale
    row = np.full(int(node_tags.max()) + 1, -1, dtype=np.int64)
    row[node_tags.astype(np.int64)] = np.arange(len(node_tags))
    quads, names = [], []
    for dim, tag in gmsh.model.getPhysicalGroups(2):
        name = gmsh.model.getPhysicalName(dim, tag)
        for entity in gmsh.model.getEntitiesForPhysicalGroup(dim, tag):
            types, _, conn = gmsh.model.mesh.getElements(2, int(entity))
            for etype, c in zip(types, conn):
                if etype != 16:  # 8-node quadrangle
                    raise InputError("mesh: the plan view did not mesh with quadrilaterals only; "
                                     "use [mesh] element = \"tet\" for this part")
                q = row[np.asarray(c, dtype=np.int64).reshape(-1, 8)]
                quads.append(q)
                names.extend([name] * len(q))
    quads = np.vstack(quads)
    # counter-clockwise seen from +z, so that the extruded hexahedra are positive (surfaces whose normal
    # is -z come clockwise); a folded element would come out positive, so none may be there
    folded = folded_elements(gmsh)
    if folded:
        raise InputError(f"mesh: the plan view has {folded} folded elements; try another [mesh] size")
    flip = _signed_area2(coords[quads[:, :4]]) < 0
    quads[flip] = quads[flip][:, [0, 3, 2, 1, 7, 6, 5, 4]]
    return coords, quads, np.array(names)


def extrude(points2d, quads, quad_regions, segments: list[Segment], description="") -> Model:
    """Stack the plan mesh into hex20 elements; regions: one volume per plan region (all its segments)."""
    from . import morph

    segments = morph.extrusion(segments)
    n2 = len(points2d)
    # z levels: every layer boundary and layer middle, shared by touching segments
    levels = {}
    elements, element_regions = [], []
    for seg in segments:
        if seg.z1 <= seg.z0 or seg.layers < 1:
            raise InputError(f"mesh: bad extrusion segment {seg}")
        zs = np.linspace(seg.z0, seg.z1, 2 * seg.layers + 1)
        for z in zs:
            levels.setdefault(_key(z), z)
    z_sorted = np.array(sorted(levels.values()))
    level_index = {_key(z): i for i, z in enumerate(z_sorted)}

    def node(level, plan):
        return level * n2 + plan

    for seg in segments:
        mask = np.isin(quad_regions, seg.regions)
        q = quads[mask]
        names = quad_regions[mask]
        zs = np.linspace(seg.z0, seg.z1, 2 * seg.layers + 1)
        for layer in range(seg.layers):
            lo, mid, hi = (level_index[_key(zs[2 * layer + k])] for k in range(3))
            corners, mids = q[:, :4], q[:, 4:]
            hexa = np.column_stack([
                node(lo, corners), node(hi, corners),  # corners 0-3 bottom, 4-7 top
                node(lo, mids), node(hi, mids),  # edges (0,1)(1,2)(2,3)(3,0) bottom, then top
                node(mid, corners),  # vertical edges (0,4)(1,5)(2,6)(3,7)
            ])
            elements.append(hexa)
            element_regions.append(names)
    elements = np.vstack(elements)
    element_regions = np.concatenate(element_regions)

    used = np.unique(elements)
    index = np.full(len(z_sorted) * n2, -1, dtype=np.int64)
    index[used] = np.arange(len(used))
    level_of, plan_of = np.divmod(used, n2)
    points = np.column_stack([points2d[plan_of], z_sorted[level_of]])
    mesh = Mesh(points=points, elements=index[elements], element_type="hex20")
    regions = {}
    for name in np.unique(element_regions):
        ids = np.flatnonzero(element_regions == name)
        regions[str(name)] = Region(str(name), np.unique(mesh.elements[ids]), ids)
    model = Model(mesh=mesh, regions=regions, description=description)
    from . import cad

    cad.attach(model, segments)  # the plan and its segments, for CAD out (only while cad.capturing)
    return model


def _key(z: float) -> int:
    return int(round(z * 1e9))  # nanometre resolution: layer levels that coincide are one level


def nodes_where(model: Model, predicate) -> np.ndarray:
    """Indices of the nodes whose coordinates satisfy ``predicate(x, y, z)`` (vectorised)."""
    p = model.mesh.points
    return np.flatnonzero(predicate(p[:, 0], p[:, 1], p[:, 2]))
