"""Thermal strain: a temperature field's free expansion as nodal loads, and the stress it leaves; rigid bodies
that expand.

An isotropic material expands by eps_th = alpha T I under a temperature change T (K, from the state the
part was made in).  Its equivalent nodal load is f = int B^T D eps_th dV = int (3 lambda + 2 mu) alpha T
div(v) dV (integrated with the stiffness's quadrature, T interpolated from the nodes: exact for the linear
fields of :class:`Temperature`, which every element reproduces), and the stress of a displacement u is
D (eps(u) - eps_th): the mechanical stress less (3 lambda + 2 mu) alpha T on the normal components.

A rigid reference stands for a rigid body (a platform, a clamp block) that expands too: its tied nodes follow
t + theta x d + alpha_r T_r d (d from the reference point, T_r the temperature there, alpha_r the body's
coefficient: the material's unless ``expansion`` names another), as Nastran's RBE2 with its ALPHA.  A rigid
coupling that did not expand would hold its region at its as-made size and stress the part next to it
(measured on a stage whose rigid platform ties three levers 60 mm out: 400 MPa per kelvin, an artefact).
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
    expansion: tuple = ()  # (rigid reference name, 1/K): its body's coefficient where not the material's

    def body_expansion(self, name: str, material) -> float:
        return dict(self.expansion).get(name, expansion_coefficient(material))

    def at(self, points: np.ndarray) -> np.ndarray:
        return self.delta + (np.asarray(points, float) - np.asarray(self.origin, float)) @ np.asarray(self.gradient, float)

    def in_frame(self, rotation: np.ndarray, offset: np.ndarray) -> np.ndarray:
        """The field on a part placed at global = rotation @ local + offset, as coefficients of
        [1, x, y, z] in the part's own frame (:func:`basis_fields`)."""
        g = np.asarray(self.gradient, float)
        return np.concatenate([[self.delta + g @ (np.asarray(offset, float) - np.asarray(self.origin, float))],
                               rotation.T @ g])


def basis_fields(points: np.ndarray) -> np.ndarray:
    """(4, n): the four fields any linear temperature is a sum of -- 1 K everywhere, then x, y, z (K/m x m)."""
    return np.vstack([np.ones(len(points)), np.asarray(points, float).T])


def expansion_coefficient(material) -> float:
    if material.thermal_expansion is None:
        raise InputError(f"material {material.name!r}: no thermal_expansion given, which [thermal] needs (give it "
                         "in an inline [material] table, e.g. thermal_expansion = \"11.7e-6 /K\")")
    return material.thermal_expansion


def expansion_modulus(material) -> float:
    """(3 lambda + 2 mu) alpha = E alpha / (1 - 2 nu): the stress a fully held unit temperature change leaves."""
    lam, mu = lame(material.youngs_modulus, material.poisson_ratio)
    return (3 * lam + 2 * mu) * expansion_coefficient(material)


def rigid_stretch(points: np.ndarray, references, prescribed_nodes: np.ndarray, temperature, material) -> np.ndarray:
    """(n_nodes, 3) m: what each rigid reference's expanding body adds to its tied nodes' motion, alpha_r T_r d
    (nodes that a fix holds stay held)."""
    g = np.zeros_like(points, dtype=float)
    for ref in references:
        if ref.coupling != "rigid":
            continue
        alpha = temperature.body_expansion(ref.name, material)
        g[ref.nodes] = alpha * temperature.at(np.asarray([ref.position]))[0] * (points[ref.nodes] - ref.position)
    g[prescribed_nodes] = 0.0
    return g


def stiffness_times(mesh, material, u_nodes: np.ndarray) -> np.ndarray:
    """(n_dofs,) K u for a field nonzero on few nodes: only the elements that touch them are assembled."""
    from .assembly import assemble
    from .mesh import Mesh

    moving = np.any(u_nodes != 0, axis=1)
    touching = moving[mesh.elements].any(axis=1)
    if not touching.any():
        return np.zeros(mesh.n_dofs)
    K, _ = assemble(Mesh(mesh.points, mesh.elements[touching], mesh.element_type), material, mass=False)
    return K @ u_nodes.ravel()


def load(mesh, material, nodal_temperature: np.ndarray) -> np.ndarray:
    """(n_dofs,) N: the equivalent nodal load of the temperatures at the nodes (K)."""
    return loads(mesh, material, [nodal_temperature])[:, 0]


def loads(mesh, material, nodal_temperatures: list) -> np.ndarray:
    """(n_dofs, k) N: :func:`load` of k temperature fields, the shape gradients computed once for all."""
    beta = expansion_modulus(material)
    et = mesh.etype
    xq, wq = et.quadrature(et.stiffness_order)
    N, _ = et.shape(xq)  # (nq, nn)
    T = np.column_stack([np.asarray(t, float) for t in nodal_temperatures])  # (n_nodes, k)
    f = np.zeros((mesh.n_nodes, 3, T.shape[1]))
    for start in range(0, len(mesh.elements), CHUNK_ELEMENTS):
        elems = mesh.elements[start:start + CHUNK_ELEMENTS]
        G, det = gradients(mesh.points, elems, et.name, xq)  # (ne, nq, nn, 3)
        Tq = np.einsum("qn,enk->eqk", N, T[elems]) * (det * wq)[:, :, None]  # (ne, nq, k)
        np.add.at(f, elems, beta * np.einsum("eqk,eqni->enik", Tq, G, optimize=True))
    return f.reshape(mesh.n_dofs, T.shape[1])


def stress_correction(material, nodal_temperature: np.ndarray) -> np.ndarray:
    """(n, 6) Pa to add to the mechanical stress of a displacement: -(3 lambda + 2 mu) alpha T on xx yy zz."""
    out = np.zeros((len(nodal_temperature), 6))
    out[:, :3] = -expansion_modulus(material) * np.asarray(nodal_temperature, float)[:, None]
    return out


def integration_point_peak(mesh, material, u_nodes: np.ndarray, nodal_temperature: np.ndarray) -> float:
    """The largest von Mises stress (Pa) of a thermal state at the stiffness's own integration points, where
    reduced-integration hex20 is exact: a nodal peak far above it is a zero-energy (hourglass) mode's, which
    the stiffness does not see (a coarse mesh, e.g. one element through a section)."""
    from .stress import _stress_from_gradient, von_mises

    et = mesh.etype
    xq, _ = et.quadrature(et.stiffness_order)
    N, _ = et.shape(xq)
    lam, mu = lame(material.youngs_modulus, material.poisson_ratio)
    beta = expansion_modulus(material)
    peak = 0.0
    for start in range(0, len(mesh.elements), CHUNK_ELEMENTS):
        elems = mesh.elements[start:start + CHUNK_ELEMENTS]
        G, _ = gradients(mesh.points, elems, et.name, xq)
        grad = np.matmul(G.transpose(0, 1, 3, 2), u_nodes[elems][:, None]).transpose(0, 1, 3, 2)
        s = _stress_from_gradient(grad, lam, mu)
        s[..., :3] -= beta * (nodal_temperature[elems] @ N.T)[..., None]
        peak = max(peak, float(von_mises(s).max()))
    return peak
