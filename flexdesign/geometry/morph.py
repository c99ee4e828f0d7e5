"""Design velocity: the nominal mesh moved onto a perturbed geometry, same nodes and same elements.

A design sensitivity needs the model at p +- h with the nominal mesh's topology (the nominal factorisation is
then reused: :mod:`flexdesign.analysis.sensitivity`), but gmsh meshes the plan of p + h afresh, with other
nodes (measured: a 1e-5 relative change of the Li lever's hinge thickness, 69 528 -> 69 404 nodes).  So the
nominal plan is *morphed* instead (Nastran SOL 200's and OptiStruct's shape perturbation; CalculiX's
``*DESIGNVARIABLES, TYPE=COORDINATE``):

* recorded once on the nominal geometry (:func:`recording`): every plan node lying on a curve of the
  OpenCASCADE model, with its curve and its normalised parameter s in [0, 1] along it;
* on the perturbed geometry (:func:`morphing`): each such node goes to the same s on the same curve, and the
  nodes inside follow by a harmonic extension (a graph Laplacian over the plan's quads, factorised once).

The z levels of an extruded kind come from its segments (:func:`flexdesign.geometry.extrude.extrude`), the
same in number.  Where the perturbed plan does not correspond (another number of curves, a curve turned
round, a node moved by more than a tenth of the shortest element edge) :class:`MorphError` says so and the
caller re-meshes instead.  Kinds call :func:`plan` with the function that meshes their plan; outside a
recording or a morph it is that function.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass, field

import numpy as np

MM = 1e-3  # metres per gmsh model unit (geometry.gmsh_mesh.MM)
ON_CURVE_MM = 1e-6  # a node this close to a curve (model units: 1 nm) lies on it


class MorphError(Exception):
    """The perturbed geometry's plan does not correspond to the nominal one's."""


@dataclass
class PlanRecord:
    """The nominal plan and where each boundary node sits on its geometry."""

    points: np.ndarray  # (n, 2) m
    quads: np.ndarray
    regions: np.ndarray
    curves: list  # curve tags of the nominal model
    node_curve: dict | None  # curve tag -> (node indices, normalised parameters); None: mesh again
    interior: np.ndarray  # node indices on no curve
    min_edge_m: float
    signatures: dict  # curve tag -> its start, middle and end points (model units)
    layers: list | None = None  # the extrusion's element layers per segment (kept: a layer count is no design)
    spans: dict | None = None  # the z spans the extrusion's segments were cut by (extrusion_spans)
    _laplacian: object = field(default=None, repr=False)


@dataclass
class _State:
    mode: str | None = None  # "record" or "morph"
    records: list = field(default_factory=list)
    next: int = 0


_state = _State()


@contextlib.contextmanager
def recording():
    """Record every plan meshed inside (a list of :class:`PlanRecord`, in the order the plans are meshed)."""
    global _state
    saved, _state = _state, _State("record")
    try:
        yield _state.records
    finally:
        _state = saved


@contextlib.contextmanager
def morphing(records: list):
    """Inside, each plan a kind meshes is the recorded nominal plan moved onto the current geometry."""
    global _state
    saved, _state = _state, _State("morph", list(records))
    try:
        yield
    finally:
        _state = saved


def active() -> bool:
    return _state.mode == "morph"


def plan(gmsh, generate):
    """``generate()``'s plan arrays (points m, quads, regions); recorded, or replaced by the morphed nominal."""
    if _state.mode == "morph":
        if _state.next >= len(_state.records):
            raise MorphError("the perturbed geometry meshes more plans than the nominal one")
        record = _state.records[_state.next]
        _state.next += 1
        if record.node_curve is None:  # a geometry without closest points (gmsh's own kernel): mesh it again
            points, quads, regions = generate()
            if not (np.array_equal(quads, record.quads) and np.array_equal(regions, record.regions)):
                raise MorphError("the perturbed plan meshes with other elements than the nominal one")
            return points, quads, regions
        return moved(gmsh, record), record.quads, record.regions
    points, quads, regions = generate()
    from . import cad

    cad.capture_plan(gmsh)  # the plan's geometry (its named surfaces exist now), for CAD out while cad.capturing
    if _state.mode == "record":
        _state.records.append(classify(gmsh, points, quads, regions))
    return points, quads, regions


def extrusion(segments: list) -> list:
    """The extrusion segments of the plan just meshed: recorded, or given the nominal layer counts (a
    thickness of p + h may round to one more layer: the nominal mesh keeps its own)."""
    from dataclasses import replace

    if _state.mode is None or not _state.records:
        return segments
    record = _current()
    if _state.mode == "record":
        record.layers = [s.layers for s in segments]
        return segments
    if record.layers is None or len(record.layers) != len(segments):
        raise MorphError("the perturbed part is extruded in other segments than the nominal one")
    return [replace(s, layers=n) for s, n in zip(segments, record.layers)]


def _current():
    return _state.records[-1] if _state.mode == "record" else _state.records[_state.next - 1]


def extrusion_spans(spans: dict) -> dict:
    """The z spans (name -> (z0, z1), m) an extruded part cuts its segments by: recorded; while morphing the
    perturbed ones, or the nominal ones where two of their cuts meet on one side only (a boss as thick as the
    rim: at p + h the boss's top parts from the rim's, another segment), so that the nominal segments stay and
    each node's z is moved onto the perturbed spans instead (:func:`moved_levels`)."""
    if _state.mode is None or not _state.records:
        return spans
    record = _current()
    if _state.mode == "record":
        record.spans = dict(spans)
        return spans
    if record.spans is None or set(record.spans) != set(spans):
        raise MorphError("the perturbed part is extruded in other spans than the nominal one")
    return spans if len(cuts(spans)) == len(cuts(record.spans)) else record.spans


def cuts(spans: dict) -> list:
    """The z levels (m) the spans (name -> (z0, z1)) cut an extrusion at, sorted, each once (to 1e-12 m)."""
    return sorted({round(v, 12) for span in spans.values() for v in span})


def moved_levels(z: np.ndarray, columns: dict, nominal: dict, perturbed: dict, base: str) -> np.ndarray:
    """Each node's z moved from the nominal spans onto the perturbed ones, piecewise linearly between the cuts of
    its own column's spans (``base``'s, and those of the region ``columns`` puts it in: region -> node indices),
    so that a boss's and a rim's tops, one z level in the nominal mesh, move apart where their thicknesses do.

    >>> moved_levels(np.array([0.0, 0.5, 1.0, 2.0, 2.0]), {"boss": np.array([3])},
    ...              {"m": (0.0, 1.0), "boss": (0.0, 2.0)}, {"m": (0.0, 1.2), "boss": (0.0, 3.0)}, "m").tolist()
    [0.0, 0.6, 1.2, 3.0, 1.2]
    """
    out = np.interp(z, np.array(nominal[base]), np.array(perturbed[base]))
    for name, nodes in columns.items():
        cuts0 = np.array(sorted({*nominal[base], *nominal[name]}))
        cuts1 = np.array(sorted({*perturbed[base], *perturbed[name]}))
        if len(cuts0) != len(cuts1):
            raise MorphError(f"the perturbed {name} has other cuts than the nominal one")
        out[nodes] = np.interp(z[nodes], cuts0, cuts1)
    return out


def classify(gmsh, points, quads, regions) -> PlanRecord:
    """Each node's curve and normalised parameter on the current (nominal) geometry."""
    xyz = np.column_stack([points / MM, np.zeros(len(points))])
    best = np.full(len(points), np.inf)
    curve_of = np.full(len(points), -1)
    param = np.zeros(len(points))
    curves = [int(t) for _, t in gmsh.model.getEntities(1)]
    corners = points[quads[:, :4]]
    half_edge = float(np.linalg.norm(corners - np.roll(corners, -1, axis=1), axis=2).min()) / 2
    try:
        gmsh.model.getClosestPoint(1, curves[0], [0.0, 0.0, 0.0])
    except Exception:  # gmsh's built-in kernel has no closest points: its (transfinite) plans mesh the same again
        return PlanRecord(points, quads, regions, curves, None, np.zeros(0, np.int64), half_edge, {})
    for tag in curves:
        x0, y0, _, x1, y1, _ = gmsh.model.getBoundingBox(1, tag)
        near = np.flatnonzero((xyz[:, 0] >= x0 - 1e-3) & (xyz[:, 0] <= x1 + 1e-3)
                              & (xyz[:, 1] >= y0 - 1e-3) & (xyz[:, 1] <= y1 + 1e-3))
        if not len(near):
            continue
        closest, _ = gmsh.model.getClosestPoint(1, tag, xyz[near].ravel())  # (its parameters are garbage in
        closest = np.reshape(closest, (-1, 3))  # gmsh 4.15 for several points: getParametrization gives them)
        d = np.linalg.norm(closest - xyz[near], axis=1)
        t = np.asarray(gmsh.model.getParametrization(1, tag, closest.ravel().tolist()))
        lo, hi = gmsh.model.getParametrizationBounds(1, tag)
        better = (d < best[near]) & (d < ON_CURVE_MM)
        idx = near[better]
        best[idx], curve_of[idx] = d[better], tag
        param[idx] = (t[better] - lo[0]) / (hi[0] - lo[0])
    signatures = {tag: _signature(gmsh, tag) for tag in curves}
    node_curve = {tag: (np.flatnonzero(curve_of == tag), param[curve_of == tag]) for tag in curves
                  if np.any(curve_of == tag)}
    used = np.zeros(len(points), bool)
    used[quads.ravel()] = True  # gmsh's plan may hold nodes no quad uses (they stay)
    return PlanRecord(points, quads, regions, curves, node_curve, np.flatnonzero((curve_of < 0) & used), half_edge,
                      signatures)


def moved(gmsh, record: PlanRecord) -> np.ndarray:
    """The nominal plan's nodes on the current geometry: boundary nodes at their parameters, the rest harmonic."""
    curves = [int(t) for _, t in gmsh.model.getEntities(1)]
    if len(curves) != len(record.curves):
        raise MorphError(f"the perturbed plan has {len(curves)} curves, the nominal {len(record.curves)}")
    # OpenCASCADE may number (and orient) the fragments' curves otherwise: each nominal curve is the perturbed
    # one whose start, middle and end points are nearest, either way round
    ours = np.array([_signature(gmsh, t) for t in curves])  # (n, 3 points, 3)
    new = record.points.copy()
    for tag, (nodes, s) in record.node_curve.items():
        sig = record.signatures[tag]
        forward = np.abs(ours - sig).max(axis=(1, 2))
        backward = np.abs(ours[:, ::-1] - sig).max(axis=(1, 2))
        k, flip = (int(np.argmin(forward)), False) if forward.min() <= backward.min() else (int(np.argmin(backward)), True)
        lo, hi = gmsh.model.getParametrizationBounds(1, curves[k])
        t = 1.0 - s if flip else s
        xyz = np.reshape(gmsh.model.getValue(1, curves[k], (lo[0] + t * (hi[0] - lo[0])).tolist()), (-1, 3))
        new[nodes] = xyz[:, :2] * MM
    d = new - record.points
    limit = 0.1 * record.min_edge_m
    worst = float(np.abs(d).max()) if len(d) else 0.0
    if worst > limit:
        raise MorphError(f"a boundary node moves {worst:.3g} m (more than {limit:.3g} m, a tenth of the shortest "
                         "element edge): the perturbed curves do not correspond to the nominal ones")
    if len(record.interior):
        d[record.interior] = _harmonic(record, d)
    return record.points + d


def _signature(gmsh, tag) -> np.ndarray:
    lo, hi = gmsh.model.getParametrizationBounds(1, tag)
    return np.reshape(gmsh.model.getValue(1, tag, [lo[0], 0.5 * (lo[0] + hi[0]), hi[0]]), (3, 3))


def _harmonic(record, d: np.ndarray) -> np.ndarray:
    """The interior nodes' displacement: L_ii d_i = -L_ib d_b over the elements' node graph (factorised once)."""
    if record._laplacian is None:
        record._laplacian = _laplacian(record.quads, len(record.points), record.interior)
    return _extend(record._laplacian, d)


def _laplacian(elements: np.ndarray, n: int, inner: np.ndarray):
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    q = elements
    rows = np.repeat(q, q.shape[1], axis=1).ravel()
    cols = np.tile(q, (1, q.shape[1])).ravel()
    A = sp.csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(n, n))
    A.setdiag(0)
    A.data[:] = 1.0
    A.eliminate_zeros()
    L = (sp.diags(np.asarray(A.sum(axis=1)).ravel()) - A).tocsr()
    boundary = np.setdiff1d(np.arange(n), inner)
    return spla.splu(L[inner][:, inner].tocsc()), L[inner][:, boundary], boundary


def _extend(laplacian, d: np.ndarray) -> np.ndarray:
    lu, L_ib, boundary = laplacian
    return lu.solve(-(L_ib @ d[boundary]))


# -- solids meshed by gmsh in 3-D (tetrahedra): nodes on points and curves placed by their parameters, then the
# rest harmonic, the surface nodes projected onto their perturbed surfaces, and the interior harmonic again
@dataclass
class SolidRecord:
    model: object  # the nominal Model
    on_points: dict  # point tag -> rows
    on_curves: dict  # curve tag -> (rows, normalised parameter)
    on_surfaces: dict  # surface tag -> rows
    signatures: dict  # (dim, tag) -> characteristic points (model units)
    min_edge_m: float
    _laplacians: dict = field(default_factory=dict, repr=False)


def solid(gmsh, model, node_tags: np.ndarray, scale: float = MM):
    """``model`` (extracted from the current gmsh mesh, its nodes ``node_tags``): recorded, or replaced by the
    recorded nominal model with its nodes moved onto the current geometry."""
    if _state.mode == "record":
        _state.records.append(_classify_solid(gmsh, model, node_tags))
        return model
    if _state.mode == "morph":
        if _state.next >= len(_state.records) or not isinstance(_state.records[_state.next], SolidRecord):
            raise MorphError("the perturbed geometry meshes other solids than the nominal one")
        record = _state.records[_state.next]
        _state.next += 1
        from dataclasses import replace

        nominal = record.model
        mesh = replace(nominal.mesh, points=_moved_solid(gmsh, record, scale))
        return replace(nominal, mesh=mesh, regions=dict(nominal.regions), mesh_info=dict(nominal.mesh_info))
    return model


def _classify_solid(gmsh, model, node_tags) -> SolidRecord:
    row = np.full(int(node_tags.max()) + 1, -1, np.int64)
    row[node_tags] = np.arange(len(node_tags))
    found = {0: {}, 1: {}, 2: {}}
    signatures = {}
    for dim in (0, 1, 2):
        for _, tag in gmsh.model.getEntities(dim):
            tags, _, params = gmsh.model.mesh.getNodes(dim, tag, includeBoundary=False, returnParametricCoord=True)
            tags = np.asarray(tags, np.int64)
            keep = (tags < len(row))
            rows = row[tags[keep]] if len(tags) else np.zeros(0, np.int64)
            inside = rows >= 0
            signatures[(dim, tag)] = _entity_signature(gmsh, dim, tag)
            if not np.any(inside):
                continue
            if dim == 1:
                lo, hi = gmsh.model.getParametrizationBounds(1, tag)
                t = np.asarray(params, float)[keep][inside]
                found[1][tag] = (rows[inside], (t - lo[0]) / (hi[0] - lo[0]))
            else:
                found[dim][tag] = rows[inside]
    e = model.mesh.elements
    P = model.mesh.points
    edges = np.linalg.norm(P[e[:, 0]] - P[e[:, 1]], axis=1)
    return SolidRecord(model, found[0], found[1], found[2], signatures, float(edges.min()) / 2)


def _entity_signature(gmsh, dim, tag) -> np.ndarray:
    if dim == 0:
        return np.reshape(gmsh.model.getValue(0, tag, []), (1, 3))
    if dim == 1:
        return _signature(gmsh, tag)
    x0, y0, z0, x1, y1, z1 = gmsh.model.getBoundingBox(dim, tag)
    return np.array([[x0, y0, z0], [x1, y1, z1], [gmsh.model.occ.getMass(dim, tag), 0.0, 0.0]])


def _match(gmsh, dim: int, signature: np.ndarray, candidates: dict) -> tuple[int, bool]:
    """The perturbed entity nearest the nominal one's signature (a curve either way round)."""
    best, flip, tag = np.inf, False, None
    for t, sig in candidates.items():
        d = np.abs(sig - signature).max()
        if d < best:
            best, flip, tag = d, False, t
        if dim == 1:
            d = np.abs(sig[::-1] - signature).max()
            if d < best:
                best, flip, tag = d, True, t
    return tag, flip


def _moved_solid(gmsh, record: SolidRecord, scale: float) -> np.ndarray:
    P0 = record.model.mesh.points
    new = P0.copy()
    fixed = np.zeros(len(P0), bool)
    ours = {dim: {t: _entity_signature(gmsh, dim, t) for _, t in gmsh.model.getEntities(dim)} for dim in (0, 1, 2)}
    for dim in (0, 1, 2):
        n_nominal = sum(1 for (d, _) in record.signatures if d == dim)
        if len(ours[dim]) != n_nominal:
            raise MorphError(f"the perturbed solid has {len(ours[dim])} entities of dimension {dim}, the nominal "
                             f"{n_nominal}")
    for tag, rows in record.on_points.items():
        t, _ = _match(gmsh, 0, record.signatures[(0, tag)], ours[0])
        new[rows] = np.reshape(gmsh.model.getValue(0, t, []), (1, 3)) * scale
        fixed[rows] = True
    for tag, (rows, s) in record.on_curves.items():
        t, flip = _match(gmsh, 1, record.signatures[(1, tag)], ours[1])
        lo, hi = gmsh.model.getParametrizationBounds(1, t)
        u = 1.0 - s if flip else s
        new[rows] = np.reshape(gmsh.model.getValue(1, t, (lo[0] + u * (hi[0] - lo[0])).tolist()), (-1, 3)) * scale
        fixed[rows] = True
    elements = record.model.mesh.elements
    d = new - P0
    free = np.flatnonzero(~fixed)
    if len(free):
        key = "surfaces"
        if key not in record._laplacians:
            record._laplacians[key] = _laplacian(elements, len(P0), free)
        d[free] = _extend(record._laplacians[key], d)
    new = P0 + d
    on_surface = np.zeros(len(P0), bool)
    for tag, rows in record.on_surfaces.items():
        t, _ = _match(gmsh, 2, record.signatures[(2, tag)], ours[2])
        closest, _ = gmsh.model.getClosestPoint(2, t, (new[rows] / scale).ravel().tolist())
        new[rows] = np.reshape(closest, (-1, 3)) * scale
        on_surface[rows] = True
    d = new - P0
    inner = np.flatnonzero(~fixed & ~on_surface)
    if len(inner):
        if "volume" not in record._laplacians:
            record._laplacians["volume"] = _laplacian(elements, len(P0), inner)
        d[inner] = _extend(record._laplacians["volume"], d)
    worst = float(np.abs(d).max()) if len(d) else 0.0
    if worst > 0.1 * record.min_edge_m:
        raise MorphError(f"a node moves {worst:.3g} m (more than a tenth of the shortest element edge, "
                         f"{0.1 * record.min_edge_m:.3g} m): the perturbed solid does not correspond to the nominal one")
    return P0 + d


__all__ = ["MorphError", "PlanRecord", "SolidRecord", "active", "classify", "extrusion", "solid", "moved", "morphing", "plan", "recording"]
