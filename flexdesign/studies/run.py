"""Run a study's design points as independent jobs; every finished point is on disk before it counts.

Each point is keyed by a hash of its full input (the description with the parameters set, the
analysis settings, the flexdesign version): ``DIR/points/<hash>/results.json`` (or ``error.json``
for a point that failed, with its one-line error) is written atomically by the worker, so a study
killed at any moment (SIGKILL included) and run again with ``--resume`` recomputes only what is
missing, and never reads a half-written file.  Executors: a local process pool (default), or an
existing dask.distributed cluster (``--scheduler tcp://host:8786``); the same function runs a
point either way, so the results are identical bit for bit.
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from multiprocessing import get_context
from pathlib import Path

from .. import __version__
from ..errors import InputError
from . import spec as studyspec


def point_key(description: dict, modes: int, pipeline: dict | None = None) -> str:
    payload = {"description": description, "modes": modes, "version": __version__}
    if pipeline and (pipeline.get("convergence") or pipeline.get("rom") or pipeline.get("level") is not None
                     or pipeline.get("threads", 1) != 1 or pipeline.get("mode_shapes")):
        payload["pipeline"] = pipeline
    payload = json.dumps(payload, sort_keys=True, default=str)
    return hashlib.sha256(payload.encode()).hexdigest()[:16]


# every point runs with a fixed thread count (the study's [analysis] threads, default 1) in a fresh worker
# with MKL's reproducible mode: the same numbers bit for bit under any executor (threaded MKL sums in a
# thread-count-dependent order: 1e-12 differences in eigenvalues); parallelism comes from the workers, or
# for a study of one big point (the main job) from its threads
POINT_ENVIRONMENT = {"MKL_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_CBWR": "COMPATIBLE"}


def _point_environment(threads: int = 1):
    os.environ.update({**POINT_ENVIRONMENT, "MKL_NUM_THREADS": str(threads), "OMP_NUM_THREADS": str(threads)})


def run_point(description: dict, source_dir: str, modes: int, folder: str, pipeline: dict | None = None) -> dict:
    """Analyse one design point (and, as the study asks, reduce it and run the simulations on its ROM),
    or one coarser level of its convergence check (``pipeline["level"]``); write its results (or its
    error) atomically; return a summary."""
    _point_environment((pipeline or {}).get("threads", 1))  # before MKL loads (a dask worker's first point)
    from .. import spec as partspec
    from ..analysis.analyze import analyze
    from ..io.output import write_json

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    pipeline = pipeline or {}
    try:
        spec = partspec.parse(description, source_dir=Path(source_dir), name=description.get("name", "point"))
        if pipeline.get("level") is not None:  # a coarser mesh of a point's convergence check
            from .. import geometry
            from ..analysis.convergence import coarser_levels
            model = geometry.build(spec)
            # level 0 is the coarsest (it needs the medium one meshed first), level 1 the medium
            level_spec, level_model = coarser_levels(spec, model.mesh_info.get("size_m"), model.mesh.n_nodes,
                                                     depth=2 - pipeline["level"])[0]
            del model
            results = analyze(level_spec, n_modes=modes, model=level_model).results
            steps = {"analyze_s": time.perf_counter() - t0}
        else:
            from ..fe.problem import REFINE_FOR_REDUCTION
            analysis = analyze(spec, n_modes=modes, refine=REFINE_FOR_REDUCTION if pipeline.get("rom") else 0)
            results = analysis.results
            steps = {"analyze_s": time.perf_counter() - t0}
            if pipeline.get("rom") is not None:
                t1 = time.perf_counter()
                results["rom"], results["metrics"] = _reduce_and_simulate(analysis, spec, pipeline, folder)
                steps["rom_and_simulations_s"] = time.perf_counter() - t1
            if pipeline.get("mode_shapes") and analysis.mode_shapes is not None:
                from ..report.mode_shapes import save
                save(analysis, folder / "modes.npz", pipeline["mode_shapes"])
            analysis.problem.factor.free()
        results["study_point"] = {"seconds": time.perf_counter() - t0, **steps}
        write_json(folder / "results.json", results)  # atomic: a temporary file, then a rename
        return {"status": "ok", "seconds": time.perf_counter() - t0}
    except InputError as exc:
        error = {"status": "failed", "error": str(exc), "seconds": time.perf_counter() - t0}
        write_json(folder / "error.json", error)
        return error


def _reduce_and_simulate(analysis, spec, pipeline: dict, folder: Path) -> tuple[dict, dict]:
    """The point's ROM from ``analyze``'s own factorisation, saved as ``rom.npz``; each simulation run on
    it (``sims/<name>/``); returns (the ROM's summary, name -> the simulation's metrics)."""
    from ..report.sim_plots import write_simulation
    from ..rom.build import reduce_problem
    from ..sim import spec as simspec
    from ..sim.experiment import simulate

    rom = reduce_problem(analysis.problem, name=spec.name, **pipeline["rom"])
    rom.save(folder / "rom.npz")
    summary = {"file": "rom.npz", "coordinates": rom.n, "inputs": rom.input_names,
               "frequencies_hz": rom.frequencies_hz()[:12].tolist(),
               **{k: rom.info[k] for k in ("method", "modes_kept", "cutoff_hz", "actuator_stiffness_n_per_m",
                                           "damping_ratio", "checks", "seconds")}}
    metrics = {}
    for name, data in pipeline["simulations"].items():
        s = simspec.parse({**data, "plant": str(folder / "rom.npz")}, name=name)
        trace, m = simulate(s)
        m["simulation"]["plant"] = "rom.npz"  # the point's own; an absolute path would change with the folder
        write_simulation(folder / "sims" / name, name, trace, m)
        metrics[name] = m
    return summary, metrics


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


def job(study, values: dict, out: Path) -> dict:
    """One design point of ``study``: its description, hash key and folder."""
    description = studyspec.with_parameters(study.base, values)
    key = point_key(description, study.modes, study.pipeline)
    return {"values": values, "description": description, "key": key, "folder": Path(out) / "points" / key,
            "pipeline": study.pipeline, "source": str(study.base_path.parent)}


def level_jobs(study, main: dict, out: Path) -> list[dict]:
    """The two coarser meshes of a point's convergence check, as points of their own (they run beside the
    point itself, on other workers)."""
    jobs = []
    for level in (0, 1):
        pipeline = {"level": level, "threads": study.pipeline.get("threads", 1)}
        key = point_key(main["description"], study.modes, pipeline)
        jobs.append({**main, "key": key, "folder": Path(out) / "points" / key, "pipeline": pipeline})
    return jobs


def attach_convergence(main: dict, levels: list[dict]):
    """Write the point's convergence table (from its two level points) into its results.json."""
    from ..analysis.convergence import assemble
    from ..io.output import write_json

    state = finished(main["folder"])
    if not state or state[0] != "ok" or "convergence" in state[1]:
        return
    results = state[1]
    level_states = [finished(j["folder"]) for j in levels]
    if all(st and st[0] == "ok" for st in level_states):
        results["convergence"] = assemble([st[1] for st in level_states] + [results])
    else:
        errors = [st[1].get("error", "failed") if st else "not computed" for st in level_states
                  if not st or st[0] != "ok"]
        results["convergence"] = {"error": "; ".join(errors)}
    write_json(main["folder"] / "results.json", results)


def row(study, j: dict) -> dict:
    """A point's line of results.csv: parameters, outputs, feasibility, status, seconds, error."""
    state = finished(j["folder"])
    status, data = state if state else ("missing", {})
    out = {"key": j["key"], **{f"param.{k}": v for k, v in j["values"].items()}, "status": status}
    if status == "ok":
        out.update(studyspec.collect(study.outputs, data))
        if study.constraints:
            out["feasible"] = studyspec.feasible(study.constraints, out)
        out["seconds"] = data.get("study_point", {}).get("seconds")
        out["error"] = ""
    else:
        out.update({name: None for name in study.outputs})
        if study.constraints:
            out["feasible"] = False
        out["seconds"] = data.get("seconds")
        out["error"] = data.get("error", "")
    return out


def prepare(study, out: Path, jobs: list[dict], resume: bool):
    """Refuse to mix with another study's points unless resuming; echo the study file."""
    out = Path(out)
    if out.exists() and not resume and any(j["folder"].exists() for j in jobs):
        raise InputError(f"--out: {str(out)!r} already holds points of a study; use --resume to continue it "
                         "or choose another folder")
    (out / "points").mkdir(parents=True, exist_ok=True)
    (out / "study.toml").write_text(study.text)


def run_study(study, out: Path, workers: int = 1, scheduler: str | None = None, resume: bool = False,
              progress=True) -> list[dict]:
    if workers < 1:
        raise InputError(f"--workers: must be >= 1, got {workers}")
    if study.optimize:
        from .optimize import optimise
        return optimise(study, out, workers=workers, scheduler=scheduler, resume=resume, progress=progress)
    jobs = [job(study, values, out) for values in study.points()]
    levels = {j["key"]: level_jobs(study, j, out) for j in jobs} if study.pipeline.get("convergence") else {}
    everything = jobs + [lj for ljs in levels.values() for lj in ljs]  # the points first: they take longest
    prepare(study, out, jobs, resume)
    todo = [j for j in everything if finished(j["folder"]) is None]
    t_start = time.perf_counter()
    done = failed = 0

    def report(n_done):
        if not progress:
            return
        elapsed = time.perf_counter() - t_start
        eta = elapsed / n_done * (len(todo) - n_done) if n_done else float("nan")
        print(f"\rpoints {len(everything) - len(todo) + n_done}/{len(everything)} done, {failed} failed, "
              f"ETA {eta:.0f} s   ",
              end="", file=sys.stderr, flush=True)

    if todo:
        report(0)
        with Executor(workers, scheduler, study.pipeline.get("threads", 1)) as executor:
            for result in executor.map(study, todo):
                done += 1
                failed += result["status"] == "failed"
                report(done)
    if progress:
        print(file=sys.stderr)
    for j in jobs:
        if j["key"] in levels:
            attach_convergence(j, levels[j["key"]])
    return [row(study, j) for j in jobs]


class Executor:
    """Where points run: a local process pool (spawned workers, kept for the executor's life) or an
    existing dask.distributed cluster; the same :func:`run_point` either way."""

    def __init__(self, workers: int = 1, scheduler: str | None = None, threads: int = 1):
        self.workers, self.scheduler, self.threads = workers, scheduler, threads

    def __enter__(self):
        if self.scheduler:
            try:
                from distributed import Client
            except ImportError:
                raise InputError("--scheduler: dask.distributed is not installed "
                                 "(pip install \"flexdesign[cluster]\")") from None
            self._client = Client(self.scheduler)
        else:  # spawn: a fresh interpreter per worker (gmsh and MKL do not survive fork safely)
            self._pool = ProcessPoolExecutor(max_workers=self.workers, mp_context=get_context("spawn"),
                                             initializer=_point_environment, initargs=(self.threads,))
        return self

    def __exit__(self, *exc):
        if self.scheduler:
            self._client.close()
        else:
            self._pool.shutdown()

    def map(self, study, jobs: list[dict]):
        """Run the jobs; yield each point's summary as it finishes."""
        if not jobs:
            return
        args = [(j["description"], j["source"], study.modes, str(j["folder"]), j["pipeline"])
                for j in jobs]
        if self.scheduler:
            from distributed import as_completed as dask_completed
            for future in dask_completed(self._client.map(run_point, *zip(*args), pure=False)):
                yield future.result()
        else:
            for future in as_completed([self._pool.submit(run_point, *a) for a in args]):
                yield future.result()
