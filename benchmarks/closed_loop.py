"""The closed loop as a design figure, printed: the dynamic error budget beside the time-domain simulation
(its RMS within 20 % is the check), and the tuned controller beside the paper's gains.

    python benchmarks/closed_loop.py                         # the nominal Li plant, the three experiments
    python benchmarks/closed_loop.py --rom reports/li2021/points/<key>/rom.npz   # and a stage's ROM
    python benchmarks/closed_loop.py --tune                  # and the controller tuned for each plant (~1-5 min each)

The simulation files are examples/li2021_step_1..3.toml; with --rom their plant is replaced by the ROM
(decoupling with its own static J); and the 3-PUU's helix under its terminal sliding mode
(examples/xiao_helix_tsmc.toml: its tracking error and the coils' hysteresis are sources too).  Nothing here is compared with itself: the budget is a frequency-domain
model of the linearised loop, the simulation the nonlinear sampled loop run in time.
"""

import argparse
import copy
import sys
import time
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

FILES = [ROOT / "examples" / f"li2021_step_{k}.toml" for k in (1, 2, 3)]
HELIX = [ROOT / "examples" / "xiao_helix_tsmc.toml"]


def experiments(rom: str | None, files=FILES):
    from flexdesign.sim.tuning import SimFile

    out = []
    for f in files:
        data = tomllib.loads(f.read_text())
        if rom:
            data = {**copy.deepcopy(data), "plant": str(Path(rom).resolve()), "decoupling": "plant"}
        out.append(SimFile(f.stem, data, f.parent))
    return out


def budget_table(label: str, files) -> float:
    """Each experiment's budget RMS beside its simulated RMS per axis; returns the worst ratio's distance from 1."""
    from flexdesign.inputs import simulation
    from flexdesign.report.text import nano
    from flexdesign.sim.experiment import simulate

    print(f"\n{label}: dynamic error budget vs the simulated steady state (true pose about the target)")
    print(f"{'experiment':16} {'axis':4} {'budget RMS':>11} {'simulated':>10} {'+-':>5} {'ratio':>6} {'exp. peak':>10} "
          f"{'sim. peak':>10} {'floor peak':>10}  {'largest source':28} {'slope':>6}")
    worst = 0.0
    for ex in files:
        t0 = time.perf_counter()
        m = simulate(simulation.parse(ex.data, name=ex.name, source_dir=ex.source_dir), budget=True)[1]["budget"]
        for axis in m["rms"]:
            k, unit = nano(axis)
            ratio = m["rms"][axis] / m["simulated"]["rms"][axis]
            worst = max(worst, abs(ratio - 1))
            top = max(m["share"], key=lambda s: m["share"][s][axis])
            source = f"{top} {100 * m['share'][top][axis]:.0f} %"
            scatter = m["simulated"]["rms_scatter"][axis]  # a window's RMS scatters by this (1 sigma, relative)
            print(f"{ex.name:16} {axis:4} {m['rms'][axis] * k:>8.3g} {unit:<2} {m['simulated']['rms'][axis] * k:>10.3g} "
                  f"{100 * scatter:>4.0f}% {ratio:>6.3f} {m['expected_peak'][axis] * k:>10.3g} {m['simulated']['peak'][axis] * k:>10.3g} "
                  f"{m['noise_floor']['expected_peak'][axis] * k:>10.3g}  {source:28} "
                  f"{m['switching_slope'][0]:>6.3g}")
        print(f"{'':16} ({time.perf_counter() - t0:.1f} s)")
    print(f"worst |budget / simulated - 1| = {worst:.3f} (goal <= 0.20)")
    return worst


def tune_table(label: str, files):
    from flexdesign.report.tune_report import lines
    from flexdesign.sim import tuning

    t0 = time.perf_counter()
    result = tuning.tune(tuning.prepare(files))
    print(f"\n{label}: the {result.controller} tuned ({time.perf_counter() - t0:.0f} s)")
    print("\n".join(lines(result)))


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rom", default=None, help="a stage's ROM (flexdesign rom --inputs displacement) as the plant too")
    p.add_argument("--tune", action="store_true", help="tune the SMC for each plant and print it beside the paper's")
    args = p.parse_args()
    plants = [("nominal Li plant", experiments(None))] + ([(f"ROM {args.rom}", experiments(args.rom))] if args.rom else [])
    plants.append(("3-PUU (Xiao & Li), helix", experiments(None, HELIX)))
    worst = max(budget_table(label, files) for label, files in plants)
    if args.tune:
        for label, files in plants:
            tune_table(label, files)
    return 0 if worst <= 0.2 else 1


if __name__ == "__main__":
    sys.exit(main())
