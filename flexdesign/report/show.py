"""``flexdesign show``: a picture of a part, named boundary regions coloured, reference points marked."""

from __future__ import annotations

import textwrap

import numpy as np


MAX_LEGEND = 14


def render(model, path, references=(), title="", spec=None):
    """``spec``: the description, whose fixes (or the kind's) and loads are marked too."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    mesh = model.mesh
    faces, _ = mesh.boundary_faces()
    corners = faces[:, : (3 if mesh.etype.face_type.startswith("tri") else 4)]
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
    cmap = plt.get_cmap("tab20")
    colours = np.array([cmap(k % 20) if k >= 0 else (0.8, 0.8, 0.8, 1.0) for k in label])
    fig = plt.figure(figsize=(8, 6), dpi=120)
    ax = fig.add_subplot(projection="3d")
    pts = mesh.points * 1e3
    ax.add_collection3d(Poly3DCollection(pts[corners], facecolors=colours, edgecolors=(0, 0, 0, 0.15),
                                         linewidths=0.2))
    _markers(ax, model, mesh, pts, references, spec)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    for setter, a, b in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), lo, hi):
        setter(a, b)
    ax.set_box_aspect(np.maximum(hi - lo, 0.05 * (hi - lo).max()))  # true proportions
    ax.set_xlabel("x (mm)", labelpad=6)
    ax.set_ylabel("y (mm)", labelpad=6)
    ax.set_zlabel("z (mm)", labelpad=6)
    ax.tick_params(labelsize=7)
    handles = [plt.Rectangle((0, 0), 1, 1, color=cmap(k % 20)) for k, n in enumerate(order) if (label == k).any()]
    names = [n for k, n in enumerate(order) if (label == k).any()]
    ax.legend(handles, names, loc="upper left", fontsize=7)
    ax.set_title("\n".join(textwrap.wrap(title or model.description, 90)), fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def _markers(ax, model, mesh, pts, references, spec):
    """The fixed nodes (a sample), the force loads (arrows), the reference points, drawn over the surface."""
    ax.computed_zorder = False  # markers drawn over the surface, not sorted behind it
    fixes = list(spec.fixes) if spec is not None and spec.fixes else list(model.default_fixes)
    held = [model.regions[f.region].nodes for f in fixes if f.region and f.region in model.regions]
    if held:
        nodes = np.unique(np.concatenate(held))
        step = max(1, len(nodes) // 400)
        ax.scatter(*(mesh.points[nodes[::step]].T * 1e3), color="red", s=4, marker="s", depthshade=False, zorder=5,
                   label="fixed")
    by_name = {r.name: r for r in references}
    size = float(np.ptp(pts, axis=0).max())
    for ld in (spec.loads if spec is not None else ()):
        ref = by_name.get(ld.reference)
        if ref is not None and ld.force is not None and np.any(ld.force):
            d = np.array(ld.force) / np.linalg.norm(ld.force) * 0.15 * size
            ax.quiver(*(ref.position * 1e3 - d), *d, color="darkorange", linewidth=2, zorder=6)
            ax.text(*(ref.position * 1e3 - d), f"  {np.linalg.norm(ld.force):.3g} N", fontsize=7, color="darkorange",
                    zorder=7)
    for ref in references:
        ax.scatter(*(ref.position * 1e3), color="k", s=40, marker="^", depthshade=False, zorder=8)
        ax.text(*(ref.position * 1e3), f"  {ref.name}", fontsize=8, zorder=9)
