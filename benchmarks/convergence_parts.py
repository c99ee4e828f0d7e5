"""The per-part mesh-convergence check against a mesh it did not choose (a benchmark, not a test: ~2.5 min).

A stage from superelements at its default mesh is checked part by part (flexdesign.analysis.convergence.plan:
the guider's two coarser meshes, the levers' two finer ones, each alone).  Its estimate of each headline figure
is printed beside that figure's actual difference to the same stage meshed whole at a finer ``[mesh] size`` (every
part refined together: plan, width layers, blocks), which the check never sees.  An estimate below its actual
difference is an under-estimate (printed UNDER; the script exits 1 if any).  Default: the suite's small
notch-guider stage (tests/test_stage_kinds.py SMALL_STAGE) at its default mesh against x0.7 its finest element.

    python benchmarks/convergence_parts.py [--file FILE] [--scale 0.7]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def small_stage() -> dict:
    sys.path.insert(0, str(ROOT / "tests"))
    from test_stage_kinds import SMALL_STAGE

    return {k: v for k, v in SMALL_STAGE.items() if k != "mesh"}


def main(argv=None) -> int:
    from flexdesign import api
    from flexdesign.analysis.convergence import headline_quantities
    from flexdesign.io.cache import Cache

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--file", help="a z_tilt_stage description (default: the suite's small stage)")
    ap.add_argument("--scale", type=float, default=0.7, help="the reference's finest element, x the default's")
    args = ap.parse_args(argv)
    source = args.file or small_stage()
    cache = Cache(Path(tempfile.mkdtemp(prefix="convergence_parts_")))  # cold: nothing from earlier runs
    t0 = time.perf_counter()
    checked = api.analyze(source, modes=4, convergence=True, cache=cache).results
    t_check = time.perf_counter() - t0
    finest = checked["mesh"]["size_m"]
    t0 = time.perf_counter()
    reference = api.analyze(source, modes=4, cache=cache, **{"mesh.size": f"{finest * args.scale!r} m"}).results
    t_ref = time.perf_counter() - t0
    conv, ref = checked["convergence"], headline_quantities(reference)
    for part, t in conv["parts"].items():
        print(f"{part}: DOFs {' / '.join(str(lv['dofs']) for lv in t['levels'])} "
              f"({'finer' if t['reported_level'] == 0 else 'coarser'})")
    print(f"check {t_check:.0f} s; reference at x{args.scale} ({reference['mesh']['dofs']} DOFs) {t_ref:.0f} s")
    print(f"{'figure':36s} {'actual':>9s} {'estimated':>9s}  ratio")
    under = []
    for name, q in conv["quantities"].items():
        if name not in ref or name.startswith("coupling_"):  # round-off parasitics: no mesh figure
            continue
        actual = abs(q["value"] - ref[name][0]) / abs(ref[name][0])
        estimated = q["estimated_relative_error"]
        flag = "" if actual <= estimated else "  UNDER"
        under += [name] if flag else []
        print(f"{name:36s} {100 * actual:8.3f} % {100 * estimated:8.3f} %  {estimated / max(actual, 1e-300):6.2f}{flag}")
    print(f"{len(under)} under-estimated" + (f": {', '.join(under)}" if under else ""))
    return 1 if under else 0


if __name__ == "__main__":
    sys.exit(main())
