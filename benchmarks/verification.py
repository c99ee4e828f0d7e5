"""Verification figures (not a test): every number of the README's verification table, printed today.

Each line: case, reference value, flexdesign's value, the difference, DOFs.  The tests assert the
tolerances; this script prints the figures the README and reports quote.

    python benchmarks/verification.py          # ~5 min on two cores
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

import meshes  # noqa: E402  (the tests' benchmark geometries)

from flexdesign import inputs  # noqa: E402
from flexdesign.formulas import elastic as analytic  # noqa: E402
from flexdesign.analysis.analyze import analyze  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent


def line(case, reference, ours, dofs, unit=""):
    print(f"{case:<58} ref {reference:>12.6g} {unit:<8} FE {ours:>12.6g}  {100 * (ours / reference - 1):+7.2f} %  "
          f"({dofs} DOFs)", flush=True)


def main():
    E, nu, rho = 210e9, 0.3, 7850.0
    for slender in (20, 30):
        side, length = 5e-3, 5e-3 * slender
        s = inputs.parse({"kind": "box", "material": "steel", "length": length, "width": side, "height": side,
                        "fix": [{"region": "xmin"}],
                        "reference": [{"name": "tip", "region": "xmax", "coupling": "averaging"}],
                        "load": [{"reference": "tip", "force": ["0 N", "0 N", "-10 N"]}]})
        r = analyze(s, n_modes=1).results
        I, A = side**4 / 12, side**2
        line(f"cantilever L/h {slender}: tip deflection (m)", analytic.cantilever_tip_deflection(10, length, E, I),
             -r["references"]["tip"]["displacement"][2], r["mesh"]["dofs"])
        line(f"cantilever L/h {slender}: f1 (Hz)", analytic.cantilever_first_frequency(length, E, I, rho, A),
             r["modes"][0]["frequency_hz"], r["mesh"]["dofs"])
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        meshes.disc(d / "disc.msh", 20.0, 1.0, size=1.0)
        r = analyze(inputs.parse({"kind": "mesh", "material": "steel", "file": str(d / "disc.msh"), "length_unit": "mm",
                                "fix": [{"region": "rim"}]}), n_modes=5).results
        ref = analytic.clamped_plate_frequencies(20e-3, 1e-3, E, nu, rho)
        for k, f_ref in zip((0, 1, 3), ref):
            line(f"clamped plate a/t 20: mode {k + 1} (Hz)", f_ref, r["modes"][k]["frequency_hz"], r["mesh"]["dofs"])
        for size in (0.1, 0.05):
            meshes.nafems_le1(d / "le1.msh", 0.1, size)
            r = analyze(inputs.parse({"kind": "mesh", "material": {"E": "210 GPa", "nu": 0.3, "density": "7800 kg/m^3"},
                                    "file": str(d / "le1.msh"), "length_unit": "m",
                                    "fix": [{"region": "xsym", "dofs": ["x"]}, {"region": "ysym", "dofs": ["y"]},
                                            {"region": "bottom", "dofs": ["z"]}],
                                    "load": [{"region": "outer", "pressure": "-10 MPa"}],
                                    "probe": [{"name": "D", "point": ["2 m", "0 m", "0.05 m"]}]}), n_modes=0).results
            line(f"NAFEMS LE1 sigma_yy(D) (Pa), size {size} m", 92.7e6, r["probes"]["D"]["stress"][1][1],
                 r["mesh"]["dofs"])
        meshes.disc(d / "ann.msh", 40.0, 1.0, size=1.5, inner_radius=10.0)
        r = analyze(meshes.annular_plate_spec(d / "ann.msh"), n_modes=0).results
        line("annular plate, face-clamped, rigid hole face: k_z (N/m)",
             analytic.annular_plate_guided_stiffness(40e-3, 10e-3, 1e-3, E, nu),
             r["references"]["boss"]["stiffness"][2][2], r["mesh"]["dofs"])
    r = analyze(inputs.load(ROOT / "geometry/annular_plate.toml"), n_modes=0).results
    a = r["analytic"]["annular_plate_z_stiffness"]
    line("annular plate 40/10/1 mm, elastic boss and rim: k_z (N/m)", a["analytic"], a["fe"], r["mesh"]["dofs"])
    for t in (1.0, 0.5, 0.25):
        s = inputs.parse({"kind": "diaphragm_guider", "material": "steel", "outer_radius": "20 mm", "boss_radius": "5 mm",
                        "thickness": f"{t} mm", "boss_thickness": "6 mm", "rim_thickness": "6 mm",
                        "rim_width": "4 mm", "pattern": "none"})
        r = analyze(s, n_modes=0).results
        a = r["analytic"]["annular_plate_z_stiffness"]
        line(f"annular plate 20/5 mm, t/(a-b) = 1/{15 / t:g}: k_z (N/m)", a["analytic"], a["fe"], r["mesh"]["dofs"])
    hinge = inputs.load(ROOT / "geometry/circular_hinge.toml")
    for width in ("10 mm", "0.5 mm"):
        for size in (None, 0.0625e-3):
            s = hinge.with_params(width=width)
            s = s if size is None else s.with_mesh_size(size)
            r = analyze(s, n_modes=0).results
            a = r["analytic"]["rotational_stiffness_1d_exact"]
            line(f"circular hinge R5 t0.5 b {width}{'' if size is None else ', fine'}: K (N m/rad)", a["analytic"],
                 a["fe"], r["mesh"]["dofs"])
    for width in ("0.8 mm", "8 mm"):
        for size in (None, 0.2e-3):
            s = inputs.parse({"kind": "parallelogram", "material": "al_7075_t6", "length": "20 mm", "thickness": "0.4 mm",
                            "leaf_spacing": "10 mm", "width": width})
            s = s if size is None else s.with_mesh_size(size)
            r = analyze(s, n_modes=0).results
            a = r["analytic"]["working_stiffness_two_leaves"]
            line(f"parallelogram L20 t0.4 b {width}{'' if size is None else ', fine'}: k_y (N/m)", a["analytic"],
                 a["fe"], r["mesh"]["dofs"])
    large_deflection()


def large_deflection():
    """Issue 19's checks: the elastica (Bisshopp & Drucker), a parallelogram's parasitic motion, the linear limit."""
    from flexdesign.analysis import nonlinear

    E, h, L = 200e9, 5e-3, 0.1
    P = E * h**4 / 12 / L**2  # PL^2/EI = 1
    for size in ("2.5 mm", "1.25 mm"):
        s = inputs.parse({"kind": "box", "material": "steel_431", "length": "100 mm", "width": "5 mm", "height": "5 mm",
                        "mesh": {"size": size, "element": "hex"}, "fix": [{"region": "xmin"}],
                        "reference": [{"name": "tip", "region": "xmax", "coupling": "averaging"}],
                        "load": [{"reference": "tip", "force": [0, 0, -P]}], "analysis": {"nonlinear": True, "steps": 8}})
        r = nonlinear.run(s).results["nonlinear"]
        tip = r["references"]["tip"]["displacement"][-1]
        line(f"elastica PL^2/EI = 1, hex20 {size}: tip deflection / L", 0.30172, -tip[2] / L, r["dofs"])
        line(f"elastica PL^2/EI = 1, hex20 {size}: axial shortening / L", 0.05643, -tip[0] / L, r["dofs"])
    for size in (None, "0.25 mm"):
        d = {"kind": "parallelogram", "material": "al_7075_t6", "length": "30 mm", "thickness": "0.5 mm",
             "leaf_spacing": "20 mm", "width": "10 mm",
             "analysis": {"stroke": {"reference": "stage", "dof": "y", "range": ["0 mm", "0.3 mm"], "steps": 3}}}
        if size:
            d["mesh"] = {"size": size}
        a = nonlinear.run(inputs.parse(d))
        st = a.results["stroke"]
        line(f"parallelogram L30 t0.5, delta 0.3 mm{', fine' if size else ''}: parasitic x (m)",
             -0.6 * 0.3e-3**2 / 0.03, st["stage"]["x"][-1], a.results["nonlinear"]["dofs"])
    s = inputs.parse({"kind": "box", "material": "steel_431", "length": "100 mm", "width": "5 mm", "height": "5 mm",
                    "mesh": {"size": "2.5 mm", "element": "hex"}, "fix": [{"region": "xmin"}],
                    "reference": [{"name": "tip", "region": "xmax", "coupling": "averaging"}],
                    "load": [{"reference": "tip", "force": [0, 0, -1e-6 * P]}], "analysis": {"nonlinear": True, "steps": 1}})
    ref = nonlinear.run(s).results["nonlinear"]["references"]["tip"]
    line("linear limit, 1e-6 of the elastica's load: tip z (m)", ref["linear_displacement"][-1][2],
         ref["displacement"][-1][2], "")
    from flexdesign.fe import calculix

    if calculix.ccx_executable() is None:
        print("CalculiX NLGEOM comparison skipped: ccx not on PATH")
        return
    s = inputs.parse({"kind": "box", "material": "steel_431", "length": "100 mm", "width": "5 mm", "height": "5 mm",
                    "mesh": {"size": "2.5 mm"}, "fix": [{"region": "xmin"}],
                    "load": [{"region": "xmax", "force": [0, 0, -0.5 * P]}], "analysis": {"nonlinear": True, "steps": 5}})
    a = nonlinear.run(s)
    with tempfile.TemporaryDirectory() as d:
        calculix.write_deck(Path(d) / "job.inp", a.problem, nlgeom_steps=5)
        calculix.run(Path(d) / "job.inp")
        history = calculix.read_displacement_history(Path(d) / "job.dat", a.problem.mesh.n_nodes)
    for step, (t, theirs) in zip(a.path.steps, history):
        ours = a.problem.node_displacements(step.u)
        print(f"{'CalculiX NLGEOM, tet10 cantilever PL^2/EI = 0.5, load factor ' + format(t, '.1f'):<58} "
              f"largest |u| difference {np.abs(ours - theirs).max() / np.abs(theirs).max():.2e} of max |u| "
              f"({a.results['nonlinear']['dofs']} DOFs)", flush=True)


if __name__ == "__main__":
    main()
