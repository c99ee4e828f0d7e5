"""Study scaling benchmark (not a test): a 16-point sweep with 1 and 2 local workers and through a
dask LocalCluster; prints points per minute and the speed-up.  Goal (issue 8): >= 1.8x on 2 cores.

Each point is the bridge lever of geometry/bridge_lever.toml at a different limb angle (~28 k DOFs,
1 mode); points run single-threaded (flexdesign.studies.jobs.POINT_ENVIRONMENT) so that every executor
gives the same numbers, which is also what makes two workers scale on two cores.

    python benchmarks/study_scaling.py [--points 16]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def study_file(folder: Path, points: int) -> Path:
    angles = ", ".join(f'"{6 + 1.5 * k:g} deg"' for k in range(points))
    path = folder / "sweep.toml"
    path.write_text(f'''base = "{ROOT / 'geometry' / 'bridge_lever.toml'}"
[parameters]
limb_angle = [{angles}]
[outputs]
R = "analytic.amplification_uniform_limbs.fe"
f1 = "modes.0.frequency_hz"
[analysis]
modes = 1
''')
    return path


def timed(path: Path, out: Path, **options) -> float:
    from flexdesign.studies import run

    t0 = time.perf_counter()
    rows = run.run(run.load(path), out, **options).rows
    assert all(r["status"] == "ok" for r in rows), [r.get("error") for r in rows if r["status"] != "ok"]
    return time.perf_counter() - t0


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=16)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        path = study_file(tmp, args.points)
        one = timed(path, tmp / "w1", workers=1)
        two = timed(path, tmp / "w2", workers=2)
        from distributed import LocalCluster
        with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
            dask = timed(path, tmp / "dask", scheduler=cluster.scheduler_address)
    n = args.points
    print(f"{n} points (bridge lever, ~28 k DOFs each)")
    for label, t in (("1 worker", one), ("2 workers", two), ("dask LocalCluster, 2 workers", dask)):
        print(f"  {label:<30} {t:7.1f} s  {60 * n / t:6.1f} points/min  speed-up {one / t:4.2f}x")
    print(f"goal: >= 1.8x on 2 cores; 2 workers: {one / two:.2f}x (ratio to goal {one / two / 1.8:.2f})")


if __name__ == "__main__":
    main()
