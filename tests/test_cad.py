"""CAD out: STEP re-imported by OpenCASCADE has the mesh's volume and box, DXF plans re-read by ezdxf have the plan's
area, and a part exported and analysed again as kind = "step" has the stiffness it had."""

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from flexdesign import inputs
from flexdesign.analysis.analyze import analyze
from flexdesign.cli import main
from flexdesign.errors import InputError
from flexdesign.geometry import cad_export as cad
from flexdesign.geometry.gmsh_mesh import session

sys.path.insert(0, str(Path(__file__).parent))
from test_stage_kinds import SMALL_STAGE, toml_text  # noqa: E402

HINGE = """kind = "notch_hinge"
material = "al_7075_t6"
profile = "circular"
radius = "2 mm"
thickness = "1 mm"
width = "2 mm"
"""
LEVER = """kind = "bridge_lever"
material = "al_7075_t6"
limb_length = "8 mm"
limb_angle = "10 deg"
limb_thickness = "1 mm"
width = "3 mm"
hinge = "leaf"
drive = "both_ends"
"""


def step_solids(path):
    """(volume m^3, box m, solids) of a STEP file as OpenCASCADE reads it back."""
    with session("read") as gmsh:
        gmsh.option.setString("Geometry.OCCTargetUnit", "MM")
        solids = [t for d, t in gmsh.model.occ.importShapes(str(path)) if d == 3]
        gmsh.model.occ.synchronize()
        volume = sum(gmsh.model.occ.getMass(3, t) for t in solids) * 1e-9
        box = np.array(gmsh.model.getBoundingBox(-1, -1)) * 1e-3
    return volume, box, len(solids)


def dxf_area(path) -> dict:
    """Area (m^2) per layer of a DXF's closed polylines, holes (loops inside an odd number of others) subtracted."""
    import ezdxf
    from ezdxf import path as dxf_path
    from matplotlib.path import Path as Polygon

    areas = {}
    loops = {}
    for e in ezdxf.readfile(path).modelspace().query("LWPOLYLINE"):
        assert e.closed
        pts = np.array([(v.x, v.y) for v in dxf_path.make_path(e).flattening(1e-5)])
        loops.setdefault(e.dxf.layer, []).append(pts)
    for layer, rings in loops.items():
        total = 0.0
        for i, ring in enumerate(rings):
            area = 0.5 * abs(np.sum(ring[:, 0] * np.roll(ring[:, 1], -1) - np.roll(ring[:, 0], -1) * ring[:, 1]))
            depth = sum(Polygon(other).contains_point(ring[0]) for j, other in enumerate(rings) if j != i)
            total += area if depth % 2 == 0 else -area
        areas[layer] = total * 1e-6
    return areas


def export(tmp_path, text: str, out: str, name: str = "part.toml", parts=None):
    path = tmp_path / name
    path.write_text(text)
    return cad.export(inputs.load(path), tmp_path / out, parts)


NOTCHED_PARALLELOGRAM = """kind = "parallelogram"
material = "al_7075_t6"
links = "notch"
length = "20 mm"
thickness = "3 mm"
leaf_spacing = "12 mm"
width = "6 mm"
hinge_radius = "1.5 mm"
hinge_thickness = "0.5 mm"
"""


# the notched parallelogram: its links' faces came clockwise, the blocks' counter-clockwise, and the plan's union
# left four faces (a DXF of four touching profiles) until every face was turned to face +z
@pytest.mark.parametrize("text, thickness", [(HINGE, 2e-3), (LEVER, 3e-3), (NOTCHED_PARALLELOGRAM, 6e-3)])
def test_step_and_dxf_hold_the_meshed_part(tmp_path, text, thickness):
    written = export(tmp_path, text, "part.step")
    mesh_volume = written["parts"]["part"]["mesh_volume_m3"]
    volume, box, solids = step_solids(tmp_path / "part.step")
    assert solids == 1 and volume == pytest.approx(mesh_volume, rel=5e-3)
    assert np.abs(box - np.array(written["box_m"])).max() < 1e-6
    export(tmp_path, text, "plan.dxf")
    (layer, area), = dxf_area(tmp_path / "plan.dxf").items()
    assert f"THICKNESS_{thickness * 1e3:g}MM" in layer
    assert area == pytest.approx(mesh_volume / thickness, rel=5e-3)


ROUND_TRIP = {  # the same supports and reference point in both models, at faces a box can pick
    "hinge": (HINGE, "base_end", "tip_end", ["-7 mm", "-3 mm", "-1 mm", "-7 mm", "3 mm", "3 mm"],
              ["7 mm", "-3 mm", "-1 mm", "7 mm", "3 mm", "3 mm"], ["7 mm", "0 mm", "1 mm"], "0.5 mm"),
}


def test_a_hinge_exported_and_analysed_again_keeps_its_stiffness(tmp_path):
    """export -> kind = "step" (tet10 at 0.5 mm, the neck 1 mm) -> analyze: the tip's six stiffnesses against the
    hex20 model's within 1 % (measured 0.07-0.84 %; the hinge's own rz 0.22 %)."""
    text, fixed, loaded, fixed_box, loaded_box, point, size = ROUND_TRIP["hinge"]
    attach = (f'[[fix]]\nregion = "{fixed}"\n[[reference]]\nname = "tip"\nregion = "{loaded}"\ncoupling = "rigid"\n'
              f'point = {json.dumps(point)}\n')
    own = tmp_path / "hinge.toml"
    own.write_text(text + attach)
    cad.export(inputs.load(own), tmp_path / "hinge.step")
    step = tmp_path / "hinge_step.toml"
    step.write_text(f'kind = "step"\nmaterial = "al_7075_t6"\nfile = "hinge.step"\n[mesh]\nsize = "{size}"\n'
                    f'[[region]]\nname = "{fixed}"\nbox = {json.dumps(fixed_box)}\n'
                    f'[[region]]\nname = "{loaded}"\nbox = {json.dumps(loaded_box)}\n' + attach)
    a, b = (analyze(inputs.load(f), n_modes=0).results["references"]["tip"]["stiffness"] for f in (own, step))
    ratios = [b[i][i] / a[i][i] - 1 for i in range(6)]
    print("hinge round trip, stiffness ratios - 1:", ratios)
    assert max(abs(r) for r in ratios) < 0.01, ratios


def test_a_stage_exports_every_part_placed_and_each_alone(tmp_path):
    stage = {**SMALL_STAGE, "mesh": {"size": "1.2 mm"}}
    written = export(tmp_path, toml_text(stage), "stage.step", "stage.toml", tmp_path / "parts")
    volume, box, solids = step_solids(tmp_path / "stage.step")
    assert solids == 3 + 3  # three struts of the notch guider (its boss is lumped), three levers
    assert volume == pytest.approx(sum(p["mesh_volume_m3"] for p in written["parts"].values()), rel=5e-3)
    for name, p in written["parts"].items():
        v, _, _ = step_solids(p["file"])
        assert v == pytest.approx(p["mesh_volume_m3"], rel=5e-3), name


def test_export_refuses_what_it_cannot_draw(tmp_path, capsys):
    (tmp_path / "box.toml").write_text('kind = "box"\nmaterial = "steel"\nlength = "10 mm"\nwidth = "2 mm"\n'
                                       'height = "2 mm"\n')
    with pytest.raises(InputError, match="export: a DXF is the plan of an extruded kind"):
        cad.export(inputs.load(tmp_path / "box.toml"), tmp_path / "box.dxf")
    assert not (tmp_path / "box.dxf").exists()
    assert main(["export", str(tmp_path / "box.toml"), "--out", str(tmp_path / "box.igs")]) == 2
    assert "--out: got 'box.igs'" in capsys.readouterr().err
    assert main(["export", str(tmp_path / "box.toml"), "--out", str(tmp_path / "box.step"), "--parts",
                 str(tmp_path / "box.toml")]) == 2
    assert "--parts: " in capsys.readouterr().err
    assert main(["export", str(tmp_path / "box.toml"), "--out", str(tmp_path / "box.step")]) in (0, None)
    volume, _, _ = step_solids(tmp_path / "box.step")
    assert volume == pytest.approx(10 * 2 * 2 * 1e-9, rel=1e-9)


def test_a_lever_exported_and_analysed_again_keeps_its_stiffness(tmp_path):
    """The lever held at both input ends and its bottom face, its top face a rigid reference: export -> kind =
    "step" (tet10 at 0.4 mm, the limbs 1 mm) -> analyze, the reference's six stiffnesses within 1 % of the hex20's."""
    written = export(tmp_path, LEVER, "lever.step")
    x0, y0, z0, x1, y1, z1 = (v * 1e3 for v in written["box_m"])
    planes = {"input_left_end": [x0, y0, z0, x0, y1, z1], "input_right_end": [x1, y0, z0, x1, y1, z1],
              "output_bottom_face": [x0, y0, z0, x1, y0, z1], "output_top_face": [x0, y1, z0, x1, y1, z1]}
    # the lever kind's own rigid references at its ends and top, given again (the STEP has none), held at the ends
    refs = {"input_left": ("input_left_end", [x0, 0.0]), "input_right": ("input_right_end", [x1, 0.0]),
            "output": ("output_top_face", [0.0, y1])}
    attach = '[[fix]]\nregion = "output_bottom_face"\n'
    for name, (region, (x, y)) in refs.items():
        attach += (f'[[reference]]\nname = "{name}"\nregion = "{region}"\ncoupling = "rigid"\n'
                   f'point = ["{x} mm", "{y} mm", "{(z0 + z1) / 2} mm"]\n')
        if name != "output":
            attach += f'[[fix]]\nreference = "{name}"\n'
    own = tmp_path / "lever.toml"
    own.write_text(LEVER + attach)
    step = tmp_path / "lever_step.toml"
    step.write_text('kind = "step"\nmaterial = "al_7075_t6"\nfile = "lever.step"\n[mesh]\nsize = "0.4 mm"\n'
                    + "".join(f'[[region]]\nname = "{n}"\nbox = {json.dumps([f"{v} mm" for v in b])}\n'
                              for n, b in planes.items()) + attach)
    a, b = (analyze(inputs.load(f), n_modes=0).results["references"]["output"]["stiffness"] for f in (own, step))
    ratios = [b[i][i] / a[i][i] - 1 for i in range(6)]
    print("lever round trip, stiffness ratios - 1:", ratios)
    assert max(abs(r) for r in ratios) < 0.01, ratios
