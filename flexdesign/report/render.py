"""Rendered pictures of solved parts and stages (PyVista over VTK, off-screen: no display needed).

Every picture looks along the same direction (:data:`VIEW`) with the same colour maps, so a study's pictures
compare: the deformed shape coloured by von Mises stress in MPa over the undeformed outline, the peak marked
and named (part, region) with a zoomed view of its neighbourhood; every requested mode in a grid (frequency,
label, effective mass); a stage as an assembly (its lumped movable part drawn, drives as arrows at their
ports, sensors marked).  The interactive view (:func:`view_html`) is vtk.js: the scene serialised by
trame-vtk into its static viewer, one self-contained HTML file, no server, no network.

Displacements are drawn scaled so that the largest is :data:`DEFORMATION` of the part's size; the factor is
in the picture's title.
"""

from __future__ import annotations

import os
import textwrap

import numpy as np

DEFORMATION = 0.08  # the largest displacement drawn at this fraction of the part's size
VIEW = (1.0, -1.3, 0.9)  # camera direction (from the focal point toward the eye), every picture
PLAN_VIEW = (0.25, -0.7, 1.0)  # the interactive view's first camera: its grid of objects from above, tilted
UP = (0.0, 0.0, 1.0)
STRESS_MAP, MODE_MAP, PART_MAP = "turbo", "viridis", "tab10"
OUTLINE = "#555555"
MAX_VIEW_FACES = 20_000  # the interactive view's surface is decimated to about this many triangles


def pyvista_module():
    # without a display VTK tries X first and prints a warning before falling back: go to EGL directly
    if not os.environ.get("DISPLAY"):
        os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
    import pyvista as pv

    pv.OFF_SCREEN = True
    return pv


def polydata(points, faces):
    """A PolyData of ``faces`` (rows of point numbers: triangles or quadrilaterals) on ``points`` (m)."""
    pv = pyvista_module()
    faces = np.asarray(faces)
    cells = np.hstack([np.full((len(faces), 1), faces.shape[1]), faces]).ravel()
    return pv.PolyData(np.asarray(points, float), cells)


def surface(mesh, arrays: dict | None = None):
    """The outer surface of an FE mesh (face corners only, unused nodes dropped) as a PolyData, with
    ``arrays`` (name -> per-node values of ``mesh``) at its points; ``surface.point_data['node']`` is each
    point's node number in ``mesh``."""
    faces, _ = mesh.boundary_faces()
    corners = faces[:, : (3 if mesh.etype.face_type.startswith("tri") else 4)]
    nodes, local = np.unique(corners, return_inverse=True)
    poly = polydata(mesh.points[nodes], local.reshape(corners.shape))
    poly.point_data["node"] = nodes
    for name, values in (arrays or {}).items():
        poly.point_data[name] = np.asarray(values)[nodes]
    return poly


def plotter(shape=(1, 1), size=(1200, 900), col_weights=None):
    pv = pyvista_module()
    p = pv.Plotter(off_screen=True, shape=shape, window_size=list(size), border=False, col_weights=col_weights)
    p.set_background("white")
    return p


def save_picture(p, path, title: str, legend: list | None = None):
    """The rendered window under its title (matplotlib's text: wrapped, never cut off), to ``path`` (PNG);
    ``legend``: (name, RGB) pairs, drawn by matplotlib at the top right (VTK's legend box clips long names)."""
    from matplotlib.figure import Figure
    from matplotlib.patches import Patch

    image = p.screenshot(return_img=True)
    p.close()
    lines = textwrap.wrap(title, max(40, image.shape[1] // 11))
    h, w = image.shape[:2]
    band = 12 + 22 * len(lines)
    fig = Figure(figsize=(w / 100, (h + band) / 100), dpi=100)
    ax = fig.add_axes((0, 0, 1, h / (h + band)))
    ax.imshow(image, interpolation="none")
    ax.set_axis_off()
    fig.text(0.01, 1 - 6 / (h + band), "\n".join(lines), va="top", fontsize=13)
    if legend:
        ax.legend([Patch(color=c) for _, c in legend], [n for n, _ in legend], loc="upper right", fontsize=11,
                  framealpha=0.9)
    fig.savefig(path)


def frame(p, bounds_of, zoom: float = 1.0, direction=VIEW, fill: float = 0.82):
    """The common camera: along ``direction`` (:data:`VIEW`), ``bounds_of`` (a dataset's points, or a
    renderer's box) fitted to ``fill`` of the viewport (VTK's own reset frames the bounding sphere: a slender part
    came out small, and any fixed zoom clipped one part or another), times ``zoom``."""
    centre = np.asarray(bounds_of.center, float)
    p.camera_position = [tuple(centre + np.asarray(direction)), tuple(centre), UP]
    p.reset_camera(bounds=bounds_of.bounds)
    if hasattr(bounds_of, "points"):  # the drawn points (a sample), not the box: a cross's box corners are empty
        drawn = np.asarray(bounds_of.points, float)[:: max(1, bounds_of.n_points // 4000)]
    elif _actor_points(bounds_of) is not None:
        drawn = _actor_points(bounds_of)
    else:
        b = np.asarray(bounds_of.bounds, float).reshape(3, 2)
        drawn = np.array([[x, y, z] for x in b[0] for y in b[1] for z in b[2]])
    corners = np.hstack([drawn, np.ones((len(drawn), 1))])
    width, height = p.renderer.GetSize()
    for _ in range(3):  # perspective: the fit moves the corners a little; three passes settle it
        matrix = p.camera.GetCompositeProjectionTransformMatrix(width / max(height, 1), -1, 1)
        m = np.array([[matrix.GetElement(i, j) for j in range(4)] for i in range(4)])
        projected = corners @ m.T
        extent = np.abs(projected[:, :2] / projected[:, 3:4]).max()
        if extent <= 0 or not np.isfinite(extent):
            break
        p.camera.zoom(fill / extent)
    p.camera.zoom(zoom)


def _actor_points(renderer):
    """A sample of the points of every dataset a renderer draws (a stage with its movable part), or None."""
    samples = []
    for actor in getattr(renderer, "actors", {}).values():
        dataset = getattr(getattr(actor, "mapper", None), "dataset", None)
        points = getattr(dataset, "points", None)
        if points is not None and len(points):
            samples.append(np.asarray(points, float)[:: max(1, len(points) // 2000)])
    return np.vstack(samples) if samples else None


def _scale(points, u) -> float:
    size = float(np.ptp(points, axis=0).max())
    peak = float(np.linalg.norm(u, axis=1).max()) if len(u) else 0.0
    return DEFORMATION * size / peak if peak > 0 else 0.0


def _bar(title: str) -> dict:
    return {"title": title, "color": "black", "title_font_size": 16, "label_font_size": 14, "fmt": "%.4g",
            "vertical": False, "position_x": 0.2, "position_y": 0.02, "height": 0.07, "width": 0.6}


def outline_of(poly):
    """The undeformed shape's feature edges (kept on the surface's field data: a grid of modes draws one)."""
    cached = getattr(poly, "_flexdesign_outline", None)
    if cached is None:
        cached = poly.extract_feature_edges(feature_angle=40, boundary_edges=True, non_manifold_edges=False,
                                            manifold_edges=False)
        poly._flexdesign_outline = cached
    return cached


def _outline(p, poly):
    """The undeformed shape: its feature edges, thin and grey, under the deformed one."""
    p.add_mesh(outline_of(poly), color=OUTLINE, line_width=1, opacity=0.6)


def peak_name(node: int, names: dict) -> str:
    """The smallest named set (``part:lever_1``, ``region:hinge``; name -> 0/1 per node) holding ``node``."""
    holding = [(int(np.count_nonzero(flags)), name) for name, flags in names.items() if flags[node]]
    if not holding:
        return "the part"
    parts = [n for _, n in sorted(holding) if n.startswith("part:")]
    regions = [n for _, n in sorted(holding) if n.startswith("region:")]
    said = [n.split(":", 1)[1] for n in parts[:1] + regions[:1]]
    return ", ".join(said) or "the part"


def deformed(mesh, u, von_mises_pa, path, title: str, names: dict | None = None, extras=None):
    """The deformed surface coloured by von Mises stress (MPa; the scale capped at the 99.9th percentile, the
    peak's own value in its label), the undeformed outline, the peak marked and named from ``names`` (see
    :func:`peak_name`), and beside it a zoomed view of the peak's neighbourhood.  ``extras(plotter, scale)``
    draws more (a stage's movable part) at the same deformation scale."""
    pv = pyvista_module()
    poly = surface(mesh, {"von_mises_mpa": von_mises_pa * 1e-6, "u": u})
    scale = _scale(poly.points, poly.point_data["u"])
    moved = poly.copy()
    moved.points = poly.points + scale * poly.point_data["u"]
    vm = moved.point_data["von_mises_mpa"]
    top = float(np.percentile(vm, 99.9)) or float(vm.max()) or 1.0
    k = int(np.argmax(vm))
    where = peak_name(int(poly.point_data["node"][k]), names or {})
    label = f"peak {vm[k]:.4g} MPa\n({where})"
    direction = facing(moved, k)
    side = "below" if direction[2] < 0 else "behind"
    seen = "" if np.allclose(direction, VIEW) else f" (seen from {side}: the peak's side)"
    p = plotter(shape=(1, 2), size=(1500, 800), col_weights=[3, 2])
    for column, (what, zoomed) in enumerate(((moved, False), (_neighbourhood(moved, k), True))):
        p.subplot(0, column)
        if not zoomed:
            _outline(p, poly)
            if extras is not None:
                extras(p, scale)
        p.add_mesh(what, scalars="von_mises_mpa", cmap=STRESS_MAP, clim=(0.0, top), show_scalar_bar=not zoomed,
                   scalar_bar_args=_bar("von Mises (MPa)"), show_edges=zoomed, edge_color="#333333",
                   line_width=0.3)
        extent = float(np.ptp(what.points, axis=0).max())
        p.add_mesh(pv.Sphere(radius=0.015 * extent, center=moved.points[k]), color="magenta", lighting=False)
        # the label beside the marker, not over it
        p.add_point_labels(moved.points[k:k + 1] + 0.06 * extent * np.asarray(UP), [label], font_size=14,
                           show_points=False, text_color="black", shape_opacity=0.7, always_visible=True)
        # with extras (a stage's movable part) the whole scene is framed, else the drawn surface's points
        frame(p, p.renderer if extras is not None and not zoomed else what, fill=0.75, direction=direction)
        p.add_text(("the peak's neighbourhood" if zoomed else "the part (grey lines: undeformed)") + seen,
                   font_size=10, color="black", position="upper_left")
    capped = f", colours capped at its 99.9th percentile {top:.4g} MPa" if top < vm[k] else ""
    save_picture(p, path, f"{title}; von Mises stress (MPa{capped}); displacement drawn x {scale:.3g}")
    return scale


def facing(poly, k: int) -> np.ndarray:
    """The camera direction that sees point ``k`` of a closed surface: :data:`VIEW` when the surface's
    outward normal there faces it, else VIEW mirrored (below, behind, or both) to face it best."""
    n = _outward_normal(poly, k)
    view = np.asarray(VIEW, float)
    candidates = [view * np.array(signs) for signs in
                  ((1, 1, 1), (1, 1, -1), (-1, -1, 1), (-1, -1, -1), (1, -1, 1), (-1, 1, 1), (1, -1, -1), (-1, 1, -1))]
    facing_k = [float(n @ c) / np.linalg.norm(c) for c in candidates]
    return view if facing_k[0] > 0.2 else candidates[int(np.argmax(facing_k))]


def _outward_normal(poly, k: int) -> np.ndarray:
    """The mean normal of the faces at point ``k`` (an FE mesh's boundary faces are outward, counter-clockwise
    seen from outside; their corners' order gives the side)."""
    faces = poly.faces.reshape(-1, poly.faces[0] + 1)[:, 1:] if poly.is_all_triangles or _uniform(poly) else None
    if faces is None:
        return np.asarray(poly.compute_normals(point_normals=True, cell_normals=False, auto_orient_normals=True,
                                               split_vertices=False)["Normals"][k])
    at = faces[np.any(faces == k, axis=1)]
    corners = poly.points[at]
    normal = np.cross(corners[:, 2] - corners[:, 0], corners[:, -1] - corners[:, 1] if at.shape[1] == 4
                      else corners[:, 1] - corners[:, 0])
    normal = normal if at.shape[1] == 4 else -normal  # (p2 - p0) x (p1 - p0) points inward for a triangle
    total = normal.sum(axis=0)
    return total / max(np.linalg.norm(total), 1e-300)


def _uniform(poly) -> bool:
    """Every face has the same number of corners (the faces array is then a plain table)."""
    n = int(poly.faces[0])
    return len(poly.faces) == poly.n_cells * (n + 1) and bool(np.all(poly.faces[:: n + 1] == n))


def _neighbourhood(poly, k: int):
    """The cells within a few element sizes of point ``k`` (at least 4 % of the part's size): what a zoomed
    view of a 1 mm notch in a 400 mm stage shows."""
    size = float(np.ptp(poly.points, axis=0).max())
    edges = poly.extract_all_edges()
    lengths = np.linalg.norm(np.diff(edges.points[edges.lines.reshape(-1, 3)[:, 1:]], axis=1)[:, 0], axis=1)
    radius = max(0.04 * size, 6.0 * float(np.median(lengths)))
    near = np.linalg.norm(poly.points - poly.points[k], axis=1) <= radius
    return poly.extract_points(near, adjacent_cells=False).extract_surface(algorithm="dataset_surface")


def _dominant(fractions: dict) -> str:
    if not fractions:
        return ""
    dof = max(fractions, key=lambda d: fractions[d])
    return f", effective mass {100 * fractions[dof]:.0f} % in {dof}"


def modes(poly, shapes: list, modes_results: list, path, title: str, columns: int = 3, extras=None):
    """Every given mode in a grid: the shape (largest displacement at :data:`DEFORMATION` of the size) over
    the undeformed outline, coloured by |u| normalised, titled with its frequency, label and the direction of
    its largest effective mass.  ``poly``: the outer surface (:func:`surface`, :func:`decimated`), ``shapes``
    at its points; ``extras``: per mode, what :func:`deformed` takes (a stage's movable part moving with it)."""
    n = len(shapes)
    columns = 2 if n == 4 else min(columns, n)  # four modes as 2 x 2, not 3 + 1
    rows = -(-n // columns)
    p = plotter(shape=(rows, columns), size=(520 * columns, 470 * rows + 40))
    for k, u in enumerate(shapes):
        u = np.asarray(u, float)
        p.subplot(k // columns, k % columns)
        moved = poly.copy()
        scale = _scale(poly.points, u)
        moved.points = poly.points + scale * u
        moved.point_data["|u|"] = np.linalg.norm(u, axis=1) / max(np.linalg.norm(u, axis=1).max(), 1e-300)
        _outline(p, poly)
        if extras is not None:
            extras[k](p, scale)
        p.add_mesh(moved, scalars="|u|", cmap=MODE_MAP, clim=(0, 1), show_scalar_bar=False)
        m = modes_results[k]
        p.add_text(f"mode {k + 1}: {m['frequency_hz']:.5g} Hz\n{m.get('label', '')}"
                   f"{_dominant(m.get('effective_mass_fraction') or {})}", font_size=9, color="black",
                   position="upper_left")
        frame(p, poly if extras is None else p.renderer, zoom=0.95)
    save_picture(p, path, title + " (colour: displacement magnitude, normalised; each shape scaled to "
          f"{100 * DEFORMATION:g} % of the size; grey lines: undeformed)")


def lumped_shape(mass6: np.ndarray, position) -> tuple:
    """The disc a lumped rigid body is drawn as: (centre, radius, thickness), m, of the same mass and inertia
    (its 6x6 about ``position``): the centre from the mass' first moments, the radius from the polar inertia
    (m R^2 / 2), the thickness from the transverse one (m (R^2/4 + H^2/12))."""
    M = np.asarray(mass6, float)
    m = M[0, 0]
    if m <= 0:
        return None
    # M[:3, 3:] = m * skew(c)^T for a body whose centre is c from the point
    c = np.array([M[1, 5], M[2, 3], M[0, 4]]) / m
    inertia = M[3:, 3:] - m * (np.dot(c, c) * np.eye(3) - np.outer(c, c))
    radius = float(np.sqrt(max(2 * inertia[2, 2] / m, 1e-12)))
    h2 = 12 * (0.5 * (inertia[0, 0] + inertia[1, 1]) / m - radius**2 / 4)
    thickness = float(np.sqrt(h2)) if h2 > 0 else 0.05 * radius
    return np.asarray(position, float) + c, radius, thickness


def _rigid(points, u6, about):
    """Points moved by a small rigid motion (u, theta) of the point ``about``."""
    return points + u6[:3] + np.cross(u6[3:], points - about)


def _platform_motion(system, state, name: str) -> np.ndarray:
    """A reference's six displacements (global axes) in ``state``; zeros without a state."""
    if state is None:
        return np.zeros(6)
    ref = system.reference(name)
    u6 = np.asarray(state)[system.reference_dofs(ref)]
    if getattr(ref, "axes", None) is not None:  # its DOFs along its own axes
        u6 = np.concatenate([ref.axes.T @ u6[:3], ref.axes.T @ u6[3:]])
    return u6


def stage_extras(system, state=None, size: float | None = None):
    """``extras`` for :func:`deformed` / :func:`assembly`: the lumped movable parts drawn as their discs (moved
    by their reference's motion at the picture's scale), the drives as arrows along their push axes at their
    ports, the sensors as small spheres on their targets with their names; ``size``: the stage's, m."""
    pv = pyvista_module()

    def draw(p, scale: float):
        # the arrows' length: a tenth of the stage (``size``, m; else the spread of its points)
        extent = size or max(np.ptp(np.array([r.position for r in system.references]), axis=0).max(), 1e-3)
        for name, m6 in (getattr(system, "lumped_masses", None) or {}).items():
            ref = system.reference(name)
            shape = lumped_shape(m6, ref.position)
            if shape is None:
                continue
            centre, radius, thickness = shape
            disc = pv.Cylinder(center=centre, direction=(0, 0, 1), radius=radius, height=thickness, resolution=90)
            disc.points = _rigid(disc.points, scale * _platform_motion(system, state, name), ref.position)
            p.add_mesh(disc, color="#b0b8c8", opacity=0.25, smooth_shading=True)
            p.add_mesh(disc.extract_feature_edges(feature_angle=30), color="#4a5878", line_width=1.5)
        for port in system.ports:
            ref = system.reference(port.reference)
            axis = ref.axes[0] if getattr(ref, "axes", None) is not None else np.array([1.0, 0.0, 0.0])
            tip = ref.position
            p.add_mesh(pv.Arrow(start=tip - 0.12 * extent * axis, direction=axis, scale=0.12 * extent), color="#e07020")
        if system.sensors:
            points = np.array([s.point for s in system.sensors], float)
            p.add_point_labels(points, [s.name for s in system.sensors], font_size=12, point_size=12,
                               point_color="#1060c0", text_color="#1060c0", shape=None, always_visible=True,
                               render_points_as_spheres=True)

    return draw


def assembly(fields: list, path, title: str, extras=None):
    """A stage as an assembly, undeformed: each part its own colour (named in the legend), seen along
    :data:`VIEW` and from above, and its first lever in its own plane when it has one; ``extras`` as for
    :func:`deformed` (its movable part, drives and sensors)."""
    pv = pyvista_module()
    import matplotlib

    colours = matplotlib.colormaps[PART_MAP]
    lever = next((f for f in fields if f.name.startswith("lever")), None)
    views = ["along the common view", "from above"] + (["the first lever in its plane"] if lever else [])
    p = plotter(shape=(1, len(views)), size=(620 * len(views), 640))
    polys = [surface(f.mesh) for f in fields]
    whole = pv.merge(polys)
    for column, what in enumerate(views):
        p.subplot(0, column)
        shown = [(lever, polys[fields.index(lever)])] if column == 2 else list(zip(fields, polys))
        for f, poly in shown:
            p.add_mesh(poly, color=colours(fields.index(f) % 10)[:3], smooth_shading=False)
        if extras is not None and column < 2:
            extras(p, 0.0)
        if column == 0:
            frame(p, p.renderer if extras is not None else whole)
        elif column == 1:
            p.view_xy()
            p.reset_camera()
        else:
            centre = np.asarray(shown[0][1].center)
            outward = centre * np.array([1.0, 1.0, 0.0]) / max(np.linalg.norm(centre[:2]), 1e-12)
            p.camera_position = [tuple(centre + outward), tuple(centre), UP]
            p.reset_camera(bounds=shown[0][1].bounds)
        p.add_text(what, font_size=10, color="black", position="upper_left")
    save_picture(p, path, title + " (grey disc: the lumped movable part; orange arrows: the drives' push axes; blue: "
          "the sensors)", legend=[(f.name, colours(k % 10)[:3]) for k, f in enumerate(fields)])


def decimated(mesh, arrays: dict, faces: int = MAX_VIEW_FACES):
    """The outer surface of ``mesh`` with ``arrays`` (per node), triangulated and decimated to about ``faces``
    triangles (:func:`_decimated`)."""
    return _decimated(surface(mesh, arrays), faces)


def _decimated(poly, faces: int = MAX_VIEW_FACES):
    """``poly`` triangulated and, above ``faces`` triangles, decimated; every point array carried over from
    the nearest original point (the decimation moves points; a field read there is the field nearby)."""
    from scipy.spatial import cKDTree

    tri = poly.triangulate()
    if tri.n_cells <= faces:
        return tri
    small = tri.decimate(1.0 - faces / tri.n_cells)
    nearest = cKDTree(tri.points).query(small.points)[1]
    for name in tri.point_data.keys():
        small.point_data[name] = tri.point_data[name][nearest]
    return small


def view_html(poly, path, static=None, mode_shapes=(), modes_results=(), title: str = ""):
    """``DIR/view.html``: the outer surface (decimated to about :data:`MAX_VIEW_FACES` triangles) in one
    self-contained vtk.js page (:func:`export_html`: no server, no network; turn, zoom and pan with the
    mouse).  The static state deformed and coloured by von Mises (MPa) and every mode (coloured by |u|) are laid
    out side by side, each over its undeformed outline and named by a 3-D label (the exported viewer has no
    list to choose objects from: what is hidden is not exported).  ``poly``: the outer surface
    (:func:`surface`, :func:`decimated`), ``static`` and ``mode_shapes`` at its points."""
    pv = pyvista_module()
    shown = []  # (name, displacement, scalars name, scalars, colour map)
    if static is not None:
        shown.append(("static: von Mises (MPa)", static[0], "von Mises (MPa)", static[1] * 1e-6, STRESS_MAP))
    for k, (u, m) in enumerate(zip(mode_shapes, modes_results)):
        name = f"mode {k + 1}: {m['frequency_hz']:.5g} Hz {m.get('label', '')}"
        shown.append((name, u, "|u|", np.linalg.norm(np.asarray(u, float), axis=1), MODE_MAP))
    base = poly.copy()
    for k, (_, u, _, values, _) in enumerate(shown):
        base.point_data[f"u{k}"] = np.asarray(u, float)
        base.point_data[f"s{k}"] = np.asarray(values, float)
    small = _decimated(base)
    size = float(np.ptp(small.points, axis=0).max())
    columns = 3 if len(shown) > 4 else max(len(shown), 1)
    p = plotter(size=(1000, 750))
    outline = small.extract_feature_edges(feature_angle=40, boundary_edges=True, non_manifold_edges=False,
                                          manifold_edges=False)
    for k, (name, _, scalars, _, cmap) in enumerate(shown):
        offset = np.array([1.5 * size * (k % columns), -1.5 * size * (k // columns), 0.0])
        moved = pv.PolyData((small.points + _scale(small.points, small.point_data[f"u{k}"]) * small.point_data[f"u{k}"]
                             + offset).astype(np.float32), small.faces)
        moved.point_data[scalars] = small.point_data[f"s{k}"].astype(np.float32)
        p.add_mesh(moved, scalars=scalars, cmap=cmap, show_scalar_bar=False, name=name)
        p.add_mesh(outline.translate(offset, inplace=False), color=OUTLINE, line_width=1, opacity=0.6)
        label = pv.Text3D(name, depth=0.0).scale(0.08 * size, inplace=False)
        p.add_mesh(label.translate(offset + np.array([small.bounds[0], small.bounds[2] - 0.18 * size, 0.0]),
                                   inplace=False), color="black")
    if title:
        heading = pv.Text3D(title, depth=0.0).scale(0.07 * size, inplace=False)
        p.add_mesh(heading.translate((small.bounds[0], small.bounds[3] + 0.15 * size, 0.0), inplace=False),
                   color="black")
    frame(p, p.renderer, direction=PLAN_VIEW)
    export_html(p, path)
    p.close()


def export_html(p, path):
    """The plotter's scene as one self-contained vtk.js page: the scene serialised by trame-vtk's serializers
    (what PyVista's own ``export_html`` runs, there through a trame server that also fetches a WebAssembly
    viewer from the network; here called directly, offline) into trame-vtk's static OfflineLocalView viewer."""
    import io
    import json
    import zipfile

    from trame_vtk.modules.vtk.serializers import (SynchronizationContext, extract_array_hash,
                                                    initialize_serializers, reference_id, serialize)
    from trame_vtk.tools.vtksz2html import write_html

    p.render()
    initialize_serializers()
    context = SynchronizationContext()
    context.set_ignore_last_dependencies(True)
    window, camera = p.render_window, p.renderer.GetActiveCamera()
    scene = serialize(None, window, reference_id(window), context, 1)
    scene["extra"] = {"vtkRefId": reference_id(window), "centerOfRotation": camera.GetFocalPoint(),
                      "camera": reference_id(camera)}
    hashes = {e["hash"]: dict(**e, content=context.get_cached_data_array(e["hash"], False))
              for e in extract_array_hash(scene)}
    archive = io.BytesIO()
    with zipfile.ZipFile(archive, "a") as z:
        z.writestr("index.json", json.dumps({"hashes": hashes, "scene": scene}), compress_type=zipfile.ZIP_DEFLATED)
    with open(path, "w", encoding="utf-8") as fh:
        write_html(archive.getvalue(), fh)
