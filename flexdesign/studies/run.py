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


def point_key(description: dict, modes: int) -> str:
    payload = json.dumps({"description": description, "modes": modes, "version": __version__},
                         sort_keys=True, default=str)
    return hashlib.sha256(payload.encode()).hexdigest()[:16]


# every point runs single-threaded in a fresh worker with MKL's reproducible mode: the same numbers bit for
# bit under any executor (threaded MKL sums in a thread-count-dependent order: 1e-12 differences in
# eigenvalues); parallelism comes from the workers
POINT_ENVIRONMENT = {"MKL_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_CBWR": "COMPATIBLE"}


def _point_environment():
    os.environ.update(POINT_ENVIRONMENT)


def run_point(description: dict, source_dir: str, modes: int, folder: str) -> dict:
    """Analyse one design point and write its results (or its error) atomically; return a summary."""
    _point_environment()  # before MKL loads (a dask worker's first point)
    from .. import spec as partspec
    from ..analysis.analyze import analyze
    from ..io.output import write_json

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    try:
        spec = partspec.parse(description, source_dir=Path(source_dir), name=description.get("name", "point"))
        results = analyze(spec, n_modes=modes).results
        results["study_point"] = {"seconds": time.perf_counter() - t0}
        write_json(folder / "results.json", results)  # atomic: a temporary file, then a rename
        return {"status": "ok", "seconds": time.perf_counter() - t0}
    except InputError as exc:
        error = {"status": "failed", "error": str(exc), "seconds": time.perf_counter() - t0}
        write_json(folder / "error.json", error)
        return error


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


def run_study(study, out: Path, workers: int = 1, scheduler: str | None = None, resume: bool = False,
              progress=True) -> list[dict]:
    if workers < 1:
        raise InputError(f"--workers: must be >= 1, got {workers}")
    out = Path(out)
    points = study.points()
    jobs = []
    for values in points:
        description = studyspec.with_parameters(study.base, values)
        key = point_key(description, study.modes)
        jobs.append({"values": values, "description": description, "key": key,
                     "folder": out / "points" / key})
    if out.exists() and not resume and any((j["folder"]).exists() for j in jobs):
        raise InputError(f"--out: {str(out)!r} already holds points of a study; use --resume to continue it "
                         "or choose another folder")
    todo = [j for j in jobs if finished(j["folder"]) is None]
    (out / "points").mkdir(parents=True, exist_ok=True)
    (out / "study.toml").write_text(study.text)
    source = str(study.base_path.parent)
    t_start = time.perf_counter()
    done = failed = 0

    def report(n_done):
        if not progress:
            return
        elapsed = time.perf_counter() - t_start
        eta = elapsed / n_done * (len(todo) - n_done) if n_done else float("nan")
        print(f"\rpoints {len(jobs) - len(todo) + n_done}/{len(jobs)} done, {failed} failed, ETA {eta:.0f} s   ",
              end="", file=sys.stderr, flush=True)

    if todo:
        args = ([j["description"] for j in todo], [source] * len(todo), [study.modes] * len(todo),
                [str(j["folder"]) for j in todo])
        for result in _executed(args, workers, scheduler):
            done += 1
            failed += result["status"] == "failed"
            report(done)
    if progress:
        print(file=sys.stderr)
    rows = []
    for j in jobs:
        state = finished(j["folder"])
        status, data = state if state else ("missing", {})
        row = {"key": j["key"], **{f"param.{k}": v for k, v in j["values"].items()}, "status": status}
        if status == "ok":
            row.update(studyspec.collect(study.outputs, data))
            row["seconds"] = data.get("study_point", {}).get("seconds")
            row["error"] = ""
        else:
            row.update({name: None for name in study.outputs})
            row["seconds"] = data.get("seconds")
            row["error"] = data.get("error", "")
        rows.append(row)
    return rows


def _executed(args, workers: int, scheduler: str | None):
    """Run ``run_point`` over the argument lists; yield each summary as it finishes."""
    if scheduler:
        try:
            from distributed import Client, as_completed as dask_completed
        except ImportError:
            raise InputError("--scheduler: dask.distributed is not installed (pip install \"flexdesign[cluster]\")") from None
        with Client(scheduler) as client:
            for future in dask_completed(client.map(run_point, *args, pure=False)):
                yield future.result()
        return
    # spawn: a fresh interpreter per worker (gmsh and MKL do not survive fork safely)
    with ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn"),
                             initializer=_point_environment) as pool:
        for future in as_completed([pool.submit(run_point, *a) for a in zip(*args)]):
            yield future.result()
