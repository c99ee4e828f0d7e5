"""Default meshes and the memory model behind the refusals (a benchmark, not a test): the figures quoted
in flexdesign/memory.py, flexdesign/geometry/planar.py, flexdesign/geometry/puu.py and docs/kinds.md.

1. The plan estimate of ``planar.Shapes.mesh`` against gmsh's quad count, for every planar part of
   geometry/*.toml (the refusal halves the estimate, so a ratio of up to 2 never refuses a model that fits).
2. The assembly's peak memory per element node pair (tracemalloc), tet10 and hex20:
   memory.ASSEMBLY_BYTES_PER_NODE_PAIR must cover both.
3. The puu limb's tip rotational stiffness at 2, 3, 4, 6 quadratic tetrahedra across each neck
   (puu.NECK_ELEMENTS; the default is 3), with the DOFs: ~4 min, the finest is 810 k DOFs.

    python benchmarks/meshes.py [--skip-puu]
"""

from __future__ import annotations

import argparse
import time
import tracemalloc
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def plan_estimates():
    from flexdesign import geometry, inputs
    from flexdesign.geometry import planar

    counted = []
    mesh = planar.Shapes.mesh

    def recording(self, *args, **kwargs):
        estimate = self.estimated_quads  # the estimate as the refusal sees it, before the halving
        seen = {}
        self.estimated_quads = lambda *a: seen.setdefault("quads", estimate(*a))
        out = mesh(self, *args, **kwargs)
        counted.append((args[5], seen["quads"], len(out[1])))
        return out

    planar.Shapes.mesh = recording
    try:
        for path in sorted((ROOT / "geometry").glob("*.toml")):
            counted.clear()
            geometry.build(inputs.load(path))
            for what, estimate, actual in counted:
                print(f"{path.name:<26} {what:<24} estimated {estimate:>8.0f} quads, gmsh {actual:>6}: "
                      f"ratio {estimate / actual:.2f}", flush=True)
    finally:
        planar.Shapes.mesh = mesh


def assembly_peaks():
    from flexdesign import geometry, inputs
    from flexdesign.fe.assembly import assemble
    from flexdesign.memory import ASSEMBLY_BYTES_PER_NODE_PAIR

    cases = {"tet10 box (~100 k DOFs)": {"kind": "box", "material": "steel", "length": 0.2, "width": 0.02,
                                         "height": 0.02, "mesh": {"size": "2.66 mm"}},
             "hex20 bridge lever (0.2 mm limbs)": {"kind": "bridge_lever", "material": "al_7075_t6",
                                                   "limb_length": "15 mm", "limb_angle": "10 deg",
                                                   "limb_thickness": "0.2 mm", "width": "10 mm", "hinge": "leaf"}}
    for name, data in cases.items():
        s = inputs.parse(data)
        mesh = geometry.build(s).mesh
        assemble(mesh, s.material)  # warm: imports and first-call allocations are not the assembly's
        tracemalloc.start()
        assemble(mesh, s.material)
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        ne, nn = mesh.elements.shape
        print(f"assembly peak, {name}: {mesh.n_dofs} DOFs, {peak / 1e6:.0f} MB = {peak / (ne * nn * nn):.0f} bytes "
              f"per element node pair (the refusal assumes {ASSEMBLY_BYTES_PER_NODE_PAIR})", flush=True)


def puu_necks(counts=(2, 3, 4, 6)):
    import numpy as np

    from flexdesign import inputs
    from flexdesign.analysis.analyze import analyze
    from flexdesign.geometry import puu

    default = puu.NECK_ELEMENTS
    try:
        for n in counts:
            puu.NECK_ELEMENTS = n
            t0 = time.perf_counter()
            r = analyze(inputs.load(ROOT / "geometry" / "puu_limb.toml"), n_modes=1).results
            K = np.diag(np.array(r["references"]["tip"]["stiffness"]))
            print(f"puu limb, {n} tets across the neck{' (default)' if n == default else ''}: {r['mesh']['dofs']} DOFs, "
                  f"tip k_rx {K[3]:.3f} N m/rad, k_ry {K[4]:.3f} N m/rad, f1 {r['modes'][0]['frequency_hz']:.2f} Hz "
                  f"({time.perf_counter() - t0:.0f} s)", flush=True)
    finally:
        puu.NECK_ELEMENTS = default


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--skip-puu", action="store_true")
    args = ap.parse_args()
    plan_estimates()
    assembly_peaks()
    if not args.skip_puu:
        puu_necks()


if __name__ == "__main__":
    main()
