"""A study file, run: this module alone decides what it is (a comparison of designs, or a study of one
description) and how it runs (plain points, or an optimisation), loads it with every expression checked
before any point runs, and returns a typed result for the report to write."""

from __future__ import annotations

from pathlib import Path

from ..spec import study as studyspec
from . import compare, optimize, outputs, sweep
from .executors import Executor


def load(path):
    """A :class:`~flexdesign.spec.study.StudySpec` or :class:`~flexdesign.spec.study.ComparisonSpec`, its
    outputs and constraints checked now."""
    spec = studyspec.load(path)
    outputs.check(spec.outputs, getattr(spec, "constraints", []))
    return spec


def run(spec, out, workers: int = 1, scheduler: str | None = None, resume: bool = False, cache: str | None = None,
        progress=None, point_timeout: float | None = None, retry_failed: bool = False):
    """-> :class:`~flexdesign.studies.sweep.StudyResult` (a study, or an optimisation: with its summary) or
    :class:`~flexdesign.studies.compare.ComparisonResult`.  ``retry_failed``: the folder's failed points are
    computed again (a memory refusal or a timeout that depended on the machine at the time), as with resume."""
    out = Path(out)
    if retry_failed:
        resume = True
        for error in (out / "points").glob("*/error.json"):
            error.unlink()
    with Executor(workers, scheduler, spec.pipeline.analysis.threads, point_timeout) as executor:
        if isinstance(spec, studyspec.ComparisonSpec):
            return compare.run(spec, out, executor, resume, cache, progress)
        constraints = outputs.check(spec.outputs, spec.constraints)
        if spec.optimize:
            return optimize.optimise(spec, constraints, out, executor, resume, cache, progress)
        return sweep.run(spec, constraints, out, executor, resume, cache, progress)


def constraints_of(spec) -> list:
    return outputs.check(spec.outputs, getattr(spec, "constraints", []))
