"""Hostile input at scale (issues 22 and 26): N random variants of the files flexdesign reads — the shipped
descriptions (through `flexdesign mesh`), studies (`study --check`), simulations (`simulate`), damaged ROM files
(a simulation's plant) and hostile `rom --out part.fmu` options — each in a child process with a 60 s limit;
every outcome sorted (flexdesign/io/fuzz.py).  Goal: zero tracebacks, zero silent empty figures, zero runs over
60 s, zero over 4 GB, every error one line naming the key.

    python benchmarks/fuzz.py [--n 1000] [--seed 1] [--workers 2]
"""

from __future__ import annotations

import argparse
import collections
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from flexdesign.io.fuzz import file_type, fmu_variants, rom_variants, run_one, variants  # noqa: E402

# of every N variants: descriptions, studies, simulations, ROM files, FMU options
SHARES = {"description": 0.45, "study": 0.2, "simulation": 0.15, "rom": 0.1, "fmu": 0.1}


def plan(n: int, seed: int, scratch: Path) -> list[tuple]:
    """(name, data, what, kind, source folder) of every variant."""
    counts = {k: int(round(v * n)) for k, v in SHARES.items()}
    counts["description"] += n - sum(counts.values())
    todo = []
    for kind, folder in (("description", "geometry"), ("study", "studies"), ("simulation", "examples")):
        files = sorted(f for f in (ROOT / folder).glob("*.toml") if file_type(f) == kind)
        todo += [(*v, kind, ROOT / folder) for v in variants(files, counts[kind], seed)]
    rom = scratch / "cantilever.npz"
    subprocess.run([sys.executable, "-m", "flexdesign", "rom", str(ROOT / "geometry" / "cantilever.toml"),
                    "--out", str(rom), "--modes", "4"], check=True, capture_output=True)
    todo += [(*v, "simulation", scratch) for v in rom_variants(rom, counts["rom"], seed, scratch / "roms")]
    todo += [(*v, "fmu", ROOT) for v in fmu_variants(ROOT / "geometry" / "cantilever.toml", counts["fmu"], seed)]
    return todo


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--time-limit", type=float, default=60.0)
    args = ap.parse_args()
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as d:
        todo = plan(args.n, args.seed, Path(d))
        with ThreadPoolExecutor(args.workers) as pool:
            outcomes = list(pool.map(lambda v: (v[3], run_one(v[0], v[1], v[2], Path(d) / "variants", args.time_limit,
                                                              source_dir=v[4], kind=v[3])), todo))
    by_kind = collections.defaultdict(collections.Counter)
    for kind, o in outcomes:
        by_kind["rom" if o.variant.startswith("rom_") else kind][o.status] += 1
    bad = [o for _, o in outcomes if o.status not in ("error", "ok")]
    for o in bad:
        print(f"{o.status:9s} {o.variant} ({o.what}): {o.message} [{o.seconds:.1f} s, {o.peak_gb:.2f} GB]")
    runs = [o for _, o in outcomes]
    slowest = max(runs, key=lambda o: o.seconds)
    largest = max(runs, key=lambda o: o.peak_gb)
    print(f"{len(runs)} variants in {time.perf_counter() - t0:.0f} s")
    for kind, counts in sorted(by_kind.items()):
        print(f"  {kind:12s} " + ", ".join(f"{k} {v}" for k, v in sorted(counts.items())))
    print(f"slowest {slowest.seconds:.1f} s ({slowest.variant}: {slowest.what}); largest {largest.peak_gb:.2f} GB "
          f"({largest.variant}: {largest.what})")
    print(f"goal: 0 tracebacks / silent / noisy / hangs / over 4 GB / unclear -> {len(bad)} "
          f"(ratio to goal: {len(bad)} / 0)")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
