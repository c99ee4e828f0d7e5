"""Design sensitivities (issue 28): the semi-analytic derivatives (the nominal mesh morphed, the nominal
factorisation reused) against numbers computed another way — beam theory's closed forms, the geometry's own
volume, and central finite differences of complete re-analyses, each side re-meshed (small meshes here; the
default meshes in benchmarks/sensitivities.py)."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from flexdesign import geometry, inputs
from flexdesign.analysis import sensitivity
from flexdesign.fe.assembly import volume
from flexdesign.geometry import morph

BOX = {"kind": "box", "material": "steel", "length": "40 mm", "width": "4 mm", "height": "3 mm",
       "mesh": {"size": "1.5 mm"}, "fix": [{"region": "xmin"}],
       "reference": [{"name": "tip", "region": "xmax", "coupling": "averaging"}],
       "load": [{"reference": "tip", "force": ["0 N", "0 N", "-1 N"]}]}


def test_cantilever_elasticities_are_beam_theorys():
    """k = 3EI/L^3 (I = w h^3 / 12): elasticities -3 (L), +3 (h), +1 (w); f1 ~ h / L^2: -2, +1, 0.  Tet10 on a
    tetrahedral mesh gmsh made: every node moved by the 3-D morph (points, curves, surfaces, interior)."""
    spec = inputs.parse(BOX)
    _, s = sensitivity.compute(spec, ["length", "width", "height"], n_modes=1)
    assert all(p.method.startswith("semi-analytic") for p in s.parameters)
    k = s.elasticities["references.tip.stiffness.2.2"]
    assert k["length"] == pytest.approx(-3, abs=0.06) and k["height"] == pytest.approx(3, abs=0.06)
    assert k["width"] == pytest.approx(1, abs=0.01)
    f = s.elasticities["modes.0.frequency_hz"]
    assert f["length"] == pytest.approx(-2, abs=0.03) and f["height"] == pytest.approx(1, abs=0.02)
    assert abs(f["width"]) < 0.01
    m = s.elasticities["mass_kg"]
    assert m["length"] == pytest.approx(1, abs=1e-6) and m["width"] == pytest.approx(1, abs=1e-6)


def test_a_mode_pairs_band_is_its_split_not_its_sorted_derivative():
    """A square cantilever's two bending modes are a pair; width and height each scattered +-1 % (uniform) split
    it: beam theory has f_y ~ w and f_z ~ h, so the upper mode is f0 (1 + max(u_w, u_h)), its 95th percentile
    f0 (1 + 0.949 a) and its 5th f0 (1 - 0.553 a) for a = 1 % (P(max <= t) = ((t + a) / 2a)^2; this mesh's own
    elasticity of f_y by w is 0.985, re-meshed at +-1 %).  The budget's pair band (the nominal pair's shapes on
    each perturbed model, a 2 x 2 eigenproblem per draw) holds that; the sorted frequency's derivative (a / 2
    per side at the crossing) would give a triangular band, 95th percentile f0 (1 + 0.68 a)."""
    from flexdesign.studies import budget

    square = {**BOX, "height": "4 mm", "load": []}
    nominal, s = sensitivity.compute(inputs.parse(square), ["width", "height"], n_modes=2)
    assert len(s.pairs) == 1 and s.pairs[0]["modes"] == [0, 1]
    found = [budget.Source(k, k, 0.004, 0.00004, "uniform", "m") for k in ("width", "height")]
    out = budget.figures(s, found, labels=sensitivity.first_of_labels(nominal.results))
    low, high = out["modes.0.frequency_hz"], out["modes.1.frequency_hz"]
    assert low["pair_band"] and high["pair_band"]
    f0 = np.sqrt(low["nominal"] * high["nominal"])
    assert (high["p95"] / f0 - 1) / 0.01 == pytest.approx(0.949, rel=0.04)
    assert (high["p05"] / f0 - 1) / 0.01 == pytest.approx(-0.553, rel=0.04)
    assert (low["p05"] / f0 - 1) / 0.01 == pytest.approx(-0.949, rel=0.04)
    assert sorted(json.loads(json.dumps(s.results()))["sensitivity"]["mode_pairs"][0]["labels"]) == ["y", "z"]


def test_morph_moves_the_nominal_mesh_onto_the_perturbed_geometry():
    """The morphed lever plan: same elements, and its volume changes as the re-meshed geometry's does."""
    raw, _ = inputs.read_description(geometry_file("bridge_lever_notch.toml"), "x")
    spec = inputs.parse(raw, source_dir=geometry_file("bridge_lever_notch.toml").parent)
    with morph.recording() as records:
        nominal = geometry.build(spec)
    p = sensitivity.parameters(spec, ["hinge_thickness"])[0]
    h = 1e-4 * p.value
    volumes = []
    for sign in (+1, -1):
        changed = sensitivity.with_value(spec, p, p.value + sign * h)
        with morph.morphing(records):
            moved = geometry.build(changed)
        assert np.array_equal(moved.mesh.elements, nominal.mesh.elements)
        assert 0 < np.abs(moved.mesh.points - nominal.mesh.points).max() < 2 * h
        volumes.append((volume(moved.mesh), volume(geometry.build(changed).mesh)))
    (mp, rp), (mm, rm) = volumes
    assert (mp - mm) == pytest.approx(rp - rm, rel=1e-3)


def geometry_file(name):
    from pathlib import Path

    return Path(__file__).resolve().parent.parent / "geometry" / name


def _checked(path, size, names, extra=None, modes=4, steps=(0.01, 0.02, 0.03)):
    raw, _ = inputs.read_description(geometry_file(path), "x")
    raw.setdefault("mesh", {})["size"] = size
    raw.update(extra or {})
    spec = inputs.parse(raw, source_dir=geometry_file(path).parent, name="check")
    _, s = sensitivity.compute(spec, names, n_modes=modes)
    rows = sensitivity.check(spec, s, n_modes=modes, steps=steps)
    return s, rows


def _assert_agree(s, rows, names):
    assert {r["parameter"] for r in rows} == set(names)
    bad = [(r["figure"], r["parameter"], r["scaled_semi_analytic"], r["scaled_finite_difference"]) for r in rows
           if not r["ok"]]
    assert not bad, bad
    # most comparisons agree within 2 % outright, not only within the finite difference's noise
    assert sum(r["limited_by_noise"] for r in rows) <= 0.35 * len(rows)


def test_notch_guider_against_remeshed_finite_differences():
    """Its hinge errors give it parasitic motion (figures that are not zero by symmetry)."""
    names = ["hinge_thickness", "hinge_thickness_errors.2"]
    errors = ["0.02 mm", "-0.01 mm", "0.03 mm", "0 mm", "-0.02 mm", "0.01 mm", "0 mm", "0.01 mm"]
    s, rows = _checked("notch_guider.toml", "1 mm", names, {"hinge_thickness_errors": errors})
    _assert_agree(s, rows, names)
    assert len(rows) > 40


def test_stage_from_superelements_against_remeshed_finite_differences():
    """A small Z-tilt stage from superelements: a guider parameter (its part morphed, its reduction linearised on
    its nominal basis), the movable ring's (no part changes), against re-analyses whose guider is re-meshed and
    reduced again.  (The lever's: benchmarks/sensitivities.py at the Li stage's own mesh - at this one its notch's
    elements scale with the hinge, a trend the re-meshed differences carry.)"""
    from test_stage_kinds import SMALL_STAGE

    spec = inputs.parse({**SMALL_STAGE, "mesh": {"size": "1.2 mm"}})
    names = ["notch_guider.strut_width", "movable_mass", "movable_radius"]
    _, s = sensitivity.compute(spec, names, n_modes=4)
    assert [p.method.split(":")[0] for p in s.parameters] == ["semi-analytic", "stage only", "stage only"]
    assert s.elasticities["mass_kg"]["movable_mass"] == pytest.approx(1 / s.nominal["mass_kg"], rel=1e-6)
    rows = sensitivity.check(spec, s, n_modes=4, steps=(0.01, 0.02, 0.03))
    _assert_agree(s, rows, names)


def test_cli_sensitivity_writes_its_files(tmp_path):
    (tmp_path / "box.toml").write_text("\n".join([
        'kind = "box"', 'material = "steel"', 'length = "40 mm"', 'width = "4 mm"', 'height = "3 mm"',
        '[mesh]', 'size = "2 mm"', '[[fix]]', 'region = "xmin"', '[[reference]]', 'name = "tip"',
        'region = "xmax"', 'coupling = "averaging"', '[[load]]', 'reference = "tip"',
        'force = ["0 N", "0 N", "-1 N"]']))
    out = tmp_path / "out"
    run = subprocess.run([sys.executable, "-m", "flexdesign", "sensitivity", str(tmp_path / "box.toml"), "--out",
                          str(out), "--parameters", "length,height", "--modes", "1", "-q"],
                         capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    results = json.loads((out / "results.json").read_text())
    assert set(results["sensitivities"]["references.tip.stiffness.2.2"]) == {"length", "height"}
    assert results["elasticities"]["mass_kg"]["length"] == pytest.approx(1, abs=1e-6)
    assert [p["key"] for p in results["sensitivity"]["parameters"]] == ["length", "height"]
    assert (out / "sensitivities.csv").read_text().count("\n") > 10 and (out / "sensitivities.png").stat().st_size
    assert "references.tip.stiffness.2.2" in run.stdout
    bad = subprocess.run([sys.executable, "-m", "flexdesign", "sensitivity", str(tmp_path / "box.toml"), "--out",
                          str(tmp_path / "bad"), "--parameters", "lenght"], capture_output=True, text=True)
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1
    assert "did you mean 'length'" in bad.stderr and not (tmp_path / "bad").exists()
    analysed = subprocess.run([sys.executable, "-m", "flexdesign", "analyze", str(tmp_path / "box.toml"), "--out",
                               str(tmp_path / "a"), "--sensitivities", "--parameters", "width", "--modes", "1",
                               "--no-pictures", "-q"], capture_output=True, text=True)
    assert analysed.returncode == 0, analysed.stderr
    both = json.loads((tmp_path / "a" / "results.json").read_text())
    assert both["elasticities"]["references.tip.stiffness.2.2"]["width"] == pytest.approx(1, abs=0.01)
    assert (tmp_path / "a" / "static.vtu").exists() and (tmp_path / "a" / "sensitivities.csv").exists()


def test_study_outputs_read_sensitivities(tmp_path):
    """``sensitivities.<figure>.<parameter>`` and ``elasticities.`` as study outputs; a parameter that is not one
    refused when the study loads, nothing computed."""
    lines = ['kind = "box"', 'material = "steel"', 'length = "40 mm"', 'width = "4 mm"', 'height = "3 mm"',
             '[mesh]', 'size = "2 mm"', '[[fix]]', 'region = "xmin"', '[[reference]]', 'name = "tip"',
             'region = "xmax"', 'coupling = "averaging"', '[[load]]', 'reference = "tip"',
             'force = ["0 N", "0 N", "-1 N"]']
    (tmp_path / "box.toml").write_text("\n".join(lines))
    study = ['base = "box.toml"', '[parameters]', 'length = ["30 mm", "40 mm"]', '[sample]', 'method = "list"',
             '[analysis]', 'modes = 1', '[outputs]', 'k = "references.tip.stiffness.2.2"',
             'dk_dh = "sensitivities.references.tip.stiffness.2.2.height"',
             'e_L = "elasticities.references.tip.stiffness.2.2.length"']
    (tmp_path / "study.toml").write_text("\n".join(study))
    run = subprocess.run([sys.executable, "-m", "flexdesign", "study", str(tmp_path / "study.toml"), "--out",
                          str(tmp_path / "out"), "-q"], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    import csv

    rows = list(csv.DictReader(open(tmp_path / "out" / "results.csv")))
    for row in rows:  # k = 3 E I / L^3: dk/dh = 3 k / h, elasticity in L about -3
        assert float(row["dk_dh"]) == pytest.approx(3 * float(row["k"]) / 0.003, rel=0.03)
        assert float(row["e_L"]) == pytest.approx(-3, abs=0.07)
    (tmp_path / "bad.toml").write_text("\n".join(study[:-1] + ['e_L = "elasticities.references.tip.stiffness.2.2.lenght"']))
    bad = subprocess.run([sys.executable, "-m", "flexdesign", "study", str(tmp_path / "bad.toml"), "--check"],
                         capture_output=True, text=True)
    assert bad.returncode == 2 and "names no parameter" in bad.stderr, bad.stderr


def test_linear_budget_of_known_sensitivities():
    """The budget's arithmetic against closed forms: a uniform +-a source has sigma a/sqrt(3) and its linear
    figure's 5 % and 95 % points at nominal -+ 0.9 a |df/dp|; normal sources add in quadrature."""
    from flexdesign.studies import budget

    s = sensitivity.Sensitivities([sensitivity.Parameter("a", 1.0, "m"), sensitivity.Parameter("b", 2.0, "m")],
                                  {"f": 10.0, "g": 5.0}, {"f": {"a": 2.0, "b": 0.0}, "g": {"a": 3.0, "b": -4.0}})
    sources = [budget.Source("a", "x", 1.0, 0.01, "uniform", "m"), budget.Source("b", "y", 2.0, 0.01, "normal", "m")]
    out = budget.figures(s, sources)
    f = out["f"]
    assert f["std"] == pytest.approx(2 * 0.01 / np.sqrt(3))
    assert f["p05"] == pytest.approx(10 - 0.9 * 0.02, rel=1e-4) and f["p95"] == pytest.approx(10 + 0.9 * 0.02, rel=1e-4)
    g = out["g"]
    assert g["std"] == pytest.approx(np.hypot(3 * 0.01 / np.sqrt(3), 4 * 0.01))
    assert g["contributions"][0]["source"] == "b" and sum(c["share"] for c in g["contributions"]) == pytest.approx(1)
    assert g["worst_case"] == pytest.approx(0.03 + 0.04)
    assert budget.too_large([budget.Source("c", "z", 1.0, 0.3, "uniform", "1")])  # +-30 %: no first-order answer
    assert not budget.too_large(sources)
    # an actuator's misalignment (nominal 0) is an angle by its tolerance's name, whatever unit the caller knew:
    # the tolerance command asks with none, and +-1 deg ran linear before
    tilted = [budget.Source("actuator1.misalignment.0", "actuator_misalignment", 0.0, np.radians(d), "uniform", "")
              for d in (1.0, 0.1)]
    assert budget.too_large(tilted[:1]) and not budget.too_large(tilted[1:])


def test_a_max_of_errors_takes_each_draws_largest_branch():
    """``e = max(|a - 1|, |b - 1|)`` with a = 1.02 +- 0.05 and b = 1 +- 0.1 (uniform, independent): the 95th
    percentile of e is 0.095 in closed form (|a - 1| never passes 0.07, so P(e <= t) = t / 0.1 above it); the
    nominal's active branch alone (a) would give 0.02 + 0.9 * 0.05 = 0.065."""
    from flexdesign.studies import budget

    results = {"a": 1.02, "b": 1.0, "sensitivities": {"a": {"p": 1.0, "q": 0.0}, "b": {"p": 0.0, "q": 1.0}}}
    outputs = {"A": "a", "B": "b", "e": "max(abs(A - 1), abs(B - 1))", "twice": "2 * e"}
    found = [budget.Source("p", "x", 0.0, 0.05, "uniform", "1"), budget.Source("q", "y", 0.0, 0.1, "uniform", "1")]
    out = budget.output_statistics(outputs, results, found)
    assert out["e.p95"] == pytest.approx(0.095, rel=0.01)
    assert out["twice.p95"] == pytest.approx(0.19, rel=0.01)
    assert out["A.p95"] == pytest.approx(1.02 + 0.045, rel=1e-3) and out["A.std"] == pytest.approx(0.05 / np.sqrt(3))


def test_slsqp_takes_the_points_sensitivities_as_gradients(tmp_path):
    """Minimise a cantilever's mass for a tip stiffness >= 5e5 N/m over height and width: k ~ w h^3, mass ~ w h,
    so the optimum is the tallest section (h on its bound) with the width that just holds k.  SLSQP gets there
    on the points' own gradients in a few evaluations; an output without a sensitivity (an effective mass
    fraction) is differenced, and the report says so."""
    import csv

    (tmp_path / "box.toml").write_text("\n".join([
        'kind = "box"', 'material = "steel"', 'length = "40 mm"', 'width = "4 mm"', 'height = "3 mm"',
        '[mesh]', 'size = "2 mm"', '[[fix]]', 'region = "xmin"', '[[reference]]', 'name = "tip"',
        'region = "xmax"', 'coupling = "averaging"', '[[load]]', 'reference = "tip"',
        'force = ["0 N", "0 N", "-1 N"]']))
    study = ['base = "box.toml"', 'constraints = ["k >= 5e5"]', '[parameters]',
             'height = {low = "2 mm", high = "4 mm"}', 'width = {low = "2 mm", high = "6 mm"}', '[optimize]',
             'minimize = "mass"', 'method = "SLSQP"', 'max_evaluations = 20', '[analysis]', 'modes = 1',
             '[outputs]', 'mass = "mass_kg"', 'k = "references.tip.stiffness.2.2"']
    (tmp_path / "study.toml").write_text("\n".join(study))
    run = subprocess.run([sys.executable, "-m", "flexdesign", "study", str(tmp_path / "study.toml"), "--out",
                          str(tmp_path / "out"), "-q"], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    rows = list(csv.DictReader(open(tmp_path / "out" / "results.csv")))
    best = next(r for r in rows if r["best"] == "True")
    assert float(best["param.height"].split()[0]) == pytest.approx(4.0, abs=1e-6)
    assert float(best["k"]) == pytest.approx(5e5, rel=1e-3) and len(rows) <= 12
    assert "gradients: design sensitivities" in (tmp_path / "out" / "report.md").read_text()
    with_fd = study[:1] + ['constraints = ["k >= 5e5", "fz <= 2"]'] + study[2:] + [
        'fz = "modes.0.effective_mass_fraction.z"']
    (tmp_path / "fd.toml").write_text("\n".join(with_fd))
    run = subprocess.run([sys.executable, "-m", "flexdesign", "study", str(tmp_path / "fd.toml"), "--out",
                          str(tmp_path / "fd"), "-q"], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    assert "finite differences for fz <= 2" in (tmp_path / "fd" / "report.md").read_text()


@pytest.mark.parametrize("method", ["SLSQP", "trust-constr", "SAO"])
def test_gradient_methods_split_a_max_of_abs_into_smooth_constraints(tmp_path, method):
    """A two-sided bound written as the designs in studies/ write it, max(abs(k / k0 - 1), ...) <= 2 %: the
    search sees one smooth constraint per side and argument (gradients.smooth_pieces), so minimising the mass
    lands on the lower side, k = 0.98 k0 with the height on its bound (k ~ w h^3, mass ~ w h), the
    never-binding argument ignored.  trust-constr's interior point approaches the bounds from inside (the height
    within 1 % of its bound in its 20 iterations); SAO, one point a step, in fewer points than SLSQP."""
    import csv

    (tmp_path / "box.toml").write_text("\n".join([
        'kind = "box"', 'material = "steel"', 'length = "40 mm"', 'width = "4 mm"', 'height = "3 mm"',
        '[mesh]', 'size = "2 mm"', '[[fix]]', 'region = "xmin"', '[[reference]]', 'name = "tip"',
        'region = "xmax"', 'coupling = "averaging"', '[[load]]', 'reference = "tip"',
        'force = ["0 N", "0 N", "-1 N"]']))
    (tmp_path / "study.toml").write_text("\n".join([
        'base = "box.toml"', 'constraints = ["k_error <= 0.02"]', '[parameters]',
        'height = {low = "2 mm", high = "4 mm"}', 'width = {low = "2 mm", high = "6 mm"}', '[optimize]',
        'minimize = "mass"', f'method = "{method}"', 'max_evaluations = 20', '[analysis]', 'modes = 1',
        '[outputs]', 'mass = "mass_kg"', 'k = "references.tip.stiffness.2.2"',
        'k_error = "max(abs(k / 5e5 - 1), 0.1 * mass)"']))
    run = subprocess.run([sys.executable, "-m", "flexdesign", "study", str(tmp_path / "study.toml"), "--out",
                          str(tmp_path / "out"), "-q"], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    rows = list(csv.DictReader(open(tmp_path / "out" / "results.csv")))
    best = next(r for r in rows if r["best"] == "True")
    assert abs(float(best["k"]) / 5e5 - 1) <= 0.02 + 1e-9
    if method in ("SLSQP", "SAO"):
        assert float(best["param.height"].split()[0]) == pytest.approx(4.0, abs=1e-6)
        assert float(best["k"]) == pytest.approx(0.98 * 5e5, rel=1e-3) and len(rows) <= (15 if method == "SLSQP" else 8)
    else:  # the optimum's mass: 0.98 k0 at h = 4 mm from k ~ w h^3 through the first point's FE stiffness
        first = rows[0]
        h0, w0 = (float(first[f"param.{n}"].split()[0]) for n in ("height", "width"))
        w_opt = w0 * (0.98 * 5e5 / float(first["k"])) * (h0 / 4.0) ** 3
        # (beam scaling leaves out the section's shear, ~(h / L)^2: 3 %)
        assert float(best["mass"]) == pytest.approx(float(first["mass"]) * w_opt * 4.0 / (w0 * h0), rel=0.03)
        assert float(best["param.height"].split()[0]) == pytest.approx(4.0, rel=0.01)


def test_study_scatter_gives_every_output_its_band(tmp_path):
    """A study's [tolerance]: each point's outputs get .p05, .p95 and .std from its linear budget, which
    constraints use; the band holds the nominal, a ratio without a sensitivity gets none (nan), and a
    statistic without a [tolerance] is refused when the study loads.  (The actuators' scatter only: it changes
    no part, so each point's sensitivities are dense stage solves.)"""
    import csv
    import math

    from test_stage_kinds import SMALL_STAGE, toml_text

    (tmp_path / "stage.toml").write_text(toml_text({**SMALL_STAGE, "mesh": {"size": "1.2 mm"}}))
    study = ['base = "stage.toml"', 'constraints = ["f1.p05 >= 10", "rz_per_z.std <= 1"]', '[parameters]',
             'movable_mass = ["1 kg"]', '[sample]', 'method = "list"', '[analysis]', 'modes = 3',
             '[tolerance]', 'hinge_thickness = "0 um"', 'limb_angle = "0 deg"', 'actuator_misalignment = "0.1 deg"',
             'drive_guidance = "normal 0.02"', '[outputs]',
             'f1 = "modes.0.frequency_hz"', 'rz_per_z = "coupling.z.parasitic.rz"', 'z_to_x = "coupling.z.ratio.x"']
    (tmp_path / "study.toml").write_text("\n".join(study))
    run = subprocess.run([sys.executable, "-m", "flexdesign", "study", str(tmp_path / "study.toml"), "--out",
                          str(tmp_path / "out"), "-q"], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    row, = list(csv.DictReader(open(tmp_path / "out" / "results.csv")))
    f1, p05, p95, std = (float(row[k]) for k in ("f1", "f1.p05", "f1.p95", "f1.std"))
    assert p05 < f1 < p95 and 0 < std < 0.1 * f1 and row["feasible"] == "True"
    assert math.isnan(float(row["z_to_x.std"])) and float(row["rz_per_z.std"]) > 0
    report = (tmp_path / "out" / "report.md").read_text()
    assert "are its first-order error budget at each point" in report and "may not hold" not in report
    no_scatter = [line for line in study if not line.startswith(("[tolerance]", "hinge_thickness", "limb_angle",
                                                                  "actuator_misalignment", "drive_guidance"))]
    (tmp_path / "bad.toml").write_text("\n".join(no_scatter))
    bad = subprocess.run([sys.executable, "-m", "flexdesign", "study", str(tmp_path / "bad.toml"), "--check"],
                         capture_output=True, text=True)
    assert bad.returncode == 2 and "needs the study's [tolerance]" in bad.stderr, bad.stderr


def test_a_robust_studys_bands_say_where_first_order_is_stretched():
    """The shipped robust study's [tolerance] holds each drive's guidance +-10 %, past the 5 % a first-order band
    carries (`flexdesign tolerance` would run Monte Carlo there): its report and printout say so, by source."""
    from flexdesign.studies import budget
    from flexdesign.studies import run as studies

    spec = studies.load(Path(__file__).parent.parent / "studies" / "li2021_robust.toml")
    warning = budget.first_order_warning(spec.base, spec.pipeline.scatter)
    assert "actuator1.guidance_scale +-10 % of its value" in warning and "monte-carlo" in warning
    assert "misalignment" not in warning  # +-0.1 deg: within the 0.5 deg first order holds to
    assert budget.first_order_warning(spec.base, (("drive_guidance", "0.02"),)) == ""


def test_a_one_sided_difference_is_second_order():
    """Where the morph refuses p - h (the spiral diaphragm's thickness: another number of graded boss layers), the
    derivative comes from p + h and p + 2h, (4 f1 - f2 - 3 f0) / 2h: a perturbed model whose value carries a bias
    C (p - p0)^2 (Rayleigh-Ritz on the nominal modes, C large where the design velocity strains elements a mode
    barely moves) gave f' + C h one-sided; here C = 1e8 would have made 3 into 1e4.  Where p + 2h is refused too,
    first order, and the method says so."""
    from dataclasses import dataclass

    from flexdesign.geometry.morph import MorphError

    @dataclass
    class Spec:
        params: dict
        kind: str = "fake"

    class Model:
        method, blocks, last, pair_shapes = "semi-analytic (h = 1e-4 p)", {}, [], []
        far_refused = False

        def perturbed(self, spec, parameter, sign):
            x = float(spec.params["x"].split()[0])
            if x < 1.0 or (self.far_refused and x > 1.00015):
                raise MorphError("other curves")
            return {"f": 2 + 3 * x + 50 * (x - 1) ** 2 + 1e8 * (x - 1) ** 2}

    base = {"f": 5.0}
    for far_refused, expected in ((False, 3.0), (True, 3.0 + (50 + 1e8) * 1e-4)):
        model = Model()
        model.far_refused = far_refused
        p = sensitivity.Parameter("x", 1.0, "m", "length")
        plus, minus, span = sensitivity._morphed_pair(model, Spec({"x": "1 m"}), p, 1e-4, base)
        assert (plus["f"] - minus["f"]) / span == pytest.approx(expected, rel=1e-6)
        assert ("first order" in p.method) == far_refused and "one-sided (not p - h" in p.method


def test_a_comparisons_linear_tolerance_is_each_designs_own_budget(tmp_path):
    """[tolerance] method = "linear" in a comparison: no samples; each design's nominal point carries its linear
    budget (the outputs' .p05/.p95/.std), the report's tolerance table says so, the verdict judges a tolerance output
    by its band's worse side; samples or a list parameter's scatter with it are refused by name.  (The actuators'
    scatter only: no part changes, each sensitivity is a dense stage solve.)"""
    from test_stage_kinds import SMALL_STAGE, toml_text

    from flexdesign.report import study_output
    from flexdesign.studies import run as studies

    for name, mass in (("light", "1 kg"), ("heavy", "2 kg")):
        (tmp_path / f"{name}.toml").write_text(toml_text({**SMALL_STAGE, "movable_mass": mass,
                                                          "mesh": {"size": "1.2 mm"}}))
    scatter = '{ stage = { hinge_thickness = "0 um", limb_angle = "0 deg", actuator_misalignment = "0.1 deg" } }'
    text = "\n".join(['[designs.light]', 'base = "light.toml"', '[designs.heavy]', 'base = "heavy.toml"',
                      '[tolerance]', 'method = "linear"', 'outputs = ["f1", "z_to_x"]', f"light = {scatter}",
                      "heavy = " + scatter.replace('"0.1 deg"', '"0.1 deg", drive_guidance = 0.1'), '[outputs]', 'f1 = "modes.0.frequency_hz"', 'z_to_x = "coupling.z.ratio.x"',
                      '[verdict]', 'f1 = "higher"', '[analysis]', 'modes = 3', ''])
    (tmp_path / "cmp.toml").write_text(text)
    spec = studies.load(tmp_path / "cmp.toml")
    result = studies.run(spec, tmp_path / "out")
    study_output.write(spec, result, tmp_path / "out", 0.0)
    assert not result.failed and not [r for r in result.rows if r["role"] == "tolerance"]
    for design in ("light", "heavy"):
        f1 = result.tolerance[design]["f1"]
        assert f1["p5"] < f1["median"] < f1["p95"] and f1["samples"] == 0 and f1["method"] == "linear"
        assert "z_to_x" not in result.tolerance[design]  # a ratio: no sensitivity, no band
    line = next(v for v in result.verdict if v["what"].startswith("tolerance"))
    assert line["what"] == "tolerance 5 % (linear budget)" and line["winner"] == "light"
    assert line["values"]["light"] == result.tolerance["light"]["f1"]["p5"]
    report = (tmp_path / "out" / "report.md").read_text()
    assert "First-order error budget of each design" in report and "no band (no sensitivity)" in report
    # the heavy design's guidance +-10 % is past what first order carries (5 %): its report says so, the light's not
    assert "heavy: A first-order band may not hold for: actuator1.guidance_scale" in report and "light: A first-order" not in report
    for bad, where in (("samples = 4", "tolerance.samples"), ("differences = [\"f1\"]", "tolerance.differences")):
        (tmp_path / "bad.toml").write_text(text.replace('method = "linear"', f'method = "linear"\n{bad}'))
        run = subprocess.run([sys.executable, "-m", "flexdesign", "study", str(tmp_path / "bad.toml"), "--check"],
                             capture_output=True, text=True)
        assert run.returncode == 2 and where in run.stderr, run.stderr


@pytest.mark.parametrize("part_name, key", [("lever1", "lever.hinge_thickness"),
                                            pytest.param("lever1", "lever.width", marks=pytest.mark.slow),
                                            ("guider", "notch_guider.boss_radius")])
def test_linearised_part_against_its_exact_reduction(part_name, key):
    """A part's first-order change (Ritz on its nominal basis, the constraint modes' change solved once) against
    the morphed part factorised and reduced afresh: the interface stiffness (statically condensed), the mass and
    the constraint modes' stresses.  ``boss_radius`` moves the tied face (the case the nominal constraint modes
    alone get 19x wrong in tilt)."""
    from test_stage_kinds import SMALL_STAGE

    from flexdesign import geometry
    from flexdesign.analysis import superelements
    from flexdesign.fe import substructure
    from flexdesign.fe.problem import REFINE_FOR_REDUCTION, Problem
    from flexdesign.geometry import morph

    spec = inputs.parse({**SMALL_STAGE, "mesh": {"size": "2 mm"}})
    part = next(p for p in geometry.layout(spec).parts if p.name == part_name)
    nominal = superelements.reduce_part(spec, part, 6, keep=True)
    p = sensitivity.parameters(spec, [key])[0]
    # a step 10x the sensitivities' own: a fresh reduction's solves are good to ~1e-5 at a notch's nodes, which
    # differenced over 1e-4 p would be the comparison's noise (the linearisation differences no solves)
    h = 1e-3 * p.value
    moved_spec = sensitivity.with_value(spec, p, p.value + h)
    moved_part = next(q for q in geometry.layout(moved_spec).parts if q.name == part_name)
    change = superelements.perturbation(moved_spec, moved_part, nominal)
    with morph.morphing(nominal.records):
        model = geometry.build_part(moved_spec, moved_part)
    exact = substructure.reduce(Problem.build(model, superelements._part_spec(moved_spec, moved_part),
                                              refine=REFINE_FOR_REDUCTION), 6)
    nb = nominal.n_interface

    def condensed(K):
        return K[:nb, :nb] - K[:nb, nb:] @ np.linalg.solve(K[nb:, nb:], K[nb:, :nb])

    S0 = condensed(nominal.K)
    d_linear = np.diag(condensed(nominal.K + change["K"]) - S0)
    d_exact = np.diag(exact.K[:nb, :nb] - S0)
    assert np.max(np.abs(d_exact)) > 1e-7 * np.max(np.abs(np.diag(S0)))  # the step moves something
    np.testing.assert_allclose(d_linear, d_exact, rtol=0.02, atol=1e-3 * np.abs(d_exact).max())
    assert change["mass_kg"] == pytest.approx(exact.info["mass_kg"] - nominal.info["mass_kg"], rel=1e-6)
    # each constraint mode's stress change at its nominal peak node
    stress = nominal.constraint_stress.astype(float)
    peak = np.abs(stress).max(axis=2).argmax(axis=1)
    columns = np.arange(len(peak))
    d_exact = exact.constraint_stress.astype(float)[columns, peak] - stress[columns, peak]
    np.testing.assert_allclose(change["constraint_stress"][columns, peak], d_exact, rtol=0.05,
                               atol=2e-3 * np.abs(d_exact).max())
    nominal.problem.release()
    if part_name == "lever1" and key.endswith("hinge_thickness"):  # the same from the part's cache entry
        cached = substructure.Superelement.from_arrays(nominal.arrays(), nominal.meta())
        again = superelements.perturbation(moved_spec, moved_part, superelements.refactorised(spec, part, cached))
        np.testing.assert_allclose(again["K"], change["K"], atol=1e-6 * np.abs(change["K"]).max())
        cached.problem.release()


def test_a_study_point_with_sensitivities_leaves_nothing_of_its_parts_behind(tmp_path, monkeypatch):
    """A study's local workers live for many points, so a point must free its parts itself, not wait for Python's
    collector (which counts objects, not bytes, and seldom ran: a robust study's worker grew by ~0.8 GB a point,
    to 11.8 GB).  With the collector off, a point whose scatter perturbs the levers (their kept reductions and
    linearisations) leaves no superelement, problem or factorisation alive, and the sensitivity run itself leaves
    none of them in a reference cycle."""
    import gc

    from flexdesign.fe.problem import Problem
    from flexdesign.fe.solvers import Factorization
    from flexdesign.fe.substructure import Superelement
    from flexdesign.studies import jobs, run as study_run
    from test_stage_kinds import SMALL_STAGE, toml_text

    heavy = (Superelement, Problem, Factorization)
    spec = inputs.parse({**SMALL_STAGE, "mesh": {"size": "1.2 mm"}})
    gc.collect()
    gc.set_debug(gc.DEBUG_SAVEALL)
    try:
        nominal, s = sensitivity.compute(spec, ["lever.hinge_thickness", "movable_mass"], n_modes=3)
        nominal.system.release()
        del nominal, s
        gc.collect()
        cycled = [type(o).__name__ for o in gc.garbage if isinstance(o, heavy)]
    finally:
        gc.set_debug(0)
        gc.garbage.clear()
    assert not cycled, cycled

    (tmp_path / "stage.toml").write_text(toml_text({**SMALL_STAGE, "mesh": {"size": "1.2 mm"}}))
    (tmp_path / "study.toml").write_text("\n".join([
        'base = "stage.toml"', '[parameters]', 'movable_mass = ["1 kg"]', '[sample]', 'method = "list"',
        '[analysis]', 'modes = 3', '[tolerance]', 'hinge_thickness = "10 um"', 'limb_angle = "0 deg"',
        '[outputs]', 'f1 = "modes.0.frequency_hz"']))
    study = study_run.load(tmp_path / "study.toml")
    point = jobs.job(study, {"movable_mass": "1 kg"}, tmp_path / "out", cache=str(tmp_path / "cache"))
    monkeypatch.setattr(jobs, "point_environment", lambda threads=1, parent=None: None)  # this process's own
    gc.collect()
    gc.disable()
    try:
        outcome = jobs.run_point(point)
        alive = [type(o).__name__ for o in gc.get_objects() if isinstance(o, heavy)]
    finally:
        gc.enable()
    assert outcome.status == "ok", outcome.error
    assert not alive, alive


def test_a_perturbed_full_stroke_looks_only_where_the_nominal_peaks_are():
    """A perturbed design's corners are evaluated at the nominal peak's and fatigue's weakest nodes only (within
    2 % of them: a step of 1e-4 cannot bring another node up from further): a fraction of each part's nodes, and
    every figure what the whole parts give (the same side of the same parameter, evaluated everywhere)."""
    from test_stage_kinds import SMALL_STAGE

    from flexdesign.io.cache import Cache

    spec = inputs.parse({**SMALL_STAGE, "mesh": {"size": "2 mm"}})
    model = sensitivity.Stage(spec, 4, Cache(enabled=False))
    nominal = model.nominal()
    sizes = {f.name: f.mesh.n_nodes for f in nominal.system.at_rest()}
    candidates = model.candidates.nodes
    assert set(candidates) == set(sizes)
    assert all(0 < len(candidates[name]) < 0.05 * sizes[name] for name in sizes), \
        {name: len(nodes) for name, nodes in candidates.items()}
    worst = nominal.results["full_stroke"]["worst_corner"]
    assert worst["node"] in candidates[worst["part"]]
    p = sensitivity.parameters(spec, ["lever.hinge_thickness"])[0]
    moved = sensitivity.with_value(spec, p, p.value * (1 + 1e-4))
    looked = model.perturbed(moved, p.key, +1)
    model.candidates = None  # the same perturbation, every node of every part
    everywhere = model.perturbed(moved, p.key, +1)
    model.release()
    for key in ("full_stroke.max_von_mises_pa", "full_stroke.safety_factor", "fatigue.safety_factor"):
        assert looked[key] == pytest.approx(everywhere[key], rel=1e-12), key
        assert looked[key] != pytest.approx(sensitivity.figures(nominal.results)[key], rel=1e-9), key
    assert looked == pytest.approx(everywhere, rel=1e-12)


def test_a_percentile_takes_its_outputs_gradient():
    """A robust constraint on ``k.p95`` gets k's gradient (the band moved with its nominal, its width held), both
    as written and as the smooth piece a gradient search sees (``k__p95``); a standard deviation gets none (the
    search differences it)."""
    from flexdesign.studies import gradients, outputs as outs

    outputs = {"k": "references.tip.stiffness.2.2", "twice": "2 * k"}
    stiffness = [[0.0] * 6, [0.0] * 6, [0.0, 0.0, 5.0, 0, 0, 0]] + [[0.0] * 6] * 3
    results = {"references": {"tip": {"stiffness": stiffness}},
               "sensitivities": {"references.tip.stiffness.2.2": {"a": 2.0, "b": -1.0}}}
    grads = gradients.output_gradients(outputs, results, ["a", "b"])
    assert grads["k.p95"].tolist() == [2.0, -1.0] and np.allclose(grads["twice.p05"], [4.0, -2.0], rtol=1e-8)
    assert "k.std" not in grads
    values = {"k": 5.0, "twice": 10.0, "k.p95": 5.5}
    piece = gradients.smooth_pieces([("k.p95", ">=", "4")], outputs)[0]
    assert np.allclose(gradients.margin_gradients([piece[:3]], values, grads, 2)[0], [2.0, -1.0], rtol=1e-8)
    assert gradients.margin_gradients([("k.std", "<=", "1")], values, grads, 2) == [None]
    assert outs.plain("k.p95") == "k__p95"
