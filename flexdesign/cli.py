"""The ``flexdesign`` command: a thin layer over the pipeline.  Bad input -> one line, exit code 2."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .errors import InputError


def _analyze(args):
    from . import spec as specmod
    from .report import text as report_text
    from .analysis.analyze import analyze
    from .analysis.convergence import convergence_study
    from .io.output import staged_directory, write_json, write_vtu

    spec = specmod.load(args.file)
    result = analyze(spec, n_modes=args.modes)
    if args.convergence:
        result.results["convergence"] = convergence_study(spec, result, n_modes=args.modes)
    with staged_directory(args.out) as tmp:
        mesh = result.problem.mesh
        u = result.problem.node_displacements(result.u_full)
        from .fe.stress import von_mises
        write_vtu(tmp / "static.vtu", mesh, {"displacement_m": u, "stress_pa": result.nodal_stress,
                                             "von_mises_pa": von_mises(result.nodal_stress)})
        if result.mode_shapes is not None:
            for k in range(result.mode_shapes.shape[1]):
                shape = result.problem.node_displacements(result.mode_shapes[:, k])
                write_vtu(tmp / f"mode_{k + 1:02d}.vtu", mesh, {"mode_shape": shape})
        write_json(tmp / "results.json", result.results)
        summary = report_text.summary(result.results)
        (tmp / "report.md").write_text(report_text.markdown(result.results, args.file))
    print(summary)
    print(f"wrote {Path(args.out) / 'results.json'}")


def _mesh(args):
    from . import geometry
    from . import spec as specmod
    from .io import meshfiles

    model = geometry.build(specmod.load(args.file))
    quality = meshfiles.quality(model)  # refuses an invalid mesh before anything is written
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.tmp{out.suffix}")
    try:
        info = meshfiles.write(model, tmp)
        tmp.replace(out)
    finally:
        tmp.unlink(missing_ok=True)
    print(meshfiles.quality_line(quality))
    extra = f" (watertight, {info['triangles']} triangles, unit {info['stl_unit']})" if info.get("watertight") else ""
    print(f"wrote {out}{extra}")


def _show(args):
    from . import geometry
    from . import spec as specmod
    from .fe.problem import resolve_references
    from .report.show import render

    spec = specmod.load(args.file)
    out = Path(args.out)
    if out.suffix.lower() != ".png":
        raise InputError(f"--out: show writes a PNG picture; got {out.name!r}")
    model = geometry.build(spec)
    out.parent.mkdir(parents=True, exist_ok=True)
    render(model, out, resolve_references(model, spec), title=f"{spec.name}: {model.description}")
    print(f"wrote {out}")


def main(argv=None):
    parser = argparse.ArgumentParser(prog="flexdesign", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    a = sub.add_parser("analyze", help="static + modal FE of a part or stage description (TOML)")
    a.add_argument("file")
    a.add_argument("--out", required=True, help="output folder (results.json, VTU files)")
    a.add_argument("--modes", type=int, default=6, help="number of modes (0 skips the modal solve); default 6")
    a.add_argument("--convergence", action="store_true",
                   help="also solve at two coarser meshes and estimate the discretisation error")
    a.set_defaults(run=_analyze)
    m = sub.add_parser("mesh", help="mesh a description and write it (.vtu, .msh, .stl) with a quality line")
    m.add_argument("file")
    m.add_argument("--out", required=True, help="part.vtu | part.msh | part.stl")
    m.set_defaults(run=_mesh)
    sh = sub.add_parser("show", help="render the part (named regions coloured, reference points marked) to PNG")
    sh.add_argument("file")
    sh.add_argument("--out", required=True, help="part.png")
    sh.set_defaults(run=_show)
    args = parser.parse_args(argv)
    try:
        args.run(args)
    except InputError as exc:
        print(f"flexdesign: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("flexdesign: interrupted", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
