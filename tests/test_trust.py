"""Nothing lost, nothing silent, nothing unbounded (issue 26): each case a user or a hostile input met on the
0.5.0 main, as a test.  Verbs run in-process through ``main`` where they are quick, in a child process where
a kill or a closed pipe is the point."""

import json
import os
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pytest

from flexdesign.cli import main
from flexdesign.errors import InputError

ROOT = Path(__file__).resolve().parent.parent
GEOMETRY = ROOT / "geometry"
STEP = ROOT / "examples" / "li2021_step_1.toml"

CANTILEVER = """
kind = "box"
material = "steel_431"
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
[[load]]
reference = "tip"
force = ["0 N", "0 N", "-1 N"]
"""


def _cli(*args, cwd=ROOT, timeout=120, **kw):
    return subprocess.run([sys.executable, "-m", "flexdesign", *map(str, args)], cwd=cwd, capture_output=True,
                          text=True, timeout=timeout, **kw)


def _study(tmp_path, parameters='limb_angle = ["5 deg"]', outputs='R = "analytic.amplification_uniform_limbs.fe"',
           extra="", name="s.toml"):
    path = tmp_path / name
    path.write_text(f'base = "{GEOMETRY / "bridge_lever.toml"}"\n{extra}\n[parameters]\n{parameters}\n'
                    f'[outputs]\n{outputs}\n[analysis]\nmodes = 1\n')
    return path


# -- data loss ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("verb", ["analyze", "simulate", "study", "tolerance", "rom.vtu", "rom.bode"])
def test_an_out_folder_of_the_users_is_refused_and_kept(verb, tmp_path, capsys):
    """`--out scratch` on a folder holding the user's notes deleted them ("replaced as a whole")."""
    scratch = tmp_path / "scratch"
    scratch.mkdir()
    (scratch / "notes.txt").write_text("mine")
    part = tmp_path / "part.toml"
    part.write_text(CANTILEVER)
    args = {"analyze": ["analyze", part, "--out", scratch],
            "simulate": ["simulate", STEP, "--out", scratch],
            "study": ["study", _study(tmp_path), "--out", scratch],
            "tolerance": ["tolerance", GEOMETRY / "li2021_stage.toml", "--out", scratch],
            "rom.vtu": ["rom", part, "--out", tmp_path / "r.npz", "--vtu", scratch],
            "rom.bode": ["rom", part, "--out", tmp_path / "r.npz", "--bode", scratch]}[verb]
    t0 = time.perf_counter()
    assert main(list(map(str, args))) == 2
    err = capsys.readouterr().err
    assert "holds files flexdesign did not write (notes.txt)" in err and err.count("\n") == 1
    assert (scratch / "notes.txt").read_text() == "mine" and time.perf_counter() - t0 < 10


def test_the_working_folder_is_refused_as_out(tmp_path, capsys):
    part = tmp_path / "part.toml"
    part.write_text(CANTILEVER)
    run = _cli("analyze", part, "--out", ".", cwd=tmp_path)
    assert run.returncode == 2 and "is the working folder" in run.stderr and part.exists()


def test_an_earlier_result_is_replaced_but_a_foreign_file_in_it_is_not(tmp_path, capsys):
    part, out = tmp_path / "part.toml", tmp_path / "out"
    part.write_text(CANTILEVER)
    assert main(["analyze", str(part), "--out", str(out), "--modes", "1", "--no-pictures"]) == 0
    assert (out / ".flexdesign-output.json").is_file()
    assert main(["analyze", str(part), "--out", str(out), "--modes", "1", "--no-pictures"]) == 0  # its own: replaced
    (out / "my_plot.py").write_text("x")
    assert main(["analyze", str(part), "--out", str(out), "--modes", "1", "--no-pictures"]) == 2
    assert "my_plot.py" in capsys.readouterr().err and (out / "my_plot.py").exists()


def test_what_a_killed_run_left_is_cleaned_and_its_previous_result_put_back(tmp_path, capsys):
    """SIGKILL mid-replacement left .I01.tmp-PID-x (a partial result) or .I02.old-PID-x/previous (the whole
    previous result) beside --out, never cleaned."""
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    partial = tmp_path / f".I01.tmp-{dead.pid}-abc"
    partial.mkdir()
    (partial / "results.json").write_text("{}")
    aside = tmp_path / f".I02.old-{dead.pid}-def" / "previous"
    aside.mkdir(parents=True)
    (aside / "results.json").write_text('{"kept": 1}')
    (aside / ".flexdesign-output.json").write_text(json.dumps({"verb": "analyze", "files": ["results.json"]}))
    live = tmp_path / f".I03.tmp-{os.getpid()}-ghi"  # a run still going: not touched
    live.mkdir()
    part = tmp_path / "part.toml"
    part.write_text(CANTILEVER)
    for name in ("I01", "I02", "I03"):
        main(["analyze", str(part), "--out", str(tmp_path / name), "--modes", "0", "--no-pictures"])
    err = capsys.readouterr().err
    assert not partial.exists() and live.exists()
    assert "its previous result is back in place" in err
    assert not (tmp_path / f".I02.old-{dead.pid}-def").exists()


def test_a_killed_cache_write_leaves_nothing_the_next_write_keeps(tmp_path):
    from flexdesign.io.cache import Cache

    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    stale = tmp_path / f".superelement-k.abc-{dead.pid}.tmp"
    stale.write_bytes(b"")
    Cache(tmp_path).put("k2", {"a": np.ones(2)}, {})
    assert not stale.exists() and Cache(tmp_path).get("k2")[0]["a"].tolist() == [1.0, 1.0]


def test_two_processes_on_one_cache_key_compute_it_once(tmp_path):
    """The second waits on the first's lock and reads its entry."""
    script = (
        "import sys, time, numpy as np\nfrom flexdesign.io.cache import Cache\nc = Cache(sys.argv[1])\n"
        "with c.computing('k'):\n    hit = c.get('k')\n    if hit is None:\n        time.sleep(1.0)\n"
        "        c.put('k', {'a': np.ones(1)}, {})\n        print('computed')\n    else:\n        print('cached')\n")
    runs = [subprocess.Popen([sys.executable, "-c", script, str(tmp_path)], stdout=subprocess.PIPE, text=True)
            for _ in range(2)]
    said = sorted(r.communicate(timeout=60)[0].strip() for r in runs)
    assert said == ["cached", "computed"]


def _children(pid: int) -> list[int]:
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            out.append(int(stat.parent.name))
    return out


def test_a_studys_workers_die_with_it(tmp_path):
    """SIGKILL of the study left its spawned worker alive (> 90 s), writing points after its parent died."""
    path = _study(tmp_path, parameters='limb_angle = ["5 deg", "6 deg", "7 deg", "8 deg", "9 deg", "10 deg"]')
    study = subprocess.Popen([sys.executable, "-m", "flexdesign", "study", str(path), "--out", str(tmp_path / "o"),
                              "--workers", "1", "-q"], cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 60
    workers = []
    while time.time() < deadline and not (tmp_path / "o" / "points").is_dir():
        time.sleep(0.2)
    time.sleep(1.0)
    workers = _children(study.pid)
    assert workers, "no worker started"
    study.send_signal(signal.SIGKILL)
    study.wait()
    deadline = time.time() + 15
    while time.time() < deadline and any(Path(f"/proc/{w}").exists() and
                                         "Z" not in Path(f"/proc/{w}/stat").read_text().rsplit(")", 1)[1][:3]
                                         for w in workers if Path(f"/proc/{w}/stat").exists()):
        time.sleep(0.3)
    alive = [w for w in workers if Path(f"/proc/{w}/stat").exists()
             and "Z" not in Path(f"/proc/{w}/stat").read_text().rsplit(")", 1)[1][:3]]
    assert not alive, f"workers {alive} outlived their study"


# -- silent figures -------------------------------------------------------------------------------------------
@pytest.mark.parametrize("expression, why", [
    ("R / 0", "divides by 0"), ("9**9**9", "no finite value"), ("9 ** 9 ** 9 ** 9", "no finite value"),
    ("modes.99.frequency_hz", "asks for mode index 99"), ("no.such.results.key", "results.json has no key 'no'"),
    ("R.__class__.__mro__", "is not a key path")])
def test_an_output_that_cannot_exist_is_refused_at_load(expression, why, tmp_path, capsys):
    path = _study(tmp_path, outputs=f'R = "analytic.amplification_uniform_limbs.fe"\nQ = "{expression}"')
    assert main(["study", str(path), "--check"]) == 2
    err = capsys.readouterr().err
    assert why in err and "outputs." in err and err.count("\n") == 1


def test_a_value_that_cannot_be_computed_is_nan_with_its_reason_and_fails_the_point(tmp_path, capsys):
    outputs = 'R = "analytic.amplification_uniform_limbs.fe"\nQ = "R / (R - R)"\nP = "R ** 1e308"'
    assert main(["study", str(_study(tmp_path, outputs=outputs)), "--out", str(tmp_path / "o"), "-q"]) == 3
    row = (tmp_path / "o" / "results.csv").read_text().splitlines()[1]
    assert ",failed," in row and ",nan,inf," in row
    assert "outputs.Q: division by zero; outputs.P: overflow" in row
    allowed = _study(tmp_path, outputs=outputs, extra="allow_missing = true", name="a.toml")
    assert main(["study", str(allowed), "--out", str(tmp_path / "a"), "-q"]) == 0
    assert ",ok," in (tmp_path / "a" / "results.csv").read_text()


@pytest.mark.parametrize("parameters, extra, message", [
    ('limb_angel = ["5 deg"]', "", "bridge_lever has no parameter 'limb_angel' (did you mean 'limb_angle'?)"),
    ('limb_angle = []', "", "parameters.limb_angle: got an empty list (allowed a list of one or more values)"),
    ('limb_angle = ["5 deg"]', '[set]\n"mesh.sise" = "1 mm"', "[mesh] has no parameter 'sise' (did you mean 'size'?)"),
    ('limb_angle = ["5 deg", "6 deg"]', '[sample]\nmethod = "lhs"\nn = 4\n[optimize]\nminimize = "R"',
     "allowed [sample] or [optimize], not both")])
def test_study_mistakes_are_found_at_load(parameters, extra, message, tmp_path, capsys):
    path = _study(tmp_path, parameters=parameters, extra=extra)
    t0 = time.perf_counter()
    assert main(["study", str(path), "--out", str(tmp_path / "o")]) == 2
    assert message in capsys.readouterr().err and time.perf_counter() - t0 < 10
    assert not (tmp_path / "o").exists()


def test_a_discrete_time_of_zero_is_refused_before_the_fe(tmp_path, capsys):
    t0 = time.perf_counter()
    assert main(["rom", str(GEOMETRY / "bridge_lever.toml"), "--out", str(tmp_path / "r.npz"), "--discrete", "0 s"]) == 2
    assert "--discrete" in capsys.readouterr().err and time.perf_counter() - t0 < 3


def test_a_trajectory_table_shorter_than_the_run_is_refused(tmp_path):
    from flexdesign.sim.experiment import simulate
    from flexdesign.inputs import simulation as simspec

    t = np.linspace(0, 0.1, 11)
    np.savetxt(tmp_path / "ref.csv", np.column_stack([t, 1e-6 + 0 * t, 0 * t, 0 * t]), delimiter=",",
               header="t,z,rx,ry", comments="")
    (tmp_path / "empty.csv").write_text("t,z,rx,ry\n")
    base = {"plant": "li2021", "duration": "0.2 s", "windows": ["0 s", "0.2 s"]}
    with pytest.raises(InputError, match=r"spans 0 .. 0.1 s but the run lasts 0 .. 0.2 s"):
        simulate(simspec.parse({**base, "trajectory": {"type": "csv", "file": "ref.csv"}}, source_dir=tmp_path))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # numpy's "input contained no data" is the tool's own line instead
        with pytest.raises(InputError, match="trajectory.file"):
            simulate(simspec.parse({**base, "trajectory": {"type": "csv", "file": "empty.csv"}}, source_dir=tmp_path))


def test_a_comparison_summary_names_the_worst_sample(tmp_path):
    """One scatter sample had a safety factor of 0.967 and no summary showed it."""
    from types import SimpleNamespace

    from flexdesign.report.compare_report import tolerance_lines
    from flexdesign.studies.tolerance import summarise

    rows = [{"status": "ok", "key": f"s{k}", "safety_factor": v, "tilt": t}
            for k, (v, t) in enumerate([(1.9, 0.7), (1.8, 0.75), (0.967, 0.72), (1.85, 0.71), (1.7, 0.9)])]
    stats = summarise(rows, ["safety_factor", "tilt"], {"safety_factor": +1})
    assert stats["safety_factor"]["worst"] == 0.967 and stats["safety_factor"]["worst_key"] == "s2"
    assert stats["tilt"]["worst_key"] == "s4"  # no sense: the farthest from the median
    comp = SimpleNamespace(samples=5, seed=1, designs=[], tolerance_outputs=["tilt"], verdict={"safety_factor": +1},
                           tolerance_method="monte-carlo")
    text = "\n".join(tolerance_lines(comp, SimpleNamespace(tolerance={"notch": stats}), ["notch"]))
    assert "| `safety_factor` | notch |" in text and "0.967" in text and "`s2`" in text


def test_no_library_warning_reaches_stderr(tmp_path):
    """Sobol's balance warning becomes the tool's own line; matplotlib's "mkdir -p failed" never shows, even
    with an unwritable cache folder."""
    from flexdesign.studies import plan
    from flexdesign.studies.run import load

    path = _study(tmp_path, parameters='limb_angle = {low = "5 deg", high = "30 deg"}', extra='[sample]\nmethod = "sobol"\nn = 5')
    notes = []
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert len(plan.points(load(path), notes.append)) == 5
    assert any("balanced at a power of two" in n for n in notes)
    part = tmp_path / "part.toml"
    part.write_text(CANTILEVER)
    env = {**os.environ, "FLEXDESIGN_CACHE": str(part / "under_a_file"), "MPLCONFIGDIR": ""}
    run = _cli("show", part, "--out", tmp_path / "p.png", env=env)
    assert run.returncode == 0 and "mkdir" not in run.stderr and "Warning" not in run.stderr, run.stderr


def test_the_same_file_gives_the_same_mesh(tmp_path):
    """The quasi-structured mesher moved nodes by up to 2e-8 m from run to run (notch guider)."""
    env = {**os.environ, "FLEXDESIGN_CACHE": str(tmp_path / "cache")}
    for name in ("notch_guider", "parallelogram_notch"):
        meshes = []
        for k in range(2):
            out = tmp_path / f"{name}{k}.inp"
            assert _cli("mesh", GEOMETRY / f"{name}.toml", "--out", out, "-q", env=env).returncode == 0
            meshes.append(out.read_bytes())
        assert meshes[0] == meshes[1], name


# -- unbounded work -------------------------------------------------------------------------------------------
def test_a_huge_grid_is_refused_before_any_work(tmp_path, capsys):
    values = ", ".join(f'"{5 + k * 0.01:.2f} deg"' for k in range(1000))
    thick = ", ".join(f'"{0.8 + k * 1e-4:.4f} mm"' for k in range(1000))
    path = _study(tmp_path, parameters=f"limb_angle = [{values}]\nlimb_thickness = [{thick}]",
                  extra='[sample]\nmethod = "grid"')
    t0 = time.perf_counter()
    assert main(["study", str(path), "--check"]) == 2
    assert "the grid has 1000000 points (allowed at most 100000" in capsys.readouterr().err
    assert time.perf_counter() - t0 < 5


def test_workers_are_capped_at_the_cores():
    from flexdesign.studies.executors import local_workers

    said = []
    n = local_workers(1000, 1, said.append)
    assert n == len(os.sched_getaffinity(0)) and "running" in said[0]


def test_a_cutoff_beyond_the_model_is_refused_at_once(tmp_path, capsys):
    t0 = time.perf_counter()
    assert main(["rom", str(GEOMETRY / "cantilever.toml"), "--out", str(tmp_path / "r.npz"), "--cutoff-hz", "1e12"]) == 2
    assert "400 fixed-interface modes" in capsys.readouterr().err and time.perf_counter() - t0 < 30


# -- exit codes and messages ----------------------------------------------------------------------------------
def test_a_file_that_is_not_a_rom_is_bad_input(tmp_path, capsys):
    from flexdesign.rom.model import load

    good = tmp_path / "good.npz"
    assert main(["rom", str(GEOMETRY / "cantilever.toml"), "--out", str(good), "--modes", "2", "-q"]) == 0
    (tmp_path / "trunc.npz").write_bytes(good.read_bytes()[:2000])
    (tmp_path / "rand.npz").write_bytes(np.random.default_rng(1).bytes(300))
    with np.load(good) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["K"] = arrays["K"].copy()
    arrays["K"][0, 0] = np.nan
    np.savez(tmp_path / "nan.npz", **arrays)
    for name in ("trunc", "rand", "nan"):
        with pytest.raises(InputError, match="is not a flexdesign ROM file") as caught:
            load(tmp_path / f"{name}.npz")
        assert "allow_pickle" not in str(caught.value)
    sim = tmp_path / "sim.toml"
    sim.write_text(STEP.read_text().replace('plant = "li2021"', f'plant = "{tmp_path / "trunc.npz"}"'))
    assert main(["simulate", str(sim), "--check"]) == 2
    assert "not a flexdesign ROM file" in capsys.readouterr().err


def test_a_closed_pipe_is_a_quiet_exit():
    run = subprocess.run(f"{sys.executable} -m flexdesign schema | head -1", shell=True, cwd=ROOT,
                         capture_output=True, text=True, timeout=60)
    assert run.stderr == "" and run.stdout


def test_results_keys_hold_every_key_an_analysis_writes(tmp_path):
    """Study outputs are checked at load against analysis.results.KEYS: a key an analysis writes but KEYS
    lacks would refuse a valid output."""
    from flexdesign.studies.jobs import point_keys

    part = tmp_path / "part.toml"
    part.write_text(CANTILEVER)
    assert main(["analyze", str(part), "--out", str(tmp_path / "o"), "--modes", "2", "--no-pictures", "-q"]) == 0
    written = set(json.loads((tmp_path / "o" / "results.json").read_text()))
    assert written <= point_keys(), written - point_keys()
