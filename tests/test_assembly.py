"""The vectorised elasticity kernel against scikit-fem's generic assembly (same forms, same rules)."""

import numpy as np
import pytest
import skfem
from skfem.models.elasticity import linear_elasticity

from flexdesign.fe.assembly import assemble, lame
from flexdesign.geometry.model import Mesh
from flexdesign.materials import Material

STEEL = Material("test", 210e9, 0.3, 7850.0)


def _skfem_mass(density):
    @skfem.BilinearForm
    def mass(u, v, w):
        return density * sum(u[i] * v[i] for i in range(3))
    return mass


def _positive(mesh_cls, p, t):
    """Reorder skfem tets to positive orientation (flexdesign refuses inverted elements)."""
    v = np.einsum("ij,ij->j", np.cross((p[:, t[1]] - p[:, t[0]]).T, (p[:, t[2]] - p[:, t[0]]).T).T, p[:, t[3]] - p[:, t[0]])
    t = t.copy()
    t[1, v < 0], t[2, v < 0] = t[2, v < 0].copy(), t[1, v < 0].copy()
    return mesh_cls(p, t)


def test_tet10_matches_scikit_fem():
    m = skfem.MeshTet.init_tensor(np.linspace(0, 1, 5), np.linspace(0, 0.5, 4), np.linspace(0, 0.3, 3))
    rng = np.random.default_rng(1)
    p = m.p + 0.02 * rng.standard_normal(m.p.shape)  # distorted, so the Jacobians differ per element
    m = _positive(skfem.MeshTet, p, m.t)
    lam, mu = lame(STEEL.youngs_modulus, STEEL.poisson_ratio)
    e = skfem.ElementVector(skfem.ElementTetP2())
    Ks = linear_elasticity(lam, mu).assemble(skfem.Basis(m, e, intorder=2))
    Ms = _skfem_mass(STEEL.density).assemble(skfem.Basis(m, e, intorder=4))
    scalar = skfem.Basis(m, skfem.ElementTetP2())
    mesh = Mesh(scalar.doflocs.T.copy(), scalar.element_dofs.T.copy(), "tet10")
    K, M = assemble(mesh, STEEL)
    basis = skfem.Basis(m, e)
    perm = np.concatenate([basis.nodal_dofs, basis.edge_dofs], axis=1).T.ravel()
    for ours, theirs in ((K, Ks[perm][:, perm]), (M, Ms[perm][:, perm])):
        assert abs(ours - theirs).max() <= 1e-12 * abs(theirs).max()


def test_hex20_matches_scikit_fem_serendipity():
    m = skfem.MeshHex.init_tensor(np.linspace(0, 1, 4), np.linspace(0, 0.5, 3), np.linspace(0, 0.3, 3))
    lam, mu = lame(STEEL.youngs_modulus, STEEL.poisson_ratio)
    e = skfem.ElementVector(skfem.ElementHexS2())
    Ks = linear_elasticity(lam, mu).assemble(skfem.Basis(m, e, intorder=3))  # 2x2x2, as flexdesign's hex20
    Ms = _skfem_mass(STEEL.density).assemble(skfem.Basis(m, e, intorder=5))
    # map skfem's DOFs to our hex20 node numbering by location
    scalar = skfem.Basis(m, skfem.ElementHexS2())
    locs = scalar.doflocs.T
    from flexdesign.fe.elements import ELEMENTS
    et = ELEMENTS["hex20"]
    Nn, _ = et.shape(et.natural_nodes)
    corners = m.p[:, m.t].T  # (ne, 8, 3) in skfem's corner order
    # skfem's hex corner order differs from VTK's: find, per element, our corners by position
    lo, hi = corners.min(axis=1), corners.max(axis=1)
    from scipy.spatial import cKDTree
    tree = cKDTree(locs)
    elements = []
    for e_lo, e_hi in zip(lo, hi):
        nat = (et.natural_nodes + 1) / 2
        pts = e_lo + nat * (e_hi - e_lo)
        _, idx = tree.query(pts)
        elements.append(idx)
    mesh = Mesh(locs.copy(), np.array(elements), "hex20")
    K, M = assemble(mesh, STEEL)
    comp = np.zeros((len(locs), 3), dtype=int)
    # scalar dof k, component c -> vector dof: skfem interleaves per scalar DOF
    vec = skfem.Basis(m, e)
    for arr, sarr in ((vec.nodal_dofs, scalar.nodal_dofs), (vec.edge_dofs, scalar.edge_dofs)):
        comp[sarr.ravel()] = arr.reshape(3, -1).T
    perm = comp.ravel()
    for ours, theirs in ((K, Ks[perm][:, perm]), (M, Ms[perm][:, perm])):
        assert abs(ours - theirs).max() <= 1e-12 * abs(theirs).max()


def test_rigid_body_motions_are_stress_free():
    m = skfem.MeshTet.init_tensor(np.linspace(0, 1, 3), np.linspace(0, 1, 3), np.linspace(0, 1, 3))
    m = _positive(skfem.MeshTet, m.p, m.t)
    scalar = skfem.Basis(m, skfem.ElementTetP2())
    mesh = Mesh(scalar.doflocs.T.copy(), scalar.element_dofs.T.copy(), "tet10")
    K, M = assemble(mesh, STEEL)
    x = mesh.points
    for motion in (np.tile([1.0, 0, 0], len(x)), np.column_stack([-x[:, 1], x[:, 0], 0 * x[:, 0]]).ravel()):
        assert np.abs(K @ motion).max() < 1e-6 * abs(K).max()
    assert np.tile([1.0, 0, 0], len(x)) @ M @ np.tile([1.0, 0, 0], len(x)) == pytest.approx(STEEL.density)


def test_a_factorised_model_keeps_each_matrix_once():
    """K and M as upper triangles, the reduced K only inside the factor (its upper triangle), the reduced
    matrices remade on demand and equal to it."""
    import scipy.linalg
    import scipy.sparse as sp

    from flexdesign import geometry, inputs
    from flexdesign.fe.problem import Problem
    from flexdesign.fe.symmetric import SymmetricMatrix

    s = inputs.parse({"kind": "box", "material": "steel", "length": "40 mm", "width": "4 mm", "height": "4 mm",
                    "fix": [{"region": "xmin"}], "reference": [{"name": "tip", "region": "xmax"}]})
    problem = Problem.build(geometry.build(s), s)
    assert isinstance(problem.K, SymmetricMatrix) and isinstance(problem.M, SymmetricMatrix)
    assert "K_red" not in vars(problem) and "M_red" not in vars(problem)
    assert not hasattr(problem.factor, "A")
    # the same sums in another order (the factor's is symmetric.congruence_upper's)
    assert abs(sp.triu(problem.K_red) - problem.factor.upper).max() <= 1e-14 * abs(problem.factor.upper).max()
    f, _ = problem.modes(2)
    assert "M_red" not in vars(problem)  # the modal solve applies T^T M T without forming it
    w2 = scipy.linalg.eigh(problem.K_red.toarray(), problem.M_red.toarray(), eigvals_only=True)
    assert np.allclose(np.sqrt(w2[:2]) / (2 * np.pi), f, rtol=1e-8)


def _random_dof_map(rng):
    """A 400 x 330 DOF map: unit rows in q's order, one out of it (a reference's node numbered late), rows tied to
    the last coordinates with three coefficients each, held (empty) rows."""
    import scipy.sparse as sp

    n_full, n_q = 400, 330
    rows, cols, vals = [], [], []
    columns = list(range(300))
    columns[120], columns[121] = 325, 120  # one unit row out of order
    for r, c in enumerate(columns):
        rows.append(r), cols.append(c), vals.append(1.0)
    for r in range(300, 380):  # tied to the last coordinates
        for c in rng.choice(np.arange(300, n_q), 3, replace=False):
            rows.append(r), cols.append(int(c)), vals.append(float(rng.standard_normal()))
    return sp.csr_matrix((vals, (rows, cols)), shape=(n_full, n_q))  # rows 380.. held: empty


def test_the_kept_congruence_equals_the_products_for_new_values_on_its_pattern():
    """symmetric.Congruence (the Newton tangent's T^T Kt T, its gather built once) against the products, for the
    matrix it was built on and for other values on the same pattern (zeros among them: a tangent's symmetry
    zeros); on_pattern keeps a superset pattern and widens it to the union where an entry falls outside."""
    import scipy.sparse as sp

    from flexdesign.fe.symmetric import Congruence, on_pattern

    rng = np.random.default_rng(11)
    T = _random_dof_map(rng)
    B = sp.random(400, 400, density=0.02, random_state=rng)
    A = (B + B.T + sp.identity(400) * 10).tocsr()
    kept = Congruence(A, T)
    for trial in range(3):
        data = rng.standard_normal(A.nnz) if trial else A.data
        data[rng.random(A.nnz) < 0.2] = 0.0
        other = sp.csr_matrix((data, A.indices, A.indptr), shape=A.shape)
        expected = sp.triu(T.T @ other @ T).toarray()
        got = kept(other.data)
        assert np.allclose(got.toarray(), expected, rtol=1e-13, atol=1e-13 * np.abs(expected).max())
        assert got.has_sorted_indices and sp.tril(got, k=-1).nnz == 0
    pattern = kept(A.data)
    smaller = sp.csr_matrix(sp.triu(sp.random(330, 330, density=0.01, random_state=rng) + sp.identity(330)))
    subset = sp.csr_matrix(pattern.multiply(smaller != 0))  # inside the pattern: kept as it is
    assert on_pattern(pattern, subset).nnz == pattern.nnz
    assert abs(on_pattern(pattern, subset) - subset).max() == 0
    widened = on_pattern(pattern, smaller)  # entries outside: the union
    def structure(M):
        return sp.csr_matrix((np.ones(M.nnz), M.indices, M.indptr), shape=M.shape)

    assert abs(widened - smaller).max() == 0 and widened.nnz == (structure(pattern) + structure(smaller)).nnz


def test_congruence_upper_equals_the_products_for_any_dof_map():
    """symmetric.congruence_upper against T^T A T formed by products: unit rows in q's order, a few out of it (a
    reference's node numbered late), tied rows with several coefficients, held (empty) rows."""
    import scipy.sparse as sp

    from flexdesign.fe.symmetric import congruence_upper

    rng = np.random.default_rng(7)
    B = sp.random(400, 400, density=0.02, random_state=rng)
    A = (B + B.T + sp.identity(400) * 10).tocsr()
    T = _random_dof_map(rng)
    expected = sp.triu(T.T @ A @ T).toarray()
    got = congruence_upper(A, T)
    assert np.allclose(got.toarray(), expected, rtol=1e-13, atol=1e-13 * np.abs(expected).max())
    assert got.has_sorted_indices and got.indices.dtype == np.int32 and sp.tril(got, k=-1).nnz == 0


def test_an_unloaded_factor_factorises_again_when_it_is_asked():
    """solvers.Factorization.unload frees the numeric factor (the nonlinear statics hold one factor at a time)
    and the next solve refactorises from the kept upper triangle: the same answer as before, to rounding."""
    import scipy.sparse as sp

    from flexdesign.fe import solvers

    if solvers.available_backend() != "pardiso":
        pytest.skip("unload frees PARDISO's memory; SuperLU keeps its factor")
    rng = np.random.default_rng(3)
    B = sp.random(200, 200, density=0.05, random_state=rng)
    A = (B @ B.T + sp.identity(200)).tocsr()
    factor = solvers.Factorization(A)
    b = rng.standard_normal(200)
    before = factor.solve(b)
    factor.unload()
    assert factor._solver is None
    after = factor.solve(b)
    assert np.allclose(after, before, rtol=1e-12, atol=0) and np.allclose(A @ after, b, rtol=1e-9)
    factor.free()


def test_a_kept_pattern_assembles_the_matrices_of_a_fresh_one():
    """Inside reusing_patterns() a mesh assembled again (a design perturbation's: the same elements, moved nodes)
    takes its node pattern and CSR layout from the last assembly: K and M equal to the last bit to a fresh one's."""
    from flexdesign.fe.assembly import reusing_patterns

    m = skfem.MeshTet.init_tensor(np.linspace(0, 1, 4), np.linspace(0, 0.5, 3), np.linspace(0, 0.3, 3))
    m = _positive(skfem.MeshTet, m.p, m.t)
    scalar = skfem.Basis(m, skfem.ElementTetP2())
    mesh = Mesh(scalar.doflocs.T.copy(), scalar.element_dofs.T.copy(), "tet10")
    moved = Mesh(mesh.points * [1.0, 1.01, 0.99], mesh.elements, "tet10")
    with reusing_patterns():
        assemble(mesh, STEEL)
        kept = assemble(moved, STEEL)
    for a, b in zip(kept, assemble(moved, STEEL)):
        assert np.array_equal(a.indptr, b.indptr) and np.array_equal(a.indices, b.indices)
        assert np.array_equal(a.data, b.data) and a.has_sorted_indices


def test_stress_at_some_nodes_is_the_whole_meshs_there():
    """Recovered from the elements around the nodes only (a perturbed design's full stroke asks for the nominal
    peak's neighbourhood): each node's average is over all of its own elements, so it is the whole mesh's."""
    from flexdesign.fe.stress import nodal_stresses

    m = skfem.MeshTet.init_tensor(np.linspace(0, 1, 5), np.linspace(0, 0.5, 4), np.linspace(0, 0.3, 3))
    m = _positive(skfem.MeshTet, m.p, m.t)
    scalar = skfem.Basis(m, skfem.ElementTetP2())
    mesh = Mesh(scalar.doflocs.T.copy(), scalar.element_dofs.T.copy(), "tet10")
    x = mesh.points
    fields = [np.column_stack([x[:, 0] ** 2, x[:, 1] * x[:, 2], np.sin(x[:, 0])]), 1e-3 * np.cos(x)]
    nodes = np.array([0, 7, len(x) // 2, len(x) - 1])
    whole = nodal_stresses(mesh, STEEL, fields)
    some = nodal_stresses(mesh, STEEL, fields, nodes=nodes)
    for w, s in zip(whole, some):
        assert s.shape == (len(nodes), 6) and np.abs(w[nodes]).max(axis=1).min() > 0
        np.testing.assert_allclose(s, w[nodes], rtol=1e-13, atol=1e-13 * np.abs(w).max())
