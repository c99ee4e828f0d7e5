"""A plain study: every design point (and its convergence levels) run as independent jobs."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from . import plan
from .executors import Executor
from .jobs import attach_convergence, job, level_jobs, output_errors, prepare, row


@dataclass
class StudyResult:
    """A study's rows (one ``results.csv`` line per point, a plain dict: parameters, outputs, status) and, for
    an optimisation, its summary."""

    rows: list
    optimisation: dict | None = None
    failed: int = 0
    scatter_warning: str = ""  # where the study's [tolerance] is past what a first-order band carries

    def __post_init__(self):
        self.failed = sum(r["status"] != "ok" for r in self.rows)


@dataclass
class Batch:
    """Points and their convergence levels, to run together."""

    jobs: list
    levels: dict = field(default_factory=dict)  # point key -> its two level jobs

    @property
    def everything(self) -> list:  # the points first: they take longest
        return self.jobs + [lj for ljs in self.levels.values() for lj in ljs]


def batch(study, values: list[dict], out: Path, cache: str | None) -> Batch:
    jobs = [job(study, v, out, cache) for v in values]
    levels = {j.key: level_jobs(j, out) for j in jobs} if study.pipeline.analysis.convergence else {}
    return Batch(jobs, levels)


def run_batch(executor: Executor, b: Batch, progress):
    """Run what is not finished yet; then write each point's convergence table from its levels."""
    from .jobs import finished

    todo = [j for j in b.everything if finished(j.folder) is None]
    if progress:
        progress.start(len(b.everything), len(b.everything) - len(todo))
    for _, outcome in executor.map(todo):
        if progress:
            progress.advance(outcome.status == "failed")
    for j in b.jobs:
        if j.key in b.levels:
            attach_convergence(j, b.levels[j.key])


def run(study, constraints: list, out: Path, executor: Executor, resume: bool, cache: str | None,
        progress=None) -> StudyResult:
    b = batch(study, plan.points(study, progress.note if progress else None), out, cache)
    prepare(study, out, b.jobs, resume)
    run_batch(executor, b, progress)
    # each output's mesh error beside it (``<output>_error``) where the point has its convergence levels
    return StudyResult([row(study, j, constraints) | output_errors(study.outputs, j, b.levels.get(j.key))
                        for j in b.jobs])
