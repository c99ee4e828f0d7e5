"""Studies: executors agree bit for bit, a killed study resumes, failed points are recorded."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from flexdesign.cli import main
from flexdesign.errors import InputError
from flexdesign.studies import outputs
from flexdesign.studies import run as studies

BASE = """kind = "box"
material = "steel"
length = "40 mm"
width = "4 mm"
height = "4 mm"
[mesh]
size = "2 mm"
[[fix]]
region = "xmin"
[[reference]]
name = "tip"
region = "xmax"
"""


def _study(tmp_path, lengths, extra=""):
    (tmp_path / "base.toml").write_text(BASE)
    values = ", ".join(f'"{v}"' for v in lengths)
    text = f"""base = "base.toml"
[parameters]
length = [{values}]
[outputs]
k_z = "references.tip.stiffness.2.2"
f1 = "modes.0.frequency_hz"
k_per_f2 = "k_z / f1 ** 2"
[analysis]
modes = 1
{extra}"""
    path = tmp_path / "study.toml"
    path.write_text(text)
    return path


def test_pool_serial_and_dask_agree_bit_for_bit(tmp_path):
    from distributed import LocalCluster

    path = _study(tmp_path, ["30 mm", "40 mm", "-1 mm"])
    # a failed point: the study finishes, says so, and exits 3
    assert main(["study", str(path), "--out", str(tmp_path / "serial")]) == 3
    assert main(["study", str(path), "--out", str(tmp_path / "pool"), "--workers", "2"]) == 3
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None) as cluster:
        assert main(["study", str(path), "--out", str(tmp_path / "dask"), "--scheduler", cluster.scheduler_address]) == 3
    def table(name):  # every column but the points' wall times
        import csv
        with open(tmp_path / name / "results.csv") as f:
            return [{k: v for k, v in row.items() if k != "seconds"} for row in csv.DictReader(f)]
    serial = (tmp_path / "serial" / "results.csv").read_text()
    assert table("pool") == table("serial") == table("dask")
    assert "failed" in serial and "box.length: got '-1 mm'" in serial  # the bad point, with its one-line error
    assert (tmp_path / "serial" / "report.html").is_file() and (tmp_path / "serial" / "k_z.png").is_file()


def test_killed_study_resumes_without_recomputing(tmp_path):
    path = _study(tmp_path, [f"{30 + 2 * k} mm" for k in range(6)])
    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "flexdesign", "study", str(path), "--out", str(out)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while time.time() < deadline and len(list(out.glob("points/*/results.json"))) < 2:
        time.sleep(0.2)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    before = {p: p.stat().st_mtime_ns for p in out.glob("points/*/results.json")}
    assert 2 <= len(before) < 6
    with pytest.raises(InputError, match="use --resume"):
        studies.run(studies.load(path), out)
    assert main(["study", str(path), "--out", str(out), "--resume"]) == 0
    after = {p: p.stat().st_mtime_ns for p in out.glob("points/*/results.json")}
    assert len(after) == 6
    assert all(after[p] == t for p, t in before.items())  # finished points were not recomputed
    rows = (out / "results.csv").read_text().splitlines()[1:]
    assert len(rows) == 6 and all(",ok," in r for r in rows)


def test_expressions_are_safe():
    assert outputs.evaluate("a / b ** 2 + abs(-1)", {"a": 8.0, "b": 2.0}) == 3.0
    for bad in ("__import__('os')", "a.__class__", "[a]", "10 ** 5000 ** 2 + 'x'"):
        with pytest.raises(InputError):
            outputs.evaluate(bad, {"a": 1.0})
    assert outputs.evaluate("a / b", {"a": 1.0, "b": 0.0}) is None
    t0 = time.perf_counter()  # powers cannot grow without bound: an overflow is no value, at once
    assert outputs.evaluate("9 ** 9 ** 9", {}) is None and outputs.evaluate("10 ** 5000", {}) is None
    assert outputs.evaluate("a * 1e308 * 10", {"a": 1.0}) is None  # inf is not a value either
    assert time.perf_counter() - t0 < 0.1


def test_bad_outputs_are_refused_when_the_study_loads(tmp_path, capsys):
    """An output naming an unknown output, or a constraint over one, fails before any point runs."""
    path = _study(tmp_path, ["30 mm"])
    path.write_text(path.read_text().replace('k_per_f2 = "k_z / f1 ** 2"', 'k_per_f2 = "k_z / f9"'))
    t0 = time.perf_counter()
    assert main(["study", str(path), "--out", str(tmp_path / "o")]) == 2
    assert "outputs.k_per_f2: 'k_z / f9' uses 'f9'" in capsys.readouterr().err
    assert time.perf_counter() - t0 < 5 and not (tmp_path / "o").exists()


def test_optimisation_finds_the_active_constraint_and_replays_from_the_points(tmp_path):
    """Lightest cantilever (40 x 4 mm, height h) with tip stiffness k_z >= 2e5 N/m: the optimum sits on the
    constraint.  k_z is the stiffness matrix's diagonal (tip rotation held): 12EI/L^3 -> h* = (k L^3 /
    (E w))^(1/3) = 2.48 mm in beam theory (the FE optimum differs by well under 3 %)."""
    import csv

    (tmp_path / "base.toml").write_text(BASE)
    (tmp_path / "opt.toml").write_text("""base = "base.toml"
constraints = ["k_z >= 2e5"]
[parameters]
height = {low = "2 mm", high = "6 mm"}
[outputs]
k_z = "references.tip.stiffness.2.2"
mass = "mass_kg"
[optimize]
minimize = "mass"
method = "COBYLA"
max_evaluations = 14
[analysis]
modes = 0
""")
    out = tmp_path / "opt"
    assert main(["study", str(tmp_path / "opt.toml"), "--out", str(out)]) == 0
    rows = list(csv.DictReader(open(out / "results.csv")))
    best = [r for r in rows if r["best"] == "True"]
    assert len(best) == 1 and best[0]["feasible"] == "True"
    k = float(best[0]["k_z"])
    assert 2e5 <= k < 2e5 * 1.05  # on the active constraint
    h_beam = (2e5 * 0.04**3 / (210e9 * 0.004)) ** (1 / 3)
    assert float(best[0]["param.height"].split()[0]) * 1e-3 == pytest.approx(h_beam, rel=0.03)
    assert "## Optimisation" in (out / "report.md").read_text()
    # a re-run replays the deterministic search from the finished points: nothing is solved again
    stamps = {p: p.stat().st_mtime_ns for p in out.glob("points/*/results.json")}
    assert main(["study", str(tmp_path / "opt.toml"), "--out", str(out), "--resume"]) == 0
    assert {p: p.stat().st_mtime_ns for p in out.glob("points/*/results.json")} == stamps


def _lightest_by_height(tmp_path, rest: str):
    """``opt.toml``: BASE's mass minimised over its height 2..6 mm; ``rest`` the [optimize] table's other lines
    and the tables after it."""
    (tmp_path / "base.toml").write_text(BASE)
    (tmp_path / "opt.toml").write_text('base = "base.toml"\n[parameters]\nheight = {low = "2 mm", high = "6 mm"}\n'
                                       '[outputs]\nmass = "mass_kg"\n[optimize]\nminimize = "mass"\n' + rest)


def test_cobylas_first_step_is_the_files_initial_step(tmp_path):
    """``initial_step`` is COBYLA's first step as a fraction of each range: from the middle of 2..6 mm a step of
    0.05 tries 4.2 mm second (the default 0.25 would try 5 mm)."""
    import csv

    _lightest_by_height(tmp_path, "max_evaluations = 3\ninitial_step = 0.05\n[analysis]\nmodes = 0\n")
    assert main(["study", str(tmp_path / "opt.toml"), "--out", str(tmp_path / "opt"), "-q"]) == 0
    rows = list(csv.DictReader(open(tmp_path / "opt" / "results.csv")))
    heights = [float(r["param.height"].split()[0]) for r in rows]
    assert heights[:2] == [pytest.approx(4.0), pytest.approx(4.2)]


def test_report_draws_the_best_points_mode_shapes(tmp_path):
    path = _study(tmp_path, ["30 mm", "40 mm"], extra="[report]\nmode_shapes = 1\n")
    assert main(["study", str(path), "--out", str(tmp_path / "out")]) == 0
    assert (tmp_path / "out" / "best_point_modes.png").stat().st_size > 10_000
    assert "best_point_modes.png" in (tmp_path / "out" / "report.md").read_text()
    bad = _study(tmp_path, ["30 mm"], extra="[report]\nmode_shapes = 3\n")
    assert main(["study", str(bad), "--out", str(tmp_path / "bad")]) == 2  # more shapes than modes


def _two_boxes(tmp_path):
    for name, height in (("thin", "4 mm"), ("thick", "5 mm")):
        (tmp_path / f"{name}.toml").write_text(f'''kind = "box"
material = "steel_431"
length = "40 mm"
width = "4 mm"
height = "{height}"
[mesh]
size = "2 mm"
[[fix]]
region = "xmin"
[[reference]]
name = "tip"
region = "xmax"
''')
    (tmp_path / "cmp.toml").write_text('''description = "two boxes"
[designs.thin]
base = "thin.toml"
[designs.thick]
base = "thick.toml"
[outputs]
k_z = "references.tip.stiffness.2.2"
[verdict]
k_z = "higher"
[analysis]
modes = 0
''')


def test_a_comparison_without_a_match_computes_every_design(tmp_path):
    """No [match]: each design is its own nominal point (it ran only the first's before: the others were
    missing from the verdict); the stiffer box is the stiffer design, its ratio the closed form's (t^3)."""
    _two_boxes(tmp_path)
    result = studies.run(studies.load(tmp_path / "cmp.toml"), tmp_path / "out")
    k = {r["design"]: r["k_z"] for r in result.rows if r.get("role") == "final"}
    assert set(k) == {"thin", "thick"} and not result.failed
    assert k["thick"] / k["thin"] == pytest.approx((5 / 4) ** 3, rel=0.1)


def test_an_optimisation_whose_every_point_fails_still_writes_its_report(tmp_path, capsys):
    """Every point failing (here: a ROM cutoff below every fixed-interface mode) is a finished study with failed
    points — exit 3, each error named in results.csv, the report written — not an internal error."""
    import csv

    _lightest_by_height(tmp_path, 'method = "COBYLA"\nmax_evaluations = 3\n[rom]\ncutoff = "1 Hz"\n[analysis]\nmodes = 2\n')
    out = tmp_path / "opt"
    assert main(["study", str(tmp_path / "opt.toml"), "--out", str(out)]) == 3
    assert "internal error" not in capsys.readouterr().err
    rows = list(csv.DictReader(open(out / "results.csv")))
    assert rows and all(r["status"] == "failed" for r in rows)
    assert (out / "report.md").is_file()


def test_cobyla_with_fewer_evaluations_than_its_first_simplex_is_refused(tmp_path, capsys):
    """scipy raises COBYLA's budget to n + 2 with a warning; the study refuses the file's smaller one instead."""
    (tmp_path / "base.toml").write_text(BASE)
    (tmp_path / "opt.toml").write_text("""base = "base.toml"
[parameters]
height = {low = "2 mm", high = "6 mm"}
width = {low = "3 mm", high = "5 mm"}
[outputs]
mass = "mass_kg"
[optimize]
minimize = "mass"
method = "COBYLA"
max_evaluations = 3
""")
    assert main(["study", str(tmp_path / "opt.toml"), "--check"]) == 2
    assert "optimize.max_evaluations: got 3 for 2 parameters (allowed >= 4" in capsys.readouterr().err


def test_a_two_parameter_sweep_draws_the_fe_beside_its_closed_form_as_lines(tmp_path):
    """FE ``analytic.<figure>.fe`` and its closed form ``.analytic`` share one figure (lines per level of the
    second parameter, not a heat map each), placed first in the report (a 2 x 2 grid: the fewest that has lines
    and levels)."""
    (tmp_path / "s.toml").write_text(f'''base = "{(Path("geometry") / "circular_hinge.toml").resolve()}"
[parameters]
thickness = ["0.5 mm", "0.8 mm"]
radius = ["4 mm", "6 mm"]
[outputs]
K_fe = "analytic.rotational_stiffness_1d_exact.fe"
K_formula = "analytic.rotational_stiffness_1d_exact.analytic"
[analysis]
modes = 0
''')
    assert main(["study", str(tmp_path / "s.toml"), "--out", str(tmp_path / "out"), "-q"]) == 0
    out = tmp_path / "out"
    assert (out / "K_fe_vs_K_formula.png").is_file()
    assert not (out / "K_fe.png").exists() and not (out / "K_formula.png").exists()
    report = (out / "report.md").read_text()
    assert report.index("K_fe_vs_K_formula.png") < report.index("<details>")


def test_many_parameters_plot_as_a_grid_not_a_strip(tmp_path):
    """An optimisation over ten parameters: its objective's plot is a grid of panels, legible at 100 %."""
    import matplotlib.image

    from flexdesign.report.study_report import plots

    rows = [{"status": "ok", **{f"param.p{k}": f"{i + k} mm" for k in range(10)}, "y": float(i * i)} for i in range(6)]
    assert plots(rows, [f"p{k}" for k in range(10)], ["y"], tmp_path) == ["y.png"]
    height, width = matplotlib.image.imread(str(tmp_path / "y.png")).shape[:2]
    assert width / height < 2.5 and width < 2500


def test_a_comparison_draws_each_designs_modes_and_its_view(tmp_path):
    _two_boxes(tmp_path)
    text = (tmp_path / "cmp.toml").read_text().replace("modes = 0", "modes = 1") + "[report]\nmode_shapes = 1\n"
    (tmp_path / "cmp.toml").write_text(text)
    assert main(["study", str(tmp_path / "cmp.toml"), "--out", str(tmp_path / "out"), "-q"]) == 0
    report = (tmp_path / "out" / "report.md").read_text()
    for design in ("thin", "thick"):
        assert (tmp_path / "out" / f"modes_{design}.png").stat().st_size > 10_000
        assert f"view_{design}.html" in report and (tmp_path / "out" / f"view_{design}.html").stat().st_size > 1e5


def test_a_points_pictures_come_with_its_interactive_view(tmp_path):
    # a point printed in full (a study with convergence levels) shows its pictures and links its view
    path = _study(tmp_path, ["30 mm"], extra="convergence = true\n[report]\npictures = true\n")
    assert main(["study", str(path), "--out", str(tmp_path / "out"), "-q"]) == 0
    views = list((tmp_path / "out" / "points").glob("*/view.html"))
    assert len(views) == 1
    assert f"points/{views[0].parent.name}/view.html" in (tmp_path / "out" / "report.md").read_text()


def test_a_convergence_level_search_meshes_nothing_the_second_time(tmp_path, monkeypatch):
    """The level sizes are found by meshing trial sizes; their node counts are cached (keyed by the whole
    description), so the same search again builds no mesh and finds the same levels; another part meshes."""
    from flexdesign import geometry, inputs
    from flexdesign.analysis import convergence
    from flexdesign.io.cache import Cache

    cache = Cache(tmp_path / "cache")
    spec = inputs.load("geometry/cantilever.toml")
    nodes, size, model = convergence.mesh_facts(spec, cache)
    assert model is not None and nodes == model.mesh.n_nodes
    monkeypatch.setenv("FLEXDESIGN_CACHE", str(tmp_path / "cache"))
    first = [(s.mesh.size, m.mesh.n_nodes) for s, m in convergence.coarser_levels(spec, size, nodes)]
    built = []
    real = geometry.build
    monkeypatch.setattr(geometry, "build", lambda s: built.append(s) or real(s))
    assert convergence.mesh_facts(spec, cache)[:2] == (nodes, size) and not built
    again = convergence.coarser_levels(spec, size, nodes)
    assert [s.mesh.size for s, _ in again] == [s for s, _ in first] and not built
    assert all(m is None for _, m in again)
    convergence.mesh_facts(spec.with_params(length="60 mm"), cache)
    assert len(built) == 1


def test_both_levels_of_a_check_take_one_direction(monkeypatch, tmp_path):
    """A mesh that coarsens once but not twice (the robust Li stage at 1.6 mm: its guider coarsens, its levers'
    necks do not) must give both level points of its check finer meshes: asked for level 1 alone, the search once
    took the one coarser mesh while level 0 took a finer one.  Level points meshed in opposite directions (an
    older study folder) make no table: the point's convergence says why."""
    from flexdesign.analysis import convergence
    from flexdesign.io.output import write_json
    from flexdesign.studies import jobs

    def coarser(spec, size, nodes, depth=2):
        if depth > 1:
            raise convergence.NoCoarserMesh("analysis.convergence: no mesh coarser than ... (a test's)")
        return [("coarser", None)]

    monkeypatch.setattr(convergence, "coarser_levels", coarser)
    monkeypatch.setattr(convergence, "finer_levels", lambda spec, size, nodes: [("finer 1", None), ("finer 0", None)])
    assert convergence.levels(None, 1e-3, 100, 1) == ([("finer 1", None)], "finer")
    assert convergence.levels(None, 1e-3, 100, 0) == ([("finer 0", None)], "finer")

    folders = {name: tmp_path / name for name in ("main", "level0", "level1")}
    for name, direction in (("main", None), ("level0", "finer"), ("level1", "coarser")):
        folders[name].mkdir()
        write_json(folders[name] / "results.json", {"convergence_direction": direction, "mesh": {"nodes": 1}})
    main = jobs.Job({}, {}, "main", folders["main"], None, str(tmp_path))
    levels = [jobs.Job({}, {}, n, folders[n], None, str(tmp_path)) for n in ("level0", "level1")]
    jobs.attach_convergence(main, levels)
    written = jobs.finished(folders["main"])[1]["convergence"]
    assert "opposite directions" in written["error"]


def test_a_comparisons_report_says_where_its_mesh_errors_are(tmp_path):
    """The verdict promises brackets only where an output has an estimate; a design whose check could not be
    made gets a line saying why (it was left out without a word); a check against finer meshes is labelled so."""
    from types import SimpleNamespace

    from flexdesign.io.output import write_json
    from flexdesign.report import compare_report

    quantity = {"unit": "Hz", "values": [100.0, 100.5, 100.6], "estimated_relative_error": 0.001, "converged": True,
                "extrapolated": None}
    checks = {"a": {"reported_level": 0, "levels": [{"dofs": 10}, {"dofs": 20}, {"dofs": 40}], "method": "Richardson",
                    "criterion": "estimated relative error < 1%",
                    "quantities": {"mode_1_frequency": quantity}},
              "b": {"error": "analysis.convergence: no mesh finer than 9 nodes (a test's)"}}
    for d, check in checks.items():
        (tmp_path / "points" / d).mkdir(parents=True)
        write_json(tmp_path / "points" / d / "results.json", {"convergence": check})
    result = SimpleNamespace(nominal=None, pairs=[{"sweep": None, "rows": {d: {"key": d, "status": "ok"}
                                                                            for d in checks}}])
    text = "\n".join(compare_report.convergence_lines(result, ["a", "b"], tmp_path))
    assert "| quantity | reported | finer | finest |" in text and "DOFs 10 / 20 / 40" in text
    assert "### b (`points/b`): no convergence estimate" in text and "no mesh finer than 9 nodes" in text
    comp = SimpleNamespace(pipeline=SimpleNamespace(analysis=SimpleNamespace(convergence=True)))
    no_estimates = [{"errors": {"a": None, "b": None}}]
    assert "in brackets" not in compare_report._convergence_sentence(comp, no_estimates)
    sentence = compare_report._convergence_sentence(comp, [{"errors": {"a": 0.01, "b": None}}])
    assert "in brackets" in sentence and "none for b" in sentence


def test_a_comparisons_outputs_get_their_mesh_error_from_the_levels(tmp_path):
    """Each verdict output's estimated mesh error: the output evaluated on the final point's convergence levels and
    Richardson'd - here 100, 100.5, 100.6 at h halving (DOFs x8), whose extrapolation 100.625 puts the reported
    (coarsest, checked against finer) value 0.621 % off; a label has none, failed levels give none."""
    from flexdesign.io.output import write_json
    from flexdesign.studies import compare, jobs

    def point(name, mass, dofs, direction=None):
        (tmp_path / name).mkdir()
        results = {"mass_kg": mass, "label": "rx", "mesh": {"dofs": dofs, "nodes": dofs // 3, "size_m": 1e-3}}
        write_json(tmp_path / name / "results.json", {**results, **({"convergence_direction": direction}
                                                                    if direction else {})})
        return jobs.Job({}, {}, name, tmp_path / name, None, str(tmp_path))

    main, finest, finer = point("main", 100.0, 10), point("l0", 100.6, 640, "finer"), point("l1", 100.5, 80, "finer")
    errors = compare.output_errors({"m": "mass_kg", "l": "label"}, main, [finest, finer])
    assert errors == {"m_error": pytest.approx(0.625 / 100.625, rel=1e-9)}
    # an output already named m_error keeps its own column
    assert set(jobs.output_errors({"m": "mass_kg", "m_error": "mass_kg"}, main, [finest, finer])) == {"m_error_error"}
    write_json(tmp_path / "l1" / "error.json", {"status": "failed", "error": "x"})
    (tmp_path / "l1" / "results.json").unlink()
    assert compare.output_errors({"m": "mass_kg"}, main, [finest, finer]) == {}


def test_a_studys_paper_table_brackets_each_figures_mesh_error():
    """The main job's first table: each FE output with its mesh error where the point has one (a loop figure none),
    a sentence saying what the brackets are; no sentence where no row has one."""
    from types import SimpleNamespace

    from flexdesign.report.study_report import paper_table

    study = SimpleNamespace(report={"paper": {"f1": 173.2, "settle": 0.2}}, outputs={"f1": "modes.0.frequency_hz",
                                                                                     "settle": "metrics.x"})
    rows = [{"status": "ok", "key": "abcdef12", "label": "a", "f1": 176.8, "f1_error": 5.6e-5, "settle": 0.13},
            {"status": "ok", "key": "0123abcd", "label": "b", "f1": 78.2, "f1_error": 3.5, "settle": 0.12}]
    text = "\n".join(paper_table(study, rows))
    assert "Mesh-convergence estimates in brackets" in text
    assert "| 176.8 (±0.0056 %) |" in text and "| 78.2 (±350 %) |" in text and "| 0.13 |" in text
    assert "in brackets" not in "\n".join(paper_table(study, [{k: v for k, v in r.items() if not k.endswith("_error")}
                                                              for r in rows]))


def test_a_study_extends_another_in_its_folder(tmp_path):
    """The shipped SAO study is the COBYLA design study's problem with another [optimize] method: the tables merged
    key by key; an extends out of the folder or in a cycle is refused naming the key."""
    from flexdesign.inputs import study as study_inputs

    studies_dir = Path(__file__).resolve().parent.parent / "studies"
    cobyla, sao = (study_inputs.load(studies_dir / f) for f in ("li2021_design.toml", "li2021_design_sao.toml"))
    assert (cobyla.optimize.method, sao.optimize.method) == ("COBYLA", "SAO")
    assert sao.optimize.max_evaluations == 12 and sao.optimize.starts == cobyla.optimize.starts == 2
    assert sao.parameters == cobyla.parameters and sao.constraints == cobyla.constraints
    assert sao.optimize.start == cobyla.optimize.start and sao.outputs == cobyla.outputs
    (tmp_path / "a.toml").write_text('extends = "b.toml"\n')
    (tmp_path / "b.toml").write_text('extends = "a.toml"\n')
    with pytest.raises(InputError, match="^extends: .* extends itself"):
        study_inputs.load(tmp_path / "a.toml")
    (tmp_path / "c.toml").write_text(f'extends = "{studies_dir / "li2021_design.toml"}"\n')
    with pytest.raises(InputError, match="^extends: .*allowed a study file in the same folder"):
        study_inputs.load(tmp_path / "c.toml")
