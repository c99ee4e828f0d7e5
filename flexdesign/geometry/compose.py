"""Whole parts from meshed pieces: copies placed by rigid frames, merged with prefixed region names.

Pieces are meshed in their own frames (a lever's plan in xy, a strut's profile in xz) and placed
by a right-handed rotation and an offset; merged pieces share no nodes, so they join only through
the couplings the kind declares (a rigid platform, clamps): a stage of separate parts on one base.
"""

from __future__ import annotations

import math

import numpy as np

from .model import Mesh, Model, Region


def place(model: Model, frames: list[np.ndarray], offsets: list[np.ndarray]) -> Model:
    """Copies of ``model``, copy k mapped x -> frames[k] @ x + offsets[k]; regions merged by name."""
    n = model.mesh.n_nodes
    points, elements, regions = [], [], {}
    for k, (F, o) in enumerate(zip(frames, offsets)):
        if np.linalg.det(F) < 0:
            raise ValueError("place: frames must be right-handed (positive elements)")
        points.append(model.mesh.points @ F.T + o)
        elements.append(model.mesh.elements + k * n)
        for name, r in model.regions.items():
            entry = regions.setdefault(name, ([], []))
            entry[0].append(r.nodes + k * n)
            if r.elements is not None:
                entry[1].append(r.elements + k * len(model.mesh.elements))
    mesh = Mesh(np.vstack(points), np.vstack(elements), model.mesh.element_type)
    out = Model(mesh=mesh, description=model.description, mesh_info=dict(model.mesh_info))
    if model.cad:
        from . import cad

        out.cad = cad.placed(model.cad, frames, offsets)
    for name, (nodes, elems) in regions.items():
        out.regions[name] = Region(name, np.concatenate(nodes), np.concatenate(elems) if elems else None)
    return out


def radial_frames(n: int, phase: float = 0.0):
    """Right-handed frames (local x radial, local y = global z, local z = x cross y) at n angles."""
    frames = []
    for k in range(n):
        phi = phase + 2 * math.pi * k / n
        e1 = np.array([math.cos(phi), math.sin(phi), 0.0])
        e2 = np.array([0.0, 0.0, 1.0])
        frames.append(np.column_stack([e1, e2, np.cross(e1, e2)]))
    return frames


def merge(parts: list[tuple[str, Model]], description: str = "") -> Model:
    """One model from several (same element type); region ``name`` of part ``prefix`` becomes
    ``prefix.name`` (no prefix: kept as is)."""
    types = {m.mesh.element_type for _, m in parts}
    if len(types) != 1:
        raise ValueError(f"merge: parts have different element types {sorted(types)}")
    points, elements, regions, info = [], [], {}, {}
    n_nodes = n_elements = 0
    for prefix, m in parts:
        points.append(m.mesh.points)
        elements.append(m.mesh.elements + n_nodes)
        for name, r in m.regions.items():
            full = f"{prefix}.{name}" if prefix else name
            regions[full] = Region(full, r.nodes + n_nodes, None if r.elements is None else r.elements + n_elements)
        info[prefix or "part"] = m.mesh_info
        n_nodes += m.mesh.n_nodes
        n_elements += len(m.mesh.elements)
    mesh = Mesh(np.vstack(points), np.vstack(elements), types.pop())
    return Model(mesh=mesh, regions=regions, description=description, mesh_info=info)


def union(model: Model, name: str, region_names: list[str]) -> Region:
    """A node region made of other regions' nodes (e.g. every face a rigid platform is bolted to)."""
    nodes = np.unique(np.concatenate([model.region(r, f"region {name!r}").nodes for r in region_names]))
    model.regions[name] = Region(name, nodes)
    return model.regions[name]
