"""FE scaling benchmark (not a test): the clamped tet10 cantilever at ~20 k, ~100 k and ~300 k DOFs.

Prints DOFs, mesh / assembly / factorisation / modal-solve seconds and peak memory for flexdesign,
and — when ``ccx`` is on the PATH — CalculiX's wall time and peak memory on the same mesh (same 6
modes), the ratio flexdesign / CalculiX and the largest frequency difference.

Reference (issue 8, this kind of machine): CalculiX 2.20 (SPOOLES, 1 thread) 14.6 s at 104 k DOFs,
51.5 s at 280 k DOFs.  Goal of issue 2: ratio <= 1.5 at 100 k DOFs.  Machines are noisy: compare
ratios within one run.

    python benchmarks/fe_scaling.py [--sizes 20000 100000 300000] [--no-ccx]
"""

from __future__ import annotations

import argparse
import json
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
    import numpy as np

    from flexdesign import geometry, spec
    from flexdesign.fe import calculix
    from flexdesign.fe.problem import Problem

    s = spec.parse({"kind": "box", "material": "steel", **BAR, "mesh": {"size": size_for(target_dofs)},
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
    ap.add_argument("--sizes", type=int, nargs="*", default=[20_000, 100_000, 300_000])
    ap.add_argument("--no-ccx", action="store_true")
    ap.add_argument("--one", type=int, help=argparse.SUPPRESS)
    args = ap.parse_args()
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
    print(f"solver: {r['solver']}; reference CalculiX times on this kind of machine: {REFERENCE_CCX_S} s "
          "(ratio goal <= 1.5 at 100k DOFs for issue 2, <= 0.5 for issue 8)")


if __name__ == "__main__":
    main()
