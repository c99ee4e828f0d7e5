"""``flexdesign show``: a rendered picture of a part (:mod:`.render`'s camera and look), its named boundary
regions coloured, the fixed nodes, the loads and the reference points marked."""

from __future__ import annotations

import numpy as np


MAX_LEGEND = 14


def _labels(model, mesh, faces):
    """Each outer face's region (the smallest named region holding it; a whole stage by part), the names."""
    inside = {name: region.face_mask(mesh) for name, region in model.regions.items()}
    if len(inside) > MAX_LEGEND:  # a whole stage: colour by part (``lever1``, ``guider``, ...)
        parts = {}
        for name, region in model.regions.items():
            if region.elements is not None:
                part = name.split(".")[0]
                parts[part] = parts[part] | inside[name] if part in parts else inside[name]
        inside = parts
    # colour each face by the smallest named region holding it (faces before volumes)
    order = sorted(inside, key=lambda n: inside[n].sum())
    label = np.full(len(faces), -1)
    for k, name in enumerate(order):
        label[(label < 0) & inside[name]] = k
    return label, order


def render(model, path, references=(), title="", spec=None):
    """``spec``: the description, whose fixes (or the kind's) and loads are marked too."""
    import matplotlib

    from . import render as rendered

    pv = rendered.pyvista_module()
    mesh = model.mesh
    faces, _ = mesh.boundary_faces()
    label, order = _labels(model, mesh, faces)
    poly = rendered.surface(mesh)  # its cells in boundary_faces' order
    cmap = matplotlib.colormaps["tab20"]
    p = rendered.plotter(size=(1300, 950))
    unnamed = label < 0
    if unnamed.any():
        p.add_mesh(poly.extract_cells(np.flatnonzero(unnamed)), color=(0.8, 0.8, 0.8), show_edges=True,
                   edge_color="#aaaaaa", line_width=0.2)
    for k, name in enumerate(order):
        if (label == k).any():
            p.add_mesh(poly.extract_cells(np.flatnonzero(label == k)), color=cmap(k % 20)[:3], show_edges=True,
                       edge_color="#777777", line_width=0.2)
    _markers(p, pv, model, mesh, references, spec)
    rendered.frame(p, poly, fill=0.8)
    legend = [(name, cmap(k % 20)[:3]) for k, name in enumerate(order) if (label == k).any()]
    rendered.save_picture(p, path, (title or model.description) + " (coloured: named regions; red: fixed nodes; "
                          "orange: loads; black: reference points)", legend=legend + [("fixed", (1.0, 0.0, 0.0))])


def _markers(p, pv, model, mesh, references, spec):
    """The fixed nodes (a sample), the force loads (arrows), the reference points, drawn over the surface."""
    size = float(np.ptp(mesh.points, axis=0).max())
    fixes = list(spec.fixes) if spec is not None and spec.fixes else list(model.default_fixes)
    held = [model.regions[f.region].nodes for f in fixes if f.region and f.region in model.regions]
    if held:
        nodes = np.unique(np.concatenate(held))
        step = max(1, len(nodes) // 400)
        p.add_mesh(pv.PolyData(mesh.points[nodes[::step]]), color="red", point_size=5, render_points_as_spheres=True)
    by_name = {r.name: r for r in references}
    for ld in (spec.loads if spec is not None else ()):
        ref = by_name.get(ld.reference)
        if ref is not None and ld.force is not None and np.any(ld.force):
            d = np.array(ld.force) / np.linalg.norm(ld.force) * 0.15 * size
            p.add_mesh(pv.Arrow(start=ref.position - d, direction=d, scale=float(np.linalg.norm(d))),
                       color="darkorange")
            p.add_point_labels(ref.position - d, [f"{np.linalg.norm(ld.force):.3g} N"], font_size=12,
                               text_color="darkorange", shape=None, show_points=False, always_visible=True)
    if references:
        points = np.array([r.position for r in references], float)
        p.add_point_labels(points, [r.name for r in references], font_size=13, point_color="black", point_size=10,
                           text_color="black", shape=None, always_visible=True, render_points_as_spheres=True)
