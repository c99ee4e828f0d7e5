"""Reference elements: interpolation, partition of unity, derivatives, quadrature."""

import numpy as np
import pytest

from flexdesign.fe.elements import ELEMENTS


@pytest.mark.parametrize("name", sorted(ELEMENTS))
def test_shape_functions(name):
    et = ELEMENTS[name]
    N, _ = et.shape(et.natural_nodes)
    np.testing.assert_allclose(N, np.eye(et.n_nodes), atol=1e-14)  # Kronecker delta at the nodes
    rng = np.random.default_rng(0)
    xi = rng.random((7, et.dim)) * 0.3
    N, dN = et.shape(xi)
    np.testing.assert_allclose(N.sum(axis=1), 1.0, atol=1e-14)
    h = 1e-6
    for k in range(et.dim):
        e = np.eye(et.dim)[k] * h
        fd = (et.shape(xi + e)[0] - et.shape(xi - e)[0]) / (2 * h)
        np.testing.assert_allclose(dN[:, :, k], fd, atol=1e-8)


@pytest.mark.parametrize("name,volume", [("tet10", 1 / 6), ("hex20", 8.0), ("tri6", 0.5), ("quad8", 4.0)])
def test_quadrature_integrates_reference_volume_and_quadratics(name, volume):
    et = ELEMENTS[name]
    x, w = et.quadrature(et.mass_order)
    assert w.sum() == pytest.approx(volume)
    # products of two shape functions (the mass integrand) must integrate exactly: compare two rules
    N, _ = et.shape(x)
    x2, w2 = et.quadrature(et.mass_order + 2)
    N2, _ = et.shape(x2)
    np.testing.assert_allclose(np.einsum("q,qa,qb->ab", w, N, N), np.einsum("q,qa,qb->ab", w2, N2, N2), atol=1e-14)


def test_faces_are_outward_for_positive_element():
    for name in ("tet10", "hex20"):
        et = ELEMENTS[name]
        X = et.natural_nodes
        centre = X.mean(axis=0)
        for face in et.faces:
            c = X[list(face[:3])]
            normal = np.cross(c[1] - c[0], c[2] - c[0])
            assert normal @ (X[list(face)].mean(axis=0) - centre) > 0
