"""Pictures of a solved part: its outer surface deformed (the largest displacement drawn at 8 % of the part's
size) and coloured by a nodal value (von Mises stress, or |u| of a mode), with a colour bar in its unit and
the axes in mm.  matplotlib's 3-D axes sort faces by their centres, which is enough for an outer surface
seen from outside."""

from __future__ import annotations

import textwrap

import numpy as np

DEFORMATION = 0.08  # of the part's size


def _surface(mesh):
    faces, _ = mesh.boundary_faces()
    return faces[:, : (3 if mesh.etype.face_type.startswith("tri") else 4)]


def _draw(ax, points_mm, faces, colour_values, vmin, vmax, cmap, elev: float = 30.0, azim: float = -60.0):
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    lo, hi = points_mm.min(axis=0), points_mm.max(axis=0)
    aspect = np.maximum(hi - lo, 0.05 * (hi - lo).max())
    faces = faces[_facing(points_mm, faces, aspect / np.maximum(hi - lo, 1e-300), elev, azim)]
    span = max(vmax - vmin, 1e-300)
    colours = cmap(np.clip((colour_values[faces].mean(axis=1) - vmin) / span, 0, 1))
    # not antialiased: with the hidden faces gone, antialiasing leaves hairline seams between neighbours
    ax.add_collection3d(Poly3DCollection(points_mm[faces], facecolors=colours, edgecolors="none", antialiased=False))
    for setter, a, b in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), lo, hi):
        setter(a, b)
    ax.set_box_aspect(aspect)
    ax.view_init(elev=elev, azim=azim)
    ax.set_xlabel("x (mm)", fontsize=7, labelpad=-2)
    ax.set_ylabel("y (mm)", fontsize=7, labelpad=-2)
    ax.set_zlabel("z (mm)", fontsize=7, labelpad=-2)
    ax.tick_params(labelsize=6, pad=-2)


def _facing(points, faces, scale, elev: float, azim: float) -> np.ndarray:
    """Which faces of a closed outer surface (outward) face the camera: the others are hidden behind them, so
    the picture is the same without them, at half the polygons (matplotlib's 3-D axes make a path per polygon:
    most of a stage's picture time).  ``scale``: the axes' box scaling of each coordinate (normals scale by its
    inverse); the margin keeps the faces at the silhouette."""
    p = points[faces]
    if faces.shape[1] >= 4:
        normal = np.cross(p[:, 2] - p[:, 0], p[:, 3] - p[:, 1])
    else:
        normal = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    normal = normal / scale
    e, a = np.radians(elev), np.radians(azim)
    eye = np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])
    length = np.linalg.norm(normal, axis=1)
    return normal @ eye >= -0.05 * length


def _deformed_points(mesh, u):
    size = float(np.ptp(mesh.points, axis=0).max())
    mag = np.linalg.norm(u, axis=1).max()
    scale = DEFORMATION * size / mag if mag > 0 else 0.0
    return (mesh.points + scale * u) * 1e3, scale


def deformed(mesh, u, values, path, title: str, unit: str = "Pa"):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    faces = _surface(mesh)
    pts, scale = _deformed_points(mesh, u)
    fig = plt.figure(figsize=(7, 5.5), dpi=110)
    ax = fig.add_subplot(projection="3d")
    cmap = plt.get_cmap("turbo")
    vmax = float(np.percentile(values, 99.9)) or float(values.max()) or 1.0
    _draw(ax, pts, faces, values, 0.0, vmax, cmap)
    mappable = plt.cm.ScalarMappable(cmap=cmap, norm=plt.Normalize(0.0, vmax))
    fig.colorbar(mappable, ax=ax, shrink=0.6, label=f"von Mises ({unit}; scale capped at the 99.9th percentile)")
    ax.set_title("\n".join(textwrap.wrap(f"{title}; displacement x {scale:.3g}", 80)), fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def mode_pictures(mesh, shapes: list, modes: list, path, title: str):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    faces = _surface(mesh)
    n = len(shapes)
    fig = plt.figure(figsize=(3.6 * n, 3.8), dpi=100)
    cmap = plt.get_cmap("viridis")
    for k, u in enumerate(shapes):
        pts, _ = _deformed_points(mesh, u)
        mag = np.linalg.norm(u, axis=1)
        ax = fig.add_subplot(1, n, k + 1, projection="3d")
        _draw(ax, pts, faces, mag, 0.0, float(mag.max()) or 1.0, cmap)
        m = modes[k]
        ax.set_title(f"mode {k + 1}: {m['frequency_hz']:.5g} Hz ({m['label']})", fontsize=8)
    fig.suptitle(title + " (colour: |u|, shapes scaled)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def plan_views(fields: list, path, title: str):
    """A stage in plan (seen from above, coloured by part) and its first lever in its own plane (seen along its
    radial axis): the drawing a designer checks before the numbers."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cmap = plt.get_cmap("tab10")
    fig = plt.figure(figsize=(11, 5), dpi=100)
    views = [(fields, 90, -90, "the stage from above (colour: part)")]
    lever = next((f for f in fields if f.name.startswith("lever")), None)
    if lever is not None:
        centre = lever.mesh.points.mean(axis=0)
        azimuth = float(np.degrees(np.arctan2(centre[1], centre[0])))
        views.append(([lever], 0, azimuth, f"{lever.name} in its plane, seen from outside"))
    for k, (parts, elevation, azimuth, what) in enumerate(views):
        ax = fig.add_subplot(1, len(views), k + 1, projection="3d")
        points = np.vstack([f.mesh.points for f in parts]) * 1e3
        faces, colours, start = [], [], 0
        for f in parts:
            surface = _surface(f.mesh) + start
            faces.append(surface)
            colours.append(np.full(len(f.mesh.points), float(fields.index(f))))
            start += len(f.mesh.points)
        _draw(ax, points, np.vstack(faces), np.concatenate(colours), 0.0, 9.0, cmap, elev=elevation, azim=azimuth)
        ax.set_title(what, fontsize=8)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
