"""diaphragm_guider: annular plate against Kirchhoff, slot patterns, hex vs tet, parameter validation."""

import numpy as np
import pytest

from flexdesign import inputs
from flexdesign.analysis.analyze import analyze
from flexdesign.errors import InputError

SMALL = {"kind": "diaphragm_guider", "material": "steel", "outer_radius": "20 mm", "boss_radius": "5 mm",
         "boss_thickness": "6 mm", "rim_thickness": "6 mm", "rim_width": "4 mm"}


def _run(n_modes=0, **params):
    return analyze(inputs.parse({**SMALL, **params}), n_modes=n_modes).results


@pytest.mark.slow  # a convergence series (~40 s): make benchmark runs it
def test_annular_plate_gap_to_kirchhoff_closes_with_thickness():
    """3-D softer than Kirchhoff (shear, compliant boss and rim junctions), gap ~ t / (a - b)."""
    gaps = []
    for t in (1.0, 0.5):
        r = _run(pattern="none", thickness=f"{t} mm", mesh={"size": "2 mm"})
        a = r["analytic"]["annular_plate_z_stiffness"]
        gaps.append(1 - a["fe_over_analytic"])
    assert 0 < gaps[1] < gaps[0]
    assert 1.5 < gaps[0] / gaps[1] < 2.6  # halving t/(a-b) about halves the gap
    assert 0.06 < gaps[0] < 0.16


# the spiral pattern (~30 s) in make benchmark; the arc, the shipped stages' pattern, in the suite
@pytest.mark.parametrize("pattern", ["arc", pytest.param("spiral", marks=pytest.mark.slow)])
def test_slotted_guider_is_a_z_theta_guider(pattern):
    r = _run(n_modes=3, pattern=pattern, thickness="1 mm", beams=3, slot_width="1 mm", mesh={"size": "2 mm"})
    K = np.array(r["references"]["boss"]["stiffness"])
    kx, ky, kz = np.diag(K)[:3]
    assert kx / kz > 20 and ky / kz > 20  # in-plane translations are constrained
    assert r["modes"][0]["label"] == "z"
    assert {r["modes"][1]["label"], r["modes"][2]["label"]} == {"rx", "ry"}
    plain = _run(pattern="none", thickness="1 mm", mesh={"size": "2 mm"})
    assert kz < 0.5 * plain["references"]["boss"]["stiffness"][2][2]  # slots make it compliant


@pytest.mark.slow  # a convergence series (~40 s): make benchmark runs it
def test_hex_and_tet_meshes_agree():
    k = {}
    for element in ("hex", "tet"):
        r = _run(pattern="arc", thickness="1 mm", beams=4, slot_width="1 mm", mesh={"size": "1.5 mm", "element": element})
        k[element] = r["references"]["boss"]["stiffness"][2][2]
        assert r["mesh"]["element"] == ("hex20" if element == "hex" else "tet10")
    assert k["hex"] == pytest.approx(k["tet"], rel=0.03)


@pytest.mark.parametrize("params,message", [
    ({"boss_radius": "25 mm"}, "diaphragm_guider.boss_radius: got '25 mm' (allowed a length (m, or a string with a unit), >= 1e-06 m, <= 0.02 m: outer_radius)"),
    ({"boss_radius": "-5 mm"}, "diaphragm_guider.boss_radius: got '-5 mm' (allowed a length"),
    ({"thickness": "0 mm"}, "diaphragm_guider.thickness: got '0 mm' (allowed a length"),
    ({"slot_width": "5.5 mm"}, "diaphragm_guider.slot_width: 0.0055 m leaves no beams"),
    ({"bridge_width": "20 mm"}, "diaphragm_guider.bridge_width: 0.02 m leaves no slot"),
    ({"beams": 2}, "diaphragm_guider.beams: got 2 (allowed a whole number, >= 3, <= 64)"),
    ({"pattern": "zigzag"}, "diaphragm_guider.pattern: got 'zigzag' (allowed \"arc\", \"spiral\" or \"none\")"),
    ({"pattern": "spiral", "spiral_sweep": 1080}, "spiral slots overlap"),
    ({"rings": 0}, "diaphragm_guider.rings: got 0 (allowed a whole number, >= 1, <= 12)"),
])
def test_bad_parameters_are_refused_before_meshing(params, message):
    with pytest.raises(InputError) as err:
        spec_ = inputs.parse({**SMALL, "thickness": "1 mm", "pattern": "arc", **params})
        from flexdesign.geometry import diaphragm
        diaphragm.read(spec_.params, diaphragm.PARAMETERS)
    assert message in str(err.value)


def test_rim_clamp_holds_the_midside_nodes_of_the_outer_face():
    """Every midside node between two clamped corners of the outer face is clamped, also one left on the
    chord inside the circle (where curving its element would fold it)."""
    from flexdesign import geometry
    from flexdesign.fe.elements import HEX_EDGES

    model = geometry.build(inputs.parse({**SMALL, "pattern": "none", "thickness": "1 mm", "mesh": {"size": "2 mm"}}))
    clamped = np.zeros(model.mesh.n_nodes, bool)
    clamped[model.regions["rim_outer"].nodes] = True
    E = model.mesh.elements
    edges = 0
    for k, (a, b) in enumerate(HEX_EDGES):
        on_face = clamped[E[:, a]] & clamped[E[:, b]]
        edges += int(on_face.sum())
        assert clamped[E[on_face, 8 + k]].all()
    assert edges > 0


def test_curved_boundaries_are_meshed_on_the_circles():
    """The boss and rim volumes of the hex mesh against pi r^2 h: gmsh's full-quad split left boundary
    nodes on the chords of a twice-coarser polygon (the 5 mm boss a 16-gon, its volume 2.5 % short);
    flexdesign.geometry.extrude puts them, and the quad8 midside nodes, back on the curves."""
    from flexdesign import geometry
    from flexdesign.fe.assembly import volume
    from flexdesign.geometry.model import Mesh

    model = geometry.build(inputs.parse({**SMALL, "pattern": "arc", "beams": 3, "slot_width": "1 mm", "thickness": "1 mm"}))
    mesh = model.mesh

    def region_volume(name):
        return volume(Mesh(mesh.points, mesh.elements[model.regions[name].elements], mesh.element_type))

    # within 0.5 %: a few nodes stay on their chords, where moving them would fold an element (-0.2 % here)
    assert region_volume("boss") == pytest.approx(np.pi * 5e-3**2 * 6e-3, rel=5e-3)
    assert region_volume("rim") == pytest.approx(np.pi * (24e-3**2 - 20e-3**2) * 6e-3, rel=5e-3)


def test_a_folded_plan_element_is_found():
    """Two quads side by side, then the same with one given clockwise (turned over): extrude.folded_elements
    counts what runs against the rest of its surface."""
    from flexdesign.geometry import gmsh_mesh
    from flexdesign.geometry.extrude import folded_elements

    with gmsh_mesh.session("folded") as gmsh:
        surface = gmsh.model.addDiscreteEntity(2)
        xy = [(0, 0), (1, 0), (2, 0), (0, 1), (1, 1), (2, 1)]
        gmsh.model.mesh.addNodes(2, surface, list(range(1, 7)), [c for x, y in xy for c in (x, y, 0.0)])
        gmsh.model.mesh.addElementsByType(surface, 3, [1, 2], [1, 2, 5, 4, 2, 3, 6, 5])
        assert folded_elements(gmsh) == 0
        gmsh.model.mesh.clear()
        gmsh.model.mesh.addNodes(2, surface, list(range(1, 7)), [c for x, y in xy for c in (x, y, 0.0)])
        gmsh.model.mesh.addElementsByType(surface, 3, [1, 2], [1, 2, 5, 4, 2, 5, 6, 3])
        assert folded_elements(gmsh) == 1


def test_plan_elements_do_not_overlap():
    """At a plan size of 1 mm gmsh's full-quad mesher folded 15 quads at the slot tips of this part (which
    plan_mesh then turned over, so they overlapped their neighbours and the slot: 1-1.7 % stiff, and no
    quality measure showed it).  Every element edge of the plan (the faces of the hexahedra on the
    membrane's bottom face, z = 0), counter-clockwise seen from +z, must be crossed once each way at most:
    an overlap runs one edge twice the same way."""
    from flexdesign import geometry

    model = geometry.build(inputs.parse({**SMALL, "pattern": "arc", "beams": 3, "slot_width": "1 mm", "thickness": "1 mm",
                                       "mesh": {"size": "1 mm"}}))
    P, E = model.mesh.points, model.mesh.elements
    bottom = E[np.all(np.abs(P[E[:, :4], 2]) < 1e-12, axis=1), :4]
    assert len(bottom) > 100
    directed = np.stack([bottom, np.roll(bottom, -1, axis=1)], axis=-1).reshape(-1, 2)
    assert len(np.unique(directed, axis=0)) == len(directed)
