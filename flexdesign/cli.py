"""flexdesign: finite-element design and analysis of flexure-based precision positioning stages.

Describe a part or a stage in a TOML file (``flexdesign schema description`` lists every key), then
analyse it (stiffness, modes, stress, a stage's J and coupling), reduce it for controller tests, simulate
the closed loop, or run design studies over it.  Bad input: one line naming the key and what is allowed,
exit code 2, nothing written.  Exit code 3: a study or tolerance run finished with failed points (each
named in its results); 4: large-deflection statics stopped short of the load (results up to the last
converged step written); 1: an internal error (one line; FLEXDESIGN_DEBUG=1 shows the traceback).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .errors import InputError

EXIT_INTERNAL, EXIT_INPUT, EXIT_FAILED_POINTS, EXIT_NOT_CONVERGED = 1, 2, 3, 4

# the library names the input key of a bad value; where the value came from a flag, say the flag
FLAGS = {
    "analyze": {"analysis.modes": "--modes", "analysis.convergence": "--convergence", "analysis.steps": "--steps"},
    "rom": {"rom.modes": "--modes", "rom.cutoff": "--cutoff-hz", "rom.method": "--method", "rom.damping": "--damping",
            "rom.rayleigh": "--rayleigh", "rom.inputs": "--inputs", "rom.actuator_stiffness": "--actuator-stiffness",
            "rom.discrete": "--discrete"},
    "study": {"study.out": "--out", "study.workers": "--workers", "study.scheduler": "--scheduler",
              "study.point_timeout": "--point-timeout"},
    "tolerance": {"study.out": "--out", "study.workers": "--workers", "study.scheduler": "--scheduler",
                  "study.point_timeout": "--point-timeout",
                  "tolerance.samples": "--samples", "tolerance.tolerances": "--tolerance", "tolerance.spec": "--spec"},
    "mesh": {"mesh.out": "--out"}, "show": {"show.out": "--out"}, "export": {"export.out": "--out"}, "simulate": {}, "schema": {},
    "sensitivity": {"analysis.modes": "--modes", "sensitivity.parameters": "--parameters"},
}


def _flagged(verb: str, message: str) -> str:
    for key, flag in FLAGS.get(verb, {}).items():
        if message.startswith(key + ":") or message.startswith(key + "["):
            return flag + message[len(key):]
    return message


def _out_folder(path, verb: str, flag: str = "--out") -> Path:
    """``--out`` must be a folder flexdesign may write (new, empty, or an earlier result of its own holding
    nothing else), checked before any work."""
    from .io.output import check_output_folder

    if path is None:
        raise InputError(f"{flag}: missing (allowed a folder to write; or --check to stop after reading the file)")
    legacy, in_place = OUTPUT_FOLDERS[verb]
    return check_output_folder(path, flag, legacy=legacy, in_place=in_place)


# verb -> (the file that marks a result folder written before the marker existed, added to in place)
OUTPUT_FOLDERS = {"analyze": (("results.json",), False), "sensitivity": (("sensitivities.csv",), False),
                  "simulate": (("metrics.json",), False), "tune": (("tune.json",), False),
                  "study": (("study.toml",), True), "tolerance": (("tolerance.json", "study.toml"), True),
                  "rom.vtu": (("rom_mode_01.vtu",), False), "rom.bode": (("frf.csv",), False)}


def _out_file(path, suffixes, verb) -> Path:
    out = Path(path)
    if out.suffix.lower() not in suffixes:
        raise InputError(f"--out: got {out.name!r} (allowed a file ending {', '.join(suffixes)})")
    if out.is_dir():
        raise InputError(f"--out: {str(out)!r} is a folder (allowed a file ending {', '.join(suffixes)})")
    for parent in out.parents:
        if parent.exists() and not parent.is_dir():
            raise InputError(f"--out: {str(parent)!r} is a file, not a folder")
    import os

    existing = next(p for p in out.parents if p.exists())
    if not os.access(existing, os.W_OK | os.X_OK) or (out.exists() and not os.access(out, os.W_OK)):
        raise InputError(f"--out: {str(out if out.exists() else existing)!r} is not writable "
                         "(allowed a file in a folder you may write into)")
    return out


def _progress(args, what="points"):
    from .progress import Progress

    return Progress(what, quiet=getattr(args, "quiet", False))


def _cache(args):
    from .io.cache import Cache

    if getattr(args, "cache", None):
        import os

        os.environ["FLEXDESIGN_CACHE"] = str(args.cache)  # the plan meshes' cache too (geometry reads the default)
        return Cache(args.cache)
    return Cache()


def _analyze(args):
    from . import api
    from .io.output import replaced_directory
    from .report import text as report_text
    from .report.files import write_analyze_folder

    out = _out_folder(args.out, "analyze")
    progress = _progress(args, "steps")
    cache = _cache(args)
    analysis = api.analyze(args.file, modes=args.modes, convergence=args.convergence, nonlinear=args.nonlinear,
                           steps=args.steps, sensitivities=_parameter_list(args) if args.sensitivities else None,
                           full=args.full, cache=cache, progress=progress.note)
    point, results = analysis.point, analysis.results
    large = point.large
    with replaced_directory(out, "analyze") as tmp:
        left_out = write_analyze_folder(tmp, point, results, args.file, pictures=_pictures(args), vtu=args.vtu or None)
    progress.close()
    for note in cache.notes:
        print(note, file=sys.stderr)
    print(report_text.summary(results))
    if left_out:
        print(left_out)
    if point.sensitivities is not None:
        from .report import sensitivity as sensitivity_report

        print(sensitivity_report.table(point.sensitivities))
    print(f"wrote {out / 'results.json'}")
    if large is not None and not large.path.converged:
        print(f"flexdesign: nonlinear statics stopped short: {large.path.message}", file=sys.stderr)
        return EXIT_NOT_CONVERGED


def _pictures(args) -> bool | None:
    """``--pictures`` / ``--no-pictures``; None: as the model's size asks (report.files.field_files)."""
    return True if getattr(args, "pictures", False) else False if args.no_pictures else None


def _parameter_list(args) -> tuple:
    """``--parameters a,b,...`` (dotted description keys), () for every numeric parameter of the kind."""
    text = getattr(args, "parameters", None)
    if text is None:
        return ()
    names = tuple(n.strip() for n in text.split(",") if n.strip())
    if not names:
        raise InputError("sensitivity.parameters: got an empty list (allowed dotted description keys, e.g. "
                         "lever.hinge_thickness,movable_mass)")
    return names


def _sensitivity(args):
    """``flexdesign sensitivity``: the analysis and every figure's derivative by every parameter, from one
    factorisation; ``--verify`` compares them with re-meshed finite differences."""
    from . import pipeline
    from . import inputs
    from .analysis import sensitivity
    from .io.output import replaced_directory, write_json
    from .report import sensitivity as sensitivity_report
    from .report import text as report_text

    out = _out_folder(args.out, "sensitivity")
    spec = inputs.load(args.file)
    names = _parameter_list(args)
    sensitivity.parameters(spec, list(names))  # an unknown name refused before any FE
    progress = _progress(args, "steps")
    cache = _cache(args)
    method = "full" if args.full else None
    point = pipeline.compute(spec, pipeline.Request(modes=args.modes, method=method, sensitivities=names), cache,
                             progress.note)
    results = pipeline.results(point)
    checked = None
    if args.verify:
        checked = sensitivity.check(spec, point.sensitivities, list(names) or None, n_modes=args.modes,
                                    method=method, cache=cache, progress=progress.note)
    point.release()
    with replaced_directory(out, "sensitivity") as tmp:
        write_json(tmp / "results.json", results)
        (tmp / "report.md").write_text(report_text.markdown(results, args.file) + "\n## Design sensitivities\n\n```\n"
                                       + sensitivity_report.table(point.sensitivities, limit=200) + "\n```\n")
        sensitivity_report.write_files(tmp, point.sensitivities, spec.name, pictures=not args.no_pictures)
        if checked is not None:
            sensitivity_report.write_check(tmp / "check.csv", checked)
    progress.close()
    print(sensitivity_report.table(point.sensitivities))
    if checked is not None:
        print(sensitivity_report.check_summary(checked))
    print(f"wrote {out / 'results.json'}, {out / 'sensitivities.csv'}")
    if checked is not None and not all(r["ok"] for r in checked):
        return EXIT_FAILED_POINTS


def _mesh(args):
    from . import geometry
    from . import inputs
    from .fe.problem import check_attachments
    from .io import meshfiles

    out = _out_file(args.out, meshfiles.FORMATS, "mesh")
    spec = inputs.load(args.file)
    model = geometry.build(spec)
    quality = meshfiles.quality(model)  # refuses an invalid mesh before anything is written
    check_attachments(model, spec)  # the regions and references analyze would use
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.tmp{out.suffix}")
    try:
        info = meshfiles.write(model, tmp, spec)
        tmp.replace(out)
    finally:
        tmp.unlink(missing_ok=True)
    print(meshfiles.quality_line(quality))
    extra = f" (watertight, {info['triangles']} triangles, unit {info['stl_unit']})" if info.get("watertight") else ""
    print(f"wrote {out}{extra}")


def _export(args):
    from . import inputs
    from .geometry import cad_export

    out = _out_file(args.out, (".step", ".stp", ".dxf"), "export")
    parts = Path(args.parts) if args.parts else None
    if parts is not None and parts.exists() and not parts.is_dir():
        raise InputError(f"--parts: {str(parts)!r} is a file (allowed a folder to write one file per part into)")
    spec = inputs.load(args.file)
    written = cad_export.export(spec, out, parts)
    for name, p in written["parts"].items():
        print(f"{name}: mesh volume {p['mesh_volume_m3'] * 1e9:.6g} mm^3" + (f"; wrote {p['file']}" if p.get("file") else ""))
    if written.get("box_m"):
        box = [round(v * 1e3, 6) for v in written["box_m"]]
        print(f"bounding box {box[:3]} .. {box[3:]} mm (the mesh's, to 1 um)")
    print(f"wrote {out}")


def _show(args):
    from . import geometry
    from . import inputs
    from .fe.problem import resolve_references
    from .report.show import render

    out = _out_file(args.out, (".png",), "show")
    spec = inputs.load(args.file)
    model = geometry.build(spec)
    out.parent.mkdir(parents=True, exist_ok=True)
    render(model, out, resolve_references(model, spec), spec=spec, title=f"{spec.name}: {model.description}")
    print(f"wrote {out}")


def _rom(args):
    from . import pipeline
    from . import inputs
    from .rom.model import FORMATS
    from .inputs.rom import options as rom_options

    out = _out_file(args.out, FORMATS, "rom")
    cutoff = args.cutoff_hz
    try:
        cutoff = float(cutoff) if cutoff is not None else None  # the flag is in Hz; a unit may still be given
    except ValueError:
        pass
    raw = {k: v for k, v in (("method", args.method), ("modes", args.modes), ("cutoff", cutoff),
                             ("damping", args.damping), ("inputs", args.inputs),
                             ("actuator_stiffness", args.actuator_stiffness),
                             ("rayleigh", list(args.rayleigh) if args.rayleigh else None)) if v is not None}
    options = rom_options(raw)
    options_dt = None
    if args.discrete is not None:  # checked before the FE, as every option
        from .units import to_si
        options_dt = to_si(args.discrete, "time", "rom.discrete")
        if not options_dt > 0:
            raise InputError(f"--discrete: got {args.discrete!r} (allowed a sample time > 0 s, e.g. \"0.2 ms\")")
    vtu = _out_folder(args.vtu, "rom.vtu", "--vtu") if args.vtu else None
    bode = _out_folder(args.bode, "rom.bode", "--bode") if args.bode else None
    spec = inputs.load(args.file)
    rom = pipeline.compute(spec, pipeline.Request(figures=False, method="full" if args.full else None, rom=options),
                           _cache(args)).reduced
    if options_dt is not None:
        rom = rom.discretised(options_dt)
    built = rom.save(out)
    if isinstance(built, dict) and not built.get("binary"):
        print(f"note: no C compiler found: {out.name} holds the sources only (compile sources/*.c for your platform)")
    from .report.text import rom_lines
    print("\n".join(rom_lines(spec.name, rom)))
    from .io.output import replaced_directory
    from .report.files import write_rom_modes
    from .report.frf import write_bode

    from functools import partial

    bode_writer = partial(write_bode, progress=_progress(args, "harmonic solves"))
    for folder, verb, write in ((vtu, "rom --vtu", write_rom_modes), (bode, "rom --bode", bode_writer)):
        if folder is not None:
            with replaced_directory(folder, verb) as tmp:
                line = write(rom, tmp)
            print(line.replace(str(tmp), str(folder)))
    print(f"wrote {out}")


def _simulate(args):
    from .io.output import replaced_directory
    from .report.sim_plots import write_simulation
    from .report.text import budget_lines, simulation_lines
    from .sim.experiment import simulate
    from .inputs import simulation

    s = simulation.load(args.file)
    if args.check:
        from .sim.build import build

        e = build(s)  # the plant (a ROM file read and checked), controller, estimator, trajectory and claims
        print(f"{args.file}: checked (plant {s.plant}, {e.controller.describe().get('controller', s.controller.type)}"
              f", {s.duration:g} s); nothing simulated")
        return 0
    out = _out_folder(args.out, "simulate")
    trace, m = simulate(s, budget=args.budget)
    with replaced_directory(out, "simulate") as tmp:
        write_simulation(tmp, s.name, trace, m)
    print("\n".join(simulation_lines(m, band_given=s.band is not None)))
    if args.budget:
        print("\n".join(budget_lines(m["budget"], m["units"])))
    print(f"wrote {out / 'metrics.json'}")


def _study(args):
    import time

    from .report import study_output
    from .studies import run as studies

    spec = studies.load(args.file)  # every key, path, expression and the point list checked
    if args.check:
        print(f"{args.file}: checked ({studies.describe(spec)}); nothing computed")
        return 0
    out = _out_folder(args.out, "study")
    t0 = time.perf_counter()
    progress = _progress(args)
    result = studies.run(spec, out, workers=args.workers, scheduler=args.scheduler, resume=args.resume,
                         cache=args.cache, progress=progress, point_timeout=args.point_timeout,
                         retry_failed=args.retry_failed)
    progress.close()
    print("\n".join(study_output.write(spec, result, out, time.perf_counter() - t0)))
    return EXIT_FAILED_POINTS if result.failed else 0


def _tune(args):
    from .io.output import replaced_directory
    from .report import tune_report
    from .sim import tuning

    if args.evaluations < 3:
        raise InputError(f"--evaluations: got {args.evaluations} (allowed an integer >= 3: two starts and a step)")
    files = tuning.load_files(args.files, args.controller)  # every file read and checked before any search
    if args.check:
        print(f"{', '.join(args.files)}: checked ({files[1]} with {files[2]} velocity estimate, {len(files[0])} "
              "experiment(s)); nothing tuned")
        return 0
    out = _out_folder(args.out, "tune")
    progress = _progress(args)
    from .units import positive

    bandwidth = positive(args.min_bandwidth, "frequency", "--min-bandwidth") if args.min_bandwidth else 0.0
    result = tuning.tune(files, evaluations=args.evaluations, progress=progress.note, min_bandwidth=bandwidth)
    progress.close()
    with replaced_directory(out, "tune") as tmp:
        printed = tune_report.write(tmp, result, files[0])
    print("\n".join(line.replace(str(tmp), str(out)) for line in printed))


def _tolerance(args):
    from .io.output import write_json
    from .report.study_report import write_csv
    from .inputs import read_description
    from .studies import run as studies
    from .studies import tolerance

    from .studies import budget as linear_budget

    out = _out_folder(args.out, "tolerance")
    base, _ = read_description(args.file)
    given = tolerance.parse_given(args.tolerance)
    tolerances, shapes = tolerance.tolerances(given), tolerance.distributions(given)
    # first order where every tolerance is small enough for it, else Monte Carlo (unless asked otherwise)
    large = linear_budget.too_large(linear_budget.sources(base, tolerances, shapes, {}))
    method = args.method or ("monte-carlo" if large else "linear")
    if large and args.method is None:
        print(f"tolerance: Monte Carlo, not the linear budget: {'; '.join(large)}")
    elif large and method == "linear":
        for reason in large:
            print(f"tolerance: warning: a first-order answer may not hold: {reason} (check with --method monte-carlo)")
    spec = tolerance.read_spec(args.spec) if args.spec else None
    if method == "linear":
        if spec is not None:
            raise InputError("--spec: judges Monte Carlo samples as built; add --method monte-carlo (the linear "
                             "method's bands are a study's .p05/.p95)")
        return _linear_budget(args, out, base, tolerances, shapes)
    study = tolerance.study(args.file, base, tolerances, args.samples, args.seed,
                            method="full" if args.full else None, shapes=shapes, spec=spec)
    progress = _progress(args)
    result = studies.run(study, out, workers=args.workers, scheduler=args.scheduler, resume=args.resume,
                         cache=args.cache, progress=progress, point_timeout=args.point_timeout,
                         retry_failed=args.retry_failed)
    progress.close()
    write_csv(result.rows, out / "samples.csv")
    stats = tolerance.summarise(result.rows)
    built = tolerance.build_yield(spec, result.rows, lambda r: _sample_results(out, r)) if spec else None
    write_json(out / "tolerance.json", {"seed": args.seed, "samples": args.samples, "statistics": stats,
                                        "units": tolerance.UNITS, **({"yield": built} if built else {})})
    print(f"{'output':>14}  {'unit':>6}  {'median':>12}  {'5 %':>12}  {'95 %':>12}  {'worst':>12}  worst sample  "
          f"(over {args.samples} samples, seed {args.seed})")
    for name, st in stats.items():
        print(f"{name:>14}  {tolerance.UNITS.get(name, ''):>6}  {st['median']:>12.5g}  {st['p5']:>12.5g}  "
              f"{st['p95']:>12.5g}  {st['worst']:>12.5g}  {st['worst_key']}")
    if built:
        _print_yield(built)
    print(f"{result.failed} samples failed; wrote {out / 'tolerance.json'} and {out / 'samples.csv'}")
    return EXIT_FAILED_POINTS if result.failed else 0


def _sample_results(out: Path, row: dict):
    """A finished sample's results.json (None where it failed)."""
    from .studies.jobs import finished

    state = finished(out / "points" / str(row.get("key")))
    return state[1] if state and state[0] == "ok" else None


def _print_yield(built: dict):
    print(f"yield: {built['met']} of {built['samples']} samples ({100 * built['fraction']:.1f} %) meet every "
          f"constraint of {built['spec']} (each sample judged as built)")
    for text, fraction in built["constraints"].items():
        print(f"  {100 * fraction:5.1f} %  {text}")
    w = built["worst"]
    if w and w["missed"]:
        print(f"worst sample {w['key']}: " + "; ".join(f"{t} by {100 * x:.3g} %" for t, x in w["missed"].items()))


def _linear_budget(args, out: Path, base: dict, tolerances: dict, shapes: dict):
    """``tolerance --method linear``: the error budget from the design sensitivities (budget.md, budget.csv,
    budget.json, budget/<figure>.png, results.json of the nominal stage with its sensitivities)."""
    from .io.output import replaced_directory, write_json
    from .report import budget as budget_report
    from .studies import budget as linear_budget
    from .studies import tolerance

    if (out / "points").exists() or (out / "samples.csv").exists():  # a Monte Carlo run's: never replaced by this
        raise InputError(f"--out: {out} holds a Monte Carlo tolerance run (points/, samples.csv); the linear budget "
                         "replaces its folder as a whole: give it another --out")
    progress = _progress(args, "steps")
    budget, results = linear_budget.linear(args.file, base, tolerances, shapes, method="full" if args.full else None,
                                           cache=_cache(args), progress=progress.note, seed=args.seed)
    progress.close()
    stats = linear_budget.statistics(budget)
    with replaced_directory(out, "tolerance") as tmp:
        write_json(tmp / "results.json", results)
        write_json(tmp / "budget.json", budget.as_json())
        write_json(tmp / "tolerance.json", {"method": "linear", "statistics": stats, "units": tolerance.UNITS})
        budget_report.write_csv(tmp / "budget.csv", budget)
        (tmp / "budget.md").write_text(budget_report.markdown(budget, Path(args.file).name))
        budget_report.bar_charts(tmp / "budget", budget)
    print(f"{'output':>14}  {'unit':>6}  {'median':>12}  {'std':>12}  {'5 %':>12}  {'95 %':>12}  largest source "
          f"(linear budget, {len(budget.sources)} sources, {budget.seconds:.1f} s)")
    for name, st in stats.items():
        b = budget.figures[tolerance.OUTPUTS[name]]
        top = b["contributions"][0]
        pair = ("  (a mode pair: band from its 2 x 2 problem)" if b.get("pair_band") else
                "  (a mode pair: its splitting is not in a linear band)" if b.get("pair") else "")
        print(f"{name:>14}  {tolerance.UNITS.get(name, ''):>6}  {st['median']:>12.5g}  {st['std']:>12.4g}  "
              f"{st['p5']:>12.5g}  {st['p95']:>12.5g}  {top['source']} ({100 * top['share']:.0f} %){pair}")
    print(f"wrote {out / 'budget.md'}, {out / 'budget.csv'} and {out / 'tolerance.json'}")


def _schema(args):
    from .schemas import json_schema, reference_markdown

    if args.markdown:
        print(reference_markdown())
    else:
        import json
        print(json.dumps(json_schema(args.file_type), indent=1))


def _executor_options(parser):
    """Options of every command that runs its points as a study."""
    parser.add_argument("--workers", type=int, default=1, help="local worker processes (default 1)")
    parser.add_argument("--scheduler", default=None, help="a dask.distributed scheduler, e.g. tcp://host:8786 "
                        "(tls://... with dask's TLS configuration)")
    parser.add_argument("--resume", action="store_true", help="continue in --out: finished points are kept")
    parser.add_argument("--retry-failed", action="store_true", help="with --resume: compute the failed points "
                        "again (a memory refusal or a timeout that depended on the machine at the time)")
    parser.add_argument("--point-timeout", type=float, default=None, help="seconds a point may take; each point then "
                        "runs in a process of its own, killed past it (a failed point saying so)")
    parser.add_argument("--cache", default=None, help="superelement cache folder (default $FLEXDESIGN_CACHE or "
                        "~/.cache/flexdesign)")


def _command(sub, name: str, help: str, run, out_help: str, file_help: str = "a description file (TOML)",
             check: str | None = None):
    """A verb: ``flexdesign NAME FILE --out OUT ...`` (``check``: a ``--check`` that reads the file and stops,
    --out then not needed)."""
    parser = sub.add_parser(name, help=help, description=help)
    parser.add_argument("file", help=file_help)
    parser.add_argument("--out", required=check is None, help=out_help)
    if check:
        parser.add_argument("--check", action="store_true", help=check)
    parser.add_argument("-q", "--quiet", action="store_true", help="no progress lines")
    parser.set_defaults(run=run, verb=name)
    return parser


class _OneLineErrors(argparse.ArgumentParser):
    """A bad option is bad input like any other: one line naming the option (exit 2), not argparse's usage
    block (``--help`` still prints it)."""

    def error(self, message):
        verb = self.prog.removeprefix("flexdesign").strip()
        sys.stderr.write(f"flexdesign: error: {verb + ': ' if verb else ''}{message} (see {self.prog} --help)\n")
        sys.exit(EXIT_INPUT)


def parser() -> argparse.ArgumentParser:
    from . import __version__

    p = _OneLineErrors(prog="flexdesign", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--version", action="version", version=f"flexdesign {__version__}")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    _analysis_verbs(sub)
    _run_verbs(sub)
    sc = sub.add_parser("schema", help="the JSON Schema of a file type (for TOML editors), or the key reference",
                        description="the JSON Schema of a file type (taplo, Even Better TOML), or with --markdown "
                        "the reference of every key (docs/reference.md)")
    sc.add_argument("file_type", nargs="?", default="description", choices=["description", "simulation", "study"],
                    help="which file type (default description)")
    sc.add_argument("--markdown", action="store_true", help="the Markdown reference of every file type instead")
    sc.set_defaults(run=_schema, verb="schema")
    return p


def _field_file_options(a):
    shown = a.add_mutually_exclusive_group()
    shown.add_argument("--pictures", action="store_true", help="draw the pictures (stress, modes) and view.html; "
                       "the default for a part or a --full stage, not for a stage from superelements (most of a "
                       "rerun's time there)")
    shown.add_argument("--no-pictures", action="store_true", help="skip the pictures (stress, modes) and view.html")
    a.add_argument("--vtu", action="store_true", help="write the VTU files (static, modes, full stroke) for a stage "
                   "from superelements too (a part and a --full stage write them always)")


def _analysis_verbs(sub):
    a = _command(sub, "analyze", "static + modal FE of a part or stage description: stiffness, modes, stress, "
                 "a stage's J, M_S2P and coupling", _analyze,
                 "output folder (results.json, report.md, VTU files, pictures/); replaced as a whole")
    a.add_argument("--modes", type=int, default=6, help="number of modes (0 skips the modal solve); default 6")
    a.add_argument("--convergence", action="store_true",
                   help="solve at further meshes (a stage's: per part) and estimate each figure's mesh error")
    a.add_argument("--full", action="store_true", help="a stage as one monolithic model (the verification path) "
                   "instead of from superelements")
    a.add_argument("--cache", default=None, help="superelement cache folder (default $FLEXDESIGN_CACHE or "
                   "~/.cache/flexdesign)")
    _field_file_options(a)
    a.add_argument("--nonlinear", action="store_true", help="also geometrically nonlinear statics (the loads ramped; "
                   "with [analysis] stroke the stroke curve); a stage runs it on its monolithic model. Exit code 4 "
                   "when the path stops short (a step that does not converge, or a buckling load)")
    a.add_argument("--steps", type=int, default=None, help="load steps of the nonlinear statics (default [analysis] "
                   "steps, 10)")
    a.add_argument("--sensitivities", action="store_true", help="also every figure's derivative by every numeric "
                   "parameter (as flexdesign sensitivity; --parameters to name them)")
    a.add_argument("--parameters", default=None, help="with --sensitivities: comma-separated dotted description "
                   "keys (default every numeric parameter of the kind)")
    d = _command(sub, "sensitivity", "design sensitivities: every headline figure's derivative by every parameter "
                 "(semi-analytic: the nominal mesh morphed, its one factorisation reused)", _sensitivity,
                 "output folder (results.json with sensitivities and elasticities, sensitivities.csv, "
                 "sensitivities.png, report.md); replaced as a whole")
    d.add_argument("--parameters", default=None, help="comma-separated dotted description keys, e.g. "
                   "lever.hinge_thickness,diaphragm.slot_width,movable_mass (default every numeric parameter of "
                   "the kind and, for a Z-tilt stage, each lever's and actuator's scatter parameters)")
    d.add_argument("--modes", type=int, default=6, help="number of modes (default 6)")
    d.add_argument("--full", action="store_true", help="a stage as one monolithic model instead of superelements")
    d.add_argument("--cache", default=None, help="superelement cache folder (its perturbed parts are cached too)")
    d.add_argument("--no-pictures", action="store_true", help="skip the heat map")
    d.add_argument("--verify", action="store_true", help="also central finite differences of complete re-analyses "
                   "(re-meshed, 10 per parameter): check.csv, exit code 3 where one disagrees")
    _command(sub, "mesh", "mesh a description and write it with a quality line", _mesh,
             "part.vtu | part.msh | part.inp (CalculiX / Abaqus) | part.stl")
    _command(sub, "show", "render the part: named regions coloured, fixes, loads and reference points marked", _show,
             "part.png")
    ex = _command(sub, "export", "CAD out: the part's solid (a stage: every part placed) as STEP in mm, or an extruded "
                  "part's plan as DXF (its thickness in the layer name), from the geometry the mesh is made of",
                  _export, "part.step | part.stp | plan.dxf")
    ex.add_argument("--parts", default=None, help="also one file per part, in its own frame, into this folder")
    r = _command(sub, "rom", "reduced-order model (Guyan / Craig-Bampton) with state space, checked against the FE",
                 _rom, "rom.npz | rom.mat | rom.json | rom.fmu")
    r.add_argument("--modes", type=int, default=None, help="fixed-interface modes kept (Craig-Bampton; default 10)")
    r.add_argument("--cutoff-hz", default=None, help="keep every fixed-interface mode below 2x this frequency "
                   "(Hz, or with a unit: \"2 kHz\"): every ROM mode below it within 0.5 %%")
    r.add_argument("--method", default=None, choices=["cb", "guyan"], help="Craig-Bampton (default) or Guyan")
    r.add_argument("--damping", type=float, default=None, help="modal damping ratio of every ROM mode (default 0.02)")
    r.add_argument("--rayleigh", type=float, nargs=2, default=None, metavar=("ALPHA", "BETA"),
                   help="Rayleigh damping D = alpha M + beta K (1/s, s) instead of modal damping")
    r.add_argument("--inputs", default=None, choices=["force", "displacement"],
                   help="port inputs: forces (N, default), or actuator displacements through --actuator-stiffness")
    r.add_argument("--actuator-stiffness", default=None, help="actuator stiffness in series, e.g. \"100 N/um\"")
    r.add_argument("--discrete", default=None, help="zero-order-hold discretisation at this sample time, e.g. "
                   "\"0.2 ms\" (written into every format)")
    r.add_argument("--bode", default=None, help="folder for frequency responses (PNG, CSV), the ROM beside the FE")
    r.add_argument("--vtu", default=None, help="folder for the kept mode shapes expanded to the mesh (VTU)")
    r.add_argument("--full", action="store_true", help="a stage reduced from its monolithic model")
    r.add_argument("--cache", default=None, help="superelement cache folder")


def _run_verbs(sub):
    sm = _command(sub, "simulate", "closed-loop simulation (plant, actuators, sensors, digital controller)", _simulate,
                  "output folder (metrics.json, trace.csv, PNG plots); replaced as a whole", "a simulation file (TOML)",
                  check="read the file and build the loop (plant, controller, trajectory), then stop: nothing "
                        "simulated")
    sm.add_argument("--budget", action="store_true", help="the dynamic error budget of the steady state: each "
                    "source's error spectrum through the linearised loop (metrics.json budget, budget.png, budget.csv)")
    tu = sub.add_parser("tune", help="tune a controller's gains for the plant of simulation files, against their "
                        "claims and the margins", description="tune a controller's gains (and its velocity "
                        "estimate) for the plant the simulation files name: the worst steady-state error over the "
                        "accuracy claim, subject to the settling claims and to modulus >= 0.5, gain margin >= 6 dB, "
                        "phase margin >= 30 deg on the plant's corners")
    tu.add_argument("files", nargs="+", help="simulation files (TOML), each an experiment on the same plant")
    tu.add_argument("--out", required=False, help="folder (the tuned files, tune.json, report.md); replaced as a whole")
    tu.add_argument("--controller", choices=("smc", "pid", "tsmc"), default=None, help="the controller type to tune "
                    "(default: the files')")
    tu.add_argument("--evaluations", type=int, default=150, help="simulations of every file the search may spend "
                    "(default 150)")
    tu.add_argument("--min-bandwidth", default=None, help="hold the loop's sensitivity bandwidth at least this on every "
                    "corner of the plant, e.g. \"20 Hz\" (default: none; without a disturbance in the files the "
                    "search trades bandwidth for noise)")
    tu.add_argument("--check", action="store_true", help="read and check the files, then stop: nothing tuned")
    tu.add_argument("-q", "--quiet", action="store_true", help="no progress lines")
    tu.set_defaults(run=_tune, verb="tune")
    st = _command(sub, "study", "run a design study (sweep, sample, optimisation or comparison) and write its report",
                  _study, "study folder (results.csv, points/, report.md, report.html)", "a study file (TOML)",
                  check="read the file and check every key, parameter path, output expression and the point "
                        "list, then stop: nothing computed")
    _executor_options(st)
    tl = _command(sub, "tolerance", "manufacturing scatter on a stage -> coupling and mode distributions", _tolerance,
                  "folder (tolerance.json, samples.csv, points/)", "a z_tilt_stage description (TOML)")
    tl.add_argument("--samples", type=int, default=8, help="scattered stages (default 8)")
    tl.add_argument("--seed", type=int, default=1, help="the scatter's random seed (default 1)")
    tl.add_argument("--tolerance", action="append", default=[],
                    help="name=value, e.g. hinge_thickness=\"5 um\" (names and defaults: hinge_thickness 10 um, "
                         "limb_angle 0.05 deg, membrane_thickness 10 um, slot_width 10 um, actuator_misalignment "
                         "0 rad (each push axis, about two axes), drive_guidance 0 (relative scatter of each "
                         "drive's guidance stiffness)); \"normal 3 um\" for a normal scatter of that sigma "
                         "(default uniform within +-); repeatable")
    tl.add_argument("--method", default=None, choices=["linear", "monte-carlo"],
                    help="linear: the error budget from the design sensitivities (one analysis and its "
                         "derivatives: budget.md, budget.csv); monte-carlo: --samples scattered stages. Default linear, "
                         "monte-carlo where a tolerance exceeds 5 %% of its value (or an angle 0.5 deg)")
    tl.add_argument("--full", action="store_true", help="each sample as one monolithic model")
    tl.add_argument("--spec", default=None, help="a study file whose constraints judge every Monte Carlo sample as "
                    "built (its .p05/.p95 read as the sample's own value): the yield, each constraint's fraction "
                    "and the worst sample, in tolerance.json (yield) and the printout")
    _executor_options(tl)


def _own_files_only():
    """matplotlib keeps its font cache in ~/.cache and ~/.config unless told: in flexdesign's cache instead (the
    one folder besides --out that flexdesign writes)."""
    import os

    if not os.environ.get("MPLCONFIGDIR"):
        import tempfile

        from .io.cache import default_folder

        # an unwritable cache (a read-only home) would make matplotlib warn "mkdir -p failed" on stderr at every
        # plot: then a folder of this user's under the system's temporary folder
        for folder in (default_folder() / "matplotlib",
                       Path(tempfile.gettempdir()) / f"flexdesign-{os.getuid()}-matplotlib"):
            try:
                folder.mkdir(parents=True, exist_ok=True)
                if os.access(folder, os.W_OK):
                    os.environ["MPLCONFIGDIR"] = str(folder)
                    break
            except OSError:
                continue


def main(argv=None):
    args = parser().parse_args(argv)
    _own_files_only()
    try:
        return args.run(args) or 0
    except InputError as exc:
        print(f"flexdesign: error: {_flagged(args.verb, str(exc))}", file=sys.stderr)
        return EXIT_INPUT
    except KeyboardInterrupt:
        print("flexdesign: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # `flexdesign schema | head`: the reader has gone; nothing to say to it
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # no second error at exit's flush
        return 0
    except MemoryError:
        print("flexdesign: error: out of memory; a coarser [mesh] size, fewer modes or fewer --workers need less",
              file=sys.stderr)
        return EXIT_INPUT
    except Exception as exc:  # a bug, not the user's input: one line, the traceback on request
        import os

        if os.environ.get("FLEXDESIGN_DEBUG"):
            raise
        import traceback

        where = traceback.extract_tb(exc.__traceback__)[-1]  # as a study's failed point names it
        print(f"flexdesign: internal error: {type(exc).__name__}: {exc} (at {Path(where.filename).name}:"
              f"{where.lineno}; FLEXDESIGN_DEBUG=1 shows the traceback; please report it)", file=sys.stderr)
        return EXIT_INTERNAL


if __name__ == "__main__":
    sys.exit(main())
