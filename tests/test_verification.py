"""FE against numbers nobody here computed: beam, plate and membrane closed forms and NAFEMS LE1."""

import math

import numpy as np
import pytest

import meshes
from flexdesign import inputs
from flexdesign.formulas import elastic as analytic
from flexdesign.analysis.analyze import analyze

STEEL = dict(E=210e9, nu=0.3, rho=7850.0)  # the built-in "steel"


def _cantilever(length, side, **extra):
    data = {"kind": "box", "material": "steel", "length": length, "width": side, "height": side,
            "fix": [{"region": "xmin"}],
            "reference": [{"name": "tip", "region": "xmax", "coupling": "averaging"}],
            "load": [{"reference": "tip", "force": ["0 N", "0 N", "-10 N"]}], **extra}
    return inputs.parse(data)


@pytest.mark.parametrize("slenderness", [20, 30])
def test_cantilever_against_euler_bernoulli(slenderness):
    side, length = 5e-3, 5e-3 * slenderness
    r = analyze(_cantilever(length, side), n_modes=1).results  # default mesh of the box kind
    I, A = side**4 / 12, side**2
    tip = -r["references"]["tip"]["displacement"][2]
    assert tip == pytest.approx(analytic.cantilever_tip_deflection(10.0, length, STEEL["E"], I), rel=0.01)
    f1 = r["modes"][0]["frequency_hz"]
    assert f1 == pytest.approx(analytic.cantilever_first_frequency(length, STEEL["E"], I, STEEL["rho"], A), rel=0.01)
    assert r["modes"][0]["label"] in ("y", "z", "ry", "rz")


def test_clamped_circular_plate_frequencies(tmp_path):
    a, t = 20.0, 1.0  # mm, a/t = 20
    meshes.disc(tmp_path / "disc.msh", a, t, size=1.0)
    s = inputs.parse({"kind": "mesh", "material": "steel", "file": str(tmp_path / "disc.msh"), "length_unit": "mm",
                    "fix": [{"region": "rim"}]})
    f = [m["frequency_hz"] for m in analyze(s, n_modes=5).results["modes"]]
    f01, f11, f21 = analytic.clamped_plate_frequencies(a * 1e-3, t * 1e-3, STEEL["E"], STEEL["nu"], STEEL["rho"])
    expected = [f01, f11, f11, f21, f21]  # (1,1) and (2,1) are double modes
    np.testing.assert_allclose(f, expected, rtol=0.02)
    assert f[0] < f01  # 3-D (shear) is softer than Kirchhoff


def test_annular_plate_closed_form():
    # Roark / Timoshenko: outer clamped, inner guided, b/a = 0.25 -> c = 0.0084554; b -> 0: 1/(16 pi)
    assert analytic.annular_plate_guided_coefficient(0.25) == pytest.approx(0.0084554, abs=5e-8)
    assert analytic.annular_plate_guided_coefficient(1e-7) == pytest.approx(1 / (16 * math.pi), rel=1e-6)
    # monotone: a bigger boss is stiffer
    cs = [analytic.annular_plate_guided_coefficient(r) for r in (0.1, 0.25, 0.5)]
    assert cs[0] > cs[1] > cs[2]


def test_annular_plate_with_rigid_boss(tmp_path):
    """Face-clamped rim, rigid (RBE2) hole face: the 3-D idealisation of Kirchhoff's boundary conditions.

    Without elastic boss/rim junctions the 3-D plate stays within 1 % of Kirchhoff at t/(a-b) = 1/30
    (shear softening ~0.5 % is offset by the clamps' Poisson stiffening and the mesh).
    """
    meshes.disc(tmp_path / "ann.msh", 40.0, 1.0, size=1.5, inner_radius=10.0)
    s = meshes.annular_plate_spec(tmp_path / "ann.msh")
    r = analyze(s, n_modes=0).results
    k = r["references"]["boss"]["stiffness"][2][2]
    k_plate = analytic.annular_plate_guided_stiffness(40e-3, 10e-3, 1e-3, STEEL["E"], STEEL["nu"])
    assert k == pytest.approx(k_plate, rel=0.01)
    assert 1.0 / k == pytest.approx(r["references"]["boss"]["displacement"][2], rel=1e-9)


def test_nafems_le1(tmp_path):
    meshes.nafems_le1(tmp_path / "le1.msh", thickness=0.1, size=0.1)
    s = inputs.parse({"kind": "mesh", "material": {"E": "210 GPa", "nu": 0.3, "density": "7800 kg/m^3"},
                    "file": str(tmp_path / "le1.msh"), "length_unit": "m",
                    "fix": [{"region": "xsym", "dofs": ["x"]}, {"region": "ysym", "dofs": ["y"]},
                            {"region": "bottom", "dofs": ["z"]}],
                    "load": [{"region": "outer", "pressure": "-10 MPa"}],  # 10 MPa outward (tension)
                    "probe": [{"name": "D", "point": ["2 m", "0 m", "0.05 m"]}]})
    r = analyze(s, n_modes=0).results
    assert r["probes"]["D"]["stress"][1][1] == pytest.approx(92.7e6, rel=0.02)


def test_step_import_matches_box(tmp_path):
    """A STEP block with regions picked by bounding box gives the same cantilever as kind = "box"."""
    import gmsh
    gmsh.initialize(interruptible=False)
    gmsh.option.setNumber("General.Terminal", 0)
    gmsh.model.occ.addBox(0, 0, 0, 100, 5, 5)
    gmsh.model.occ.synchronize()
    gmsh.write(str(tmp_path / "bar.step"))
    gmsh.finalize()
    s = inputs.parse({"kind": "step", "material": "steel", "file": str(tmp_path / "bar.step"),
                    "region": [{"name": "root", "box": ["-1 mm", "-1 mm", "-1 mm", "0 mm", "6 mm", "6 mm"]}],
                    "mesh": {"size": "2.5 mm"}, "fix": [{"region": "root"}]})
    f_step = analyze(s, n_modes=2).results["modes"][0]["frequency_hz"]
    I, A = 5e-3**4 / 12, 25e-6
    assert f_step == pytest.approx(analytic.cantilever_first_frequency(0.1, STEEL["E"], I, STEEL["rho"], A), rel=0.01)
