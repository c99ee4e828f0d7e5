"""Reduced-order models: the textbook chain, static exactness, frequencies, files, step response."""

import numpy as np
import pytest
import scipy.linalg as sla
import scipy.sparse.linalg as spla

from flexdesign import inputs
from flexdesign.cli import main
from flexdesign.errors import InputError
from flexdesign.rom.build import build_rom
from flexdesign.rom.model import load
from flexdesign.fe.reduction import craig_bampton, guyan

CHAIN_K = np.diag([2., 2., 2., 1.]) - np.diag([1., 1., 1.], 1) - np.diag([1., 1., 1.], -1)
CHAIN_M = np.diag([2., 2., 2., 1.])


def test_textbook_chain():
    r = craig_bampton(CHAIN_K, CHAIN_M, [3], n_modes=3)
    np.testing.assert_allclose(np.diag(r.K), [0.25, 0.292893, 1, 1.707107], atol=1e-6)
    np.testing.assert_allclose(r.K - np.diag(np.diag(r.K)), 0, atol=1e-12)  # CB: K block diagonal
    np.testing.assert_allclose(np.abs(r.M[0]), [2.75, 1.207107, 0.5, 0.207107], atol=1e-6)
    first = [sla.eigh(craig_bampton(CHAIN_K, CHAIN_M, [3], n_modes=k).K, craig_bampton(
        CHAIN_K, CHAIN_M, [3], n_modes=k).M, eigvals_only=True)[0] for k in range(4)]
    np.testing.assert_allclose(first, [1 / 11, 0.076555, 0.076159, 0.076120], atol=1e-6)
    assert guyan(CHAIN_K, CHAIN_M, [3]).K[0, 0] == pytest.approx(0.25)


BEAM = {"kind": "box", "material": "steel", "length": "200 mm", "width": "10 mm", "height": "2 mm",
        "mesh": {"size": "2 mm", "element": "hex"}, "fix": [{"region": "xmin"}],
        "reference": [{"name": "tip", "region": "xmax", "point": ["200 mm", "5 mm", "1 mm"]}],
        "sensor": [{"name": "S", "reference": "tip", "point": ["200 mm", "5 mm", "1 mm"], "direction": [0, 0, 1]}]}


@pytest.mark.parametrize("method", ["cb", "guyan"])
def test_static_gain_is_exact(method):
    rom = build_rom(inputs.parse(BEAM), method=method, modes=6)
    assert rom.info["checks"]["static_gain_relative_error"] < 1e-8


def test_cb_frequencies_below_cutoff_and_files(tmp_path):
    rom = build_rom(inputs.parse(BEAM), cutoff=3000.0)
    table = rom.info["checks"]["frequencies"]
    assert len(table) >= 3 and all(abs(row["relative_error"]) < 0.005 for row in table)
    G = rom.dc_gain()
    for ext in ("npz", "mat", "json"):
        back = load(tmp_path / f"rom.{ext}") if rom.save(tmp_path / f"rom.{ext}") is None else None
        np.testing.assert_allclose(back.K, rom.K, rtol=1e-12)
        np.testing.assert_allclose(back.dc_gain(), G, rtol=1e-9, atol=1e-12 * np.abs(G).max())
        assert back.input_names == rom.input_names and back.output_names == rom.output_names
    import control
    sys = load(tmp_path / "rom.npz").to_control()
    np.testing.assert_allclose(control.dcgain(sys), G, rtol=1e-6, atol=1e-9 * np.abs(G).max())
    assert "tip_z" in sys.output_labels and "tip_z_force" in sys.input_labels


@pytest.mark.slow  # ~15-30 s: make benchmark runs it
def test_step_response_matches_full_newmark():
    """Step force on the tip: python-control on the exported ROM vs Newmark (average acceleration)
    on the full FE matrices, same Rayleigh damping, sensor S over the first 50 ms."""
    import control

    alpha, beta = 30.0, 1e-6
    rom = build_rom(inputs.parse(BEAM), modes=8, rayleigh=[alpha, beta])
    problem, _ = rom.expansion
    j_in = rom.input_names.index("tip.z.force")
    j_out = rom.output_names.index("S")
    t = np.arange(0.0, 0.05, 5e-5)
    y_rom = control.forced_response(rom.to_control()[j_out, j_in], t, np.ones_like(t)).outputs

    K, M = problem.K_red, problem.M_red
    D = alpha * M + beta * K
    from flexdesign.rom.build import _output_rows_full
    nd = problem.dofmap.n_node_dofs
    T = problem.dofmap.T.tocsr()
    f = np.asarray(T.T @ np.eye(problem.dofmap.n_full)[:, problem.reference("tip").dofs(nd)[2]]).ravel()
    sensor = np.asarray((_output_rows_full(problem)[-1] @ T).todense()).ravel()
    dt = t[1] - t[0]
    a0, a1 = 4 / dt**2, 2 / dt
    lu = spla.splu((K + a0 * M + a1 * D).tocsc())
    u = np.zeros(K.shape[0]); v = np.zeros_like(u); acc = spla.spsolve(M.tocsc(), f)
    y_full = [0.0]
    for _ in t[1:]:
        rhs = f + M @ (a0 * u + 4 / dt * v + acc) + D @ (a1 * u + v)
        u_new = lu.solve(rhs)
        v_new = 2 / dt * (u_new - u) - v
        acc = a0 * (u_new - u) - 4 / dt * v - acc
        u, v = u_new, v_new
        y_full.append(sensor @ u)
    y_full = np.array(y_full)
    assert np.abs(y_rom - y_full).max() < 0.02 * np.abs(y_full).max()


def test_rom_errors(write_toml, tmp_path, capsys):
    with pytest.raises(InputError, match="rom.cutoff: 1 Hz is below the first fixed-interface mode"):
        build_rom(inputs.parse(BEAM), cutoff=1.0)
    with pytest.raises(InputError, match="rom.modes: the interior has only"):
        # 10 hex20 (324 DOFs); at 20 mm its 3 elements have 4 spurious zero-energy modes of the 2x2x2 rule
        build_rom(inputs.parse({**BEAM, "mesh": {"size": "10 mm", "element": "hex"}, "length": "40 mm"}),
                  modes=350)
    path = write_toml("\n".join(f"{k} = {v!r}".replace("'", '"') for k, v in BEAM.items() if isinstance(v, str))
                      + '\n[mesh]\nsize = "2 mm"\nelement = "hex"\n[[fix]]\nregion = "xmin"\n[[reference]]\nname = "tip"\n'
                      'region = "xmax"\n')
    assert main(["rom", str(path), "--out", str(tmp_path / "r.txt")]) == 2
    assert "--out: got 'r.txt' (allowed a file ending" in capsys.readouterr().err
    # the library names the key; the CLI the flag the value came from
    assert main(["rom", str(path), "--out", str(tmp_path / "r.npz"), "--cutoff-hz", "1"]) == 2
    assert capsys.readouterr().err.startswith("flexdesign: error: --cutoff-hz: 1 Hz is below the first")
    (tmp_path / "bad.npz").write_bytes(b"not a zip")
    with pytest.raises(InputError, match="is not a flexdesign ROM"):
        load(tmp_path / "bad.npz")


def test_averaging_reference_is_an_interface():
    """An RBE3 tip point (a fit of the face's nodes, not a DOF) as the interface: still exact in statics,
    and its fixed-interface modes hold the fit, not the face."""
    beam = {**BEAM, "reference": [{"name": "tip", "region": "xmax", "coupling": "averaging",
                                   "point": ["200 mm", "5 mm", "1 mm"]}]}
    rom = build_rom(inputs.parse(beam), cutoff=1500.0)
    assert rom.info["checks"]["static_gain_relative_error"] < 1e-8
    assert all(abs(row["relative_error"]) < 0.005 for row in rom.info["checks"]["frequencies"])
    assert rom.interface_names[:3] == ["tip.x", "tip.y", "tip.z"]
