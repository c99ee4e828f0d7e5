"""CAD out: write a part's solid as STEP (mm) and an extruded part's plan as DXF (the pieces :mod:`.cad` kept).

:func:`write_step` rebuilds each piece in OpenCASCADE (plan faces extruded over their segments, fused per piece,
placed) and writes it in millimetres; :func:`write_dxf` writes each segment's fused plan outline as closed
polylines (arcs as bulges) on a layer that names its z range and thickness, with ezdxf; :func:`export` is the
``flexdesign export`` verb's work.
"""

from __future__ import annotations

import contextlib
import math
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError
from .cad import MM, Piece, _curve, capturing


# -- building and writing -------------------------------------------------------------------------------------
def _face(occ, loops: list) -> int:
    """An OpenCASCADE plane surface from loops of curves: the largest the outer one, turned counter-clockwise (all
    faces of a plan facing +z, or a union leaves faces of opposite sides unmerged); gmsh orients the holes."""
    points = {}

    def point(x, y):  # one vertex where curves meet (a loop must be connected, not only closed)
        key = (round(x, 7), round(y, 7))
        if key not in points:
            points[key] = occ.addPoint(x, y, 0)
        return points[key]

    ordered = sorted(loops, key=lambda loop: -abs(_area(loop)))
    wires = []
    for k, loop in enumerate(ordered):
        if k == 0 and _area(loop) < 0:
            loop = [(kind, pts[::-1]) for kind, pts in loop[::-1]]
        curves = []
        for kind, pts in loop:
            curves += _edges(occ, kind, pts, point)
        wires.append(occ.addCurveLoop(curves))
    return occ.addPlaneSurface(wires)


def _edges(occ, kind, pts, point) -> list:
    tags = [point(x, y) for x, y in pts]
    if kind == "line" or len(tags) == 2:
        return [occ.addLine(tags[0], tags[-1])]
    if kind == "arc" or _on_circle(pts):
        pick = np.linspace(0, len(pts) - 1, 5).round().astype(int)  # a quarter of the arc at most per piece
        return _arc(occ, pts[pick], [tags[i] for i in pick])
    ends = [pts[1] - pts[0], pts[-1] - pts[-2]]
    return [occ.addSpline(tags, tangents=[float(v) for t in ends for v in (*(t / np.linalg.norm(t)), 0.0)])]


def _on_circle(pts, tolerance: float = 1e-6) -> bool:
    """A sampled curve that is a circular arc (the built-in kernel's splines through a notch's circle): its
    samples within ``tolerance`` x the radius of the circle through them."""
    x, y = pts[:, 0], pts[:, 1]
    A = np.column_stack([x, y, np.ones(len(x))])
    (a, b, c), *_ = np.linalg.lstsq(A, x**2 + y**2, rcond=None)
    centre = np.array([a / 2, b / 2])
    r2 = c + centre @ centre
    if r2 <= 0:
        return False
    r = np.sqrt(r2)
    return bool(np.abs(np.linalg.norm(pts - centre, axis=1) - r).max() < tolerance * r)


def _centre(pts) -> tuple[float, float]:
    """The centre of the circle through a sampled arc's first three points (distinct on any arc)."""
    (ax, ay), (bx, by), (cx, cy) = pts[:3]
    d = 2 * (ax * (by - cy) + bx * (cy - ay) + cx * (ay - by))
    ux = ((ax**2 + ay**2) * (by - cy) + (bx**2 + by**2) * (cy - ay) + (cx**2 + cy**2) * (ay - by)) / d
    uy = ((ax**2 + ay**2) * (cx - bx) + (bx**2 + by**2) * (ax - cx) + (cx**2 + cy**2) * (bx - ax)) / d
    return ux, uy


def _arc(occ, pts, tags) -> list:
    """An exact circular arc through its samples: one arc each between consecutive samples (a quarter of it at
    most: a full circle too)."""
    centre = occ.addPoint(*_centre(pts), 0)
    arcs = [occ.addCircleArc(a, centre, b) for a, b in zip(tags[:-1], tags[1:])]
    occ.remove([(0, centre)])  # a construction point only: left in, a notch's centre widened the part's box
    return arcs


def _area(loop) -> float:
    pts = np.vstack([pts[:-1] for _, pts in loop])
    return 0.5 * float(np.sum(pts[:, 0] * np.roll(pts[:, 1], -1) - np.roll(pts[:, 0], -1) * pts[:, 1]))


def _solids(gmsh, piece: Piece) -> list:
    """The piece's solids (dim-3 tags) in the current model, each copy placed."""
    occ = gmsh.model.occ
    if piece.brep is not None:
        with tempfile.TemporaryDirectory(prefix="flexdesign-cad-") as scratch:
            path = Path(scratch) / "solid.brep"
            path.write_text(piece.brep)
            base = [e for e in occ.importShapes(str(path)) if e[0] == 3]
    else:
        volumes = []
        for seg in piece.segments:
            for name in seg.regions:
                for loops in piece.faces.get(name, []):
                    face = _face(occ, loops)
                    occ.translate([(2, face)], 0, 0, seg.z0 / MM)
                    volumes += [e for e in occ.extrude([(2, face)], 0, 0, (seg.z1 - seg.z0) / MM) if e[0] == 3]
        base, _ = occ.fuse(volumes[:1], volumes[1:]) if len(volumes) > 1 else (volumes, None)
    out = []
    for k, (R, o) in enumerate(piece.placements):
        copy = base if k == len(piece.placements) - 1 else occ.copy(base)
        _transform(occ, copy, R, o)
        out += [t for d, t in copy if d == 3]
    return out


def _transform(occ, entities, R, o):
    if not np.allclose(R, np.eye(3)):
        A = np.eye(4)
        A[:3, :3] = R
        occ.affineTransform(entities, A[:3].ravel().tolist())
    if np.any(o):
        occ.translate(entities, *(np.asarray(o) / MM))


def write_step(path, parts: list, check_against=None):
    """``parts``: (name, pieces, rotation, offset m) -> one STEP file (mm), a solid per piece copy, named by part.
    ``check_against``: the meshes' bounding box (m) the solids' must match to 1 um (else an InputError)."""
    from .gmsh_mesh import session

    with session("cad") as gmsh:
        occ = gmsh.model.occ
        named = []
        for name, pieces, R, o in parts:
            for piece in pieces:
                for tag in _solids(gmsh, Piece(piece.faces, piece.segments, piece.brep,
                                              [(R @ R0, R @ o0 + o) for R0, o0 in piece.placements])):
                    named.append((name, tag))
        occ.synchronize()
        for name, tag in named:
            gmsh.model.setEntityName(3, tag, name)
        box = np.array(gmsh.model.getBoundingBox(-1, -1)) * MM
        if check_against is not None and np.abs(box - np.asarray(check_against)).max() > 1e-6:
            raise InputError(f"export: the CAD solids' bounding box {np.round(box * 1e3, 4).tolist()} mm is not the "
                             f"mesh's {np.round(np.asarray(check_against) * 1e3, 4).tolist()} mm; this kind's geometry is "
                             "changed after meshing in a way the export does not follow")
        with _quiet_stdout():  # OpenCASCADE prints its transfer statistics on stdout
            gmsh.write(str(path))
    return box


@contextlib.contextmanager
def _quiet_stdout():
    import os
    import sys

    sys.stdout.flush()
    saved = os.dup(1)
    with open(os.devnull, "w") as null:
        os.dup2(null.fileno(), 1)
        try:
            yield
        finally:
            os.dup2(saved, 1)
            os.close(saved)


def write_dxf(path, named: list):
    """``named``: (part name, piece).  Each extruded piece's plan outline per run of segments with the same
    regions (a kind grades its layers in several): closed LWPOLYLINEs (arcs as bulges), millimetres, on a layer
    named by the part, its z range and thickness; the header's $INSUNITS says mm."""
    import ezdxf

    plans = [(name, p) for name, p in named if p.faces is not None]
    if not plans:
        raise InputError("export: a DXF is the plan of an extruded kind (lever, diaphragm, notch hinge, "
                         "parallelogram, notch guider); this one is meshed in 3-D: export a .step")
    doc = ezdxf.new("R2010", setup=True)
    doc.header["$INSUNITS"] = 4  # millimetres
    msp = doc.modelspace()
    for k, (name, piece) in enumerate(plans):
        for seg in _runs(piece.segments):
            layer = (f"{name}{'_' + str(k + 1) if sum(n == name for n, _ in plans) > 1 else ''}_Z{seg.z0 * 1e3:.4g}_TO_"
                     f"{seg.z1 * 1e3:.4g}MM_THICKNESS_{(seg.z1 - seg.z0) * 1e3:.4g}MM").replace("-", "M").replace(".", "P")
            doc.layers.add(layer)
            for loop in _outline(piece, seg):
                msp.add_lwpolyline(loop, format="xyb", close=True, dxfattribs={"layer": layer})
    doc.saveas(path)


def _runs(segments: list) -> list:
    """Consecutive segments with the same regions as one (their z ranges joined)."""
    from dataclasses import replace

    out = []
    for seg in sorted(segments, key=lambda s: s.z0):
        if out and set(out[-1].regions) == set(seg.regions) and abs(out[-1].z1 - seg.z0) < 1e-12:
            out[-1] = replace(out[-1], z1=seg.z1)
        else:
            out.append(seg)
    return out


def _outline(piece: Piece, seg) -> list:
    """The segment's regions fused into faces, their boundary loops as (x, y, bulge) vertices (mm)."""
    from .gmsh_mesh import session

    loops = []
    with session("dxf") as gmsh:
        occ = gmsh.model.occ
        faces = [(2, _face(occ, f)) for name in seg.regions for f in piece.faces.get(name, [])]
        fused, _ = occ.fuse(faces[:1], faces[1:]) if len(faces) > 1 else (faces, None)
        occ.synchronize()
        for _, tag in fused:
            _, curve_loops = occ.getCurveLoops(tag)
            for loop in curve_loops:
                loops.append(_vertices(gmsh, [int(c) for c in loop]))
    return loops


def _vertices(gmsh, loop: list) -> list:
    """A loop's vertices (x, y, bulge): an arc's samples with the bulge tan(sweep / 4) of each sub-arc."""
    out = []
    for signed in loop:
        kind, pts = _curve(gmsh, signed)
        if kind == "arc":
            c = np.array(_centre(pts))
            for a, b in zip(pts[:-1], pts[1:]):
                u, v = a - c, b - c
                sweep = math.atan2(u[0] * v[1] - u[1] * v[0], u @ v)
                out.append((a[0], a[1], math.tan(sweep / 4)))
        else:
            out += [(x, y, 0.0) for x, y in pts[:-1]]
    return out


# -- the export verb ------------------------------------------------------------------------------------------
@dataclass
class ExportedPart:
    name: str
    pieces: list
    rotation: np.ndarray
    offset: np.ndarray
    mesh_volume_m3: float
    mesh_box_m: np.ndarray  # placed: x0 y0 z0 x1 y1 z1


def export(spec, out: Path, parts_dir: Path | None = None) -> dict:
    """Write ``spec``'s part (a stage: every part placed) to ``out`` (.step/.stp or .dxf) and, with ``parts_dir``,
    one file per part in its own frame; returns what was written (volumes, boxes) for the printout."""
    from . import build, build_part, layout
    from ..fe.assembly import volume

    with capturing():
        stage = layout(spec)
        built = [(spec.name or "part", build(spec), np.eye(3), np.zeros(3))] if stage is None else [
            (p.name, build_part(spec, p), p.rotation, p.offset) for p in stage.parts]
    parts = []
    for name, model, R, o in built:
        if not model.cad:
            raise InputError(f"export: kind {spec.kind!r} ({name}) keeps no CAD geometry to export (a mesh file "
                             "has none)")
        placed_points = model.mesh.points @ np.asarray(R).T + o
        parts.append(ExportedPart(name, model.cad, np.asarray(R, float), np.asarray(o, float), volume(model.mesh),
                                  np.concatenate([placed_points.min(axis=0), placed_points.max(axis=0)])))
    box = np.concatenate([np.min([p.mesh_box_m[:3] for p in parts], axis=0),
                          np.max([p.mesh_box_m[3:] for p in parts], axis=0)])
    written = {"file": str(out), "parts": {p.name: {"mesh_volume_m3": p.mesh_volume_m3,
                                                    "copies": sum(len(piece.placements) for piece in p.pieces)}
                                           for p in parts}}
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.stem}.tmp{out.suffix.lower()}")  # an earlier file is replaced only when done
    try:
        if out.suffix.lower() == ".dxf":  # plans in their own (x, y) frames: a stage's placed would leave the plane
            write_dxf(tmp, [(p.name, piece) for p in _distinct(parts, stage) for piece in p.pieces])
        else:
            written["box_m"] = write_step(tmp, [(p.name, p.pieces, p.rotation, p.offset) for p in parts], box).tolist()
        tmp.replace(out)
    finally:
        tmp.unlink(missing_ok=True)
    if parts_dir is not None:
        parts_dir.mkdir(parents=True, exist_ok=True)
        for p in parts:
            path = parts_dir / f"{p.name}{out.suffix.lower()}"
            if path.suffix == ".dxf":
                write_dxf(path, [(p.name, piece) for piece in p.pieces])
            else:
                write_step(path, [(p.name, p.pieces, np.eye(3), np.zeros(3))])
            written["parts"][p.name]["file"] = str(path)
    return written


def _distinct(parts: list, stage) -> list:
    """A stage's parts without the copies of an equal one (its three equal levers: one plan)."""
    if stage is None:
        return parts
    keys = {p.name: p.key for p in stage.parts}
    seen, out = set(), []
    for p in parts:
        if keys[p.name] not in seen:
            seen.add(keys[p.name])
            out.append(p)
    return out
