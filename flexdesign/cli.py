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


def _rom(args):
    from . import spec as specmod
    from .io.output import write_vtu
    from .rom.build import build_rom
    from .units import to_si

    spec = specmod.load(args.file)
    out = Path(args.out)
    if out.suffix.lower() not in (".npz", ".mat", ".json"):
        raise InputError(f"--out: ROM format must be .npz, .mat or .json, got {out.name!r}")
    cutoff = None
    if args.cutoff_hz is not None:
        try:
            cutoff = float(args.cutoff_hz)  # the option is in Hz; a unit may still be given ("2 kHz")
        except ValueError:
            cutoff = to_si(args.cutoff_hz, "frequency", "--cutoff-hz")
    k_act = to_si(args.actuator_stiffness, "stiffness", "--actuator-stiffness") if args.actuator_stiffness else None
    rom = build_rom(spec, method=args.method, n_modes=args.modes, cutoff_hz=cutoff, damping=args.damping,
                    inputs=args.inputs, actuator_stiffness=k_act,
                    rayleigh=tuple(args.rayleigh) if args.rayleigh else None)
    rom.save(out)
    checks = rom.info["checks"]
    print(f"{spec.name}: {rom.info['method']} ROM, {len(rom.interface_names)} interface DOFs + "
          f"{rom.info['modes_kept']} fixed-interface modes = {rom.n} coordinates (full model {rom.info['full_dofs']} DOFs)")
    print("inputs: " + ", ".join(rom.input_names))
    print(f"outputs: {len(rom.output_names)} (" + ", ".join(rom.output_names[:8])
          + (", ..." if len(rom.output_names) > 8 else "") + ")")
    print(f"static gain vs full FE: max relative difference {checks['static_gain_relative_error']:.2e}")
    print("mode  full FE (Hz)  ROM (Hz)  difference")
    for row in checks["frequencies"]:
        print(f"{row['mode']:>4}  {row['full_hz']:>12.6g}  {row['rom_hz']:>8.6g}  {100 * row['relative_error']:+.3f} %")
    missed = checks["first_mode_outside_tolerance"]
    print(f"first mode outside {100 * checks['frequency_tolerance']:.1f} %: "
          + (f"mode {missed}" if missed else "none of those checked"))
    if args.vtu:
        problem, red = rom.expansion
        folder = Path(args.vtu)
        folder.mkdir(parents=True, exist_ok=True)
        nb = red.n_boundary
        for k in range(red.T.shape[1] - nb):
            u = problem.node_displacements(problem.dofmap.T @ red.T[:, nb + k])
            write_vtu(folder / f"rom_mode_{k + 1:02d}.vtu", problem.mesh, {"mode_shape": u})
        print(f"wrote {red.T.shape[1] - nb} kept mode shapes to {folder}")
    print(f"wrote {out}")


def _simulate(args):
    from .io.output import staged_directory
    from .report.sim_plots import write_simulation
    from .sim import metrics
    from .sim import spec as simspec
    from .sim.experiment import simulate

    s = simspec.load(args.file)
    trace, m = simulate(s)
    with staged_directory(args.out) as tmp:
        write_simulation(tmp, s.name, trace, m)
    for window, peak in (m["max_tracking_error"] if "settling_time_s" not in m else {}).items():
        print(f"tracking error {window}: max {peak:.4g} m, RMS {m['rms_tracking_error'][window]:.4g} m")
    for name, value in m.get("claim_values", {}).items():
        print(f"claim {name}: {value:.4g} m")
    for axis in metrics.AXES if "settling_time_s" in m else ():
        st = m["settling_time_s"][axis]
        when = (f"{st * 1e3:.1f} ms" if st is not None else
                "never" if axis in m["stepped_axes"] or s.band is not None else "(not stepped)")
        print(f"{axis}: settling time {when}, steady-state peak error "
              f"{m['steady_state_peak_error'][axis]:.3g} {'m' if axis == 'z' else 'rad'} "
              f"(measured {m['steady_state_peak_error_measured'][axis]:.3g})")
    print(f"peak command {m['peak_command']:.4g}, chattering {m['chattering']:.3g}")
    for claim, ok in m.get("claim_met", {}).items():
        print(f"claim {claim}: {'met' if ok else 'NOT met'}")
    print(f"wrote {Path(args.out) / 'metrics.json'}")


def _study(args):
    import time

    from .report.study_report import write_csv, write_reports
    from .studies import run as studyrun
    from .studies import spec as studyspec

    study = studyspec.load(args.file)
    out = Path(args.out)
    t0 = time.perf_counter()
    if not isinstance(study, studyspec.Study):  # a comparison of designs
        return _comparison(study, args, out, t0)
    rows = studyrun.run_study(study, out, workers=args.workers, scheduler=args.scheduler, resume=args.resume)
    write_csv(rows, out / "results.csv")
    write_reports(study, rows, out, time.perf_counter() - t0)
    n_ok = sum(r["status"] == "ok" for r in rows)
    names = list(study.parameters) + list(study.outputs)
    print("  ".join(f"{n:>14}" for n in names) + "  status")
    for r in rows:
        vals = [r[f"param.{p}"] for p in study.parameters] + [r.get(o) for o in study.outputs]
        print("  ".join(f"{v:>14.6g}" if isinstance(v, float) else f"{str(v):>14}" for v in vals) + f"  {r['status']}"
              + (f" ({r['error']})" if r.get("error") else ""))
    print(f"{len(rows)} points, {n_ok} ok, {len(rows) - n_ok} failed; wrote {out / 'results.csv'} and {out / 'report.md'}")


def _comparison(comp, args, out: Path, t0: float):
    import time

    from .report.compare_report import write_comparison_reports
    from .studies.compare import run_comparison, verdict

    result = run_comparison(comp, out, workers=args.workers, scheduler=args.scheduler, resume=args.resume)
    write_comparison_reports(comp, result, out, time.perf_counter() - t0)
    names = [d.name for d in comp.designs]
    print(f"{'output':>24} {'':>16} " + " ".join(f"{n:>14}" for n in names) + "  winner")
    for line in verdict(comp, result):
        vals = [line["values"].get(n) for n in names]
        print(f"{line['output']:>24} {line['what']:>16} "
              + " ".join(f"{v:>14.6g}" if isinstance(v, float) else f"{str(v):>14}" for v in vals)
              + f"  {line['winner'] or '-'}" + (f" ({line['by']:.3g}x)" if line["by"] else ""))
    failed = [r for r in result["rows"] if r["status"] != "ok" or r.get("error")]
    for r in failed:
        print(f"{r['design']} {r['role']} {r['sweep']}: {r['status']} {r.get('error', '')}")
    print(f"{len(result['rows'])} points, {len(failed)} with errors; wrote {out / 'results.csv'} and "
          f"{out / 'report.md'}")


def _tolerance(args):
    from .analysis import tolerance
    from .io.output import write_json
    from .report.study_report import write_csv
    from .spec import read_toml
    from .studies import run as studyrun
    from .studies.spec import Study

    base, text = read_toml(args.file)
    values = tolerance.perturbations(base, tolerance.parse_tolerances(args.tolerance), args.samples, args.seed)
    path = Path(args.file).resolve()
    study = Study(path=path, base_path=path, base=base, parameters=values, method="list", n=args.samples,
                  seed=args.seed, outputs=dict(tolerance.OUTPUTS), modes=3,
                  text=f"# flexdesign tolerance {args.file} --samples {args.samples} --seed {args.seed}\n")
    out = Path(args.out)
    rows = studyrun.run_study(study, out, workers=args.workers, scheduler=args.scheduler, resume=args.resume)
    write_csv(rows, out / "samples.csv")
    stats = tolerance.summarise(rows)
    write_json(out / "tolerance.json", {"seed": args.seed, "samples": args.samples, "statistics": stats,
                                        "units": {"f": "Hz", "z_to_x": "m/m", "rz_per_z": "rad/m"}})
    print(f"{'output':>10}  {'median':>12}  {'5 %':>12}  {'95 %':>12}  (over {args.samples} samples, seed {args.seed})")
    for name, st in stats.items():
        print(f"{name:>10}  {st['median']:>12.5g}  {st['p5']:>12.5g}  {st['p95']:>12.5g}")
    failed = sum(r["status"] != "ok" for r in rows)
    print(f"{failed} samples failed; wrote {out / 'tolerance.json'} and {out / 'samples.csv'}")


def _executor_options(parser):
    """Options of every command that runs its points as a study."""
    parser.add_argument("--workers", type=int, default=1, help="local worker processes (default 1)")
    parser.add_argument("--scheduler", default=None, help="a dask.distributed scheduler, e.g. tcp://host:8786")
    parser.add_argument("--resume", action="store_true", help="continue in --out: finished points are kept")


def _command(sub, name: str, help: str, run, out_help: str):
    """A verb: ``flexdesign NAME FILE --out OUT ...``."""
    parser = sub.add_parser(name, help=help)
    parser.add_argument("file")
    parser.add_argument("--out", required=True, help=out_help)
    parser.set_defaults(run=run)
    return parser


def main(argv=None):
    parser = argparse.ArgumentParser(prog="flexdesign", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    a = _command(sub, "analyze", "static + modal FE of a part or stage description (TOML)", _analyze,
                 "output folder (results.json, VTU files)")
    a.add_argument("--modes", type=int, default=6, help="number of modes (0 skips the modal solve); default 6")
    a.add_argument("--convergence", action="store_true",
                   help="also solve at two coarser meshes and estimate the discretisation error")
    _command(sub, "mesh", "mesh a description and write it (.vtu, .msh, .stl) with a quality line", _mesh,
             "part.vtu | part.msh | part.stl")
    _command(sub, "show", "render the part (named regions coloured, reference points marked) to PNG", _show,
             "part.png")
    r = _command(sub, "rom", "reduced-order model (Guyan / Craig-Bampton) with state space, checked", _rom,
                 "rom.npz | rom.mat | rom.json")
    r.add_argument("--modes", type=int, default=None, help="fixed-interface modes kept (CB; default 10)")
    r.add_argument("--cutoff-hz", default=None, help="keep every fixed-interface mode below this frequency (Hz)")
    r.add_argument("--method", default="cb", choices=["cb", "guyan"])
    r.add_argument("--damping", type=float, default=0.02, help="modal damping ratio of every ROM mode (default 0.02)")
    r.add_argument("--rayleigh", type=float, nargs=2, default=None, metavar=("ALPHA", "BETA"),
                   help="Rayleigh damping D = alpha M + beta K (1/s, s) instead of modal damping")
    r.add_argument("--inputs", default="force", choices=["force", "displacement"],
                   help="port inputs: forces (N), or actuator displacements through --actuator-stiffness")
    r.add_argument("--actuator-stiffness", default=None, help="actuator stiffness in series, e.g. \"100 N/um\"")
    r.add_argument("--vtu", default=None, help="folder for the kept mode shapes expanded to the mesh (VTU)")
    _command(sub, "simulate", "closed-loop simulation (plant, actuators, sensors, digital controller)", _simulate,
             "output folder (metrics.json, trace.csv, PNG plots)")
    st = _command(sub, "study", "run a design study (sweep or sample) and write its report", _study,
                  "study folder (results.csv, points/, report.md, report.html)")
    _executor_options(st)
    tl = _command(sub, "tolerance", "manufacturing scatter on a stage -> coupling and mode distributions", _tolerance,
                  "folder (tolerance.json, samples.csv, points/)")
    tl.add_argument("--samples", type=int, default=8)
    tl.add_argument("--seed", type=int, default=1)
    tl.add_argument("--tolerance", action="append", default=[],
                    help="name=value, e.g. hinge_thickness=\"5 um\" (names: hinge_thickness, limb_angle, "
                         "membrane_thickness, slot_width)")
    _executor_options(tl)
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
