"""`flexdesign mesh` and `flexdesign show`; parameter sets that mesh and solve or fail cleanly."""

import numpy as np
import trimesh
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from flexdesign import inputs
from flexdesign.analysis.analyze import analyze
from flexdesign.cli import main
from flexdesign.errors import InputError

HINGE = """kind = "notch_hinge"
material = "al_7075_t6"
profile = "circular"
radius = "2 mm"
thickness = "0.4 mm"
width = "2 mm"
"""


def test_mesh_formats_and_quality_line(write_toml, tmp_path, capsys):
    path = write_toml(HINGE)
    for ext in ("vtu", "msh", "stl"):
        assert main(["mesh", str(path), "--out", str(tmp_path / f"part.{ext}")]) == 0
        out = capsys.readouterr().out
        assert "mesh quality:" in out and "worst scaled Jacobian" in out
    stl = trimesh.load(tmp_path / "part.stl")
    assert stl.is_watertight and stl.volume > 0


def test_msh_round_trip_keeps_regions_and_answers(write_toml, tmp_path):
    """Mesh written as .msh and re-read through kind = "mesh" gives the same tip stiffness."""
    path = write_toml(HINGE)
    assert main(["mesh", str(path), "--out", str(tmp_path / "hinge.msh")]) == 0
    direct = analyze(inputs.load(path), n_modes=0).results["references"]["tip"]["stiffness"]
    imported = analyze(inputs.parse({
        "kind": "mesh", "material": "al_7075_t6", "file": str(tmp_path / "hinge.msh"), "length_unit": "m",
        "fix": [{"region": "base"}],
        "reference": [{"name": "tip", "region": "tip", "coupling": "rigid", "point": ["2 mm", "0 mm", "1 mm"]}]}),
        n_modes=0).results["references"]["tip"]["stiffness"]
    np.testing.assert_allclose(np.diag(imported), np.diag(direct), rtol=1e-9)


def test_show_writes_png(write_toml, tmp_path):
    out = tmp_path / "hinge.png"
    assert main(["show", str(write_toml(HINGE)), "--out", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 10_000
    # read back: the part drawn (not blank), in frame (the outer rows and columns white), its regions coloured
    import matplotlib.colors
    import matplotlib.image

    body = matplotlib.image.imread(str(out))[60:, :, :3]  # below the title
    drawn = np.any(body < 0.9, axis=2)
    assert 0.05 < drawn.mean() < 0.8
    assert not drawn[-3:].any() and not drawn[:, :3].any()
    saturated = (body.max(axis=2) - body.min(axis=2)) > 0.25
    hues = np.unique(np.round(matplotlib.colors.rgb_to_hsv(body[saturated])[:, 0] * 12))
    assert saturated.mean() > 0.02 and len(hues) >= 2


def test_unknown_mesh_format(write_toml, tmp_path, capsys):
    assert main(["mesh", str(write_toml(HINGE)), "--out", str(tmp_path / "part.obj")]) == 2
    assert "--out: got 'part.obj' (allowed a file ending .vtu, .msh, .inp, .stl)" in capsys.readouterr().err


lengths = st.floats(min_value=-1.0, max_value=12.0, allow_nan=False)


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(profile=st.sampled_from(["circular", "corner_filleted", "elliptical", "leaf"]),
       thickness=lengths, size=lengths, length=lengths, width=lengths)
def test_random_hinges_solve_or_fail_cleanly(profile, thickness, size, length, width):
    params = {"kind": "notch_hinge", "material": "steel", "profile": profile, "thickness": f"{thickness / 10} mm",
              "width": f"{width} mm", "radius": f"{size} mm", "fillet_radius": f"{size / 4} mm",
              "length": f"{length} mm", "semi_axis_x": f"{length / 2} mm", "semi_axis_y": f"{size / 2} mm"}
    keep = {"circular": ["radius"], "corner_filleted": ["length", "fillet_radius"],
            "elliptical": ["semi_axis_x", "semi_axis_y"], "leaf": ["length"]}[profile]
    params = {k: v for k, v in params.items()
              if k not in ("radius", "fillet_radius", "length", "semi_axis_x", "semi_axis_y") or k in keep}
    try:
        r = analyze(inputs.parse(params), n_modes=1).results
    except InputError as exc:
        assert "\n" not in str(exc) and ":" in str(exc)
        return
    assert np.isfinite(r["modes"][0]["frequency_hz"]) and r["modes"][0]["frequency_hz"] > 0
    assert all(np.isfinite(v) for row in r["references"]["tip"]["compliance"] for v in row)


@settings(max_examples=8, deadline=None)
@given(length=lengths, width=lengths, height=lengths)
def test_random_boxes_solve_or_fail_cleanly(length, width, height):
    try:
        r = analyze(inputs.parse({"kind": "box", "material": "steel", "length": f"{length} mm", "width": f"{width} mm",
                                "height": f"{height} mm", "mesh": {"size": f"{max(length, width, height, 1e-3) / 3} mm"},
                                "fix": [{"region": "xmin"}]}), n_modes=1).results
    except InputError as exc:
        assert "\n" not in str(exc)
        return
    assert r["modes"][0]["frequency_hz"] > 0
