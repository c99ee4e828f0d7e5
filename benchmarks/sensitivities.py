"""Design sensitivities (issue 28): their cost against one analysis, and their derivatives against central finite
differences of complete re-analyses (each side re-meshed).

* cost: the designed Li stage (geometry/li2021_design.toml at --size, default its own mesh), every parameter
  ``flexdesign sensitivity`` takes by default, as whole processes: one analysis with an empty cache, the
  sensitivities with an empty cache, again with only the nominal parts cached (after an analyze), and again
  with everything cached; each time and its ratio to the cold analysis (the goal: <= 3x);
* check: ``flexdesign sensitivity --verify`` for three parameters of each part of the Li stage (lever,
  membrane, movable ring) at --check-size, of the notch guider (hinge errors so that it has parasitic
  motion) and of the 3-PUU limb: how many derivatives agree within 2 % (or 1e-3 of the figure's largest, or
  the finite difference's own noise), and the worst disagreement.

    python benchmarks/sensitivities.py [--size "1.6 mm"] [--check-size "1.6 mm"] [--skip-cost] [--skip-check]
"""

from __future__ import annotations

import argparse
import csv
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DESIGN = ROOT / "geometry" / "li2021_design.toml"
GOAL = 3.0  # the sensitivities of every parameter within 3x one analysis


def run(args: list[str], cache: Path) -> float:
    t0 = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "flexdesign", *args, "-q", "--cache", str(cache)],
                          capture_output=True, text=True)
    if done.returncode not in (0, 3):
        sys.exit(f"failed: flexdesign {' '.join(args)}\n{done.stderr}")
    return time.perf_counter() - t0


def described(folder: Path, base: Path, size: str | None, extra: str = "") -> Path:
    path = folder / f"{base.stem}_bench.toml"
    lines = [f'base = "{base}"', extra]
    if size:
        lines += ["[mesh]", f'size = "{size}"']
    path.write_text("\n".join(lines) + "\n")
    return path


def cost(size: str | None):
    with tempfile.TemporaryDirectory() as scratch:
        scratch = Path(scratch)
        file = described(scratch, DESIGN, size)
        t_analysis = run(["analyze", str(file), "--out", str(scratch / "a"), "--no-pictures"], scratch / "c1")
        t_cold = run(["sensitivity", str(file), "--out", str(scratch / "s1"), "--no-pictures"], scratch / "c2")
        run(["analyze", str(file), "--out", str(scratch / "a3"), "--no-pictures"], scratch / "c3")
        t_nominal_cached = run(["sensitivity", str(file), "--out", str(scratch / "s3"), "--no-pictures"],
                               scratch / "c3")
        t_warm = run(["sensitivity", str(file), "--out", str(scratch / "s4"), "--no-pictures"], scratch / "c3")
        results = json.loads((scratch / "s1" / "results.json").read_text())
        n = len(results["sensitivity"]["parameters"])
        methods = {}
        for p in results["sensitivity"]["parameters"]:
            methods.setdefault(p["method"].split(":")[0].split(" (")[0], []).append(p["key"])
        print(f"cost, Li design stage at {size or 'its default mesh'}: {n} parameters, "
              f"{len(results['sensitivities'])} figures")
        print(f"  one analysis, empty cache:                 {t_analysis:8.1f} s (reference)")
        for what, t in (("sensitivities, empty cache", t_cold), ("sensitivities, nominal parts cached", t_nominal_cached),
                        ("sensitivities, everything cached", t_warm)):
            print(f"  {what + ':':42s} {t:8.1f} s  ratio {t / t_analysis:5.2f} (goal <= {GOAL:g})")
        for method, keys in methods.items():
            print(f"  {method}: {len(keys)} ({', '.join(keys)})")


def check(name: str, base: Path, size: str | None, parameters: list[str], extra: str = ""):
    with tempfile.TemporaryDirectory() as scratch:
        scratch = Path(scratch)
        file = described(scratch, base, size, extra)
        t = run(["sensitivity", str(file), "--out", str(scratch / "s"), "--parameters", ",".join(parameters),
                 "--verify", "--no-pictures"], scratch / "cache")
        rows = list(csv.DictReader(open(scratch / "s" / "check.csv")))
        bad = [r for r in rows if r["ok"] != "True"]
        noisy = sum(r["limited_by_noise"] == "True" for r in rows)
        print(f"check, {name} at {size or 'its default mesh'} ({', '.join(parameters)}): {len(rows)} derivatives, "
              f"{len(rows) - len(bad)} agree ({noisy} within the finite difference's noise), {t:.0f} s")
        for r in bad[:8]:
            print(f"  disagrees: {r['figure']} by {r['parameter']}: {float(r['scaled_semi_analytic']):.5g} against "
                  f"{float(r['scaled_finite_difference']):.5g} +- {float(r['finite_difference_error']):.2g}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", default=None, help="the cost run's mesh size (default: the description's own)")
    ap.add_argument("--check-size", default="1.6 mm", help="the Li stage's mesh in the check (default 1.6 mm)")
    ap.add_argument("--skip-cost", action="store_true")
    ap.add_argument("--skip-check", action="store_true")
    a = ap.parse_args()
    if not a.skip_cost:
        cost(a.size)
    if not a.skip_check:
        check("Li design stage, lever", DESIGN, a.check_size, ["lever.hinge_thickness", "lever.limb_thickness",
                                                                "lever1.limb_angle"])
        check("Li design stage, membrane", DESIGN, a.check_size, ["diaphragm.thickness", "diaphragm.slot_width",
                                                                   "diaphragm.boss_radius"])
        check("Li design stage, movable ring", DESIGN, a.check_size, ["movable_mass", "movable_radius",
                                                                       "movable_thickness"])
        errors = '["0.02 mm", "-0.01 mm", "0.03 mm", "0 mm", "-0.02 mm", "0.01 mm", "0 mm", "0.01 mm"]'
        check("notch guider", ROOT / "geometry" / "notch_guider.toml", None,
              ["hinge_thickness", "strut_width", "hinge_thickness_errors.2"], f"hinge_thickness_errors = {errors}")
        check("3-PUU limb", ROOT / "geometry" / "puu_limb.toml", None, ["hinge_thickness", "leaf_thickness",
                                                                        "rod_length"])


if __name__ == "__main__":
    main()
