"""Guiders (diaphragm, notch): the guidance figures, manufacturing errors as mesh morphs, and the
comparison study that matches one design to another."""

import numpy as np
import pytest

from flexdesign import geometry, inputs
from flexdesign.analysis import guidance
from flexdesign.analysis.analyze import analyze
from flexdesign.formulas.hinges import Profile, compliance_exact
from flexdesign.cli import main
from flexdesign.errors import InputError

NOTCH = {"kind": "notch_guider", "material": "steel_431", "outer_radius": "20 mm", "boss_radius": "5 mm",
         "struts": 4, "strut_width": "4 mm", "strut_height": "4 mm", "hinge_radius": "1.5 mm",
         "hinge_thickness": "0.5 mm", "mesh": {"size": "0.25 mm"}}
DIAPHRAGM = {"kind": "diaphragm_guider", "material": "steel_431", "outer_radius": "20 mm", "boss_radius": "5 mm",
             "thickness": "1 mm", "boss_thickness": "6 mm", "rim_thickness": "6 mm", "rim_width": "4 mm",
             "pattern": "arc", "beams": 3, "slot_width": "1 mm", "mesh": {"size": "2 mm"}}


def _guidance(data, modes=0):
    return analyze(inputs.parse(data), n_modes=modes).results


@pytest.fixture(scope="module")
def notch_nominal():
    return _guidance(NOTCH, modes=6)


def test_notch_guider_figures(notch_nominal):
    g = notch_nominal["guidance"]
    K = np.array(notch_nominal["references"]["boss"]["stiffness"])
    assert g["working_stiffness"]["z"] == K[2, 2] and g["constraint_stiffness"]["rz"] == K[5, 5]
    assert g["stiffness_ratios"]["x/z"] == pytest.approx(K[0, 0] / K[2, 2])
    # symmetric four-strut part: a z load moves nothing else (to rounding)
    assert max(abs(v) for k, v in g["parasitic"]["z"].items()) < 1e-8
    # the first mode dominated by x, y or theta_z (four struts: theta_z, the struts bending sideways)
    mode = g["first_parasitic_mode"]
    assert mode["label"] in ("x", "y", "rz") and mode["frequency_hz"] > notch_nominal["modes"][2]["frequency_hz"]


def test_full_stroke_stress_is_the_load_case_scaled():
    """z stroke alone (tilts ~0): the worst corner's stress = the 10 N load case's x stroke / deflection."""
    data = {**NOTCH, "stroke": ["80 um", "1e-6 urad", "1e-6 urad"],
            "load": [{"reference": "boss", "force": ["0 N", "0 N", "10 N"]}]}
    r = _guidance(data)
    dz = r["references"]["boss"]["displacement"][2]
    assert r["guidance"]["full_stroke"]["max_von_mises_pa"] == pytest.approx(
        r["stress"]["max_von_mises_pa"] * 80e-6 / dz, rel=1e-6)


def test_uniform_notch_errors_follow_the_hinge_law(notch_nominal):
    """Every notch 20 um thicker: k_z grows as the exact 1-D hinge stiffness does (K ~ t^2.5)."""
    r = _guidance({**NOTCH, "hinge_thickness_errors": ["20 um"] * 8})
    ratio = r["guidance"]["working_stiffness"]["z"] / notch_nominal["guidance"]["working_stiffness"]["z"]
    width = 4e-3

    def hinge(t):
        return 1 / compliance_exact(Profile("circular", 1.5e-3, t), width, 200e9)["rz_moment"]

    assert ratio == pytest.approx(hinge(0.52e-3) / hinge(0.5e-3), rel=0.01)


def test_one_stiffer_strut_tilts_the_boss_away_from_it(notch_nominal):
    """Strut 1 (along +x) stiffer: under +z the +x side lags, theta_y > 0 (u_z = -theta_y x), no theta_x."""
    r = _guidance({**NOTCH, "hinge_thickness_errors": ["20 um", "20 um"] + ["0 um"] * 6})
    z = r["guidance"]["parasitic"]["z"]
    assert z["ry"] > 0 and abs(z["rx"]) < 1e-3 * z["ry"]
    # a 16 mm strut pitch: the tilt is small but far above the nominal part's rounding
    assert z["ry"] > 1e4 * abs(notch_nominal["guidance"]["parasitic"]["z"]["ry"])


def test_neck_morph_changes_one_notch_only():
    """Strut 1's inner notch 20 um thicker: its neck spans t + 20 um; nothing beyond one hinge radius of it
    moves."""
    from dataclasses import replace

    from flexdesign.geometry import notch_guider

    g = notch_guider.read({k: v for k, v in NOTCH.items() if k not in ("kind", "material", "mesh")})
    model = notch_guider.build_guider(g, 0.25e-3)
    before = model.mesh.points.copy()
    after = before.copy()
    per_strut = len(before) // g.struts
    notch_guider._morph_necks(after, per_strut, replace(g, hinge_thickness_errors=(20e-6,) + (0.0,) * 7), 0.0)
    centre = g.boss_radius + g.hinge_offset
    far = np.ones(len(before), bool)
    far[:per_strut] = np.abs(before[:per_strut, 0] - centre) >= g.hinge_radius
    assert np.array_equal(after[far], before[far]) and not np.array_equal(after, before)
    neck = np.flatnonzero(np.abs(before[:per_strut, 0] - centre) < 0.05 * g.hinge_radius)  # around the apex
    assert np.ptp(before[neck, 2]) == pytest.approx(0.5e-3, rel=0.03)
    assert np.ptp(after[neck, 2]) / np.ptp(before[neck, 2]) == pytest.approx(1.04, rel=2e-3)


def test_a_notch_centred_microns_inside_the_strut_edge_meshes_cleanly():
    """hinge_thickness + 2 hinge_radius = strut_height to 4 um (0.996 + 3 vs 4 mm, where the comparison's
    match landed): the cut leaves 2 um arcs at the discs' seams, healed away.  Unhealed, gmsh folded one
    quad per layer there (worst Jacobian ratio 0.012, a 2 GPa stress artefact)."""
    from flexdesign.fe import quality

    data = {k: v for k, v in NOTCH.items() if k != "mesh"} | {"hinge_thickness": "0.996 mm"}
    assert quality.jacobian_ratio(geometry.build(inputs.parse(data)).mesh).min() > 0.2


@pytest.mark.slow  # a convergence series (~40 s): make benchmark runs it
def test_diaphragm_wedge_thickens_one_side():
    """A +20 um wedge along x: the membrane is 1.02 mm thick at the clamped edge on +x, 0.98 mm on -x,
    and the boss tilts away from the stiffer side; the opposite wedge tilts it back."""
    data = {**DIAPHRAGM, "thickness_wedge": ["20 um", "0 um"]}
    model = geometry.build(inputs.parse(data))
    pts = model.mesh.points
    on_edge = np.flatnonzero(np.abs(np.hypot(pts[:, 0], pts[:, 1]) - 20e-3) < 1e-7)
    for side in (1, -1):
        candidates = on_edge[np.sign(pts[on_edge, 0]) == side]
        corner = candidates[np.argmin(np.abs(pts[candidates, 1]))]  # the edge node nearest the x axis
        column = np.flatnonzero(np.hypot(*(pts[:, :2] - pts[corner, :2]).T) < 1e-9)
        membrane = pts[np.intersect1d(column, model.regions["membrane"].nodes), 2]  # not the rim above and below
        expected = 1e-3 + 20e-6 * pts[corner, 0] / 20e-3
        assert membrane.max() - membrane.min() == pytest.approx(expected, rel=1e-9)
    tilt = {}
    for sign in (1, 0, -1):
        r = _guidance({**DIAPHRAGM, "thickness_wedge": [f"{20 * sign} um", "0 um"]})
        tilt[sign] = r["guidance"]["parasitic"]["z"]["ry"]
    # the wedge's share, the nominal part's own tilt (meshing noise of a symmetric drawing) taken off: the
    # morphed mesh keeps the nominal topology, so the change is the wedge's and linear in it
    change = {sign: tilt[sign] - tilt[0] for sign in (1, -1)}
    assert change[1] > 0 > change[-1]
    assert change[1] == pytest.approx(-change[-1], rel=0.1)


@pytest.mark.parametrize("data,message", [
    ({**NOTCH, "hinge_thickness_errors": ["1 um"] * 3}, r"notch_guider\.hinge_thickness_errors: expected a list of 8"),
    ({**NOTCH, "hinge_thickness_errors": ["0.3 mm"] + ["0 um"] * 7},
     r"notch_guider\.hinge_thickness_errors\[0\]: got '0.3 mm' \(allowed within \+-0.00025 m\)"),
    ({**DIAPHRAGM, "thickness_wedge": ["0.3 mm", "0 um"]}, r"diaphragm_guider\.thickness_wedge\[0\]: got '0.3 mm' \(allowed within"),
    ({**NOTCH, "stroke": ["-80 um", "1 urad", "1 urad"]}, r"notch_guider\.stroke: got \[-8e-05, 1e-06, 1e-06\] \(allowed every entry > 0"),
])
def test_bad_guider_errors_are_refused(data, message):
    with pytest.raises(InputError, match=message):
        geometry.build(inputs.parse(data))


def test_first_parasitic_mode_skips_local_and_working_modes():
    def mode(k, f, label, fr):
        fractions = dict.fromkeys(("x", "y", "z", "rx", "ry", "rz"), 0.0) | {label: fr}
        return {"mode": k, "frequency_hz": f, "label": label, "effective_mass_fraction": fractions}

    modes = [mode(1, 100.0, "z", 0.8), mode(2, 200.0, "x", 0.001), mode(3, 300.0, "rz", 0.4)]
    assert guidance.first_parasitic_mode(modes, ["x", "y", "rz"])["mode"] == 3
    none = guidance.first_parasitic_mode(modes[:2], ["x", "y", "rz"])
    assert none["mode"] is None and none["above_hz"] == 200.0


COMPARISON = """
description = "a leaf parallelogram matched to a four-notch one"
[designs.notches]
base = "{geometry}/parallelogram_notch.toml"
[designs.leaves]
base = "{geometry}/parallelogram.toml"
[match]
output = "k_y"
parameter = {{leaves = "thickness"}}
range = {{leaves = {{low = "0.2 mm", high = "2 mm"}}}}
exponent = {{leaves = 3}}
tolerance = 0.003
[sweep]
parameter = "hinge_thickness"
values = ["0.5 mm", "0.6 mm"]
nominal = "0.5 mm"
[outputs]
k_y = "references.stage.stiffness.1.1"
k_x = "references.stage.stiffness.0.0"
x_over_y = "k_x / k_y"
[verdict]
x_over_y = "higher"
[analysis]
modes = 0
"""


@pytest.mark.slow  # ~15-25 s: make benchmark runs it
def test_comparison_matches_a_leaf_parallelogram_to_the_closed_form(tmp_path):
    """The matched leaf thickness against k = 2 E b t^3 / L^3 solved for t; a re-run with --resume
    solves nothing again."""
    import csv
    from pathlib import Path

    geometry_dir = Path(__file__).resolve().parents[1] / "geometry"
    study = tmp_path / "cmp.toml"
    study.write_text(COMPARISON.format(geometry=geometry_dir.as_posix()))
    assert main(["study", str(study), "--out", str(tmp_path / "out")]) == 0
    rows = list(csv.DictReader(open(tmp_path / "out" / "results.csv")))
    assert {r["sweep"] for r in rows if r["role"] == "final"} == {"0.5 mm", "0.6 mm"}  # a match per sweep value
    rows = [r for r in rows if r["sweep"] == "0.5 mm"]
    final = {r["design"]: r for r in rows if r["role"] == "final"}
    k_target = float(final["notches"]["k_y"])
    assert float(final["leaves"]["k_y"]) == pytest.approx(k_target, rel=0.003)
    t = float(final["leaves"]["param.thickness"].split()[0]) * 1e-3
    # a 10 mm wide leaf bends between a beam (E) and a plate (E / (1 - nu^2)): t between the two formulas
    t_beam = (k_target * 0.03**3 / (2 * 71.7e9 * 0.01)) ** (1 / 3)
    t_plate = t_beam * (1 - 0.33**2) ** (1 / 3)
    assert t_plate < t < t_beam
    assert 2 <= sum(r["design"] == "leaves" for r in rows) <= 6  # the secant search converges in a few steps
    report = (tmp_path / "out" / "report.md").read_text()
    assert "## Verdict" in report and "x_over_y" in report
    points = sorted(p.name for p in (tmp_path / "out" / "points").iterdir())
    assert main(["study", str(study), "--out", str(tmp_path / "out"), "--resume"]) == 0
    assert sorted(p.name for p in (tmp_path / "out" / "points").iterdir()) == points


def test_comparison_refuses_a_match_without_a_range(tmp_path, capsys):
    study = tmp_path / "bad.toml"
    from pathlib import Path

    geometry_dir = Path(__file__).resolve().parents[1] / "geometry"
    study.write_text(COMPARISON.replace('range = {{leaves = {{low = "0.2 mm", high = "2 mm"}}}}\n', "")
                     .format(geometry=geometry_dir.as_posix()))
    assert main(["study", str(study), "--out", str(tmp_path / "out")]) == 2
    assert "match: design 'leaves' needs parameter" in capsys.readouterr().err


def test_a_guider_whose_boss_is_held_is_refused_by_name():
    held = {**NOTCH, "mesh": {"size": "1 mm"}, "fix": [{"region": "strut_outer_ends"}, {"reference": "boss"}]}
    with pytest.raises(InputError, match=r"fix: the guider's working DOFs \['z', 'rx', 'ry'\] of reference 'boss'"):
        analyze(inputs.parse(held), n_modes=0)


def test_a_material_without_yield_or_fatigue_data_gives_no_factor_and_says_why():
    plain = {**NOTCH, "material": {"E": "200 GPa", "nu": 0.3, "density": "7800 kg/m^3"}, "mesh": {"size": "1 mm"}}
    r = _guidance(plain)
    assert r["guidance"]["full_stroke"]["safety_factor"] is None
    assert r["fatigue"]["safety_factor"] is None and "endurance_limit" in r["fatigue"]["reason"]
