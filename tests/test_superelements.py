"""Stages from superelements against the monolithic model on the same part meshes, a part's condensed
stiffness against the part analysed alone, the cache, and what a superelement stage refuses."""

import json

import numpy as np
import pytest

from flexdesign import inputs
from flexdesign.analysis.analyze import analyze
from flexdesign.errors import InputError
from flexdesign.io.cache import Cache

from test_stage_kinds import SMALL_STAGE

STAGE = {**SMALL_STAGE, "mesh": {"size": "1.2 mm"},
         "thermal": {"delta_t": "1 K", "gradient": ["5 K/m", "-3 K/m", "20 K/m"], "origin": ["0 mm", "0 mm", "10 mm"]}}


@pytest.fixture(scope="module")
def both(tmp_path_factory):
    s = inputs.parse(STAGE)
    cache = Cache(tmp_path_factory.mktemp("cache"))
    se = analyze(s, n_modes=6, cache=cache)
    full = analyze(s, n_modes=6, method="full")
    return se, full, cache, s


def test_superelements_match_the_monolithic_model(both):
    se, full, _, _ = both
    a, b = se.results, full.results
    fa = np.array([m["frequency_hz"] for m in a["modes"]])
    fb = np.array([m["frequency_hz"] for m in b["modes"]])
    assert np.abs(fa / fb - 1).max() < 1e-3  # first six modes within 0.1 %
    for key in ("J", "M_S2P", "platform_stiffness"):
        x, y = np.array(a[key], float), np.array(b[key], float)
        assert np.abs(x - y).max() < 1e-7 * np.abs(y).max(), key  # statics: constraint modes are exact
    fs_a, fs_b = a["full_stroke"]["max_von_mises_pa"], b["full_stroke"]["max_von_mises_pa"]
    assert fs_a == pytest.approx(fs_b, rel=5e-3)
    assert a["full_stroke"]["worst_corner"]["location_m"] == pytest.approx(b["full_stroke"]["worst_corner"]["location_m"],
                                                                           abs=1e-9)
    assert a["mesh"]["dofs"] == b["mesh"]["dofs"] and a["mass_kg"] == pytest.approx(b["mass_kg"], rel=1e-12)
    # effective masses: the z mode's (not degenerate) agree
    z = next(k for k, m in enumerate(b["modes"]) if m["label"] == "z")
    assert a["modes"][z]["effective_mass_fraction"]["z"] == pytest.approx(b["modes"][z]["effective_mass_fraction"]["z"],
                                                                          rel=1e-4)


def test_thermal_drift_from_superelements_is_the_monolithic_models(both):
    """A part's thermal load reduced to its interfaces plus its fixed-interface field is the exact static answer."""
    se, full, _, _ = both
    a, b = se.results["thermal"], full.results["thermal"]
    for name, ref in b["references"].items():
        for key in ("displacement", "drift_per_kelvin"):
            x, y = np.array(a["references"][name][key]), np.array(ref[key])
            for group in (slice(0, 3), slice(3, 6)):  # translations (m), rotations (rad): each to its own scale
                assert np.abs(x[group] - y[group]).max() < 1e-6 * np.abs(y[group]).max() + 1e-18, (name, key)
    for name, s in b["sensors"].items():
        assert a["sensors"][name]["reading_per_kelvin_m_per_k"] == pytest.approx(s["reading_per_kelvin_m_per_k"],
                                                                                 rel=1e-7, abs=1e-18)
    assert a["max_von_mises_pa"] == pytest.approx(b["max_von_mises_pa"], rel=5e-3)
    assert a["max_displacement_m"] == pytest.approx(b["max_displacement_m"], rel=1e-6)
    assert any("rigid reference's body expands" in n for n in a["assumptions"])
    # every body of one steel: the stage expands freely but for its clamps and held ports; this coarse guider (one
    # element across its hinges) shows a zero-energy mode at the nodes, and says so
    assert a["max_von_mises_integration_points_pa"] < 20e6
    assert ("zero-energy" in a.get("warning", "")) == (a["max_von_mises_pa"] > 3 * a["max_von_mises_integration_points_pa"])


def test_superelements_are_reported_and_shared(both):
    se, _, _, _ = both
    parts = {p["name"]: p for p in se.results["superelements"]["parts"]}
    assert set(parts) == {"guider", "lever1", "lever2", "lever3"}
    assert parts["lever2"]["same_as"] == "lever1" and parts["lever3"]["same_as"] == "lever1"  # one reduction
    assert parts["lever1"]["interface_dofs"] == 12 and parts["guider"]["interface_dofs"] == 6
    assert parts["lever1"]["modes_kept"] >= 20 and parts["lever1"]["cutoff_hz"] > 0
    assert se.results["superelements"]["truncation"]["change_with_half_the_part_modes"] < 1e-3


def test_a_stage_from_superelements_writes_its_fields(both, tmp_path):
    """static.vtu holds every part's displacement and stress, one block per part, on the merged mesh."""
    import meshio

    from flexdesign.report.files import write_analysis_files

    se = both[0]
    write_analysis_files(tmp_path, se, pictures=False)
    m = meshio.read(tmp_path / "static.vtu")
    n = sum(p["nodes"] for p in se.results["superelements"]["parts"])
    assert len(m.points) == n
    assert m.point_data["stress_pa"].shape == (n, 6)
    assert {k for k in m.point_data if k.startswith("part:")} == {"part:guider", "part:lever1", "part:lever2", "part:lever3"}
    from flexdesign.report.mode_shapes import save  # a study's saved surface modes, the same merged mesh

    save(se, tmp_path / "modes.npz", 2)
    saved = np.load(tmp_path / "modes.npz")
    assert saved["shapes"].shape == (2, len(saved["points"]), 3) and np.all(np.isfinite(saved["shapes"]))


def test_a_stage_from_superelements_writes_its_heavy_files_on_request(both, tmp_path, capsys):
    """analyze's default for a stage from superelements: results.json and the report, the VTU files and pictures
    left out and said so (in the output and the report); --vtu writes the fields, --full its own by default."""
    from flexdesign.cli import main

    from test_stage_kinds import toml_text

    file = tmp_path / "stage.toml"
    file.write_text(toml_text(STAGE))
    cache = ["--cache", str(both[2].folder), "--modes", "2", "-q"]
    assert main(["analyze", str(file), "--out", str(tmp_path / "a"), *cache]) == 0
    said = capsys.readouterr().out
    assert "--vtu and --pictures write them" in said
    written = {p.name for p in (tmp_path / "a").iterdir()}
    assert written == {"results.json", "report.md", "report.html", ".flexdesign-output.json"}
    assert "--vtu and --pictures write them" in (tmp_path / "a" / "report.md").read_text()
    assert main(["analyze", str(file), "--out", str(tmp_path / "b"), "--vtu", "--no-pictures", *cache]) == 0
    assert "write them" not in capsys.readouterr().out
    written = {p.name for p in (tmp_path / "b").iterdir()}
    assert {"static.vtu", "mode_02.vtu", "modes.pvd", "full_stroke.vtu"} <= written and "pictures" not in written
    assert json.loads((tmp_path / "a" / "results.json").read_text())["J"] == \
        json.loads((tmp_path / "b" / "results.json").read_text())["J"]


def test_a_parts_condensed_stiffness_is_the_part_analysed_alone(both):
    """The lever's superelement, its driven end held: the stiffness left at its output is the lever
    analysed alone with the same clamp, the driven end held in all six DOFs, the output free."""
    se, _, _, s = both
    lever = next(p for p in se.system.parts if p.name == "lever1").element
    K_oo = lever.K[:6, :6]  # interfaces: output, input_right
    alone = {"kind": "bridge_lever", "material": STAGE["material"], **STAGE["lever"], "drive": "one_end",
             "mesh": {"size": STAGE["mesh"]["size"]},
             "fix": [{"region": "input_left_end"}, {"reference": "input_right"}]}
    from flexdesign.geometry.z_tilt_stage import mesh_sizes, read

    lever_size, _, _ = mesh_sizes(read(s.params), s.mesh.size)
    alone["mesh"]["size"] = lever_size
    r = analyze(inputs.parse(alone), n_modes=0).results
    C = np.array(r["references"]["output"]["compliance"])
    np.testing.assert_allclose(np.linalg.inv(K_oo), C, rtol=1e-8, atol=1e-8 * np.abs(C).max())


def test_the_cache_is_used_and_a_corrupt_entry_rebuilt(both, tmp_path):
    se, _, cache, s = both
    again = analyze(s, n_modes=6, cache=cache)
    assert all(p["cache_hit"] or p["same_as"] for p in again.results["superelements"]["parts"])
    assert [m["frequency_hz"] for m in again.results["modes"]] == [m["frequency_hz"] for m in se.results["modes"]]
    entry = next(cache.folder.glob("superelement-*.npz"))
    entry.write_bytes(b"not an archive")
    fresh = Cache(cache.folder)
    third = analyze(s, n_modes=6, cache=fresh)
    assert any("ignored unreadable entry" in note for note in fresh.notes)
    np.testing.assert_allclose(third.results["J"], se.results["J"], rtol=1e-7)  # MKL threads: last digits


@pytest.mark.parametrize("extra,message", [
    ({"fix": [{"region": "lever1.input_left_end"}]}, "fix[0].region: a stage solved from superelements takes fixes"),
    ({"reference": [{"name": "extra", "region": "guider.rim_top"}]}, "reference[0]: a stage solved from superelements"),
    ({"load": [{"region": "lever1.output_top_face", "force": [0, 0, 1]}]}, "load[0].region"),
])
def test_what_a_superelement_stage_refuses(extra, message):
    with pytest.raises(InputError, match=message.replace("[", r"\[").replace("]", r"\]").replace(".", r"\.")):
        analyze(inputs.parse({**STAGE, **extra}), n_modes=0, cache=Cache(enabled=False))


@pytest.mark.slow  # 45-90 s on 2 cores (the monolithic stage's ROM beside it): make benchmark runs it
def test_stage_rom_from_superelements_matches_the_monolithic_rom():
    from flexdesign.rom.build import build_rom

    s = inputs.parse(STAGE)
    options = {"modes": 6, "inputs": "displacement", "actuator_stiffness": "20 N/um"}
    a, b = build_rom(s, options), build_rom(s, options, full=True)
    assert a.info["checks"]["static_gain_relative_error"] < 1e-9
    G_a, G_b = a.dc_gain(), b.dc_gain()
    assert np.abs(G_a - G_b).max() < 1e-6 * np.abs(G_b).max()
    np.testing.assert_allclose(a.frequencies_hz()[:6], b.frequencies_hz()[:6], rtol=1e-3)
    assert json.dumps(a.info["M_S2P"]) == json.dumps(b.info["M_S2P"])


def test_parts_of_other_materials(both):
    """[part_material]: aluminium levers in a steel stage.  Each lever is reduced in aluminium (its condensed
    output stiffness is the aluminium lever analysed alone), the stage's mass changes by exactly the levers'
    volume times the densities' difference, and what has one material refuses the mixture by name."""
    from flexdesign.fe.assembly import volume
    from flexdesign.geometry import build_part, layout
    from flexdesign.geometry.z_tilt_stage import mesh_sizes, read
    from flexdesign.materials import LIBRARY

    se, _, cache, s = both
    mixed = inputs.parse({**STAGE, "part_material": {n: "al_7075_t6" for n in ("lever1", "lever2", "lever3")}})
    m = analyze(mixed, n_modes=0, cache=cache)
    lever_volume = volume(build_part(mixed, next(p for p in layout(mixed).parts if p.name == "lever1")).mesh)
    steel, al = LIBRARY["steel_431"], LIBRARY["al_7075_t6"]
    assert se.results["mass_kg"] - m.results["mass_kg"] == pytest.approx(3 * lever_volume * (steel.density - al.density),
                                                                          rel=1e-9)
    assert [p["same_as"] for p in m.results["superelements"]["parts"]] == [None, None, "lever1", "lever1"]
    assert m.results["material"]["parts"]["lever2"]["name"] == "al_7075_t6"
    lever = next(p for p in m.system.parts if p.name == "lever1").element
    lever_size, _, _ = mesh_sizes(read(s.params), s.mesh.size)
    alone = {"kind": "bridge_lever", "material": "al_7075_t6", **STAGE["lever"], "drive": "one_end",
             "mesh": {"size": lever_size}, "fix": [{"region": "input_left_end"}, {"reference": "input_right"}]}
    C = np.array(analyze(inputs.parse(alone), n_modes=0).results["references"]["output"]["compliance"])
    np.testing.assert_allclose(np.linalg.inv(lever.K[:6, :6]), C, rtol=1e-8, atol=1e-8 * np.abs(C).max())
    # thermal: the levers expand at aluminium's coefficient (the monolithic model, one material, would not)
    assert m.results["thermal"]["references"]["platform"]["drift_per_kelvin"][2] != pytest.approx(
        se.results["thermal"]["references"]["platform"]["drift_per_kelvin"][2], rel=0.1)
    with pytest.raises(InputError, match="part_material: a stage of mixed materials is solved from superelements"):
        analyze(mixed, n_modes=0, method="full")
    with pytest.raises(InputError, match=r"part_material.lever9: not a part of this stage \(allowed guider, lever1"):
        analyze(inputs.parse({**STAGE, "part_material": {"lever9": "steel"}}), n_modes=0, cache=cache)
    with pytest.raises(InputError, match="part_material.lever1: unknown material 'unobtainium'"):
        inputs.parse({**STAGE, "part_material": {"lever1": "unobtainium"}})
    with pytest.raises(InputError, match="kind 'box' is not a stage"):
        analyze(inputs.parse({"kind": "box", "material": "steel", "length": "10 mm", "width": "2 mm",
                              "height": "2 mm", "part_material": {"body": "steel"}}), n_modes=0)
