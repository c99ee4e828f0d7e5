"""Thermal strain: a temperature field's free expansion as nodal loads, and the stress it leaves.

An isotropic material expands by eps_th = alpha T I under a temperature change T (K, from the state the
part was made in).  Its equivalent nodal load is f = int B^T D eps_th dV = int (3 lambda + 2 mu) alpha T
div(v) dV (integrated with the stiffness's quadrature, T interpolated from the nodes: exact for the linear
fields of :class:`Temperature`, which every element reproduces), and the stress of a displacement u is
D (eps(u) - eps_th): the mechanical stress less (3 lambda + 2 mu) alpha T on the normal components.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from .assembly import CHUNK_ELEMENTS, gradients, lame


@dataclass(frozen=True)
class Temperature:
    """T(x) = delta + gradient . (x - origin): K, K/m, m."""

    delta: float = 0.0
    gradient: tuple = (0.0, 0.0, 0.0)
    origin: tuple = (0.0, 0.0, 0.0)

    def at(self, points: np.ndarray) -> np.ndarray:
        return self.delta + (np.asarray(points, float) - np.asarray(self.origin, float)) @ np.asarray(self.gradient, float)

    def in_frame(self, rotation: np.ndarray, offset: np.ndarray) -> np.ndarray:
        """The field on a part placed at global = rotation @ local + offset, as coefficients of
        [1, x, y, z] in the part's own frame (:data:`BASIS`)."""
        g = np.asarray(self.gradient, float)
        return np.concatenate([[self.delta + g @ (np.asarray(offset, float) - np.asarray(self.origin, float))],
                               rotation.T @ g])


def basis_fields(points: np.ndarray) -> np.ndarray:
    """(4, n): the four fields any linear temperature is a sum of -- 1 K everywhere, then x, y, z (K/m x m)."""
    return np.vstack([np.ones(len(points)), np.asarray(points, float).T])


def expansion_modulus(material) -> float:
    """(3 lambda + 2 mu) alpha = E alpha / (1 - 2 nu): the stress a fully held unit temperature change leaves."""
    alpha = material.thermal_expansion
    if alpha is None:
        raise InputError(f"material {material.name!r}: no thermal_expansion given, which [thermal] needs (give it "
                         "in an inline [material] table, e.g. thermal_expansion = \"11.7e-6 /K\")")
    lam, mu = lame(material.youngs_modulus, material.poisson_ratio)
    return (3 * lam + 2 * mu) * alpha


def load(mesh, material, nodal_temperature: np.ndarray) -> np.ndarray:
    """(n_dofs,) N: the equivalent nodal load of the temperatures at the nodes (K)."""
    beta = expansion_modulus(material)
    et = mesh.etype
    xq, wq = et.quadrature(et.stiffness_order)
    N, _ = et.shape(xq)  # (nq, nn)
    f = np.zeros((mesh.n_nodes, 3))
    for start in range(0, len(mesh.elements), CHUNK_ELEMENTS):
        elems = mesh.elements[start:start + CHUNK_ELEMENTS]
        G, det = gradients(mesh.points, elems, et.name, xq)  # (ne, nq, nn, 3)
        Tq = nodal_temperature[elems] @ N.T  # (ne, nq)
        np.add.at(f, elems, beta * np.einsum("eq,eqni->eni", Tq * det * wq, G))
    return f.ravel()


def stress_correction(material, nodal_temperature: np.ndarray) -> np.ndarray:
    """(n, 6) Pa to add to the mechanical stress of a displacement: -(3 lambda + 2 mu) alpha T on xx yy zz."""
    out = np.zeros((len(nodal_temperature), 6))
    out[:, :3] = -expansion_modulus(material) * np.asarray(nodal_temperature, float)[:, None]
    return out
