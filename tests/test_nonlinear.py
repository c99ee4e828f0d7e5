"""Large-deflection statics against closed forms (the elastica, a leaf parallelogram's parasitic motion, a column's
buckling load), CalculiX NLGEOM on the same mesh, and the linear limit."""

import json

import numpy as np
import pytest

from flexdesign import geometry, inputs
from flexdesign.analysis import nonlinear
from flexdesign.fe import calculix
from flexdesign.fe import nonlinear as fe_nonlinear
from flexdesign.fe.assembly import assemble
from flexdesign.fe.hyperelastic import StVenantKirchhoff

E, SIDE, LENGTH = 200e9, 5e-3, 0.1  # steel_431, a 100 x 5 x 5 mm cantilever
EI = E * SIDE**4 / 12


def cantilever(load: dict, steps: int, element: str = "hex", size: str = "2.5 mm", tip: bool = True) -> inputs.PartSpec:
    return inputs.parse({"kind": "box", "material": "steel_431", "length": "100 mm", "width": "5 mm", "height": "5 mm",
                       "mesh": {"size": size, "element": element}, "fix": [{"region": "xmin"}],
                       "reference": [{"name": "tip", "region": "xmax", "coupling": "averaging"}] if tip else [],
                       "load": [load], "analysis": {"nonlinear": True, "steps": steps}})


def test_tangent_is_the_derivative_of_the_internal_force_and_the_linear_stiffness_at_rest():
    s = inputs.parse({"kind": "box", "material": "steel", "length": "20 mm", "width": "4 mm", "height": "3 mm",
                    "mesh": {"size": "2 mm"}})
    mesh = geometry.build(s).mesh
    kernel = StVenantKirchhoff(mesh, s.material)
    K, _ = assemble(mesh, s.material, mass=False)
    assert abs(kernel.tangent(np.zeros((mesh.n_nodes, 3))) - K).max() < 1e-12 * abs(K).max()
    rng = np.random.default_rng(0)
    u = 2e-4 * rng.standard_normal((mesh.n_nodes, 3))
    du = 1e-9 * rng.standard_normal((mesh.n_nodes, 3))
    fd = (kernel.internal_force(u + du) - kernel.internal_force(u - du)) / 2
    assert np.abs(fd - kernel.tangent(u) @ du.ravel()).max() < 1e-7 * np.abs(fd).max()


def test_elastica_tip_under_a_transverse_dead_load():
    """PL^2/EI = 1 (Bisshopp & Drucker 1945): tip deflection 0.30172 L, axial shortening 0.05643 L."""
    P = EI / LENGTH**2
    a = nonlinear.run(cantilever({"reference": "tip", "force": [0, 0, -P]}, steps=8))
    r = a.results["nonlinear"]
    assert r["converged"]
    tip = np.array(r["references"]["tip"]["displacement"][-1])
    assert -tip[2] / LENGTH == pytest.approx(0.30172, rel=0.01)
    assert -tip[0] / LENGTH == pytest.approx(0.05643, rel=0.01)
    assert r["load_factors"][-1] == 1.0 and len(r["iterations"]) == 8
    # the linear answer beside it: 1/3 L (Euler-Bernoulli), far from the elastica
    assert -r["references"]["tip"]["linear_displacement"][-1][2] / LENGTH == pytest.approx(1 / 3, rel=0.01)


def test_linear_limit():
    """At 1e-6 of the elastica's load the nonlinear answer is the linear one to 1e-6."""
    a = nonlinear.run(cantilever({"reference": "tip", "force": [0, 0, -1e-6 * EI / LENGTH**2]}, steps=1))
    ref = a.results["nonlinear"]["references"]["tip"]
    ours, linear = np.array(ref["displacement"][-1]), np.array(ref["linear_displacement"][-1])
    assert np.abs(ours - linear).max() < 1e-6 * np.abs(linear).max()


@pytest.mark.slow  # ~15-30 s: make benchmark runs it
def test_parallelogram_parasitic_motion():
    """A leaf parallelogram driven sideways by delta moves back along its leaves by 0.6 delta^2 / L (each leaf
    an S-curve, fixed-guided), within 3 % for delta = 1 % of L; the driving force stays linear to 0.1 %."""
    d = {"kind": "parallelogram", "material": "al_7075_t6", "length": "30 mm", "thickness": "0.5 mm",
         "leaf_spacing": "20 mm", "width": "10 mm",
         "analysis": {"stroke": {"reference": "stage", "dof": "y", "range": ["0 mm", "0.3 mm"], "steps": 3}}}
    a = nonlinear.run(inputs.parse(d))
    s = a.results["stroke"]
    assert s["values"] == pytest.approx([0, 0.15e-3, 0.3e-3])
    for delta, x in zip(s["values"][1:], s["stage"]["x"][1:]):
        assert x == pytest.approx(-0.6 * delta**2 / 0.03, rel=0.03)
    assert s["force"][-1] == pytest.approx(s["linear"]["force"][-1], rel=1e-3)
    assert s["linear"]["stage"]["x"][-1] == pytest.approx(0.0, abs=1e-12)  # linear FE has no parasitic motion


@pytest.mark.skipif(calculix.ccx_executable() is None, reason="CalculiX (ccx) not on PATH: apt-get install calculix-ccx")
def test_matches_calculix_nlgeom_at_every_step(tmp_path):
    """The same tet10 mesh, loads and five equal increments in ccx (*STEP, NLGEOM): displacements within 0.5 %."""
    P = 0.5 * EI / LENGTH**2
    s = cantilever({"region": "xmax", "force": [0, 0, -P]}, steps=5, element="tet", tip=False)
    a = nonlinear.run(s)
    calculix.write_deck(tmp_path / "job.inp", a.problem, nlgeom_steps=5)
    calculix.run(tmp_path / "job.inp")
    history = calculix.read_displacement_history(tmp_path / "job.dat", a.problem.mesh.n_nodes)
    assert [round(t, 6) for t, _ in history] == [0.2, 0.4, 0.6, 0.8, 1.0]
    for step, (_, theirs) in zip(a.path.steps, history):
        ours = a.problem.node_displacements(step.u)
        assert np.abs(ours - theirs).max() < 5e-3 * np.abs(theirs).max()


def test_a_buckling_load_inside_the_range_is_found_and_named():
    """A cantilever column under 1.5x its Euler load pi^2 EI / (4 L^2): the path stops between the load factors
    around 1 / 1.5, the linear estimate says 0.667 (within the solid's 2 % of Euler)."""
    P_cr = np.pi**2 * EI / (4 * LENGTH**2)
    a = nonlinear.run(cantilever({"reference": "tip", "force": [-1.5 * P_cr, 0, 0]}, steps=5))
    r = a.results["nonlinear"]
    assert not r["converged"] and r["buckling"] is not None
    lo, hi = r["buckling"]["between_load_factors"]
    assert lo < 1 / 1.5 <= hi
    assert min(v for v in r["linear_buckling_estimate"]["lambda"] if v and v > 0) == pytest.approx(1 / 1.5, rel=0.02)
    assert "buckling" in r["message"] and f"{lo:.4g}" in r["message"]
    assert len(r["load_factors"]) >= 3  # the converged part of the curve is kept


def test_a_step_that_does_not_converge_is_cut_back_then_reported(tmp_path, monkeypatch, capsys):
    """Two iterations per step are too few for the elastica: each step is halved CUTBACKS times, then the path
    stops, naming the load factor reached; results.json keeps the converged part and the exit code is 4."""
    from flexdesign.cli import main

    monkeypatch.setattr(fe_nonlinear, "MAX_ITERATIONS", 2)
    path = tmp_path / "cantilever.toml"
    path.write_text(f"""kind = "box"
material = "steel_431"
length = "100 mm"
width = "5 mm"
height = "5 mm"
[mesh]
size = "2.5 mm"
element = "hex"
[[fix]]
region = "xmin"
[[reference]]
name = "tip"
region = "xmax"
coupling = "averaging"
[[load]]
reference = "tip"
force = ["0 N", "0 N", "-{2 * EI / LENGTH**2} N"]
""")
    code = main(["analyze", str(path), "--out", str(tmp_path / "out"), "--nonlinear", "--steps", "4", "--modes", "0",
                 "--no-pictures", "-q"])
    assert code == 4
    err = capsys.readouterr().err
    assert "no convergence beyond load factor" in err and "cutbacks" in err
    r = json.loads((tmp_path / "out" / "results.json").read_text())["nonlinear"]
    assert r["converged"] is False and r["message"].startswith("no convergence beyond load factor")
    assert (tmp_path / "out" / "steps.pvd").exists()


@pytest.mark.slow  # ~15-30 s: make benchmark runs it
def test_stroke_through_a_stage_pose(tmp_path):
    """A small stage's z pose driven through its three ports (walking piezo drives: the rods' strokes through
    their series springs): at +-20 um the nonlinear answer is the linear one within 1 %, and the sensors read
    the pose."""
    from test_stage_kinds import SMALL_STAGE

    d = {**SMALL_STAGE, "mesh": {"size": "2 mm"}, "actuator": {"type": "walking_piezo"},
         "analysis": {"stroke": {"pose": "z", "range": ["-20 um", "20 um"], "steps": 3}}}
    a = nonlinear.run(inputs.parse(d))
    s = a.results["stroke"]
    assert set(s["actuator_forces"]) == {"actuator1", "actuator2", "actuator3"}
    for name in ("S1", "S2", "S3"):
        assert s[name][-1] == pytest.approx(s["linear"][name][-1], rel=0.01)
        assert np.mean([s[n][-1] for n in ("S1", "S2", "S3")]) == pytest.approx(20e-6, rel=0.01)
