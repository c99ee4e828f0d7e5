"""The linear error budget (``flexdesign tolerance --method linear``) against Monte Carlo of the same scatter
(``--method monte-carlo``): each figure's standard deviation both ways, their ratio, and the two runs' times.

The default scatter is the stage-level guider comparison's: each lever's notch +-10 um and limb angle +-0.05 deg,
the membrane and slots +-10 um, each actuator's axis +-0.1 deg about two axes, its drive's guidance +-30 %.

    python benchmarks/budget_vs_monte_carlo.py [--file geometry/li2021_design.toml] [--size "3 mm"]
        [--samples 64] [--workers 2] [--out DIR]   (an --out keeps both runs: a rerun resumes the Monte Carlo)
"""

from __future__ import annotations

import argparse
import glob
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
SCATTER = ["actuator_misalignment=0.1 deg", "drive_guidance=0.3"]  # the rest: the tolerance defaults
FIGURES = [f"J.{i}.{j}" for i in range(3) for j in range(3)] + [
    "modes.0.frequency_hz", "modes.1.frequency_hz", "modes.2.frequency_hz", "coupling.z.parasitic.x",
    "coupling.z.parasitic.y", "coupling.z.parasitic.rz", "full_stroke.safety_factor"]


def flexdesign(*args) -> float:
    t0 = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "flexdesign", *args, "-q"], capture_output=True, text=True)
    if done.returncode not in (0, 3):
        sys.exit(f"failed: flexdesign {' '.join(args)}\n{done.stderr}")
    return time.perf_counter() - t0


def lookup(results: dict, path: str):
    node = results
    for part in path.split("."):
        node = node[int(part)] if isinstance(node, list) else node[part]
    return node


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--file", default=str(ROOT / "geometry" / "li2021_design.toml"))
    ap.add_argument("--size", default="3 mm", help="mesh size (default 3 mm: the Li levers' floor)")
    ap.add_argument("--samples", type=int, default=64)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default=None)
    a = ap.parse_args()
    out = Path(a.out) if a.out else Path(tempfile.mkdtemp(prefix="flexdesign-budget-"))
    out.mkdir(parents=True, exist_ok=True)
    file = out / "stage.toml"
    file.write_text(f'base = "{Path(a.file).resolve()}"\n[mesh]\nsize = "{a.size}"\n')
    scatter = [x for s in SCATTER for x in ("--tolerance", s)]
    cache = ["--cache", str(out / "cache")]
    t_linear = flexdesign("tolerance", str(file), "--out", str(out / "linear"), "--method", "linear", *scatter, *cache)
    mc_args = ["tolerance", str(file), "--out", str(out / "mc"), "--method", "monte-carlo", "--samples", str(a.samples),
               "--workers", str(a.workers), *scatter, *cache]
    t_mc = flexdesign(*mc_args, *(["--resume"] if (out / "mc").exists() else []))
    budget = json.loads((out / "linear" / "budget.json").read_text())["figures"]
    samples = [json.loads(Path(f).read_text()) for f in glob.glob(str(out / "mc" / "points" / "*" / "results.json"))]
    print(f"linear budget {t_linear:.0f} s; Monte Carlo {len(samples)} samples {t_mc:.0f} s "
          f"({a.size}; a std from {len(samples)} samples is itself +-{100 / np.sqrt(2 * (len(samples) - 1)):.0f} %)")
    print(f"{'figure':28s} {'nominal':>12s} {'MC median':>12s} {'MC std':>10s} {'linear std':>10s} {'linear/MC-1':>11s}")
    for f in FIGURES:
        v = np.array([lookup(r, f) for r in samples], float)
        b = budget.get(f)
        if b is None:  # no derivative (a symmetric design's parasitic motion at round-off: budget.md's notes)
            print(f"{f:28s} {'':12s} {np.median(v):12.6g} {v.std(ddof=1):10.4g} {'no band':>10s}")
            continue
        pair = "  (a mode pair)" if b.get("pair") else ""
        print(f"{f:28s} {b['nominal']:12.6g} {np.median(v):12.6g} {v.std(ddof=1):10.4g} {b['std']:10.4g} "
              f"{100 * (b['std'] / v.std(ddof=1) - 1):+10.1f} %{pair}")


if __name__ == "__main__":
    main()
