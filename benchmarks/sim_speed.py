"""Closed-loop simulation speed (not a test): one simulated second at a 5 kHz servo rate, the Li
SMC loop with 11 nm sensor noise, on (a) the paper's nominal plant and (b) an FE plant: a stage's
Craig-Bampton ROM driven by three walking piezo actuators; and (c) the 3-PUU's 20 s helix under its terminal
sliding mode (examples/xiao_helix_tsmc.toml), compiled and as the Python loop.  Prints the wall time, the speed
relative to real time and the ratio to the goal (issue 6: >= 100x faster than real time with a ~30-state ROM).

The ROM is the small test stage's (tests/test_stage_kinds.py SMALL_STAGE at a 1.2 mm mesh, Guyan plus
a few fixed-interface modes), built once (~1 min), or read from ``--rom FILE``.

    python benchmarks/sim_speed.py [--rom stage_rom.npz] [--modes 2]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
GOAL = 100.0  # x faster than real time


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--rom", help="a stage ROM (flexdesign rom --inputs displacement); default: build one")
    parser.add_argument("--modes", type=int, default=2, help="fixed-interface modes of the built ROM")
    args = parser.parse_args()
    from flexdesign.rom.model import load
    from flexdesign.inputs import simulation as simspec
    from flexdesign.sim.experiment import simulate

    if args.rom:
        rom_path = Path(args.rom)
    else:
        from flexdesign import inputs
        from flexdesign.rom.build import build_rom
        sys.path.insert(0, str(ROOT / "tests"))
        from test_stage_kinds import SMALL_STAGE
        rom = build_rom(inputs.parse({**SMALL_STAGE, "mesh": {"size": "1.2 mm"}}), modes=args.modes,
                        inputs="displacement", actuator_stiffness=2e7)
        rom_path = Path("/tmp/flexdesign_sim_speed_rom.npz")
        rom.save(rom_path)
    rom = load(rom_path)
    base = {"duration": "1 s", "servo_period": "0.2 ms", "seed": 1,
            "controller": {"type": "smc", "velocity": "lowpass", "cutoff": "500 Hz"}, "sensors": {"noise_pv": "11 nm"},
            "trajectory": {"type": "step", "start": ["0 um", "0 urad", "0 urad"], "target": ["2 um", "0 urad", "0 urad"],
                           "at": "0.01 s"}}
    print(f"{'plant':>28}  {'states':>6}  {'wall (s)':>8}  {'x real time':>11}  {'/ goal 100x':>11}")
    for label, plant in (("li2021 nominal", "li2021"), (f"FE ROM ({rom.n} coordinates)", str(rom_path))):
        s = simspec.parse({**base, "plant": plant})
        simulate(s)  # warm-up (imports, discretisation caches)
        t0 = time.perf_counter()
        _, m = simulate(s)
        wall = time.perf_counter() - t0
        states = 6 if plant == "li2021" else 6 + 2 * rom.n
        speed = 1.0 / wall
        print(f"{label:>28}  {states:>6}  {wall:>8.3f}  {speed:>11.1f}  {speed / GOAL:>11.3f}   "
              f"(z settles in {m['settling_time_s']['z'] * 1e3:.1f} ms)")
    helix(GOAL)


def helix(goal: float):
    """The 3-PUU's helix: the compiled task-space loop against the Python loop it is tested against."""
    from flexdesign.inputs import simulation as simspec
    from flexdesign.sim import build, loop

    s = simspec.load(ROOT / "examples" / "xiao_helix_tsmc.toml")
    for compiled in (True, True, False):  # the first compiled run loads numba's cache
        e = build.build(s)
        t0 = time.perf_counter()
        trace = loop.run(e.plant, e.controller, e.trajectory, sensors=e.sensors, compiled=compiled, **e.run_options)
        wall = time.perf_counter() - t0
        if compiled:
            compiled_wall = wall
    speed = s.duration / compiled_wall
    print(f"{'3-PUU helix, tsmc (compiled)':>28}  {12:>6}  {compiled_wall:>8.3f}  {speed:>11.1f}  {speed / goal:>11.3f}")
    print(f"{'3-PUU helix, tsmc (Python)':>28}  {12:>6}  {wall:>8.3f}  {s.duration / wall:>11.1f}  "
          f"{s.duration / wall / goal:>11.3f}   ({trace.info['loop']}: the reference the compiled loop is tested against)")


if __name__ == "__main__":
    main()
