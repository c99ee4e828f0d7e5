"""Large-deflection statics against closed forms (the elastica, a leaf parallelogram's parasitic motion, a column's
buckling load), CalculiX NLGEOM on the same mesh, and the linear limit."""

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from flexdesign import geometry, inputs
from flexdesign.errors import InputError
from flexdesign.analysis import nonlinear
from flexdesign.fe import calculix
from flexdesign.fe import nonlinear as fe_nonlinear
from flexdesign.fe.assembly import assemble
from flexdesign.fe.hyperelastic import StVenantKirchhoff

E, SIDE, LENGTH = 200e9, 5e-3, 0.1  # steel_431, a 100 x 5 x 5 mm cantilever
EI = E * SIDE**4 / 12
# a slender strip for the large rotations: 100 x 2 x 1 mm, nu = 0 (no anticlastic curvature: the elastica's plane
# bending), hex20 at 2 mm (one element through the section: quadratic, exact for the bending stress)
STRIP_EI = E * 2e-3 * 1e-3**3 / 12
NU0 = {"name": "steel_nu0", "E": "200 GPa", "nu": 0.0, "density": "7800 kg/m^3", "yield_strength": "1 GPa"}


def cantilever(load: dict, steps: int, element: str = "hex", size: str = "2.5 mm", tip: bool = True) -> inputs.PartSpec:
    return inputs.parse({"kind": "box", "material": "steel_431", "length": "100 mm", "width": "5 mm", "height": "5 mm",
                       "mesh": {"size": size, "element": element}, "fix": [{"region": "xmin"}],
                       "reference": [{"name": "tip", "region": "xmax", "coupling": "averaging"}] if tip else [],
                       "load": [load], "analysis": {"nonlinear": True, "steps": steps}})


def strip(coupling: str, load: dict, steps: int) -> inputs.PartSpec:
    return inputs.parse({"kind": "box", "material": NU0, "length": "100 mm", "width": "2 mm", "height": "1 mm",
                         "mesh": {"size": "2 mm", "element": "hex"}, "fix": [{"region": "xmin"}],
                         "reference": [{"name": "tip", "region": "xmax", "coupling": coupling}],
                         "load": [load], "analysis": {"nonlinear": True, "steps": steps}})


def elastica(alpha: float) -> tuple[float, float, float]:
    """The cantilever under a dead transverse tip load P, alpha = P L^2 / EI, as the boundary-value problem
    theta'' = -alpha cos(theta), theta(0) = 0, theta'(1) = 0 (s the arc length / L; x' = cos, w' = sin): the tip's
    deflection / L, shortening / L and rotation (rad)."""
    from scipy.integrate import solve_bvp

    s = np.linspace(0, 1, 201)
    solution = solve_bvp(lambda s, y: np.vstack([y[1], -alpha * np.cos(y[0]), np.cos(y[0]), np.sin(y[0])]),
                         lambda a, b: np.array([a[0], b[1], a[2], a[3]]), s,
                         np.vstack([0.5 * s, 0 * s, s, 0 * s]), tol=1e-10, max_nodes=100000)
    assert solution.success
    theta, _, x, w = solution.y[:, -1]
    return w, 1 - x, theta


def test_the_boundary_value_problem_is_the_published_elastica():
    """Bisshopp & Drucker (1945) at PL^2/EI = 1: 0.30172 L and 0.05643 L."""
    w, shortening, _ = elastica(1.0)
    assert w == pytest.approx(0.30172, abs=2e-5) and shortening == pytest.approx(0.05643, abs=2e-5)


def _elastica_case(alpha, coupling):
    steps = {1: 4, 3: 10, 6: 20, 10: 25}[alpha]
    a = nonlinear.run(strip(coupling, {"reference": "tip", "force": [0, 0, -alpha * STRIP_EI / LENGTH**2]}, steps))
    r = a.results["nonlinear"]
    assert r["converged"], r["message"]
    tip = np.array(r["references"]["tip"]["displacement"][-1])
    w, shortening, theta = elastica(alpha)
    assert -tip[2] / LENGTH == pytest.approx(w, rel=0.01)
    assert -tip[0] / LENGTH == pytest.approx(shortening, rel=0.01)
    assert tip[4] == pytest.approx(theta, rel=0.01)  # rigid: its rotation vector; averaging: its face's finite fit
    assert len(r["iterations"]) == steps and max(r["iterations"]) <= 6  # the goal (4-7 before the
    # first tangent of a step took the converged stress)
    if alpha == 1:  # the linear answer beside it: 1/3 L (Euler-Bernoulli), far from the elastica's 0.30172
        assert -r["references"]["tip"]["linear_displacement"][-1][2] / LENGTH == pytest.approx(1 / 3, rel=0.01)
    return r


@pytest.mark.parametrize("coupling", ["rigid", "averaging"])
@pytest.mark.parametrize("alpha", [1, 3])
def test_elastica_through_a_rigid_and_an_averaging_tip(alpha, coupling):
    """PL^2/EI = 1 and 3 (tip rotations 0.46 and 0.99 rad): deflection, shortening and rotation within 1 % of the
    boundary-value problem (a rigid tip turned its nodes by theta x r before: 47 % off at 2.5, called converged)."""
    _elastica_case(alpha, coupling)


@pytest.mark.slow  # 5-8 s each: make benchmark runs them
@pytest.mark.parametrize("coupling", ["rigid", "averaging"])
@pytest.mark.parametrize("alpha", [6, 10])
def test_elastica_at_larger_loads(alpha, coupling):
    _elastica_case(alpha, coupling)


def test_a_tip_moment_rolls_the_cantilever_into_a_full_circle():
    """M L / EI = 2 pi on a rigid tip: a circle of radius L / 2 pi, the tip back at the root (within 1 % of L) after a
    turn of 2 pi (the rotation re-based past 90 degrees, so the rotation vector never meets its singularity)."""
    a = nonlinear.run(strip("rigid", {"reference": "tip", "moment": [0, -2 * np.pi * STRIP_EI / LENGTH, 0]}, 16))
    r = a.results["nonlinear"]
    assert r["converged"], r["message"]
    tip = np.array(r["references"]["tip"]["displacement"][-1])
    assert np.linalg.norm(tip[:3] - [-LENGTH, 0, 0]) < 0.01 * LENGTH
    assert tip[4] == pytest.approx(-2 * np.pi, rel=0.01)
    half = np.array(r["references"]["tip"]["displacement"][7])  # M L / EI = pi: a half circle of radius L / pi
    assert half[2] == pytest.approx(2 * LENGTH / np.pi, rel=0.01) and half[0] == pytest.approx(-LENGTH, rel=0.01)


def test_an_averaging_moment_past_its_dead_couple_limit_stops_and_says_so():
    """An averaging (RBE3) tip spreads a moment as dead nodal forces, 1 - cos(theta) off at a rotation theta: the
    path stops, naming the reference, the error and the remedy, once that passes 0.1 %."""
    a = nonlinear.run(strip("averaging", {"reference": "tip", "moment": [0, -0.5 * STRIP_EI / LENGTH, 0]}, 20))
    r = a.results["nonlinear"]
    assert not r["converged"] and r["limitation"]["reference"] == "tip"
    assert "dead nodal forces" in r["message"] and 'coupling = "rigid"' in r["message"]
    assert r["limitation"]["relative_error"] > 1e-3
    for k, factor in enumerate(r["load_factors"]):  # the steps kept are within the limit: a small turn each
        assert abs(r["references"]["tip"]["displacement"][k][4]) < 0.06
    assert len(r["load_factors"]) >= 1


SHIPPED = sorted((Path(__file__).resolve().parent.parent / "geometry").glob("*.toml"))
HEAVY = {"annular_plate", "diaphragm_arc", "diaphragm_spiral", "notch_guider", "bridge_lever_notch", "li2021_stage",
         "li2021_design", "li2021_design_notch", "li2021_stage_notch"}


@pytest.mark.parametrize("path", [p for p in SHIPPED if p.stem not in HEAVY], ids=lambda p: p.stem)
def test_nonlinear_on_a_shipped_file_runs_or_says_why_not(path):
    """--nonlinear on each shipped geometry file: it runs, or refuses in one line naming what is missing."""
    spec = inputs.load(path)
    coarse = replace(spec.mesh, size=max(spec.mesh.size or 0, 2.5e-3))  # what it runs, not how finely
    try:
        a = nonlinear.run(replace(spec, mesh=coarse, analysis=replace(spec.analysis, steps=1)))
    except InputError as exc:
        assert "\n" not in str(exc) and "analysis." in str(exc)
        return
    assert a.results["nonlinear"]["load_factors"]


@pytest.mark.slow  # the stages and guiders at their default meshes: minutes each (make benchmark)
@pytest.mark.parametrize("path", [p for p in SHIPPED if p.stem in HEAVY], ids=lambda p: p.stem)
def test_nonlinear_on_a_heavy_shipped_file_runs_or_says_why_not(path):
    test_nonlinear_on_a_shipped_file_runs_or_says_why_not(path)


def test_nothing_to_follow_is_refused_in_one_line():
    s = inputs.parse({"kind": "box", "material": "steel", "length": "20 mm", "width": "4 mm", "height": "3 mm",
                      "mesh": {"size": "2 mm"}, "fix": [{"region": "xmin"}]})
    with pytest.raises(InputError, match="nothing to follow"):
        nonlinear.run(s)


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


@pytest.mark.slow  # 1-2 min each at the default mesh: make benchmark runs them
@pytest.mark.parametrize("steps", [5, 9, 11])
def test_the_leaf_parallelogram_does_not_buckle_at_two_millimetres(steps):
    """geometry/parallelogram.toml over +-2 mm: a false buckling load at 9 steps before (an iterate's indefinite
    tangent taken for a critical point); now every step count gives the same 14.24 N and the parasitic motion
    0.6 delta^2 / L predicts (-80 um; the FE's leaves are 7 % stiffer than Euler-Bernoulli's, so within 10 %)."""
    spec = inputs.load(Path(__file__).resolve().parent.parent / "geometry" / "parallelogram.toml")
    stroke = inputs.parse({"kind": "box", "material": "steel", "length": "1 mm", "width": "1 mm", "height": "1 mm",
                           "analysis": {"stroke": {"reference": "stage", "dof": "y", "range": ["-2 mm", "2 mm"],
                                                   "steps": steps}}}).analysis
    r = nonlinear.run(replace(spec, analysis=stroke)).results
    assert r["nonlinear"]["converged"] and r["nonlinear"]["buckling"] is None, r["nonlinear"]["message"]
    assert r["stroke"]["force"][-1] == pytest.approx(14.24, rel=2e-3)
    assert r["stroke"]["stage"]["x"][-1] == pytest.approx(-0.6 * 2e-3**2 / 0.03, rel=0.1)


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


@pytest.mark.skipif(calculix.ccx_executable() is None, reason="CalculiX (ccx) not on PATH: apt-get install calculix-ccx")
def test_matches_calculix_rigid_body_at_large_rotation(tmp_path):
    """The elastica at PL^2/EI = 6 (tip rotation 1.28 rad) through a rigid tip: the same hex20 mesh in ccx with
    *RIGID BODY and *STEP, NLGEOM in the same 20 increments; every node within 1e-4 L at every step (measured
    1.1e-5)."""
    a = nonlinear.run(strip("rigid", {"reference": "tip", "force": [0, 0, -6 * STRIP_EI / LENGTH**2]}, 20))
    calculix.write_deck(tmp_path / "job.inp", a.problem, nlgeom_steps=20)
    calculix.run(tmp_path / "job.inp")
    history = calculix.read_displacement_history(tmp_path / "job.dat", a.problem.mesh.n_nodes)
    assert len(history) == 20 == len(a.path.steps)
    for step, (t, theirs) in zip(a.path.steps, history):
        assert t == pytest.approx(step.load_factor)
        assert np.abs(a.problem.node_displacements(step.u) - theirs).max() < 1e-4 * LENGTH


def test_a_buckling_load_inside_the_range_is_found_and_named():
    """A cantilever column under 1.5x its Euler load pi^2 EI / (4 L^2): the path stops between the load factors
    around 1 / 1.5, the linear estimate says 0.667 (within the solid's 2 % of Euler)."""
    P_cr = np.pi**2 * EI / (4 * LENGTH**2)
    a = nonlinear.run(cantilever({"reference": "tip", "force": [-1.5 * P_cr, 0, 0]}, steps=5))
    r = a.results["nonlinear"]
    assert not r["converged"] and r["buckling"] is not None
    lo, hi = r["buckling"]["between_load_factors"]
    assert lo < 1 / 1.5 <= hi
    # bracketed between converged states and refined: both ends within 2 % of Euler's load
    assert lo == pytest.approx(1 / 1.5, rel=0.02) and hi == pytest.approx(1 / 1.5, rel=0.02)
    assert r["buckling"]["negative_eigenvalues"] >= 1
    assert min(v for v in r["linear_buckling_estimate"]["lambda"] if v and v > 0) == pytest.approx(1 / 1.5, rel=0.02)
    assert "buckling" in r["message"] and f"{lo:.4g}" in r["message"]
    assert len(r["load_factors"]) >= 3  # the converged part of the curve is kept


def test_lateral_torsional_buckling_of_a_deep_cantilever_is_bracketed_between_converged_states():
    """A 100 x 1 x 10 mm strip (nu = 0) loaded at its tip's centroid in its stiff plane to 1.3x Timoshenko's
    P_cr = 4.013 sqrt(EI_weak GJ) / L^2: the path stops between two converged states, the first positive definite
    and the second with one negative eigenvalue, within 2 % of the linear estimate times the pre-buckling
    curvature's 1 / sqrt((1 - EI_w/EI_s)(1 - GJ/EI_s)) (measured 0.818 against 0.803 x 1.015) and within 5 % of
    the closed form times the same (0.781; the solid's clamped root restrains its warping a little)."""
    b, h = 1e-3, 10e-3
    EI_weak, EI_strong, GJ = E * h * b**3 / 12, E * b * h**3 / 12, E / 2 * h * b**3 / 3 * (1 - 0.63 * b / h)
    P_cr = 4.013 * np.sqrt(EI_weak * GJ) / LENGTH**2
    prebuckling = 1 / np.sqrt((1 - EI_weak / EI_strong) * (1 - GJ / EI_strong))
    spec = inputs.parse({"kind": "box", "material": NU0, "length": "100 mm", "width": "1 mm", "height": "10 mm",
                         "mesh": {"size": "2 mm", "element": "hex"}, "fix": [{"region": "xmin"}],
                         "reference": [{"name": "tip", "region": "xmax", "coupling": "averaging"}],
                         "load": [{"reference": "tip", "force": [0, 0, -1.3 * P_cr]}],
                         "analysis": {"nonlinear": True, "steps": 6}})
    r = nonlinear.run(spec).results["nonlinear"]
    assert not r["converged"] and r["buckling"]["negative_eigenvalues"] == 1
    lo, hi = r["buckling"]["between_load_factors"]
    assert hi - lo < 0.005
    linear = min(v for v in r["linear_buckling_estimate"]["lambda"] if v and v > 0)
    assert lo == pytest.approx(linear * prebuckling, rel=0.02)
    assert lo == pytest.approx(prebuckling / 1.3, rel=0.05)


def test_past_the_bifurcation_with_an_imperfection_the_column_follows_its_post_buckling_branch():
    """The same column at 1.5 P_cr with [analysis] imperfection (the first buckling mode scaled to 0.01 mm, 1e-4 L):
    no critical point (the imperfect column's path is stable), the tip's sideways deflection within 2 % of the
    buckled elastica's (theta'' + alpha sin theta = 0, the boundary-value problem's nontrivial branch), and the
    result says that the geometry was perturbed."""
    from scipy.integrate import solve_bvp

    P_cr = np.pi**2 * EI / (4 * LENGTH**2)
    spec = inputs.parse({"kind": "box", "material": "steel_431", "length": "100 mm", "width": "5 mm", "height": "5 mm",
                         "mesh": {"size": "5 mm", "element": "hex"}, "fix": [{"region": "xmin"}],
                         "reference": [{"name": "tip", "region": "xmax", "coupling": "averaging"}],
                         "load": [{"reference": "tip", "force": [-1.5 * P_cr, 0, 0]}],
                         "analysis": {"steps": 12, "imperfection": "0.01 mm"}})
    assert spec.analysis.nonlinear  # an imperfection implies the nonlinear statics
    r = nonlinear.run(spec).results["nonlinear"]
    assert r["converged"] and r["buckling"] is None, r["message"]
    assert "perturbed by the first linear buckling mode" in r["imperfection"]["note"]
    assert r["imperfection"]["mode_load_factor"] == pytest.approx(1 / 1.5, rel=0.02)
    alpha = 1.5 * np.pi**2 / 4
    s = np.linspace(0, 1, 101)
    sol = solve_bvp(lambda s, y: np.vstack([y[1], -alpha * np.sin(y[0]), np.sin(y[0])]),
                    lambda a, b: np.array([a[0], b[1], a[2]]), s, np.vstack([np.sin(np.pi * s / 2), np.cos(np.pi * s / 2),
                                                                           1 - np.cos(np.pi * s / 2)]), tol=1e-10)
    tip = np.array(r["references"]["tip"]["displacement"][-1])
    sideways = np.hypot(tip[1], tip[2]) / LENGTH
    assert sideways == pytest.approx(abs(sol.y[2, -1]), rel=0.02)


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


def test_a_refactorised_tangent_and_the_ldlt_inertia_are_what_a_fresh_factorisation_and_the_eigenvalues_say():
    """The Newton tangent keeps PARDISO's ordering and refactorises new numbers on it: the same solution as a fresh
    factorisation; the LDL^T's inertia counts numpy's negative eigenvalues (what a critical point is read from)."""
    import scipy.sparse as sp

    from flexdesign.fe import solvers
    from flexdesign.fe.symmetric import upper_triangle

    if solvers.available_backend() != "pardiso":
        pytest.skip("PARDISO (pypardiso/MKL) not available")
    rng = np.random.default_rng(3)
    n = 40
    B = sp.random(n, n, density=0.15, random_state=4) + sp.eye(n)
    A = (B @ B.T + n * sp.eye(n)).tocsr()
    f = solvers.Factorization(upper_triangle(A), upper=True)
    A2 = (A + sp.diags(rng.random(n))).tocsr()
    b = rng.standard_normal(n)
    assert f.same_pattern(upper_triangle(A2))
    f.refactor(upper_triangle(A2))
    assert np.allclose(f.solve(b), np.linalg.solve(A2.toarray(), b), rtol=1e-10, atol=1e-12)
    shifted = (A2 - sp.diags(np.r_[np.full(3, 3 * n), np.zeros(n - 3)]) * 2).tocsr()  # some eigenvalues below zero
    negative = int(np.sum(np.linalg.eigvalsh(shifted.toarray()) < 0))
    assert negative > 0
    with pytest.raises(InputError):
        solvers.Factorization(upper_triangle(shifted), upper=True)  # Cholesky refuses it
    ldlt = solvers.Factorization(upper_triangle(shifted), upper=True, indefinite=True)
    assert ldlt.inertia == (n - negative, negative)
    assert np.allclose(shifted @ ldlt.solve(b), b, atol=1e-8 * np.abs(b).max())


@pytest.mark.parametrize("value, message", [("-1 mm", "a length > 0"), ("2 cm", "<= 10 mm")])
def test_an_imperfection_out_of_range_is_refused_in_one_line(value, message):
    with pytest.raises(InputError, match="analysis.imperfection") as exc:
        inputs.parse({"kind": "box", "material": NU0, "length": "100 mm", "width": "2 mm", "height": "1 mm",
                      "fix": [{"region": "xmin"}], "analysis": {"imperfection": value}})
    assert message in str(exc.value) and "\n" not in str(exc.value)


def test_an_imperfection_needs_loads_that_buckle_the_part():
    spec = inputs.parse({"kind": "box", "material": NU0, "length": "100 mm", "width": "2 mm", "height": "1 mm",
                         "mesh": {"size": "2 mm", "element": "hex"}, "fix": [{"region": "xmin"}],
                         "reference": [{"name": "tip", "region": "xmax", "coupling": "averaging"}],
                         "load": [{"reference": "tip", "force": [10.0, 0, 0]}],
                         "analysis": {"imperfection": "0.01 mm"}})
    with pytest.raises(InputError, match="reach only 1/"):  # tension: its "buckling" load is 1.2e5 x the loads
        nonlinear.run(spec)
