"""Element validity and quality: curved quadratic elements can fold at a midside node while
staying positive at the Gauss points, so the Jacobian is checked at the nodes too."""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from .assembly import CHUNK_ELEMENTS, jacobians


def jacobian_ratio(mesh) -> np.ndarray:
    """Per element: min det J / max det J over its nodes and stiffness Gauss points (1 = undistorted)."""
    et = mesh.etype
    xq, _ = et.quadrature(et.stiffness_order)
    xi = np.vstack([et.natural_nodes, xq])
    ratios = np.empty(len(mesh.elements))
    for start in range(0, len(mesh.elements), CHUNK_ELEMENTS):
        elems = mesh.elements[start:start + CHUNK_ELEMENTS]
        _, det, _ = jacobians(mesh.points, elems, et.name, xi)
        ratios[start:start + len(elems)] = det.min(axis=1) / np.abs(det).max(axis=1).clip(1e-300)
    return ratios


POOR_ELEMENT = 0.05  # Jacobian ratio below which an element's stresses are not to be trusted


def poor_element_nodes(mesh, ratios: np.ndarray) -> np.ndarray:
    """The nodes of every element whose Jacobian ratio is below POOR_ELEMENT (sorted, unique)."""
    return np.unique(mesh.elements[ratios < POOR_ELEMENT])


def check_elements(mesh, ratios: np.ndarray | None = None) -> float:
    """Raise on any inverted or degenerate element; return the worst Jacobian ratio."""
    ratios = jacobian_ratio(mesh) if ratios is None else ratios
    bad = np.flatnonzero(~(ratios > 1e-6))
    if len(bad):
        e = int(bad[0])
        centre = mesh.points[mesh.elements[e]].mean(axis=0)
        raise InputError(f"mesh: {len(bad)} element(s) inverted or degenerate (element {e} near "
                         f"{np.round(centre, 6).tolist()} m has Jacobian ratio {ratios[e]:.3g}, must be > 0); "
                         "set [mesh] optimize_high_order = true or change the mesh size")
    return float(ratios.min())
