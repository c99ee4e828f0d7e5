"""bridge_lever, notch_guider, z_tilt_stage, puu_limb, puu3_stage: closed forms, symmetry, layout checks."""

import math

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from flexdesign import geometry, inputs
from flexdesign.analysis.analyze import analyze
from flexdesign.errors import InputError
from flexdesign.fe.problem import Problem
from flexdesign.geometry import bridge_lever
from flexdesign.geometry.rigid import mass_matrix

LEVER = {"kind": "bridge_lever", "material": "al_7075_t6", "limb_length": "15 mm", "limb_angle": "10 deg",
         "limb_thickness": "1 mm", "width": "10 mm", "hinge": "leaf"}


def test_uniform_limb_formula_reproduces_the_published_example():
    g = bridge_lever.read({k: v for k, v in LEVER.items() if k not in ("kind", "material")})
    R = bridge_lever.closed_forms(g)["amplification_uniform_limbs"].compute(None)
    assert R == pytest.approx(4.940, abs=5e-4)


def test_leaf_bridge_amplification_against_closed_form():
    """FE R per side is 2.5 % below the fixed-guided formula (blocks and limb roots are not rigid)."""
    r = analyze(inputs.parse(LEVER), n_modes=0).results
    ratio = r["analytic"]["amplification_uniform_limbs"]["fe_over_analytic"]
    assert 0.95 < ratio < 1.0
    # both ends driven: symmetric, the output moves along y only
    out = np.array(r["ports"]["input_left"]["response"]["output"]) + r["ports"]["input_right"]["response"]["output"]
    assert abs(out[0]) < 1e-6 * abs(out[1])


def test_notch_bridge_driven_at_one_end_is_near_the_rigid_link_ratio():
    """Thin notches in stiff bars: R per side within 1 % of cot(theta); each output block moves R/2."""
    r = analyze(inputs.parse({**LEVER, "material": "steel_431", "limb_length": "12 mm", "limb_angle": "51 deg",
                            "limb_thickness": "2 mm", "hinge": "notch", "hinge_radius": "1 mm",
                            "hinge_thickness": "0.4 mm", "width": "8 mm", "drive": "one_end"}), n_modes=0).results
    a = r["analytic"]["amplification_rigid_link"]
    assert a["analytic"] == pytest.approx(1 / math.tan(math.radians(51)))
    assert 0.99 < a["fe_over_analytic"] < 1.0
    resp = r["ports"]["input_right"]["response"]
    assert resp["output"][1] == pytest.approx(-resp["output_bottom"][1], rel=1e-3)
    assert resp["output"][1] == pytest.approx(a["fe"] / 2, rel=1e-3)


GUIDER = {"kind": "notch_guider", "material": "steel_431", "outer_radius": "20 mm", "boss_radius": "5 mm",
          "struts": 4, "strut_width": "4 mm", "strut_height": "4 mm", "hinge_radius": "1.5 mm",
          "hinge_thickness": "0.5 mm"}


def test_notch_guider_has_the_diaphragms_freedoms():
    r = analyze(inputs.parse({**GUIDER, "mesh": {"size": "0.25 mm"}}), n_modes=3).results
    K = np.diag(np.array(r["references"]["boss"]["stiffness"]))
    assert K[0] > 100 * K[2] and K[1] > 100 * K[2]  # x, y constrained against z
    assert K[5] > 1.5 * K[3]  # theta_z constrained against the tilts
    assert K[3] == pytest.approx(K[4], rel=1e-6)  # four struts: equal tilt axes
    # two-hinge struts with the exact 1-D hinge stiffness: FE softer (bar bending, hinge shear)
    assert 0.85 < r["analytic"]["z_stiffness_two_hinge_struts"]["fe_over_analytic"] < 1.0
    assert r["modes"][0]["label"] == "z"
    # the rigid boss's lumped mass is counted: 7750 kg/m^3 x pi (5 mm)^2 x 4 mm
    assert r["mass_kg"] > 7750 * math.pi * 0.005**2 * 0.004


def test_lumped_tip_mass_against_rayleigh():
    """A 1 kg point mass on a steel cantilever tip: f = sqrt(k / (M + 33/140 m_beam)) / 2 pi."""
    s = inputs.parse({"kind": "box", "material": "steel", "length": "100 mm", "width": "10 mm", "height": "10 mm",
                    "mesh": {"size": "2.5 mm"}, "fix": [{"region": "xmin"}],
                    "reference": [{"name": "tip", "region": "xmax", "point": ["100 mm", "5 mm", "5 mm"]}]})
    model = geometry.build(s)
    model.lumped_masses = {"tip": mass_matrix(1.0, np.zeros((3, 3)), np.zeros(3))}
    problem = Problem.build(model, s)
    f, _ = problem.modes(1)
    E, I, L = 210e9, 0.01**4 / 12, 0.1
    m_beam = 7850 * 0.1 * 0.01 * 0.01
    f_rayleigh = math.sqrt(3 * E * I / L**3 / (1.0 + 33 / 140 * m_beam)) / (2 * math.pi)
    assert f[0] == pytest.approx(f_rayleigh, rel=0.02)  # L/h = 10: shear softens ~1 %


def test_reference_local_axes_rotate_the_compliance():
    base = {"kind": "notch_hinge", "material": "al_7075_t6", "profile": "circular", "radius": "2 mm",
            "thickness": "0.5 mm", "width": "2 mm"}
    c, s_ = math.cos(0.5), math.sin(0.5)
    axes = [[c, s_, 0.0], [-s_, c, 0.0]]
    # the same rigid tip point twice: the kind's default, and the file's own (same name wins) turned
    C = np.array(analyze(inputs.parse(base), n_modes=0).results["references"]["tip"]["compliance"])
    r = analyze(inputs.parse({**base, "reference": [
        {"name": "tip", "region": "tip", "point": ["2 mm", "0 mm", "1 mm"], "axes": axes}]}), n_modes=0).results
    Ct = np.array(r["references"]["tip"]["compliance"])
    A = np.array(axes + [[0.0, 0.0, 1.0]])
    L = np.kron(np.eye(2), A)
    # atol: the couplings that are zero by symmetry come out as the solve's round-off, ~1e-12 of the largest entry
    np.testing.assert_allclose(Ct, L @ C @ L.T, rtol=1e-6, atol=1e-11 * np.abs(C).max())


def test_axes_must_be_perpendicular():
    with pytest.raises(InputError, match=r"reference\[0\].axes: the x and y axes must be perpendicular"):
        inputs.parse({"kind": "box", "material": "steel", "length": 1, "width": 1, "height": 1,
                    "reference": [{"name": "a", "region": "xmax", "axes": [[1, 0, 0], [1, 1, 0]]}]})


SMALL_STAGE = {
    "kind": "z_tilt_stage", "material": "steel_431", "guider": "notch", "lever_radius": "60 mm",
    "sensor_radius": "58 mm", "movable_mass": "1 kg", "movable_radius": "70 mm", "movable_thickness": "10 mm",
    "spring_stiffness": "10 kN/m", "spring_radius": "40 mm",
    "notch_guider": {"outer_radius": "40 mm", "boss_radius": "10 mm", "struts": 3, "strut_width": "10 mm",
                     "strut_height": "5 mm", "hinge_radius": "2 mm", "hinge_thickness": "1 mm"},
    "lever": {"limb_length": "12 mm", "limb_angle": "51.34 deg", "limb_thickness": "3 mm", "hinge": "notch",
              "hinge_radius": "1.2 mm", "hinge_thickness": "0.8 mm", "width": "6 mm",
              "output_leaf_length": "6 mm", "output_leaf_thickness": "1 mm"},
    "mesh": {"size": "0.5 mm"}}


def toml_text(data: dict) -> str:
    """A description dict (one level of tables) as the TOML file a user would write."""
    import json

    top = "\n".join(f"{k} = {json.dumps(v)}" for k, v in data.items() if not isinstance(v, dict))
    tables = "".join(f"\n[{k}]\n" + "\n".join(f"{a} = {json.dumps(b)}" for a, b in v.items())
                     for k, v in data.items() if isinstance(v, dict))
    return top + tables + "\n"


@pytest.fixture(scope="module")
def small_stage():
    return analyze(inputs.parse(SMALL_STAGE), n_modes=4).results


def test_stage_transmission_is_circulant_and_sensors_average_to_z(small_stage):
    r = small_stage
    J = np.array(r["J"])
    assert r["J_rows"] == ["S1", "S2", "S3"] and r["J_columns"] == ["actuator1", "actuator2", "actuator3"]
    # three identical levers at 120 deg: J is circulant (each lever's chirality makes J12 != J13)
    for k in range(3):
        np.testing.assert_allclose(np.roll(np.roll(J, k, 0), k, 1), J, rtol=1e-3, atol=1e-4 * abs(J).max())
    # sensor i sits opposite lever i: pushing lever i lifts the far side more than the near one
    assert J[0, 1] > J[0, 0] and J[0, 2] > J[0, 0]
    # Z = mean of the sensors (M_S2P row 1) equals the platform reference's z, per unit stroke
    for k, port in enumerate(r["J_columns"]):
        z = r["ports"][port]["response"]["platform"][2]
        assert J[:, k].mean() == pytest.approx(z, rel=1e-9)
    assert r["mass_kg"] > 1.0  # the movable part is counted


def test_stage_modes_are_the_working_freedoms(small_stage):
    labels = [m["label"] for m in small_stage["modes"][:3]]
    assert sorted(labels) == ["rx", "ry", "z"]
    f = [m["frequency_hz"] for m in small_stage["modes"]]
    tilts = [m["frequency_hz"] for m in small_stage["modes"][:3] if m["label"] in ("rx", "ry")]
    assert tilts[0] == pytest.approx(tilts[1], rel=1e-3) and f[0] > 0


@pytest.mark.parametrize("change,message", [
    ({"lever_radius": "30 mm"}, "z_tilt_stage.lever_radius: the levers overlap the guider"),
    ({"sensor_radius": "80 mm"}, "z_tilt_stage.sensor_radius: sensors must sit under the movable part"),
    ({"movable_mass": "-1 kg"}, "z_tilt_stage.movable_mass: got '-1 kg' (allowed a mass (kg, or a string with a unit), > 0 kg)"),
    ({"guider": "diaphragm"}, "z_tilt_stage.diaphragm: missing (allowed a [diaphragm] table of the guider's parameters"),
    ({"lever": {**SMALL_STAGE["lever"], "drive": "both_ends"}}, "z_tilt_stage.lever.drive"),
    ({"lever": {**SMALL_STAGE["lever"], "hinge_radius": "4 mm"}}, "z_tilt_stage.lever.hinge_radius: two notches"),
])
def test_stage_layout_errors(change, message):
    import re

    with pytest.raises(InputError, match=re.escape(message)):
        geometry.build(inputs.parse({**SMALL_STAGE, **change}))


def test_a_mesh_guider_scale_coarsens_the_guider_alone():
    """[mesh] guider_scale: the guider's mesh size times it, the levers' as they were; a [mesh] size scales both alike
    (the ratio held, so a convergence check's levels coarsen both); out of range or on another kind: a one-line
    error naming it; not a design parameter (the sensitivities' default list leaves it out)."""
    import re

    from flexdesign.analysis.sensitivity import parameters

    def sizes(**mesh):
        info = geometry.layout(inputs.parse({**SMALL_STAGE, "mesh": {**SMALL_STAGE["mesh"], **mesh}})).mesh_info
        return info["guider_size_m"], info["lever_neck_size_m"]

    guider, lever = sizes()
    assert sizes(guider_scale=3) == pytest.approx((3 * guider, lever), rel=1e-12)
    assert sizes(guider_scale=3, size="1 mm") == pytest.approx((6 * guider, 2 * lever), rel=1e-12)
    coarse = inputs.parse({**SMALL_STAGE, "mesh": {**SMALL_STAGE["mesh"], "guider_scale": 2}})
    nominal = inputs.parse(SMALL_STAGE)
    assert (geometry.build_part(coarse, geometry.layout(coarse).parts[0]).mesh.n_nodes
            < geometry.build_part(nominal, geometry.layout(nominal).parts[0]).mesh.n_nodes)
    assert not any("guider_scale" in p.key for p in parameters(coarse))
    for bad, where in (({**SMALL_STAGE, "mesh": {"guider_scale": 0.1}}, "mesh.guider_scale"),
                       ({**LEVER, "mesh": {"guider_scale": 2}}, "mesh.guider_scale: sets a z_tilt_stage's guider")):
        with pytest.raises(InputError, match=re.escape(where)) as e:
            inputs.parse(bad)
        assert "\n" not in str(e.value)


def test_guider_and_lever_errors():
    with pytest.raises(InputError, match=r"notch_guider\.strut_width / boss_radius: 4 struts of 0.01 m crowd a boss"):
        geometry.build(inputs.parse({**GUIDER, "strut_width": "10 mm"}))
    with pytest.raises(InputError, match=r"bridge_lever\.limb_angle: the output blocks would touch"):
        geometry.build(inputs.parse({**LEVER, "limb_angle": "1.5 deg", "limb_thickness": "1 mm"}))


PUU_LIMB = {"leaf_length": "20 mm", "leaf_thickness": "1 mm", "leaf_width": "12 mm", "leaf_spacing": "16 mm",
            "block_height": "8 mm", "rod_length": "40 mm", "rod_width": "6 mm", "rod_angle": "45 deg",
            "hinge_radius": "2 mm", "hinge_thickness": "1 mm"}


def test_puu_stage_translates_the_platform():
    """Three limbs at 120 deg: the sum of the unit strokes lifts the platform (pure z by symmetry);
    the transmission J (X Y Z per stroke) has the 3-fold symmetry of the layout."""
    r = analyze(inputs.parse({"kind": "puu3_stage", "material": "al_7075_t6", "base_radius": "60 mm",
                            "platform_mass": "0.2 kg", "limb": PUU_LIMB, "mesh": {"size": "1 mm"}}),
                n_modes=0).results
    J = np.array(r["J"])
    total = J.sum(axis=1)
    assert abs(total[0]) < 1e-3 * abs(total[2]) and abs(total[1]) < 1e-3 * abs(total[2])
    np.testing.assert_allclose(J[2], J[2, 0], rtol=1e-3)  # every stroke lifts the platform alike
    # an inward-inclined rod: pushing a carriage outwards (its +x) pulls the platform down and outwards
    assert J[2, 0] < 0 and J[0, 0] > 0


def test_puu_limb_errors():
    with pytest.raises(InputError, match=r"puu_limb\.rod_length: the two universal joints overlap"):
        geometry.build(inputs.parse({"kind": "puu_limb", "material": "steel", **PUU_LIMB, "rod_length": "15 mm"}))
    # 2 um necks at a third of that: ~2.6e9 tetrahedra in the neck slabs alone, refused before gmsh starts
    with pytest.raises(InputError, match=r"\(sizes set by puu_limb.hinge_thickness / 3\)"):
        geometry.build(inputs.parse({"kind": "puu_limb", "material": "steel", **PUU_LIMB, "hinge_thickness": "0.002 mm"}))


@settings(max_examples=6, deadline=None)
@given(angle=st.floats(-5, 85), thickness=st.one_of(st.floats(-0.5, 0.0009), st.floats(0.4, 3.0)),
       length=st.floats(-2, 20), hinge=st.sampled_from(["leaf", "notch"]))
@example(angle=10.0, thickness=0.001, length=20.0, hinge="leaf")  # 1 um limbs: ~500 k hex20, ~110 GB
@example(angle=10.0, thickness=0.004, length=20.0, hinge="notch")  # found by CI: meshed for minutes, then killed
def test_random_levers_solve_or_fail_cleanly(angle, thickness, length, hinge):
    """Random levers solve or are refused in one line - the ones too fine to mesh in this machine's
    memory before gmsh starts.  mesh.max_dofs keeps the solved ones small (a 0.4 mm notched limb of
    20 mm is 470 k DOFs at the default sizes)."""
    params = {**LEVER, "limb_angle": f"{angle} deg", "limb_thickness": f"{thickness} mm",
              "limb_length": f"{length} mm", "hinge": hinge, "width": "3 mm", "mesh": {"max_dofs": 60_000}}
    if hinge == "notch":
        params |= {"hinge_radius": f"{thickness / 2} mm", "hinge_thickness": f"{thickness / 4} mm"}
    try:
        r = analyze(inputs.parse(params), n_modes=1).results
    except InputError as exc:
        assert "\n" not in str(exc) and ":" in str(exc)
        if thickness in (0.001, 0.004):
            assert "(set by bridge_lever." in str(exc) and "estimated from the plan's areas and sizes" in str(exc)
        return
    assert r["modes"][0]["frequency_hz"] > 0
    assert np.isfinite(r["analytic"]["amplification_rigid_link"]["fe"])


def test_four_notch_parallelogram_against_rigid_links():
    """k_y = 4 K / l^2 with the exact 1-D notch stiffness: FE 3 % softer (measured 0.9705)."""
    r = analyze(inputs.parse({"kind": "parallelogram", "material": "al_7075_t6", "links": "notch", "length": "20 mm",
                            "thickness": "3 mm", "leaf_spacing": "12 mm", "width": "6 mm",
                            "hinge_radius": "1.5 mm", "hinge_thickness": "0.5 mm"}), n_modes=0).results
    assert 0.95 < r["analytic"]["working_stiffness_four_notches"]["fe_over_analytic"] < 1.0
    K = np.diag(np.array(r["references"]["stage"]["stiffness"]))
    assert K[0] > 300 * K[1]


def test_stage_characterisation(small_stage):
    """M_S2P from the FE sensor layout is eq. (2) of Li et al.; the decoupled command achieves the pose."""
    from flexdesign.reference_data import m_s2p

    r = small_stage
    np.testing.assert_allclose(np.array(r["M_S2P"]), m_s2p(0.058), rtol=1e-9, atol=1e-12)
    for axis in ("z", "rx", "ry"):
        assert r["coupling"][axis]["achieved"] == pytest.approx(1.0, rel=1e-9)
    assert r["stiffness_ratios"]["x/z"] > 5 and r["working_stiffness"]["z"] > 0
    fs = r["full_stroke"]
    assert fs["max_von_mises_pa"] > 0 and fs["safety_factor"] > 0 and fs["actuator_stroke_needed_m"] > 80e-6
    assert len(fs["worst_corner"]["strokes_m"]) == 3


def test_collinear_sensors_are_refused_before_solving():
    sensors = [{"name": f"S{k}", "reference": "platform", "point": ["0 mm", f"{y} mm", "0 mm"], "direction": [0, 0, 1]}
               for k, y in ((1, -58), (2, 0), (3, 58))]
    with pytest.raises(InputError, match=r"sensors: they do not determine the pose \['z', 'rx', 'ry'\]"):
        analyze(inputs.parse({**SMALL_STAGE, "sensor": sensors}), n_modes=0)


def test_tolerance_spec_judges_each_sample_as_built(tmp_path):
    """``tolerance --spec STUDY``: the study's constraints on every Monte Carlo sample (``.p05`` read as the
    sample's own value): the yield, each constraint's fraction, the worst sample with what it misses.  Only the
    actuators scattered (no part changes: the parts reduced once, from the cache)."""
    import json

    from flexdesign.cli import main

    (tmp_path / "stage.toml").write_text(toml_text({**SMALL_STAGE, "mesh": {"size": "1.2 mm"}}))
    (tmp_path / "spec.toml").write_text('base = "stage.toml"\nconstraints = ["f1.p05 >= 1", "f1 <= 1", "m <= 1e6", "J11 <= 1e3"]\n'
                                        '[parameters]\nmovable_mass = ["1 kg"]\n[sample]\nmethod = "list"\n'
                                        '[tolerance]\nactuator_misalignment = "0.1 deg"\n[outputs]\n'
                                        'f1 = "modes.0.frequency_hz"\nm = "mass_kg"\nJ11 = "J.0.0"\n')
    scatter = ["--tolerance", "hinge_thickness=0 um", "--tolerance", "limb_angle=0 deg", "--tolerance",
               "actuator_misalignment=0.1 deg"]
    common = [str(tmp_path / "stage.toml"), "--spec", str(tmp_path / "spec.toml"), "--cache", str(tmp_path / "c"), "-q"]
    assert main(["tolerance", *common, "--samples", "2", "--out", str(tmp_path / "tol"), "--method", "monte-carlo",
                 *scatter]) == 0
    built = json.loads((tmp_path / "tol" / "tolerance.json").read_text())["yield"]
    assert built["samples"] == 2 and built["met"] == 0 and built["fraction"] == 0
    # J11 is the study's own (J.0.0), beside the tolerance printout's J11 (J.1.1 in its 0-based names): no clash
    assert built["constraints"] == {"f1 >= 1": 1.0, "f1 <= 1": 0.0, "m <= 1e6": 1.0, "J11 <= 1e3": 1.0}
    assert set(built["worst"]["missed"]) == {"f1 <= 1"} and built["worst"]["missed"]["f1 <= 1"] > 1
    # the linear method's bands are the study's own .p05/.p95: --spec there is refused, nothing written
    assert main(["tolerance", *common, "--out", str(tmp_path / "lin"), "--method", "linear", *scatter]) == 2
    assert not (tmp_path / "lin").exists()


def test_a_linear_budget_asked_past_first_order_says_so(tmp_path, capsys):
    """``tolerance --method linear`` with an actuator axis +-1 deg (first order holds to 0.5 deg; the command's
    default there is Monte Carlo): the budget is made as asked, and both the printout and budget.md say where it may
    not hold (the angle limit read a unit the command never gave: +-1 deg ran linear without a word)."""
    from flexdesign.cli import main

    (tmp_path / "stage.toml").write_text(toml_text({**SMALL_STAGE, "mesh": {"size": "1.2 mm"}}))
    scatter = ["--tolerance", "hinge_thickness=0 um", "--tolerance", "limb_angle=0 deg", "--tolerance",
               "actuator_misalignment=1 deg"]
    assert main(["tolerance", str(tmp_path / "stage.toml"), "--out", str(tmp_path / "lin"), "--method", "linear",
                 "--cache", str(tmp_path / "c"), "-q", *scatter]) == 0
    assert "a first-order answer may not hold: actuator1.misalignment.0 +-1 deg" in capsys.readouterr().out
    assert "a first-order band may not hold for: actuator1.misalignment.0 +-1 deg" in (tmp_path / "lin" / "budget.md").read_text()


@pytest.mark.slow  # ~15-30 s: make benchmark runs it
def test_tolerance_scatter_breaks_the_symmetry(tmp_path, capsys):
    """Each lever and the guider perturbed within +-10 um / +-0.05 deg: reproducible for a seed, and the
    ideal stage's vanishing z -> x coupling becomes finite."""
    import json
    import tomllib

    from flexdesign.studies import tolerance
    from flexdesign.cli import main

    text = toml_text({**SMALL_STAGE, "mesh": {"size": "1.2 mm"}})
    path = tmp_path / "stage.toml"
    path.write_text(text)
    base = tomllib.loads(text)
    a = tolerance.perturbations(base, tolerance.DEFAULT_TOLERANCES, 3, seed=7)
    assert a == tolerance.perturbations(base, tolerance.DEFAULT_TOLERANCES, 3, seed=7)
    assert a != tolerance.perturbations(base, tolerance.DEFAULT_TOLERANCES, 3, seed=8)
    assert all(abs(v - 0.8e-3) <= 10e-6 for v in a["lever2.hinge_thickness"])
    assert main(["tolerance", str(path), "--samples", "2", "--seed", "7", "--out", str(tmp_path / "tol"),
                 "--workers", "2", "--method", "monte-carlo"]) == 0
    stats = json.loads((tmp_path / "tol" / "tolerance.json").read_text())["statistics"]
    assert 1e2 < stats["z_to_x"]["median"] < 1e9  # symmetric: ~1e12 (round-off); scattered: finite
    assert stats["f1"]["p5"] > 0
