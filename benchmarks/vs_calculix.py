"""flexdesign against CalculiX on the same mesh (a benchmark, not a test; issue 8).

1. The clamped tet10 cantilever at ~100 k, ~300 k and ~550 k DOFs (the sizes asked for: 100 k, 300 k, 620 k), 6 modes: flexdesign's wall time
   (mesh + assembly + factorisation + modal solve) and peak memory beside CalculiX 2.20's (SPOOLES,
   1 thread) on the same mesh, their ratios (goals: time <= 0.5, memory <= 1.5) and the largest
   frequency difference (goal <= 0.1 %).
2. Assembly of K and M (tet10) against scikit-fem's generic ``asm`` on the same mesh (goal >= 5x;
   tests/test_assembly.py checks the matrices equal to 1e-12).
3. The largest whole stage (geometry/li2021_stage.toml, finer [mesh] sizes) that fits in this
   machine's memory: PARDISO's analysis phase predicts each mesh's factor memory (no numerical
   factorisation), a power law in the DOFs is fitted, and the DOFs at 85 % of the memory are printed;
   the finest of those meshes that fits is then solved (6 modes) in its own process: DOFs, time, peak.

Machines are shared and noisy: compare ratios within one run.

    python benchmarks/vs_calculix.py [--sizes 100000 300000 550000] [--no-ccx] [--skip-assembly] [--skip-largest]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

# bar 200 x 20 x 20 mm; element size chosen for the target DOF count (calibrated: dofs ~ 23.5 V / h^3)
BAR = dict(length=0.2, width=0.02, height=0.02)
REFERENCE_CCX_S = {104_000: 14.6, 280_000: 51.5}


def size_for(dofs: int) -> float:
    volume = BAR["length"] * BAR["width"] * BAR["height"]
    return (23.5 * volume / dofs) ** (1 / 3)


def one(target_dofs: int, with_ccx: bool) -> dict:
    from flexdesign import geometry, inputs  # first: it sets OpenBLAS's threads before numpy loads it

    import numpy as np

    from flexdesign.fe import calculix
    from flexdesign.fe.problem import Problem

    s = inputs.parse({"kind": "box", "material": "steel", **BAR, "mesh": {"size": size_for(target_dofs)},
                    "fix": [{"region": "xmin"}]})
    t0 = time.perf_counter()
    model = geometry.build(s)
    t_mesh = time.perf_counter() - t0
    timing = {}
    t0 = time.perf_counter()
    problem = Problem.build(model, s, timing)
    freqs, _ = problem.modes(6)
    t_total = time.perf_counter() - t0
    out = {"dofs": problem.dofmap.n_free, "mesh_s": t_mesh, "assembly_s": timing["assembly_s"],
           "factorization_s": timing["factorization_s"], "modal_s": problem.timing["modal_solve_s"],
           "fe_s": t_total, "solver": timing["solver"],
           "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, "freqs": freqs.tolist()}
    if with_ccx and calculix.ccx_executable():
        with tempfile.TemporaryDirectory() as d:
            calculix.write_deck(Path(d) / "job.inp", problem, n_modes=6)
            del problem, model
            r = calculix.run(Path(d) / "job.inp")
            fc = calculix.read_frequencies(Path(d) / "job.dat")[:6]
        out.update(ccx_s=r["wall_s"], ccx_peak_mb=(r["peak_rss_kb"] or 0) / 1024,
                   max_freq_diff=float(np.max(np.abs(np.array(freqs) / fc - 1))))
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", type=int, nargs="*", default=[100_000, 300_000, 620_000])
    ap.add_argument("--no-ccx", action="store_true")
    ap.add_argument("--skip-assembly", action="store_true")
    ap.add_argument("--skip-largest", action="store_true")
    ap.add_argument("--one", type=int, help=argparse.SUPPRESS)
    ap.add_argument("--stage-size", type=float, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.stage_size:
        print(json.dumps(stage_solve(args.stage_size)))
        return
    if args.one:
        print(json.dumps(one(args.one, not args.no_ccx)))
        return
    print(f"{'DOFs':>8} {'mesh s':>7} {'asm s':>6} {'fact s':>7} {'modal s':>7} {'FE s':>6} {'peak MB':>8} "
          f"{'ccx s':>6} {'ccx MB':>7} {'FE/ccx':>6} {'freq diff':>9}")
    for n in args.sizes:
        cmd = [sys.executable, __file__, "--one", str(n)] + (["--no-ccx"] if args.no_ccx else [])
        r = json.loads(subprocess.run(cmd, capture_output=True, text=True, check=True).stdout.splitlines()[-1])
        ccx = r.get("ccx_s")
        # wall time of the FE job as a user sees it: mesh + assembly + solves
        ours = r["mesh_s"] + r["fe_s"]
        print(f"{r['dofs']:>8} {r['mesh_s']:>7.2f} {r['assembly_s']:>6.2f} {r['factorization_s']:>7.2f} "
              f"{r['modal_s']:>7.2f} {ours:>6.2f} {r['peak_mb']:>8.0f} "
              + (f"{ccx:>6.2f} {r['ccx_peak_mb']:>7.0f} {ours / ccx:>6.2f} {r['max_freq_diff']:>9.1e}" if ccx else
                 f"{'-':>6} {'-':>7} {'-':>6} {'-':>9}"), flush=True)
        if ccx:
            print(f"{'':>8} memory ratio {r['peak_mb'] / r['ccx_peak_mb']:.2f} (goal <= 1.5), time ratio "
                  f"{ours / ccx:.2f} (goal <= 0.5)", flush=True)
    if args.sizes:
        print(f"solver: {r['solver']}; reference CalculiX times on this kind of machine: {REFERENCE_CCX_S} s")
    if not args.skip_assembly:
        assembly_against_scikit_fem()
    if not args.skip_largest:
        largest_stage()


def assembly_against_scikit_fem(target_dofs: int = 100_000):  # (the tensor mesh lands at ~430 k)
    """Our vectorised kernel against skfem's asm for K and M on one tet10 mesh (same quadrature)."""
    import numpy as np
    import skfem
    from skfem.models.elasticity import linear_elasticity

    from flexdesign.fe.assembly import assemble, lame
    from flexdesign.geometry.model import Mesh
    from flexdesign.materials import Material

    steel = Material("steel", 210e9, 0.3, 7850.0)
    n = max(2, round((target_dofs / 3 / 8 / 10) ** (1 / 3) * 2))  # P2 nodes ~ (2n)^2 (10 n) / 8 x 8
    m = skfem.MeshTet.init_tensor(np.linspace(0, 1, 5 * n + 1), np.linspace(0, 0.1, n + 1), np.linspace(0, 0.1, n + 1))
    t = m.t.copy()  # positive orientation (flexdesign refuses inverted elements): swap two vertices where needed
    p = m.p
    v = np.einsum("ij,ij->j", np.cross((p[:, t[1]] - p[:, t[0]]).T, (p[:, t[2]] - p[:, t[0]]).T).T, p[:, t[3]] - p[:, t[0]])
    t[1, v < 0], t[2, v < 0] = t[2, v < 0].copy(), t[1, v < 0].copy()
    m = skfem.MeshTet(p, t)
    lam, mu = lame(steel.youngs_modulus, steel.poisson_ratio)
    e = skfem.ElementVector(skfem.ElementTetP2())

    @skfem.BilinearForm
    def mass(u, v, w):
        return steel.density * sum(u[i] * v[i] for i in range(3))

    t0 = time.perf_counter()
    skfem_K = linear_elasticity(lam, mu).assemble(skfem.Basis(m, e, intorder=2))
    skfem_M = mass.assemble(skfem.Basis(m, e, intorder=4))
    t_skfem = time.perf_counter() - t0
    scalar = skfem.Basis(m, skfem.ElementTetP2())
    mesh = Mesh(scalar.doflocs.T.copy(), scalar.element_dofs.T.copy(), "tet10")
    t0 = time.perf_counter()
    K, M = assemble(mesh, steel)
    t_ours = time.perf_counter() - t0
    print(f"assembly K + M, tet10, {K.shape[0]} DOFs: flexdesign {t_ours:.2f} s, scikit-fem asm {t_skfem:.2f} s, "
          f"speed-up {t_skfem / t_ours:.1f}x (goal >= 5x); nnz {K.nnz} vs {skfem_K.nnz}", flush=True)
    del skfem_M


STAGE = Path(__file__).resolve().parents[1] / "geometry" / "li2021_stage.toml"


def stage_solve(size_mm: float) -> dict:
    """The Li stage at ``size_mm``: mesh, assemble, factorise, 6 modes (in its own process, so that its
    peak memory is its own)."""
    from flexdesign import geometry, inputs
    from flexdesign.fe.problem import Problem

    s = inputs.load(STAGE).with_mesh_size(size_mm * 1e-3)
    t0 = time.perf_counter()
    model = geometry.build(s)
    timing = {}
    problem = Problem.build(model, s, timing)
    freqs, _ = problem.modes(6)
    return {"dofs": problem.dofmap.n_free, "wall_s": time.perf_counter() - t0, "factorization_s": timing["factorization_s"],
            "modal_s": problem.timing["modal_solve_s"], "predicted_gb": timing.get("factor_memory_predicted_gb"),
            "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, "freqs": freqs.tolist()}


def largest_stage(sizes_mm=(0.25, 0.18, 0.13, 0.1)):
    """PARDISO's predicted factor memory of the Li stage at finer meshes -> the DOFs that fit; then the
    finest sampled mesh that fits is solved for real (6 modes), its DOFs, time and peak memory printed."""
    import numpy as np
    from scipy.optimize import brentq

    from flexdesign import geometry, memory, inputs
    from flexdesign.fe import solvers
    from flexdesign.fe.assembly import assemble

    available = memory.available_memory_bytes()
    total = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    budget = memory.MEMORY_HEADROOM * (available or total)
    points = []
    for size in sizes_mm:
        s = inputs.load(STAGE).with_mesh_size(size * 1e-3)
        t0 = time.perf_counter()
        model = geometry.build(s)
        K, _ = assemble(model.mesh, s.material)
        predicted = solvers.predicted_factor_bytes(K)  # the analysis reads the pattern only
        points.append((size, 3 * model.mesh.n_nodes, predicted))
        print(f"li2021 stage, mesh size {size} mm: {3 * model.mesh.n_nodes} DOFs, predicted factor "
              f"{predicted / 1e9:.2f} GB ({time.perf_counter() - t0:.0f} s to mesh, assemble and analyse)", flush=True)
        del model, K
    _, n, b = (np.array(v, float) for v in zip(*points))
    slope, intercept = np.polyfit(np.log(n), np.log(b), 1)
    largest = float(np.exp((np.log(memory.MEMORY_HEADROOM * total) - intercept) / slope))
    print(f"factor memory ~ DOFs^{slope:.2f}; with {total / 1e9:.1f} GB ({(available or 0) / 1e9:.1f} GB free now) the "
          f"largest stage that factorises within {memory.MEMORY_HEADROOM:.0%} of it: ~{largest / 1e6:.2f} M DOFs "
          "(the factor alone)", flush=True)
    # the factor beside its model's matrices (K, M, reduced, the factor's upper triangle: 8.4 GB at 1.07 M hex20 DOFs)
    fitting = [p for p in points if p[2] < 0.6 * budget]
    if not fitting:
        return
    size = max(fitting, key=lambda p: p[1])[0]  # the most DOFs (a finer size can give fewer: parts keep their own floors)
    cmd = [sys.executable, __file__, "--stage-size", str(size)]
    r = json.loads(subprocess.run(cmd, capture_output=True, text=True, check=True).stdout.splitlines()[-1])
    print(f"li2021 stage solved at {size} mm: {r['dofs']} DOFs, {r['wall_s']:.0f} s (factorisation "
          f"{r['factorization_s']:.0f} s, 6 modes {r['modal_s']:.0f} s), peak {r['peak_mb'] / 1e3:.1f} GB "
          f"(factor predicted {r['predicted_gb']:.1f} GB); first modes "
          + ", ".join(f"{f:.2f}" for f in r["freqs"][:3]) + " Hz", flush=True)
    # the whole run: the factor's power law plus the rest of the measured peak (the matrices, full and
    # reduced, the mesh), proportional to the DOFs
    rest_per_dof = (r["peak_mb"] * 2**20 - r["predicted_gb"] * 1e9) / r["dofs"]
    fits = brentq(lambda dofs: np.exp(intercept) * dofs**slope + rest_per_dof * dofs - memory.MEMORY_HEADROOM * total,
                  r["dofs"] / 8, r["dofs"] * 8)
    print(f"with the rest of the run ({rest_per_dof / 1e3:.1f} kB per DOF beside the factor) the largest stage "
          f"that runs within {memory.MEMORY_HEADROOM:.0%} of {total / 1e9:.1f} GB: ~{fits / 1e6:.2f} M DOFs", flush=True)


if __name__ == "__main__":
    main()
