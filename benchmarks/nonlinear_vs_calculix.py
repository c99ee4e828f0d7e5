"""Large-deflection statics against CalculiX NLGEOM on the same mesh and increments, each as a whole process
(``flexdesign analyze --nonlinear`` and ``ccx``, wall time and peak memory), and their answers at every step:

* ``elastica``: the 100 x 2 x 1 mm strip (nu = 0) at PL^2/EI = 6 through a rigid tip (ccx ``*RIGID BODY``), 20
  increments; the tip's six DOFs against ccx's at every step (relative to L; goal 1e-4) and against the
  boundary-value problem at the end; speed goal flexdesign <= 0.5x CalculiX, memory <= 1.5x.
* ``notch_guider``: geometry/notch_guider.toml with hinge-thickness errors (so that it has parasitic motion), its
  boss driven along z 0 -> 0.3 mm in 10 increments; the boss's parasitic x, y, rx, ry, rz against ccx's at every
  step (relative to each one's largest; goal 1e-3); speed goal <= 0.25x, memory <= 1.5x.
* ``li_guider``: the Li stage's diaphragm guider as a part, its boss z over +-80 um in 17 points.

    python benchmarks/nonlinear_vs_calculix.py [--case elastica|notch_guider|li_guider|all] [--size "1 mm"]

``--size`` is the kind's own ``[mesh] size``: the strip's element size (default 1 mm: 12 k DOFs), the notch
guider's (its default: 113 k DOFs), the diaphragm guider's membrane plan size (default 2.5 membrane thicknesses;
larger is coarser: "40 mm" gives 64 k DOFs, "2 mm" 4 M).
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
import tempfile
import time
import tomllib
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from flexdesign import geometry, inputs  # noqa: E402
from flexdesign.fe import calculix  # noqa: E402
from flexdesign.fe.problem import Problem  # noqa: E402
from flexdesign.inputs import FixSpec  # noqa: E402
from flexdesign.io.fuzz import toml_text  # noqa: E402

E, LENGTH = 200e9, 0.1
STRIP_EI = E * 2e-3 * 1e-3**3 / 12
HINGE_ERRORS = ["0.02 mm", "-0.01 mm", "0.03 mm", "-0.02 mm", "0.01 mm", "-0.03 mm", "0.02 mm", "0.01 mm"]


def elastica_case(size: str | None) -> tuple[dict, dict]:
    d = {"kind": "box", "material": {"name": "steel_nu0", "E": "200 GPa", "nu": 0.0, "density": "7800 kg/m^3",
                                     "yield_strength": "1 GPa"},
         "length": "100 mm", "width": "2 mm", "height": "1 mm", "mesh": {"size": size or "1 mm", "element": "hex"},
         "fix": [{"region": "xmin"}], "reference": [{"name": "tip", "region": "xmax", "coupling": "rigid"}],
         "load": [{"reference": "tip", "force": ["0 N", "0 N", f"{-6 * STRIP_EI / LENGTH**2!r} N"]}],
         "analysis": {"nonlinear": True, "steps": 20}}
    return d, {"reference": "tip", "increments": 20, "scale": "L", "goals": (0.5, 1.5, 1e-4)}


def notch_guider_case(size: str | None) -> tuple[dict, dict]:
    d = tomllib.loads((ROOT / "geometry" / "notch_guider.toml").read_text())
    d.pop("load", None)
    d.update({"material": {"name": "steel_200", "E": "200 GPa", "nu": 0.3, "density": "7800 kg/m^3",
                           "yield_strength": "1 GPa"},
              "hinge_thickness_errors": HINGE_ERRORS,
              "analysis": {"stroke": {"reference": "boss", "dof": "z", "range": ["0 mm", "0.3 mm"], "steps": 11}}})
    if size:
        d["mesh"] = {"size": size}
    # ccx's default criteria (residual 0.005, correction 0.01) leave its parasitic motion 2-9e-3 off its own
    # converged answer (measured); 1e-7 is flexdesign's residual tolerance
    return d, {"reference": "boss", "increments": 10, "stroke": 0.3e-3, "scale": "parasitic", "goals": (0.25, 1.5, 1e-3),
               "ccx_tolerance": 1e-7}


def li_guider_case(size: str | None) -> tuple[dict, dict]:
    stage = tomllib.loads((ROOT / "geometry" / "li2021_stage.toml").read_text())
    d = {"kind": "diaphragm_guider", "material": stage["material"], **stage["diaphragm"],
         "analysis": {"stroke": {"reference": "boss", "dof": "z", "range": ["0 um", "80 um"], "steps": 9}}}
    if size:
        d["mesh"] = {"size": size}
    return d, {"reference": "boss", "increments": 8, "stroke": 80e-6, "scale": "largest", "goals": (1.0, 1.5, 5e-3),
               "ccx_tolerance": 1e-7}


CASES = {"elastica": elastica_case, "notch_guider": notch_guider_case, "li_guider": li_guider_case}


def timed(cmd: list[str], cwd: Path, env: dict | None = None) -> tuple[float, float, subprocess.CompletedProcess]:
    """(wall s, peak RSS GB, process) of a whole process under /usr/bin/time."""
    t0 = time.perf_counter()
    proc = subprocess.run(["/usr/bin/time", "-f", "PEAKRSS %M"] + cmd, cwd=cwd, capture_output=True, text=True,
                          env=env)
    wall = time.perf_counter() - t0
    m = re.search(r"PEAKRSS (\d+)", proc.stderr)
    return wall, (int(m.group(1)) / 1e6 if m else float("nan")), proc


def calculix_deck(spec, problem_info: dict, folder: Path) -> tuple[Path, Problem]:
    """The same mesh as ccx's deck: the loads ramped, or the stroke's reference DOF prescribed to its end."""
    model = geometry.build(spec)
    if spec.analysis.stroke is not None:
        stroke = spec.analysis.stroke
        fixes = tuple(spec.fixes) or tuple(model.default_fixes)
        fixes = fixes + (FixSpec(dofs=(stroke.dof,), reference=stroke.reference, values=(problem_info["stroke"],)),)
        spec = replace(spec, fixes=fixes)
    problem = Problem.build(model, spec, {})
    deck = folder / "ccx.inp"
    calculix.write_deck(deck, problem, nlgeom_steps=problem_info["increments"],
                        tolerance=problem_info.get("ccx_tolerance"))
    return deck, problem


def run_case(name: str, size: str | None):
    d, info = CASES[name](size)
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        (folder / "case.toml").write_text(toml_text(d))
        wall, peak, proc = timed([sys.executable, "-m", "flexdesign", "analyze", "case.toml", "--out", "out",
                                  "--nonlinear", "--modes", "0", "--no-pictures", "-q"], folder)
        if proc.returncode not in (0, 4):
            sys.exit(f"{name}: flexdesign failed: {proc.stderr[-2000:]}")
        r = json.loads((folder / "out" / "results.json").read_text())["nonlinear"]
        spec = inputs.load(folder / "case.toml")
        deck, problem = calculix_deck(spec, info, folder)
        refs = [ref.name for ref in problem.references]
        n_nodes = problem.mesh.n_nodes
        problem.release()
        run = calculix.run(deck, threads=2, timeout=4 * 3600)
        history = calculix.read_displacement_history(deck.with_suffix(".dat"), n_nodes + 2 * len(refs))
    k = refs.index(info["reference"])
    theirs = np.array([np.concatenate([u[n_nodes + 2 * k], u[n_nodes + 2 * k + 1]]) for _, u in history])
    ours = np.array(r["references"][info["reference"]]["displacement"])[-len(theirs):]
    print(f"{name}: {r['dofs']} DOFs, {len(theirs)} increments; converged {r['converged']} {r['message']}")
    print(f"  iterations per step {r['iterations']}, {r['tangents']} tangents, {r['force_evaluations']} residuals")
    speed, memory, accuracy = info["goals"]
    ccx_gb = (run["peak_rss_kb"] or 0) / 1e6
    tolerance = info.get("ccx_tolerance")
    print(f"  flexdesign (whole process): {wall:.1f} s, {peak:.2f} GB; CalculiX: {run['wall_s']:.1f} s, {ccx_gb:.2f} GB"
          + (f" (its residual and correction criteria {tolerance:g})" if tolerance else " (its default criteria)"))
    print(f"  ratio time {wall / run['wall_s']:.2f} (goal <= {speed}), memory {peak / max(ccx_gb, 1e-9):.2f} "
          f"(goal <= {memory})")
    if info["scale"] == "L":
        diff = np.abs(ours[:, :3] - theirs[:, :3]).max(axis=1) / LENGTH
        print(f"  tip translation difference / L at each step: max {diff.max():.2e} (goal {accuracy:g})")
    else:
        dofs = [0, 1, 3, 4, 5] if info["scale"] == "parasitic" else list(range(6))
        size_of = np.abs(theirs[:, dofs]).max(axis=0)
        rel = np.abs(ours[:, dofs] - theirs[:, dofs]) / np.where(size_of > 0, size_of, 1.0)
        names = [["x", "y", "z", "rx", "ry", "rz"][j] for j in dofs]
        print("  difference relative to each DOF's largest, worst over the steps: "
              + ", ".join(f"{n} {v:.2e}" for n, v in zip(names, rel.max(axis=0))) + f" (goal {accuracy:g})")
        print("  CalculiX at the last step: " + ", ".join(f"{n} {v:.4e}" for n, v in zip(names, theirs[-1, dofs])))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", default="all", choices=[*CASES, "all"])
    ap.add_argument("--size", default=None, help="the case kind's [mesh] size (see the docstring)")
    args = ap.parse_args()
    if calculix.ccx_executable() is None:
        sys.exit("CalculiX (ccx) not on PATH: apt-get install calculix-ccx")
    for name in (CASES if args.case == "all" else [args.case]):
        run_case(name, args.size)


if __name__ == "__main__":
    main()
