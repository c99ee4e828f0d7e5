"""A study's points as independent jobs; every finished point is on disk before it counts.

Each point is keyed by a hash of its full input (the description with the parameters set, the pipeline,
the flexdesign version): ``DIR/points/<hash>/results.json`` (or ``error.json`` for a point that failed,
with its one-line error) is written atomically by the worker, so a study killed at any moment (SIGKILL
included) and run again with ``--resume`` recomputes only what is missing, and never reads a half-written
file.  :func:`run_point` is the one function every executor runs, so results are identical bit for bit.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import time
import traceback
from dataclasses import asdict, dataclass, replace
from pathlib import Path

from .. import __version__
from ..errors import InputError
from ..inputs.study import Pipeline, with_parameters
from . import outputs as outs


def point_keys() -> frozenset:
    """The top-level keys of a study point's results.json: the analysis' and what the pipeline adds."""
    from ..analysis.results import KEYS

    return KEYS | {"rom", "metrics", "tune", "study_point", "convergence_direction", "convergence_part",
                   "convergence_note"}


@dataclass(frozen=True)
class Job:
    """One point: its parameter values, its description, where it lives, what it computes."""

    values: dict
    description: dict
    key: str
    folder: Path
    pipeline: Pipeline
    source: str  # the base description's folder (relative paths in it)
    level: int | None = None  # a coarser mesh of a point's convergence check (0 coarsest)
    cache: str | None = None  # the superelement cache folder


@dataclass
class Outcome:
    """What a worker reports of a point it ran."""

    status: str  # "ok" or "failed"
    seconds: float
    error: str = ""


def point_key(description: dict, pipeline: Pipeline, level: int | str | None = None) -> str:
    options = asdict(pipeline)
    if not options.get("tune"):
        options.pop("tune_evaluations", None)
    if not options.get("tune_min_bandwidth"):
        options.pop("tune_min_bandwidth", None)
    for option in ("pictures", "sensitivities", "gradients", "scatter", "tune"):  # off: a key from before they were
        if not options.get(option):
            options.pop(option, None)
    payload = {"description": description, "pipeline": options, "level": level, "version": __version__}
    return hashlib.sha256(json.dumps(payload, sort_keys=True, default=str).encode()).hexdigest()[:16]


def job(study, values: dict, out: Path, cache: str | None = None) -> Job:
    """One design point of ``study``: its description, hash key and folder."""
    base_path, base = study.base_path, study.base
    if "base" in values and getattr(study, "bases", None):  # a list sample naming each point's description file
        base_path, base = study.bases[values["base"]]
    description = with_parameters(base, {k: v for k, v in values.items() if k != "base"})
    key = point_key(description, study.pipeline)
    return Job(values, description, key, Path(out) / "points" / key, study.pipeline, str(base_path.parent),
               cache=cache)


def level_jobs(main: Job, out: Path) -> list[Job]:
    """The further meshes of a point's convergence check (two, or two per group of a stage's parts:
    analysis.convergence.plan), as points of their own (they run beside the point itself, on other workers);
    only the analysis is repeated there."""
    from .. import inputs
    from ..analysis import convergence

    method = main.pipeline.analysis.method
    try:
        spec = inputs.parse(main.description, source_dir=Path(main.source), name=main.description.get("name", "point"))
        per_part, count = bool(convergence.part_groups(spec, method)), convergence.level_count(spec, method)
    except InputError:  # the point fails on its own, saying why; its levels then fail alike
        per_part, count = False, 2
    pipeline = Pipeline(analysis=main.pipeline.analysis)
    jobs = []
    for level in range(count):
        # a per-part level is another mesh than a whole-mesh level of the same index (a study resumed across them)
        key = point_key(main.description, pipeline, f"{level} per part" if per_part else level)
        jobs.append(replace(main, key=key, folder=Path(out) / "points" / key, pipeline=pipeline, level=level))
    return jobs


# every point runs with a fixed thread count (the study's [analysis] threads, default 1) in a fresh worker
# with MKL's reproducible mode: the same numbers bit for bit under any executor (threaded MKL sums in a
# thread-count-dependent order: 1e-12 differences in eigenvalues); parallelism comes from the workers, or
# for a study of one big point (the main job) from its threads.  The AUTO branch (the machine's own
# instructions, deterministic reductions and scheduling): COMPATIBLE, SSE2 on every machine, made PARDISO's
# numeric factorisation 2.4x slower (a 254 k-DOF lever on one thread: 17.7 s against 7.5 s), for
# reproducibility across processor generations that no study needs
POINT_ENVIRONMENT = {"MKL_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_CBWR": "AUTO"}


def point_environment(threads: int = 1, parent: int | None = None):
    """A worker's environment; ``parent``: the study's process id (given by the study, so that a study killed
    while its worker was still starting is seen as gone: the worker's own parent id is then init's already)."""
    os.environ.update({**POINT_ENVIRONMENT, "MKL_NUM_THREADS": str(threads), "OMP_NUM_THREADS": str(threads)})
    _die_with_parent(parent)


def _die_with_parent(parent: int | None = None, every_s: float = 0.5):
    """A worker ends when the study that started it is gone (SIGKILLed: no one would read its points, and it
    must not write more of them into the folder).  A thread watches the parent's process id; once per worker."""
    import threading

    if getattr(_die_with_parent, "watching", False):
        return
    parent = os.getppid() if parent is None else parent

    def watch():
        while True:
            time.sleep(every_s)
            if os.getppid() != parent:
                os._exit(1)

    threading.Thread(target=watch, name="flexdesign-parent-watch", daemon=True).start()
    _die_with_parent.watching = True


def run_point(j: Job) -> Outcome:
    """Analyse one design point (and, as the study asks, reduce it and run the simulations on its ROM), or
    one coarser level of its convergence check; write its results (or its error) atomically."""
    point_environment(j.pipeline.analysis.threads)  # before MKL loads (a dask worker's first point)
    from .. import pipeline
    from ..io.output import write_json

    from ..geometry import watchdog

    j.folder.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    # a part that gmsh cannot finish ends this process: the point is recorded as failed first
    watchdog.ON_EXPIRY[:] = [lambda message: record_failure(j, message, time.perf_counter() - t0)]
    try:
        point, meta = _compute(j)
        study_point = {"seconds": time.perf_counter() - t0, "values": j.values, "key": j.key,
                       **({"convergence_level": j.level} if j.level is not None else {}), **point.seconds}
        # atomic: a temporary file, then a rename
        write_json(j.folder / "results.json", pipeline.results(point, study_point=study_point, **meta))
        return Outcome("ok", time.perf_counter() - t0)
    except InputError as exc:
        error = str(exc)
    except Exception as exc:  # anything else is a failed point too, with what it was: the study goes on
        where = traceback.extract_tb(exc.__traceback__)[-1]
        error = f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''} (in {Path(where.filename).name}:{where.lineno})"
    finally:
        point = None
        _collect_garbage()
    return record_failure(j, error, time.perf_counter() - t0)


def _collect_garbage():
    """A long-lived worker's point leaves reference cycles holding its arrays (a system and its parts, a
    factorisation and its problem), which Python's collector, counting objects rather than bytes, seldom visits:
    without a collection after each point the Li notch stage's robust study grew its worker by ~0.8 GB a point
    (11.8 GB after 30).  Collected, and the freed heap given back to the system."""
    import gc

    from ..memory import release_freed_memory

    gc.collect()
    release_freed_memory()


def record_failure(j: Job, error: str, seconds: float = 0.0) -> Outcome:
    """Write a failed point's error.json (atomically) and its outcome."""
    from ..io.output import write_json

    j.folder.mkdir(parents=True, exist_ok=True)
    write_json(j.folder / "error.json", {"status": "failed", "error": error, "seconds": seconds})
    return Outcome("failed", seconds, error)


def _compute(j: Job):
    """(the point's :class:`flexdesign.pipeline.Point`, further results.json keys): one
    :func:`flexdesign.pipeline.compute` (a convergence level: the same pipeline on that level's mesh, found by
    :func:`flexdesign.analysis.convergence.plan`)."""
    from .. import pipeline
    from .. import inputs
    from ..io.cache import Cache

    a = j.pipeline.analysis
    if j.cache:
        os.environ["FLEXDESIGN_CACHE"] = str(j.cache)  # the plan meshes' cache too (geometry reads the default)
    cache = Cache(j.cache) if j.cache else Cache()
    spec = inputs.parse(j.description, source_dir=Path(j.source), name=j.description.get("name", "point"))
    if j.level is not None:  # a coarser (or finer) mesh of a point's convergence check
        from ..analysis import convergence
        from .. import geometry

        from ..analysis.system import method_of

        (level,) = convergence.plan(spec, a.method, cache, index=j.level)
        full = method_of(level.spec, a.method) == "full"  # (no model when its node count was cached)
        point = pipeline.compute(level.spec, pipeline.Request(modes=a.modes, method=a.method), cache,
                                 model=(geometry.build(level.spec) if level.model is None else level.model) if full
                                 else None)
        point.release()
        return point, level.facts()
    sensitivities = None
    if j.pipeline.sensitivities or j.pipeline.gradients or j.pipeline.scatter:
        from ..analysis.sensitivity import parameters_of_paths
        from .budget import scatter_sources

        named = parameters_of_paths(j.pipeline.sensitivities, spec)
        scattered = [s.key for s in scatter_sources(j.description, j.pipeline.scatter)] if j.pipeline.scatter else []
        sensitivities = tuple(dict.fromkeys(named + list(j.pipeline.gradients) + scattered))
    request = pipeline.Request(modes=a.modes, method=a.method, rom=j.pipeline.rom, simulations=j.pipeline.simulations,
                               sensitivities=sensitivities,
                               tune=j.pipeline.tune_evaluations if j.pipeline.tune else 0,
                               tune_min_bandwidth=j.pipeline.tune_min_bandwidth)
    point = pipeline.compute(spec, request, cache, folder=j.folder)
    try:
        _write_point_files(j, point)
    finally:
        point.release()
    return point, {}


def _write_point_files(j: Job, point):
    """A point's files beside its results.json: each simulation's, pictures and mode shapes as the study asks."""
    from ..report.sim_plots import write_simulation

    for name, (trace, m) in point.simulations.items():
        write_simulation(j.folder / "sims" / name, name, trace, m)
    if point.tuning is not None:
        from ..report.tune_report import write as write_tuning
        (j.folder / "tune").mkdir(exist_ok=True)
        write_tuning(j.folder / "tune", *point.tuning)
    if j.pipeline.pictures:
        from ..report.files import write_pictures
        write_pictures(j.folder, point.analysis)
    if j.pipeline.mode_shapes and point.analysis.mode_shapes is not None:
        from ..report.mode_shapes import save
        save(point.analysis, j.folder / "modes.npz", j.pipeline.mode_shapes)


def finished(folder: Path):
    """(status, results or error) of a finished point, or None."""
    for name, status in (("results.json", "ok"), ("error.json", "failed")):
        f = folder / name
        if f.is_file():
            try:
                return status, json.loads(f.read_text())
            except json.JSONDecodeError:
                return None  # cannot happen with atomic writes; recompute if it does
    return None


def attach_convergence(main: Job, levels: list[Job]):
    """Write the point's convergence table (from its two level points) into its results.json."""
    from ..io.output import write_json

    state = finished(main.folder)
    if not state or state[0] != "ok" or "convergence" in state[1]:
        return
    results = state[1]
    results["convergence"] = convergence_from_levels(results, levels)
    write_json(main.folder / "results.json", results)


def convergence_from_levels(results: dict, levels: list[Job], quantities=None) -> dict:
    """A point's convergence table from its finished level points (``quantities`` as
    :func:`~flexdesign.analysis.convergence.table`'s; :func:`~flexdesign.analysis.convergence.table_of_levels` pairs
    them, per part where they are), or ``{"error": why}`` where a level failed, was not computed or a pair was meshed
    in opposite directions."""
    from ..analysis.convergence import table_of_levels

    level_states = [finished(j.folder) for j in levels]
    if all(st and st[0] == "ok" for st in level_states):
        return table_of_levels(results, [st[1] for st in level_states], quantities)
    errors = [st[1].get("error", "failed") if st else "not computed" for st in level_states
              if not st or st[0] != "ok"]
    return {"error": "; ".join(dict.fromkeys(errors))}  # the levels often fail alike


def output_errors(outputs: dict, main: Job, levels: list[Job]) -> dict:
    """``{output}_error``: each output's estimated mesh error at a final point, the outputs evaluated on the point's
    convergence levels' results and Richardson'd as the analysis' own quantities are (a comparison's verdict and a
    study's paper table put them in brackets); nothing where the point has no levels or they give no table."""
    state = finished(main.folder)
    if not levels or not state or state[0] != "ok":
        return {}

    def numeric_outputs(results: dict) -> dict:
        values, _ = outs.collect_with_reasons(outputs, results)
        return {name: (float(v), "") for name, v in values.items()
                if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)}

    found = convergence_from_levels(state[1], levels, numeric_outputs).get("quantities", {})
    # an output already named <name>_error (J_error beside J) keeps its column: its mesh error is not written
    return {f"{name}_error": q["estimated_relative_error"] for name, q in found.items()
            if f"{name}_error" not in outputs}


def row(study, j: Job, constraints: list) -> dict:
    """A point's line of results.csv: parameters, outputs, feasibility, status, seconds, error.  A computed
    point whose outputs have no finite value somewhere is "failed" with the reasons (unless ``allow_missing``)."""
    state = finished(j.folder)
    status, data = state if state else ("missing", {})
    out = {"key": j.key, **{f"param.{k}": v for k, v in j.values.items()}, "status": status}
    if status == "ok":
        values, reasons = outs.collect_with_reasons(study.outputs, data)
        out.update(values)
        if study.pipeline.scatter:  # each output's p05, p95, std under the study's [tolerance]
            from .budget import output_statistics, scatter_sources

            out.update(output_statistics(study.outputs, data, scatter_sources(j.description, study.pipeline.scatter)))
        if constraints:
            out["feasible"] = outs.feasible(constraints, out)
        out["seconds"] = data.get("study_point", {}).get("seconds")
        # an output without a finite value is never an empty cell without a word: nan (or inf) in the cell,
        # the reason in the row, and a failed point unless the study allows it
        out["error"] = "; ".join(f"outputs.{name}: {why}" for name, why in reasons.items())
        if reasons and not getattr(study, "allow_missing", False):
            out["status"] = "failed"
    else:
        out.update({name: None for name in study.outputs})
        if constraints:
            out["feasible"] = False
        out["seconds"] = data.get("seconds")
        out["error"] = data.get("error", "")
    return out


def prepare(study, out: Path, jobs: list[Job], resume: bool):
    """Refuse to mix with another study's points unless resuming; echo the study file."""
    out = Path(out)
    if out.exists() and not resume and any(j.folder.exists() for j in jobs):
        raise InputError(f"study.out: {str(out)!r} already holds points of a study; use --resume to continue it "
                         "or choose another folder")
    (out / "points").mkdir(parents=True, exist_ok=True)
    (out / "study.toml").write_text(study.text)
    from ..io.output import mark

    mark(out, "study")
