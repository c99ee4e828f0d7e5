"""Hostile input: seeded variants of the shipped files through `flexdesign mesh` (benchmarks/fuzz.py runs a
thousand), every plausible notch hinge meshing, the gmsh watchdog, per-point time limits and retries, and no
files written outside --out and the cache."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from flexdesign import geometry, inputs
from flexdesign.fe.quality import check_elements
from flexdesign.io.fuzz import run_one, variants

ROOT = Path(__file__).resolve().parent.parent
FAST = [ROOT / "geometry" / f"{name}.toml" for name in ("cantilever", "circular_hinge", "parallelogram", "bridge_lever",
                                                         "notch_guider", "diaphragm_arc", "filleted_hinge")]


def test_seeded_variants_end_in_one_line_errors_or_meshes(tmp_path):
    from concurrent.futures import ThreadPoolExecutor

    todo = variants(FAST, 14, seed=7)
    with ThreadPoolExecutor(2) as pool:
        outcomes = list(pool.map(lambda v: run_one(*v, tmp_path, 60.0, source_dir=ROOT / "geometry"), todo))
    bad = [(o.variant, o.what, o.status, o.message) for o in outcomes if o.status not in ("error", "ok")]
    assert not bad
    assert any(o.status == "error" for o in outcomes)


@pytest.mark.parametrize("profile, ratios", [("circular", (0.25, 0.5, 1, 1.5, 2, 2.5, 3, 5, 10, 20)),
                                             ("elliptical", (0.5, 2, 10)), ("corner_filleted", (0.5, 2, 10))])
def test_every_plausible_notch_hinge_meshes(profile, ratios):
    """t = 0.5 mm, R (or the semi-axis, or half the length) from t/4 to 20 t: every one a valid mesh (R = 1 and
    1.25 mm folded before: the structured plan's cusp where the arc meets the blocks)."""
    t = 0.5
    for ratio in ratios:
        d = {"kind": "notch_hinge", "material": "steel", "profile": profile, "thickness": f"{t} mm", "width": "5 mm"}
        if profile == "circular":
            d["radius"] = f"{ratio * t} mm"
        elif profile == "elliptical":
            d |= {"semi_axis_x": f"{ratio * t} mm", "semi_axis_y": f"{ratio * t / 2} mm"}
        else:
            d |= {"length": f"{2 * ratio * t} mm", "fillet_radius": f"{ratio * t / 2} mm"}
        assert check_elements(geometry.build(inputs.parse(d)).mesh) > 0, (profile, ratio)


def _flexdesign(*args, env=None, cwd=None, timeout=120):
    return subprocess.run([sys.executable, "-m", "flexdesign", *args], capture_output=True, text=True,
                          env={**os.environ, **(env or {})}, cwd=cwd, timeout=timeout)


def test_a_mesh_past_its_time_limit_is_one_line_naming_the_part(tmp_path):
    run = _flexdesign("mesh", str(ROOT / "geometry" / "diaphragm_arc.toml"), "--out", str(tmp_path / "d.vtu"),
                      env={"FLEXDESIGN_MESH_TIME_LIMIT": "0.2"})
    assert run.returncode == 2 and "Traceback" not in run.stderr
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and "diaphragm_guider" in lines[0] and "did not finish within 0 s" in lines[0]
    assert not (tmp_path / "d.vtu").exists()


def test_point_timeout_fails_the_point_and_retry_failed_computes_it_again(tmp_path):
    study = tmp_path / "study.toml"
    study.write_text(f"""base = "{ROOT / 'geometry' / 'cantilever.toml'}"
[parameters]
height = ["5 mm"]
[outputs]
f1 = "modes.0.frequency_hz"
[analysis]
modes = 1
""")
    out = tmp_path / "out"
    first = _flexdesign("study", str(study), "--out", str(out), "--point-timeout", "0.05", "-q")
    assert first.returncode == 3, first.stderr
    errors = list((out / "points").glob("*/error.json"))
    assert len(errors) == 1 and "point-timeout" in errors[0].read_text()
    again = _flexdesign("study", str(study), "--out", str(out), "--resume", "-q")
    assert again.returncode == 3  # --resume alone keeps the failure
    retried = _flexdesign("study", str(study), "--out", str(out), "--resume", "--retry-failed", "-q")
    assert retried.returncode == 0, retried.stderr
    assert len(list((out / "points").glob("*/results.json"))) == 1 and not list((out / "points").glob("*/error.json"))


def test_nothing_is_written_outside_out_and_the_cache(tmp_path):
    home = tmp_path / "home"
    home.mkdir()
    run = _flexdesign("analyze", str(ROOT / "geometry" / "cantilever.toml"), "--out", str(tmp_path / "out"), "-q",
                      env={"HOME": str(home), "XDG_CACHE_HOME": "", "XDG_CONFIG_HOME": "", "MPLCONFIGDIR": "",
                           "FLEXDESIGN_CACHE": str(tmp_path / "cache")})
    assert run.returncode == 0, run.stderr
    written = [p for p in home.rglob("*") if p.is_file()]
    assert written == [], written
    assert (tmp_path / "out" / "pictures").is_dir()
