"""A study file, run: this module alone decides what it is (a comparison of designs, or a study of one
description) and how it runs (plain points, or an optimisation), loads it with every expression checked
before any point runs, and returns a typed result for the report to write."""

from __future__ import annotations

from pathlib import Path

from ..inputs import study as studyspec
from . import compare, optimize, outputs, paths, plan, sweep
from .executors import Executor
from .jobs import point_keys


def load(path):
    """A :class:`~flexdesign.inputs.study.StudySpec` or :class:`~flexdesign.inputs.study.ComparisonSpec`, checked
    now, before any point runs: its outputs (key paths against results.json's keys and the points' modes,
    expressions) and constraints, its parameter paths, its sample's size."""
    spec = studyspec.load(path)
    constraints_of(spec)
    paths.check_study(spec)
    if isinstance(spec, studyspec.StudySpec) and not spec.optimize:
        plan.points(spec)
    return spec


def describe(spec) -> str:
    """What a loaded study will do, in a few words (``flexdesign study --check``)."""
    if isinstance(spec, studyspec.ComparisonSpec):
        return f"a comparison of {len(spec.designs)} designs, {len(spec.outputs)} outputs"
    if spec.optimize:
        o = spec.optimize
        return (f"an optimisation ({o.method}, {'minimise' if o.sense > 0 else 'maximise'} {o.objective}, "
                f"at most {o.max_evaluations} evaluations), {len(spec.outputs)} outputs")
    return f"{len(plan.points(spec))} points, {len(spec.outputs)} outputs"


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
    with Executor(workers, scheduler, spec.pipeline.analysis.threads, point_timeout,
                  progress.note if progress else None) as executor:
        if isinstance(spec, studyspec.ComparisonSpec):
            return compare.run(spec, out, executor, resume, cache, progress)
        constraints = constraints_of(spec)
        if spec.optimize:
            result = optimize.optimise(spec, constraints, out, executor, resume, cache, progress)
        else:
            result = sweep.run(spec, constraints, out, executor, resume, cache, progress)
    if spec.pipeline.scatter:  # said with the bands: where a tolerance is past what first order carries
        from .budget import first_order_warning

        result.scatter_warning = first_order_warning(spec.base, spec.pipeline.scatter)
    return result


def constraints_of(spec) -> list:
    """The study's constraints, parsed, with every output checked."""
    return outputs.check(spec.outputs, getattr(spec, "constraints", []), top_level=point_keys(), modes=spec.modes,
                         statistics=bool(getattr(spec, "pipeline", None) and spec.pipeline.scatter))
