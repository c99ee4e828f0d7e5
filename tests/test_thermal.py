"""Thermal statics: free expansion, expanding rigid bodies, Timoshenko's bimetal strip, CalculiX on a lever."""

import tomllib

import numpy as np
import pytest
import scipy.sparse.linalg as spla

from flexdesign import geometry, inputs
from flexdesign.analysis.analyze import analyze
from flexdesign.errors import InputError
from flexdesign.fe import assembly, calculix, thermal
from flexdesign.fe.mesh import Mesh
from flexdesign.fe.problem import Problem
from flexdesign.fe.thermal import Temperature
from flexdesign.materials import Material

ROLLERS = """
[[fix]]
region = "xmin"
dofs = ["x"]
[[fix]]
region = "ymin"
dofs = ["y"]
[[fix]]
region = "zmin"
dofs = ["z"]
"""


def box(extra: str, element: str = "tet"):
    return inputs.parse(tomllib.loads(f"""
kind = "box"
material = "steel"
length = "40 mm"
width = "4 mm"
height = "6 mm"
[mesh]
element = "{element}"
{ROLLERS}
{extra}
"""))


def test_uniform_change_on_rollers_is_free_expansion():
    """Three symmetry planes hold the block without holding its expansion: u = alpha dT x, no stress."""
    a = analyze(box('[[reference]]\nname = "end"\nregion = "xmax"\ncoupling = "averaging"\n'
                    '[thermal]\ndelta_t = "10 K"'), n_modes=0)
    t = a.results["thermal"]
    alpha = 12e-6  # the library's generic steel
    expected = alpha * 10 * np.array([40e-3, 2e-3, 3e-3])  # the averaging point is the face's centroid
    assert np.array(t["references"]["end"]["displacement"][:3]) == pytest.approx(expected, rel=1e-9)
    assert t["references"]["end"]["drift_per_kelvin"][0] == pytest.approx(alpha * 40e-3, rel=1e-9)
    assert t["max_von_mises_pa"] < 1e-6 * 210e9 * alpha * 10
    assert t["max_displacement_m"] == pytest.approx(alpha * 10 * np.linalg.norm([40e-3, 4e-3, 6e-3]), rel=1e-9)


@pytest.mark.parametrize("body, stressed", [("", False), ('expansion = {end = "0 /K"}', True)])
def test_a_rigid_reference_expands_with_its_body(body, stressed):
    """A rigid end block of the part's own steel lets the part expand freely; one that does not expand holds
    the end face at its as-made size and stresses the part next to it."""
    spec = inputs.parse(tomllib.loads(f"""
kind = "box"
material = "steel"
length = "40 mm"
width = "4 mm"
height = "6 mm"
[[reference]]
name = "end"
region = "xmax"
coupling = "rigid"
[[fix]]
region = "xmin"
dofs = ["x"]
[[fix]]
reference = "end"
dofs = ["y", "z", "rx", "ry", "rz"]
[thermal]
delta_t = "10 K"
{body}
"""))
    a = analyze(spec, n_modes=0)
    t = a.results["thermal"]
    assert t["references"]["end"]["displacement"][0] == pytest.approx(12e-6 * 10 * 40e-3, rel=1e-6 if not stressed
                                                                      else 0.05)
    if stressed:
        assert t["max_von_mises_pa"] > 1e6
    else:
        assert t["max_von_mises_pa"] < 1e-6 * 210e9 * 12e-6 * 10


def test_bimetal_strip_curves_as_timoshenko():
    """Two layers bonded, heated: Timoshenko's (1925) curvature kappa = 6 (a2 - a1) dT (1 + m)^2 /
    (h (3 (1 + m)^2 + (1 + m n) (m^2 + 1 / (m n)))), m = t1 / t2, n = E1 / E2, h = t1 + t2.  nu = 0: a beam's
    formula on a 3-D strip; its curvature read far from the clamped end (Saint-Venant)."""
    L, W, h, dT = 60e-3, 2e-3, 2e-3, 50.0
    s = inputs.parse({"kind": "box", "material": "steel", "length": f"{L * 1e3} mm", "width": f"{W * 1e3} mm",
                      "height": f"{h * 1e3} mm", "mesh": {"element": "hex", "size": "0.5 mm"},
                      "fix": [{"region": "xmin"}]})
    model = geometry.build(s)
    mesh = model.mesh
    corners_z = np.unique(mesh.points[mesh.elements[:, :8], 2].round(12))
    t1 = corners_z[np.argmin(np.abs(corners_z - h / 2))]  # the layers meet on element faces
    t2 = h - t1
    lower = Material("invar-like", 140e9, 0.0, 8000.0, thermal_expansion=2e-6)
    upper = Material("brass-like", 100e9, 0.0, 8500.0, thermal_expansion=19e-6)
    centroid_z = mesh.points[mesh.elements].mean(axis=1)[:, 2]
    K = None
    f = np.zeros(mesh.n_dofs)
    for material, chosen in ((lower, centroid_z < t1), (upper, centroid_z >= t1)):
        layer = Mesh(mesh.points, mesh.elements[chosen], mesh.element_type)
        Kl, _ = assembly.assemble(layer, material, mass=False)
        K = Kl if K is None else K + Kl
        f += thermal.load(layer, material, np.full(mesh.n_nodes, dT))
    held = np.zeros(mesh.n_dofs, bool)
    held[(3 * model.regions["xmin"].nodes[:, None] + np.arange(3)).ravel()] = True
    free = ~held
    u = np.zeros(mesh.n_dofs)
    u[free] = spla.spsolve(K[free][:, free].tocsc(), f[free])
    w = u.reshape(-1, 3)[:, 2]
    p = mesh.points
    line = (np.abs(p[:, 1]) < 1e-12) & (np.abs(p[:, 2] - t1) < 1e-9) & (p[:, 0] > 0.3 * L) & (p[:, 0] < 0.9 * L)
    kappa = -2 * np.polyfit(p[line, 0], w[line], 2)[0]  # the upper layer expands more: the strip curves down
    m, n = t1 / t2, lower.youngs_modulus / upper.youngs_modulus
    expected = 6 * (upper.thermal_expansion - lower.thermal_expansion) * dT * (1 + m) ** 2 / (
        h * (3 * (1 + m) ** 2 + (1 + m * n) * (m**2 + 1 / (m * n))))
    assert kappa == pytest.approx(expected, rel=0.01)  # measured: 3e-10 (nu = 0: the beam's field is the 3-D one)


@pytest.mark.skipif(calculix.ccx_executable() is None, reason="CalculiX (ccx) not on PATH")
def test_lever_thermal_response_matches_calculix(tmp_path):
    """The bridge lever (hex20, rigid ports held, mount clamped) under a uniform change and a gradient: CalculiX's
    *TEMPERATURE / *EXPANSION on the same mesh.  Its *RIGID BODY does not expand: the ports' bodies here neither."""
    data = tomllib.load(open("geometry/bridge_lever.toml", "rb"))
    data |= {"fix": [{"region": "output_bottom_face"}, {"reference": "input_left"}, {"reference": "input_right"}],
             "mesh": {"size": "1.5 mm"}}
    s = inputs.parse(data)
    problem = Problem.build(geometry.build(s), s)
    T = Temperature(2.0, (30.0, -20.0, 50.0), (0.0, 0.0, 0.0),
                    expansion=tuple((r.name, 0.0) for r in problem.references))
    u = problem.thermal_response(T)
    nodes = calculix.write_deck(tmp_path / "job.inp", problem, static=True, temperature=T)
    calculix.run(tmp_path / "job.inp")
    theirs = calculix.read_node_displacements(tmp_path / "job.dat", problem.mesh.n_nodes + 2 * len(problem.references))
    ours = problem.node_displacements(u)
    scale = np.abs(theirs).max()
    assert np.abs(ours - theirs[:problem.mesh.n_nodes]).max() < 1e-6 * scale
    rn, rot = nodes["output"]
    out = u[problem.references[0].dofs(problem.dofmap.n_node_dofs)]
    assert np.abs(out[:3] - theirs[rn - 1]).max() < 1e-6 * scale


def test_what_thermal_refuses():
    with pytest.raises(InputError, match="thermal.expansion.nowhere: not a rigid reference"):
        analyze(box('[thermal]\ndelta_t = "1 K"\nexpansion = {nowhere = "1e-6 /K"}'), n_modes=0)
    with pytest.raises(InputError, match="thermal.delta_t"):
        box('[thermal]\ndelta_t = "1 degC"')
    with pytest.raises(InputError, match="thermal.expansion.end"):
        box('[thermal]\ndelta_t = "1 K"\nexpansion = {end = "unobtainium"}')
    spec = inputs.parse(tomllib.loads(f"""
kind = "box"
length = "40 mm"
width = "4 mm"
height = "6 mm"
[material]
E = "200 GPa"
nu = 0.3
density = "7800 kg/m^3"
{ROLLERS}
[thermal]
delta_t = "1 K"
"""))
    with pytest.raises(InputError, match="thermal_expansion"):
        analyze(spec, n_modes=0)
