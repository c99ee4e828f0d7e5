"""flexdesign against CalculiX on the same mesh (skipped where ccx is not installed; CI installs it)."""

import numpy as np
import pytest

import meshes
from flexdesign import inputs, geometry
from flexdesign.fe import calculix
from flexdesign.fe.problem import Problem

pytestmark = pytest.mark.skipif(calculix.ccx_executable() is None,
                                reason="CalculiX (ccx) not on PATH: apt-get install calculix-ccx")


def test_modal_frequencies_match_calculix(tmp_path):
    s = inputs.parse({"kind": "box", "material": "steel_431", "length": "60 mm", "width": "8 mm", "height": "4 mm",
                    "mesh": {"size": "2 mm"}, "fix": [{"region": "xmin"}]})
    problem = Problem.build(geometry.build(s), s)
    ours, _ = problem.modes(6)
    calculix.write_deck(tmp_path / "job.inp", problem, n_modes=6)
    calculix.run(tmp_path / "job.inp")
    theirs = calculix.read_frequencies(tmp_path / "job.dat")
    np.testing.assert_allclose(ours, theirs[:6], rtol=1e-3)
    assert np.max(np.abs(ours / theirs[:6] - 1)) < 1e-5  # in practice equal to ccx's printed digits


def test_curved_mesh_with_rigid_coupling_matches_calculix(tmp_path):
    """Annular plate, rigid boss (RBE2 = ccx *RIGID BODY): static and modal on one curved tet10 mesh."""
    meshes.disc(tmp_path / "ann.msh", 40.0, 1.0, size=2.5, inner_radius=10.0)
    s = meshes.annular_plate_spec(tmp_path / "ann.msh")
    problem = Problem.build(geometry.build(s), s)
    u = problem.solve_static()
    nodes = calculix.write_deck(tmp_path / "job.inp", problem, static=True)
    calculix.run(tmp_path / "job.inp")
    uc = calculix.read_node_displacements(tmp_path / "job.dat", problem.mesh.n_nodes + 2)
    ref_node = nodes["boss"][0] - 1
    assert u[problem.references[0].dofs(problem.dofmap.n_node_dofs)[2]] == pytest.approx(uc[ref_node, 2], rel=1e-5)
    ours = problem.node_displacements(u)
    assert np.abs(ours - uc[: problem.mesh.n_nodes]).max() < 1e-5 * np.abs(uc).max()


@pytest.mark.slow  # ~15-25 s: make benchmark runs it
def test_hex20_diaphragm_matches_calculix(tmp_path):
    """Extruded hex20 (C3D20) with a rigid boss: modal solve on the same mesh in both codes."""
    s = inputs.parse({"kind": "diaphragm_guider", "material": "steel_431", "outer_radius": "15 mm",
                    "boss_radius": "4 mm", "thickness": "1.5 mm", "boss_thickness": "4 mm", "rim_thickness": "4 mm",
                    "rim_width": "3 mm", "pattern": "arc", "beams": 3, "slot_width": "1.2 mm", "mesh": {"size": "2.5 mm"}})
    problem = Problem.build(geometry.build(s), s)
    assert problem.mesh.element_type == "hex20"
    ours, _ = problem.modes(4)
    calculix.write_deck(tmp_path / "job.inp", problem, n_modes=4)
    calculix.run(tmp_path / "job.inp")
    theirs = calculix.read_frequencies(tmp_path / "job.dat")[:4]
    np.testing.assert_allclose(ours, theirs, rtol=1e-3)
