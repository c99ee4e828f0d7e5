"""Large-deflection statics against CalculiX NLGEOM on the same mesh (issue 19's speed goal): the Li stage's
diaphragm guider (geometry/li2021_stage.toml's [diaphragm], as a part: rim held, rigid boss) driven along z by
prescribed displacement over +-80 um in 17 points (8 increments each side of zero).  One run each; prints both
times, their ratio (goal <= 1x CalculiX's) and the largest displacement difference at every point.

    python benchmarks/nonlinear_vs_calculix.py [--size "2 mm"] [--threads 2]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
import tomllib
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from flexdesign import inputs  # noqa: E402
from flexdesign.analysis import nonlinear  # noqa: E402
from flexdesign.fe import calculix  # noqa: E402
from flexdesign.fe.problem import Problem  # noqa: E402
from flexdesign.inputs import FixSpec  # noqa: E402

STROKE = 80e-6  # m
STEPS = 17


def guider(size: str | None) -> dict:
    stage = tomllib.loads((ROOT / "geometry" / "li2021_stage.toml").read_text())
    d = {"kind": "diaphragm_guider", "material": stage["material"], **stage["diaphragm"],
         "analysis": {"stroke": {"reference": "boss", "dof": "z", "range": [f"{-STROKE * 1e6:g} um",
                                                                           f"{STROKE * 1e6:g} um"], "steps": STEPS}}}
    if size:
        d["mesh"] = {"size": size}
    return d


def calculix_branch(s, model, sign: float, folder: Path, threads: int):
    """ccx on the same mesh: the boss's z prescribed to sign x 80 um over (STEPS - 1) / 2 increments."""
    fixes = tuple(model.default_fixes) + (FixSpec(dofs=(2,), reference="boss", values=(sign * STROKE,)),)
    problem = Problem.build(model, replace(s, fixes=fixes), {})
    deck = folder / f"branch_{'up' if sign > 0 else 'down'}.inp"
    calculix.write_deck(deck, problem, nlgeom_steps=(STEPS - 1) // 2)
    problem.release()
    run = calculix.run(deck, threads=threads, timeout=4 * 3600)
    return run, calculix.read_displacement_history(deck.with_suffix(".dat"), model.mesh.n_nodes)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", default=None, help="mesh size (default: the stage's guider mesh)")
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    if calculix.ccx_executable() is None:
        sys.exit("CalculiX (ccx) not on PATH: apt-get install calculix-ccx")
    s = inputs.parse(guider(args.size), source_dir=ROOT / "geometry", name="li2021_guider")
    t0 = time.perf_counter()
    ours = nonlinear.run(s)
    t_ours = time.perf_counter() - t0
    r = ours.results["nonlinear"]
    print(f"Li guider, {r['dofs']} DOFs, +-{STROKE * 1e6:g} um in {STEPS} points")
    print(f"  flexdesign: {t_ours:.1f} s (build, buckling estimate and path; {sum(r['iterations'])} iterations, "
          f"{r['tangents']} tangents, {r['force_evaluations']} residuals), converged {r['converged']}")
    model = ours.problem.model
    with tempfile.TemporaryDirectory() as d:
        total, worst = 0.0, 0.0
        for sign in (-1.0, 1.0):
            run, history = calculix_branch(s, model, sign, Path(d), args.threads)
            total += run["wall_s"]
            for t, u in history:
                target = sign * STROKE * t
                k = int(np.argmin([abs(st.stroke - target) for st in ours.path.steps]))
                mine = ours.problem.node_displacements(ours.path.steps[k].u)
                worst = max(worst, float(np.abs(mine - u).max() / max(np.abs(u).max(), 1e-30)))
            print(f"  CalculiX branch {sign * STROKE * 1e6:+g} um: {run['wall_s']:.1f} s, peak "
                  f"{(run['peak_rss_kb'] or 0) / 1e6:.2f} GB, {len(history)} increments")
    print(f"  CalculiX NLGEOM: {total:.1f} s; ratio flexdesign / CalculiX = {t_ours / total:.2f} (goal <= 1)")
    print(f"  largest displacement difference at any point: {worst:.2e} of the largest displacement (goal < 5e-3)")
    s_curve = ours.results["stroke"]
    print(f"  force at +80 um: {s_curve['force'][-1]:.6g} N (linear {s_curve['linear']['force'][-1]:.6g} N); tangent "
          f"stiffness {s_curve['tangent_stiffness'][0]:.6g} .. {s_curve['tangent_stiffness'][len(s_curve['values']) // 2]:.6g}"
          f" .. {s_curve['tangent_stiffness'][-1]:.6g} N/m")


if __name__ == "__main__":
    main()
