"""Stages from superelements against the monolithic model (``--full``), on the same part meshes, one run:

* the Li stage at its default mesh: cold cache, warm cache with only the movable part changed, one lever
  parameter changed, and --full; time and peak memory of each (a child process each), the first six
  modes, J, M_S2P, the platform stiffness and the full-stroke stress beside --full's;
* the guider's fixed-interface modes: ARPACK (one solve at a time) against block Lanczos (block solves);
* the Xiao 3-PUU stage: the same comparison, its ratio to --full.

    python benchmarks/superelements.py [--skip-full] [--li-only | --xiao-only]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

CHILD = r"""
import json, resource, sys, time, tomllib
from flexdesign import inputs
from flexdesign.analysis.analyze import analyze
from flexdesign.io.cache import Cache
path, method, cache, changes = sys.argv[1], sys.argv[2], sys.argv[3], json.loads(sys.argv[4])
data = tomllib.loads(open(path).read())
for key, value in changes.items():
    table = data
    *head, last = key.split(".")
    for h in head:
        table = table.setdefault(h, {})
    table[last] = value
s = inputs.parse(data, name="bench")
t0 = time.perf_counter()
a = analyze(s, n_modes=6, method=method, cache=Cache(cache))
r = a.results
keep = {k: r.get(k) for k in ("J", "M_S2P", "platform_stiffness", "modes", "full_stroke", "mesh", "superelements")}
keep["seconds"] = time.perf_counter() - t0
keep["peak_gb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6
print("RESULT " + json.dumps(keep))
"""


def run(path, method, cache, changes=None) -> dict:
    out = subprocess.run([sys.executable, "-c", CHILD, str(path), method, str(cache), json.dumps(changes or {})],
                         capture_output=True, text=True, cwd=ROOT)
    line = next((ln for ln in out.stdout.splitlines() if ln.startswith("RESULT ")), None)
    if line is None:
        raise SystemExit(out.stderr[-2000:])
    return json.loads(line[7:])


def compare(se: dict, full: dict) -> str:
    fa = np.array([m["frequency_hz"] for m in se["modes"]])
    fb = np.array([m["frequency_hz"] for m in full["modes"]])
    parts = [f"modes max {np.abs(fa / fb - 1).max():.2e}"]
    for key in ("J", "M_S2P", "platform_stiffness"):
        if se.get(key) is not None:
            x, y = np.array(se[key], float), np.array(full[key], float)
            parts.append(f"{key} {np.abs(x - y).max() / np.abs(y).max():.2e}")
    s, f = se["full_stroke"]["max_von_mises_pa"], full["full_stroke"]["max_von_mises_pa"]
    parts.append(f"full-stroke stress {abs(s / f - 1):.2e}")
    return ", ".join(parts)


def warm_process(path: Path, cache: Path, changes: dict, options=()) -> tuple[float, str]:
    """`flexdesign analyze` on ``path`` with ``changes`` (top-level keys) and its parts in ``cache``, timed as a
    whole process with its default outputs (a stage from superelements: results.json and the report) or
    ``options``' (``--vtu --pictures``): (seconds, what it wrote)."""
    import tomllib

    data = tomllib.loads(path.read_text())
    lines = [line for line in path.read_text().splitlines() if line.split("=")[0].strip() not in changes]
    head = [f'{key} = "{value}"' for key, value in changes.items() if "." not in key and key in data]
    changed = path.with_name(f".bench-warm-{os.getpid()}.toml")  # beside it: a base file is named relative to it
    changed.write_text("\n".join(head + lines) + "\n")
    out = Path(tempfile.mkdtemp(prefix="se-bench-out-"))
    try:
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "flexdesign", "analyze", str(changed), "--out", str(out / "a"),
                        "--cache", str(cache), "-q", *options], check=True, capture_output=True, cwd=ROOT)
        seconds = time.perf_counter() - t0
    finally:
        changed.unlink()
    files = sorted(p.name for p in (out / "a").iterdir() if not p.name.startswith("."))
    size = sum(p.stat().st_size for p in (out / "a").rglob("*") if p.is_file()) / 1e6
    return seconds, f"{len(files)} entries, {size:.0f} MB"


def floor_line(phases: dict) -> str:
    """A part's reduction against its floor: PARDISO's numeric factorisation of the part's stiffness alone (issue 32:
    the Craig-Bampton reduction - factorisation, constraint modes, fixed-interface modes - within 2x of it)."""
    floor = phases["factorisation_numeric"]
    craig_bampton = (phases["factorisation_analysis"] + floor + phases["constraint_modes"]
                     + phases["fixed_interface_modes"])
    rest = ", ".join(f"{k.replace('_', ' ')} {v:.1f} s" for k, v in phases.items()
                     if k in ("mesh", "assembly", "dof_map", "stress", "thermal_basis"))
    return (f"floor (numeric factorisation) {floor:.1f} s; Craig-Bampton {craig_bampton:.1f} s = {craig_bampton / floor:.2f}x "
            f"the floor (analysis {phases['factorisation_analysis']:.1f} s, constraint modes "
            f"{phases['constraint_modes']:.1f} s, fixed-interface modes {phases['fixed_interface_modes']:.1f} s); {rest}")


def stage(name, path, changes_warm, change_part, skip_full):
    cache = Path(tempfile.mkdtemp(prefix="se-bench-"))
    print(f"\n{name} ({path.name})")
    cold = run(path, "superelements", cache)
    print(f"  superelements, cold cache: {cold['seconds']:.1f} s, peak {cold['peak_gb']:.2f} GB "
          f"({cold['mesh']['dofs']} DOFs -> {cold['mesh'].get('reduced_coordinates')} coordinates)")
    for p in cold["superelements"]["parts"]:
        print(f"    {p['name']}: {p['dofs']} DOFs, {p['interface_dofs']} interface DOFs + {p['modes_kept']} modes "
              f"(to {p['cutoff_hz']:.4g} Hz), {p['seconds_to_reduce']:.1f} s" + (f" (as {p['same_as']})" if p["same_as"] else ""))
        if not p["same_as"]:
            print("      " + floor_line(p["reduction_phases_s"]))
    warm = run(path, "superelements", cache, changes_warm)
    print(f"  warm, only {', '.join(changes_warm)} changed: {warm['seconds']:.1f} s, peak {warm['peak_gb']:.2f} GB")
    for options in ((), ("--vtu", "--pictures")):
        seconds, outputs = warm_process(path, cache, changes_warm, options)
        print(f"  warm as a whole process (flexdesign analyze {' '.join(options) or 'with its default outputs'}: "
              f"{outputs}): {seconds:.1f} s")
    part = run(path, "superelements", cache, change_part)
    print(f"  one part parameter changed ({', '.join(change_part)}): {part['seconds']:.1f} s, peak {part['peak_gb']:.2f} GB")
    if skip_full:
        return
    full = run(path, "full", cache)
    print(f"  --full: {full['seconds']:.1f} s, peak {full['peak_gb']:.2f} GB")
    print(f"  ratios to --full: cold {cold['seconds'] / full['seconds']:.3f} (memory {cold['peak_gb'] / full['peak_gb']:.2f}), "
          f"warm {warm['seconds'] / full['seconds']:.4f}, one part {part['seconds'] / full['seconds']:.3f}")
    print(f"  superelements vs --full (relative): {compare(cold, full)}")


def eigensolvers():
    """The Li guider's 20 fixed-interface modes, the boss held: ARPACK one solve at a time against blocks."""
    from flexdesign import geometry, inputs
    from flexdesign.fe import solvers, substructure
    from flexdesign.fe.problem import REFINE_FOR_REDUCTION, Problem
    from flexdesign.inputs import PartSpec

    s = inputs.load(ROOT / "geometry" / "li2021_stage.toml")
    part = geometry.layout(s).parts[0]
    model = geometry.build_part(s, part)
    p = Problem.build(model, PartSpec(kind="part", material=s.material, params={}, mesh=s.mesh), {},
                      refine=REFINE_FOR_REDUCTION, keep_stiffness=False)
    idx = np.concatenate([p.dofmap.T[r.dofs(p.dofmap.n_node_dofs)].indices for r in p.references])
    KinvCt = np.column_stack([p.unit_load_response(r) for r in p.references])
    Psi = KinvCt @ np.linalg.inv(KinvCt[idx])
    import scipy.sparse.linalg as spla

    n = p.factor.n
    Mop = p.reduced_mass_operator()

    def op(x):
        y = np.asarray(p.factor.solve(x)).ravel()
        return y - Psi @ y[idx]

    t0 = time.perf_counter()
    v0 = np.random.default_rng(12345).standard_normal(n)
    w_a, _ = spla.eigsh(p.factor.matrix_operator(), k=20, M=Mop, sigma=0.0, which="LM",
                        OPinv=spla.LinearOperator((n, n), matvec=op, dtype=float), v0=v0 - Psi @ v0[idx],
                        tol=substructure.MODE_TOLERANCE, ncv=41)
    t_arpack = time.perf_counter() - t0
    t0 = time.perf_counter()
    w_b, _ = solvers.block_lanczos(p.factor.solve, Mop, n, 20, block=substructure.MODE_BLOCK,
                                   tol=substructure.MODE_TOLERANCE, project=lambda X: X - Psi @ X[idx])
    t_block = time.perf_counter() - t0
    diff = np.abs(np.sqrt(np.sort(w_a)) / np.sqrt(w_b) - 1).max()
    print(f"\nthe Li guider's 20 fixed-interface modes ({n} DOFs): ARPACK {t_arpack:.1f} s, block Lanczos "
          f"({substructure.MODE_BLOCK} a block) {t_block:.1f} s: ratio {t_block / t_arpack:.2f}; frequencies agree to "
          f"{diff:.1e}")
    p.release()


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--skip-full", action="store_true", help="no --full runs (they take minutes and 15 GB)")
    ap.add_argument("--li-only", action="store_true")
    ap.add_argument("--xiao-only", action="store_true")
    args = ap.parse_args()
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    if not args.xiao_only:
        stage("Li et al. stage", ROOT / "geometry" / "li2021_stage.toml", {"movable_mass": "9 kg"},
              {"lever.hinge_thickness": "1.02 mm"}, args.skip_full)
        eigensolvers()
    if not args.li_only:
        stage("Xiao & Li 3-PUU stage", ROOT / "geometry" / "xiao_3puu.toml", {"platform_mass": "0.25 kg"},
              {"limb.hinge_thickness": "1.05 mm"}, args.skip_full)


if __name__ == "__main__":
    main()
