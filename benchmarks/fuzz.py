"""Hostile input at scale (issue 22): N random variants of the shipped geometry files through `flexdesign mesh`,
each in a child process with a 60 s limit; every outcome sorted (flexdesign/io/fuzz.py).  Goal: zero tracebacks,
zero runs over 60 s, zero over 4 GB, every error one line naming the key.

    python benchmarks/fuzz.py [--n 1000] [--seed 1] [--workers 2]
"""

from __future__ import annotations

import argparse
import collections
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from flexdesign.io.fuzz import run_one, variants  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--time-limit", type=float, default=60.0)
    args = ap.parse_args()
    files = sorted((ROOT / "geometry").glob("*.toml"))
    todo = variants(files, args.n, args.seed)
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as d, ThreadPoolExecutor(args.workers) as pool:
        outcomes = list(pool.map(lambda v: run_one(*v, Path(d) / "variants", args.time_limit,
                                                   source_dir=ROOT / "geometry"), todo))
    counts = collections.Counter(o.status for o in outcomes)
    bad = [o for o in outcomes if o.status not in ("error", "ok")]
    for o in bad:
        print(f"{o.status:9s} {o.variant} ({o.what}): {o.message} [{o.seconds:.1f} s, {o.peak_gb:.2f} GB]")
    slowest = max(outcomes, key=lambda o: o.seconds)
    largest = max(outcomes, key=lambda o: o.peak_gb)
    print(f"{len(outcomes)} variants in {time.perf_counter() - t0:.0f} s: " + ", ".join(f"{k} {v}" for k, v in
                                                                                   sorted(counts.items())))
    print(f"slowest {slowest.seconds:.1f} s ({slowest.variant}: {slowest.what}); largest {largest.peak_gb:.2f} GB "
          f"({largest.variant}: {largest.what})")
    print(f"goal: 0 tracebacks / hangs / over 4 GB / unclear -> {len(bad)} (ratio to goal: {len(bad)} / 0)")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
