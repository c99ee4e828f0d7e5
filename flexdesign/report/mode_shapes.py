"""Mode-shape pictures for reports: the deformed outer surface of a part, coloured by |u|.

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
    np.savez_compressed(path, points=mesh.points[nodes].astype(np.float32), faces=local.reshape(corners.shape),
                        shapes=u.astype(np.float32), frequencies_hz=[m["frequency_hz"] for m in modes],
                        labels=[m["label"] for m in modes])


def render(npz_path, png_path, title: str = ""):
    """One 3-D view per saved mode, the largest displacement drawn at 8 % of the part's size."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    data = np.load(npz_path)
    pts, faces, shapes = data["points"].astype(float), data["faces"], data["shapes"].astype(float)
    size = float(np.ptp(pts, axis=0).max())
    n = len(shapes)
    fig = plt.figure(figsize=(3.6 * n, 3.6), dpi=100)
    cmap = plt.get_cmap("viridis")
    for k in range(n):
        u = shapes[k]
        mag = np.linalg.norm(u, axis=1)
        scale = 0.08 * size / max(mag.max(), 1e-300)
        deformed = (pts + scale * u) * 1e3
        ax = fig.add_subplot(1, n, k + 1, projection="3d")
        colour = cmap(mag[faces].mean(axis=1) / max(mag.max(), 1e-300))
        ax.add_collection3d(Poly3DCollection(deformed[faces], facecolors=colour, edgecolors="none"))
        lo, hi = deformed.min(axis=0), deformed.max(axis=0)
        for setter, a, b in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), lo, hi):
            setter(a, b)
        ax.set_box_aspect(np.maximum(hi - lo, 0.05 * (hi - lo).max()))
        ax.set_axis_off()
        ax.set_title(f"mode {k + 1}: {data['frequencies_hz'][k]:.5g} Hz ({data['labels'][k]})", fontsize=8)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(png_path)
    plt.close(fig)
