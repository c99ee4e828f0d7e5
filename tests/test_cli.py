"""`flexdesign analyze` end to end, and bad input: one line, exit code 2, nothing half-written."""

import json
import re

import meshio
import numpy as np
import pytest

from flexdesign.cli import main

CANTILEVER = """
kind = "box"
material = "steel_431"
length = "40 mm"
width = "4 mm"
height = "4 mm"
[[fix]]
region = "xmin"
[[reference]]
name = "tip"
region = "xmax"
coupling = "averaging"
[[load]]
reference = "tip"
force = ["0 N", "0 N", "-1 N"]
[[probe]]
name = "root_top"
point = ["2 mm", "2 mm", "4 mm"]
"""


def test_analyze_writes_results_and_vtu(write_toml, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["analyze", str(write_toml(CANTILEVER)), "--out", str(out), "--modes", "3"]) == 0
    r = json.loads((out / "results.json").read_text())
    assert set(r["mesh"]) >= {"nodes", "elements", "dofs", "element"} and r["mesh"]["element"] == "tet10"
    assert len(r["modes"]) == 3 and set(r["modes"][0]) >= {"frequency_hz", "label", "effective_mass_fraction"}
    assert set(r["modes"][0]["effective_mass_fraction"]) == {"x", "y", "z", "rx", "ry", "rz"}
    tip = r["references"]["tip"]
    assert np.array(tip["stiffness"]).shape == (6, 6) and np.array(tip["compliance"]).shape == (6, 6)
    np.testing.assert_allclose(np.array(tip["stiffness"]) @ np.array(tip["compliance"]), np.eye(6), atol=1e-6)
    assert tip["displacement"][2] < 0
    assert np.array(r["probes"]["root_top"]["stress"]).shape == (3, 3)
    assert r["stress"]["max_von_mises_pa"] > 0 and len(r["stress"]["max_von_mises_location_m"]) == 3
    assert {"mesh_s", "assembly_s", "factorization_s"} <= set(r["timing"])
    vtu = meshio.read(out / "static.vtu")
    assert "displacement_m" in vtu.point_data and (out / "mode_03.vtu").exists()
    # the Voigt stress's components named for ParaView (its own 6-component order is XX YY ZZ XY YZ XZ)
    header = re.search(r'<DataArray[^>]*Name="stress_pa"[^>]*>', (out / "static.vtu").read_text()).group(0)
    assert [re.search(f'ComponentName{i}="(\\w+)"', header).group(1) for i in range(6)] == ["xx", "yy", "zz", "yz", "xz", "xy"]
    printed = capsys.readouterr().out
    assert "mode" in printed and "['" not in printed  # vectors printed as numbers, not Python lists


def test_modes_zero_skips_modal_solve(write_toml, tmp_path):
    out = tmp_path / "out"
    assert main(["analyze", str(write_toml(CANTILEVER)), "--out", str(out), "--modes", "0", "--no-pictures"]) == 0
    assert json.loads((out / "results.json").read_text())["modes"] == []


def test_convergence_reports_error_estimates(write_toml, tmp_path):
    out = tmp_path / "out"
    assert main(["analyze", str(write_toml(CANTILEVER)), "--out", str(out), "--modes", "1", "--convergence",
                 "--no-pictures"]) == 0
    conv = json.loads((out / "results.json").read_text())["convergence"]
    assert len(conv["levels"]) == 3
    nodes = [lv["nodes"] for lv in conv["levels"]]  # each level 1.25x (coarse) and 1.4x (medium) coarser than the next
    assert nodes[0] * 1.25 <= nodes[1] and nodes[1] * 1.4 <= nodes[2]
    f1 = conv["quantities"]["mode_1_frequency"]
    assert len(f1["values"]) == 3 and f1["estimated_relative_error"] < 0.01 and f1["converged"]


def test_a_mesh_that_cannot_coarsen_is_checked_against_finer_ones(tmp_path):
    """The README's circular hinge: its mesher's floor (elements across the neck) gives no coarser mesh, so
    --convergence refines instead and estimates the reported (coarsest) value's error against those."""
    from pathlib import Path

    out = tmp_path / "hinge"
    hinge = Path(__file__).parent.parent / "geometry" / "circular_hinge.toml"
    assert main(["analyze", str(hinge), "--out", str(out), "--modes", "1", "--convergence", "--no-pictures"]) == 0
    r = json.loads((out / "results.json").read_text())
    conv = r["convergence"]
    assert conv["reported_level"] == 0
    nodes = [lv["nodes"] for lv in conv["levels"]]
    assert nodes[0] == r["mesh"]["nodes"] and nodes[0] * 1.25 <= nodes[1] and nodes[1] * 1.4 <= nodes[2]
    k = conv["quantities"]["tip_stiffness_rz"]
    assert k["values"][0] == pytest.approx(r["references"]["tip"]["stiffness"][5][5], rel=1e-12)
    assert k["converged"] and k["estimated_relative_error"] < 0.01
    # the report heads its columns in that order, and the printed line states the reported value, not the finest
    from flexdesign.report import text

    assert "| quantity | reported | finer | finest |" in (out / "report.md").read_text()
    line = next(x for x in text.mode_lines(r) if x.startswith("convergence tip_stiffness_rz:"))
    assert f"{k['values'][0]:.6g}" in line and f"{k['values'][2]:.6g}" not in line
    # a study's check whose level points failed ({"error": why}) is said, not a KeyError (it lost a whole study's report)
    failed = {**r, "convergence": {"error": "level 1: factorising 1703601 DOFs needs about 22.1 GB"}}
    assert "No estimate: level 1: factorising 1703601 DOFs" in text.markdown(failed, "hinge.toml")
    assert any("convergence: no estimate (level 1" in x for x in text.mode_lines(failed))


def _bad(text_or_path, tmp_path, capsys, write_toml, *extra):
    out = tmp_path / "out"
    out.mkdir(exist_ok=True)
    (out / "results.json").write_text('{"earlier": true}')
    path = text_or_path if not isinstance(text_or_path, str) else write_toml(text_or_path)
    code = main(["analyze", str(path), "--out", str(out), *extra])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert len(err.splitlines()) == 1 and err.startswith("flexdesign: error:")
    assert "Traceback" not in err
    assert json.loads((out / "results.json").read_text()) == {"earlier": True}  # earlier result kept
    assert sorted(p.name for p in out.iterdir()) == ["results.json"]  # nothing half-written
    assert not list(tmp_path.glob(".out.*"))  # no staging folder left behind
    return err


@pytest.mark.parametrize("change,expect", [
    (("kind = \"box\"", "kind = \"cube\""), "kind: unknown kind 'cube' (allowed box, bridge_lever"),
    (("steel_431", "unobtainium"), "material: unknown material 'unobtainium' (allowed al_6061_t6"),
    (("\"40 mm\"", "\"40 MPa\""), "box.length: '40 MPa' is not a length (its unit is MPa); use a unit of m "
                                   "(allowed a length (m, or a string with a unit), >= 1e-06 m, <= 1 m)"),
    (("\"40 mm\"", "\"-40 mm\""), "box.length: got '-40 mm' (allowed a length (m, or a string with a unit), "
                                   ">= 1e-06 m, <= 1 m)"),
    (("\"40 mm\"", "\"mm\""), "box.length: cannot read 'mm' as a length: it must start with a number"),
    (("region = \"xmin\"", "region = \"root\""), "region 'root' is not in the model; regions are"),
    (("[[fix]]\nregion = \"xmin\"", "[[fix]]\nregion = \"xmin\"\ndofs = [\"z\"]"), "not constrained"),
    (("force = [\"0 N\", \"0 N\", \"-1 N\"]", "force = [\"0 N\", \"-1 N\"]"),
     "load[0].force: expected a list of 3 values"),
    (("length = \"40 mm\"", "length = \"40 mm\"\ncolour = \"red\""),
     "box: unknown key 'colour' (allowed height, length, width)"),
    (("[[fix]]", "[[fix]\n"), "is not valid TOML"),
])
def test_bad_input_one_line_exit_2(change, expect, write_toml, tmp_path, capsys):
    err = _bad(CANTILEVER.replace(*change), tmp_path, capsys, write_toml)
    assert expect in err


def test_missing_file(tmp_path, capsys, write_toml):
    assert "does not exist" in _bad(tmp_path / "nope.toml", tmp_path, capsys, write_toml)


def test_bad_modes_count(write_toml, tmp_path, capsys):
    assert "error: --modes: got -1" in _bad(CANTILEVER, tmp_path, capsys, write_toml, "--modes", "-1")


def test_input_that_is_a_directory_or_an_out_under_a_file(write_toml, tmp_path, capsys):
    assert "is a directory, not a TOML file" in _bad(tmp_path, tmp_path, capsys, write_toml)
    (tmp_path / "a_file").write_text("x")
    assert main(["analyze", str(write_toml(CANTILEVER)), "--out", str(tmp_path / "a_file" / "out")]) == 2
    assert "is a file, not a folder" in capsys.readouterr().err


def test_analyze_replaces_the_folder_as_a_whole(write_toml, tmp_path):
    out = tmp_path / "out"
    path = write_toml(CANTILEVER)
    assert main(["analyze", str(path), "--out", str(out), "--modes", "4", "--no-pictures"]) == 0
    assert (out / "mode_04.vtu").exists()
    assert main(["analyze", str(path), "--out", str(out), "--modes", "2", "--no-pictures"]) == 0
    assert (out / "mode_02.vtu").exists() and not (out / "mode_03.vtu").exists()
    pvd = (out / "modes.pvd").read_text()
    assert pvd.count("<DataSet") == 2 and "mode_02.vtu" in pvd
    assert meshio.read(out / "mode_02.vtu").field_data["frequency_hz"][0] > 0


def _tet10_mesh(points):
    edges = [(0, 1), (1, 2), (0, 2), (0, 3), (1, 3), (2, 3)]
    mids = [(points[a] + points[b]) / 2 for a, b in edges]
    return np.vstack([points, mids]), np.arange(10)[None]


def test_inverted_element_is_refused(tmp_path, capsys, write_toml):
    corners = np.array([[0, 0, 0], [0, 1, 0], [1, 0, 0], [0, 0, 1]], float)  # negative orientation
    pts, cells = _tet10_mesh(corners)
    meshio.write(tmp_path / "bad.vtu", meshio.Mesh(pts, [("tetra10", cells)]))
    err = _bad(f'kind = "mesh"\nmaterial = "steel"\nfile = "{tmp_path / "bad.vtu"}"\n[[fix]]\nregion = "all"\n',
               tmp_path, capsys, write_toml)
    assert "inverted or degenerate" in err


def test_corrupt_mesh_file(tmp_path, capsys, write_toml):
    (tmp_path / "junk.msh").write_bytes(b"\x00\x01 not a mesh \xff" * 50)
    err = _bad(f'kind = "mesh"\nmaterial = "steel"\nfile = "{tmp_path / "junk.msh"}"\n', tmp_path, capsys, write_toml)
    assert "cannot read 'junk.msh'" in err


def test_abaqus_inp_import_with_node_sets(tmp_path):
    """A CalculiX/Abaqus .inp with NSETs (written by meshio) imports through kind = "mesh", length_unit mm."""
    import meshio

    from flexdesign import geometry, inputs
    from flexdesign.analysis.analyze import analyze

    s = inputs.parse({"kind": "box", "material": "steel", "length": "40 mm", "width": "4 mm", "height": "4 mm"})
    model = geometry.build(s)
    m = model.mesh
    meshio.write(tmp_path / "bar.inp", meshio.Mesh(m.points * 1e3, [("tetra10", m.elements)],
                                                   point_sets={"ROOT": model.regions["xmin"].nodes}))
    r_inp = analyze(inputs.parse({"kind": "mesh", "material": "steel", "file": str(tmp_path / "bar.inp"),
                                "length_unit": "mm", "fix": [{"region": "ROOT"}]}), n_modes=1).results
    r_box = analyze(inputs.parse({**{"kind": "box", "material": "steel", "length": "40 mm", "width": "4 mm",
                                   "height": "4 mm"}, "fix": [{"region": "xmin"}]}), n_modes=1).results
    assert r_inp["modes"][0]["frequency_hz"] == pytest.approx(r_box["modes"][0]["frequency_hz"], rel=1e-9)


def test_superlu_fallback_gives_the_same_answers(monkeypatch):
    from flexdesign import inputs
    from flexdesign.analysis.analyze import analyze

    s = inputs.parse({"kind": "box", "material": "steel", "length": "30 mm", "width": "3 mm", "height": "3 mm",
                    "fix": [{"region": "xmin"}], "reference": [{"name": "tip", "region": "xmax"}]})
    fast = analyze(s, n_modes=3).results
    monkeypatch.setenv("FLEXDESIGN_SOLVER", "superlu")
    slow = analyze(s, n_modes=3).results
    assert slow["timing"]["solver"] == "superlu"
    np.testing.assert_allclose([m["frequency_hz"] for m in slow["modes"]],
                               [m["frequency_hz"] for m in fast["modes"]], rtol=1e-9)
    np.testing.assert_allclose(slow["references"]["tip"]["stiffness"], fast["references"]["tip"]["stiffness"],
                               rtol=1e-7)


def test_a_model_too_big_for_the_memory_is_refused_before_assembling_or_factorising(write_toml, tmp_path, capsys,
                                                                                     monkeypatch):
    """The mesher's lower bound, the assembly's pattern and PARDISO's analysis predict the memory; with
    (pretend) 1 MB free the run stops with the numbers, exit code 2, nothing written - not a killed process."""
    from flexdesign import memory
    from flexdesign.errors import InputError
    from flexdesign.fe import solvers
    from flexdesign.geometry import gmsh_mesh

    monkeypatch.setattr(memory, "available_memory_bytes", lambda: 1_000_000)
    assert main(["analyze", str(write_toml(CANTILEVER)), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err  # first the mesher's lower bound
    assert "meshing into at least ~" in err and "(a lower bound from the volumes and sizes)" in err
    monkeypatch.setattr(gmsh_mesh, "check_memory", lambda *args: None)  # past the mesher: the assembly's own
    assert main(["analyze", str(write_toml(CANTILEVER)), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "tet10 elements" in err and "(the node pattern and the element blocks), more than 85% of the 1.0 MB free" in err
    assert err.count("\n") == 1 and not (tmp_path / "out").exists()
    if solvers.available_backend() != "pardiso":
        return  # the factor's prediction is PARDISO's
    monkeypatch.setattr(memory, "available_memory_bytes", lambda: 100_000)
    with pytest.raises(InputError, match=r"factorising 2000 DOFs needs about .* MB \(PARDISO's estimate\), more than "
                                         r"85% of the 0.1 MB free"):
        solvers.Factorization(sp_laplacian(2000))
    monkeypatch.undo()
    f = solvers.Factorization(sp_laplacian(2000))
    assert f.predicted_bytes > 2000 * 8  # at least the factor's diagonal


def test_a_mesh_too_fine_for_the_memory_is_refused_before_gmsh_meshes_it(write_toml, tmp_path, capsys):
    """A 20 um mesh of a 100 mm bar is ~7.5e9 tetrahedra at least (volume / size^3 x 6): refused at once,
    not meshed for hours."""
    fine = CANTILEVER.replace('height = "4 mm"', 'height = "4 mm"\n[mesh]\nsize = "0.02 mm"')
    assert main(["analyze", str(write_toml(fine)), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "meshing into at least ~" in err and "(sizes set by mesh.size)" in err and err.count("\n") == 1


def test_max_dofs_refuses_a_finer_mesh_before_assembling(write_toml, tmp_path, capsys):
    path = write_toml(CANTILEVER + "[mesh]\nmax_dofs = 100\n")
    assert main(["analyze", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("flexdesign: error: mesh.max_dofs: the mesh has ") and "more than max_dofs = 100" in err
    assert main(["analyze", str(write_toml(CANTILEVER + "[mesh]\nmax_dofs = 0\n")), "--out", str(tmp_path / "o")]) == 2
    assert capsys.readouterr().err == "flexdesign: error: mesh.max_dofs: got 0 (allowed a whole number, >= 1)\n"


def sp_laplacian(n):
    import scipy.sparse as sp

    return sp.diags([-np.ones(n - 1), 2.001 * np.ones(n), -np.ones(n - 1)], [-1, 0, 1], format="csr")


def test_factor_memory_estimate_does_not_overflow():
    """MKL reports kB in int32: a 3 GB factor is 3e6 kB, 3e9 bytes - past int32 once in bytes."""
    from flexdesign.fe.solvers import pardiso_factor_bytes

    iparm = np.zeros(64, dtype=np.int32)
    iparm[14], iparm[15], iparm[16] = 2_000_000, 1_000_000, 2_000_000
    assert pardiso_factor_bytes(iparm) == 3_000_000 * 1024
