"""How far each kind's default mesh is from converged (a benchmark, not a test: ~25 min on two cores).

Issue 3 asks that a description file with no ``[mesh]`` table give stiffnesses and first frequencies
within 1 % of the converged value.  For every file in geometry/ (its ``[mesh]`` table dropped) this
solves the default mesh and two finer ones, ``[mesh] size`` x 0.7 and x 0.5 of the default size (x 0.8 and
x 0.65 where the finest would exceed FINEST_DOFS; every kind refines its whole mesh with the size: plan,
layers, blocks), extrapolates each figure from the three finest levels
(Richardson, flexdesign.analysis.convergence.richardson, h = the size), and prints the default's
relative error against that value: the reference stiffness matrix's diagonal and the first three
frequencies.  A whole stage is refined to x0.9 and x0.75
where the finest fits (STAGE_FINEST_DOFS: the Xiao stage, 1.14 M DOFs and 11.4 GB at x0.75); one too large
for that (the Li stage: 861 k DOFs, 15 GB at the default) is extrapolated from the default and the two
coarser levels of ``--convergence`` (x1.5 and x2.25, grown until each mesh has fewer nodes than the next
finer one: a stage's mesher may switch strategy with the size), which states the default's error only as
well as their asymptotic range allows (the Xiao stage's x2.25 level alone put a 1.7 % bound on its
actuators' k_rx, which the finer levels put at 0.32 %).

    python benchmarks/default_meshes.py [FILE ...]
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
STAGE_KINDS = ("z_tilt_stage", "puu3_stage")
FINE_SCALES, CLOSE_SCALES, STAGE_SCALES = (0.7, 0.5), (0.8, 0.65), (0.9, 0.75)
FINEST_DOFS = 700_000  # the finest level's DOFs, estimated as the default's x scale^-2.5 (extruded meshes: -2 to -3)
STAGE_FINEST_DOFS = 1_200_000


def figures(results: dict) -> dict[str, tuple[float, str]]:
    from flexdesign.analysis.convergence import headline_quantities

    wanted = {f"mode_{i}_frequency" for i in (1, 2, 3)}
    return {k: v for k, v in headline_quantities(results).items()
            if k in wanted or ("_stiffness_" in k and not k.startswith(("working_", "constraint_")))}


def study(path: Path) -> list[str]:
    """Solve the default and the scaled meshes of ``path``; one line per figure, the failures returned."""
    from flexdesign import inputs
    from flexdesign.analysis.analyze import analyze
    from flexdesign.analysis.convergence import CONVERGED_BELOW, coarser_levels, richardson

    s = inputs.load(path)
    s = replace(s, mesh=inputs.MeshSettings())
    t0 = time.perf_counter()
    default = analyze(s, n_modes=3).results
    size = default["mesh"]["size_m"]
    levels = {1.0: default}
    default_dofs = default["mesh"]["dofs"]
    if s.kind in STAGE_KINDS and default_dofs / STAGE_SCALES[-1] ** 2.5 > STAGE_FINEST_DOFS:  # too large to refine: coarser
        for level_spec, model in coarser_levels(s, size, default["mesh"]["nodes"]):
            levels[level_spec.mesh.size / size] = analyze(level_spec, n_modes=3, model=model).results
    else:
        scales = (STAGE_SCALES if s.kind in STAGE_KINDS else
                  FINE_SCALES if default_dofs / FINE_SCALES[-1] ** 2.5 <= FINEST_DOFS else CLOSE_SCALES)
        for scale in scales:
            levels[scale] = analyze(s.with_mesh_size(size * scale), n_modes=3).results
    order = sorted(levels, reverse=True)  # coarsest first
    finest3 = order[-3:]
    dofs = ", ".join(f"x{k:g} {levels[k]['mesh']['dofs']}" for k in order)
    print(f"\n{path.name}: default size {size * 1e3:.4g} mm; DOFs {dofs} ({time.perf_counter() - t0:.0f} s)", flush=True)
    per_level = {k: figures(lv) for k, lv in levels.items()}
    failed = []
    for name, (value, unit) in per_level[1.0].items():
        est = richardson(list(finest3), [per_level[k][name][0] for k in finest3])
        reference = est["extrapolated"]
        values = "  ".join(f"{per_level[k][name][0]:.6g}" for k in order)
        if reference is None:  # not monotone: the error is bounded by the largest change between levels
            error, how = est["estimated_relative_error"], "largest change"
        else:
            error, how = abs(value / reference - 1), f"p {est['observed_order']:.2f}"
        flag = "" if error < CONVERGED_BELOW else "  > 1 %"
        if flag:
            failed.append(f"{path.name} {name}")
        print(f"  {name:<34} {values}  {unit:<8} converged {reference if reference is not None else float('nan'):.6g} "
              f"({how}): default {100 * error:.2f} %{flag}", flush=True)
    return failed


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("files", nargs="*", type=Path)
    args = ap.parse_args()
    files = args.files or sorted((ROOT / "geometry").glob("*.toml"))
    failed = []
    for path in files:
        failed += study(path)
    print(f"\n{len(failed)} figures more than 1 % from converged" + (": " + ", ".join(failed) if failed else ""))


if __name__ == "__main__":
    main()
