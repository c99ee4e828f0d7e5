"""Mode-shape pictures for reports: the deformed outer surface of a part, coloured by |u| (rendered by :mod:`.render`).

A study point saves its first modes on the boundary surface only (``save``: face corners and their
displacements, float32 — a few hundred kB for a guider), so a report can draw the best point's
shapes without solving it again (``render``).
"""

from __future__ import annotations

import numpy as np


def save(analysis, path, n_modes: int = 4):
    """The outer surface (face corners) and the first ``n_modes`` shapes at its nodes, to ``path`` (.npz); a
    stage from superelements: every part's placed mesh and its recovered shape."""
    from .files import merged

    shapes = analysis.mode_shapes[:, :n_modes]
    fields = [merged(analysis.system.fields(shapes[:, k])) for k in range(shapes.shape[1])]
    mesh = fields[0][0]
    faces, _ = mesh.boundary_faces()
    corners = faces[:, : (3 if mesh.etype.face_type.startswith("tri") else 4)]
    nodes, local = np.unique(corners, return_inverse=True)
    u = np.stack([displacement[nodes] for _, displacement, _ in fields])
    modes = analysis.results["modes"][: shapes.shape[1]]
    dofs = list((modes[0].get("effective_mass_fraction") or {}).keys()) if modes else []
    np.savez_compressed(path, points=mesh.points[nodes].astype(np.float32), faces=local.reshape(corners.shape),
                        shapes=u.astype(np.float32), frequencies_hz=[m["frequency_hz"] for m in modes],
                        labels=[m["label"] for m in modes], mass_dofs=dofs,
                        effective_mass=[[m["effective_mass_fraction"][d] for d in dofs] for m in modes])


def render(npz_path, png_path, title: str = ""):
    """Every saved mode in a grid (:func:`~flexdesign.report.render.modes`)."""
    from . import render as rendered

    data = np.load(npz_path)
    rendered.modes(_surface(data), list(data["shapes"].astype(float)), _modes(data), png_path, title)


def view(npz_path, html_path, title: str = ""):
    """The saved modes as an interactive view (:func:`~flexdesign.report.render.view_html`)."""
    from . import render as rendered

    data = np.load(npz_path)
    rendered.view_html(_surface(data), html_path, mode_shapes=list(data["shapes"].astype(float)),
                       modes_results=_modes(data), title=title)


def _modes(data) -> list[dict]:
    """The saved modes as results.json lists them (frequency, label, effective mass where saved)."""
    dofs = [str(d) for d in data["mass_dofs"]] if "mass_dofs" in data else []
    fractions = data["effective_mass"] if dofs else [None] * len(data["labels"])
    return [{"frequency_hz": float(f), "label": str(lab),
             "effective_mass_fraction": dict(zip(dofs, map(float, row))) if row is not None else {}}
            for f, lab, row in zip(data["frequencies_hz"], data["labels"], fractions)]


def _surface(data):
    from . import render as rendered

    faces = data["faces"]
    return rendered.polydata(data["points"].astype(float), faces)
