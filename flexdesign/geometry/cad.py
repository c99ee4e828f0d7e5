"""CAD out: a part's solid as STEP (mm) and an extruded part's plan as DXF, from the geometry its mesh is made of.

While :func:`capturing` is active, every plan a kind meshes (:func:`flexdesign.geometry.morph.plan`) is read off
its gmsh model -- each named surface's boundary loops, a line by its ends, a circular arc by five points (made
exact again on export), any other curve (the built-in kernel's splines) by :data:`SAMPLES` points (an
arc again where they lie on a circle) -- and
:func:`~flexdesign.geometry.extrude.extrude` attaches it, with its extrusion segments, to the model it makes as
a :class:`Piece`; :func:`~flexdesign.geometry.compose.place` carries the pieces through its copies.  A solid
meshed in 3-D keeps its OpenCASCADE shape (BREP).  :mod:`.cad_export` writes them.

What a kind adds to its mesh afterwards as a morph (a manufacturing error) is not drawn: the CAD is the
nominal drawing; lumped bodies (a guider's boss, a stage's movable part) are not solids of the mesh either.
"""

from __future__ import annotations

import contextlib
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import InputError

MM = 1e-3
# points a curve other than a line or a circle (the built-in kernel's splines) is kept by: drawn as an exact arc
# where they lie on a circle (a circular notch), else as the spline through them with their end tangents (free
# ends overshot a notch's steep end by 14 um, into the next block, and the fuse failed)
SAMPLES = 65


@dataclass
class Piece:
    """One solid of a model: an extruded plan (``faces``: region -> [loops], a loop a list of curves
    ("line", points) / ("arc", 5 points) / ("spline", points), model units mm; ``segments``) or a 3-D shape
    (``brep`` text); copies at ``placements`` (rotation, offset m)."""

    faces: dict | None = None
    segments: list | None = None
    brep: str | None = None
    placements: list = field(default_factory=lambda: [(np.eye(3), np.zeros(3))])


@dataclass
class _State:
    active: bool = False
    plan: dict | None = None


_state = _State()


@contextlib.contextmanager
def capturing():
    global _state
    saved, _state = _state, _State(True)
    try:
        yield
    finally:
        _state = saved


# -- reading the kinds' geometry -----------------------------------------------------------------------------
def capture_plan(gmsh):
    """Read the current gmsh 2-D model's named surfaces (called by morph.plan while capturing)."""
    if not _state.active:
        return
    faces = {}
    occ = bool(gmsh.model.occ.getEntities(2))
    for dim, group in gmsh.model.getPhysicalGroups(2):
        name = gmsh.model.getPhysicalName(dim, group)
        for tag in gmsh.model.getEntitiesForPhysicalGroup(dim, group):
            faces.setdefault(name, []).append(_loops(gmsh, int(tag), occ))
    _state.plan = faces


def _loops(gmsh, tag: int, occ: bool) -> list:
    if occ:
        _, curve_loops = gmsh.model.occ.getCurveLoops(tag)
        loops = [[int(c) for c in loop] for loop in curve_loops]
    else:
        loops = [[int(np.sign(t) * abs(t)) for _, t in gmsh.model.getBoundary([(2, tag)], oriented=True)]]
    return [chained for loop in loops for chained in _chain([_curve(gmsh, c) for c in loop])]


def _chain(curves: list) -> list:
    """Curves ordered head to tail into closed loops (the built-in kernel gives a surface's boundary unordered)."""
    left, loops = list(curves), []
    while left:
        loop = [left.pop(0)]
        while left and np.linalg.norm(loop[-1][1][-1] - loop[0][1][0]) > 1e-7:
            end = loop[-1][1][-1]
            k = next((i for i, (_, p) in enumerate(left) if min(np.linalg.norm(p[0] - end), np.linalg.norm(p[-1] - end))
                      < 1e-7), None)
            if k is None:
                raise InputError("export: a plan surface's boundary is not one closed chain of curves")
            kind, pts = left.pop(k)
            loop.append((kind, pts if np.linalg.norm(pts[0] - end) < 1e-7 else pts[::-1]))
        loops.append(loop)
    return loops


def _curve(gmsh, signed: int):
    tag = abs(signed)
    lo, hi = gmsh.model.getParametrizationBounds(1, tag)
    kind = gmsh.model.getType(1, tag)
    n = 2 if kind == "Line" else 5 if kind == "Circle" else SAMPLES
    t = np.linspace(lo[0], hi[0], n)
    pts = np.asarray(gmsh.model.getValue(1, tag, t)).reshape(-1, 3)[:, :2]
    if signed < 0:
        pts = pts[::-1]
    if kind not in ("Line", "Circle"):  # a spline's samples, coincident ones dropped (a degenerate curve: a line)
        keep = np.concatenate([[True], np.linalg.norm(np.diff(pts, axis=0), axis=1) > 1e-9])
        keep[-1] = True
        pts = pts[keep]
    return ("line" if kind == "Line" or len(pts) == 2 else "arc" if kind == "Circle" else "spline", pts)


def attach(model, segments):
    """Give the model an extrusion just made its plan and segments (called by extrude while capturing)."""
    if _state.active and _state.plan is not None:
        model.cad = [Piece(faces=_state.plan, segments=list(segments))]


def capture_solid(gmsh, model):
    """Keep a 3-D meshed model's OpenCASCADE shape (called by gmsh_mesh.extract_valid while capturing)."""
    if not _state.active or model is None:
        return
    with tempfile.TemporaryDirectory(prefix="flexdesign-cad-") as scratch:
        path = Path(scratch) / "solid.brep"
        gmsh.write(str(path))
        model.cad = [Piece(brep=path.read_text())]


def placed(pieces: list, frames, offsets) -> list:
    """The pieces of copies x -> F x + o of a model (compose.place)."""
    return [Piece(p.faces, p.segments, p.brep, [(F @ R, F @ o0 + o) for F, o in zip(frames, offsets)
                                                  for R, o0 in p.placements]) for p in pieces]


