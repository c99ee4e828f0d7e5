"""One design point, computed: the single pipeline behind ``analyze``, ``rom``, a study's point and a tolerance
sample, and the single builder of its ``results.json``.

:class:`Request` says what to compute — the linear analysis (modes, method), its mesh-convergence check, the
large-deflection statics, a reduced model and the simulations run on it — and :func:`compute` computes it, in
that order, on one system (the analysis' own: a ROM is reduced from the factorisation the analysis made).
:class:`Point` holds what was computed, typed; :func:`results` is the one place that turns it into the
``results.json`` dict.  A figure added to the pipeline is added here, once, for every caller.

>>> from flexdesign import inputs
>>> beam = inputs.parse({"kind": "box", "material": "steel", "length": "40 mm", "width": "4 mm", "height": "4 mm",
...                    "mesh": {"size": "4 mm"}, "fix": [{"region": "xmin"}],
...                    "reference": [{"name": "tip", "region": "xmax"}],
...                    "load": [{"reference": "tip", "force": ["0 N", "0 N", "-1 N"]}]})
>>> point = compute(beam, Request(modes=2))
>>> sorted(set(results(point)) & {"modes", "references", "convergence", "rom"})
['modes', 'references']
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

from .analysis.analyze import Analysis, analyze
from .analysis import convergence as mesh_convergence
from .fe.problem import REFINE_FOR_REDUCTION
from .inputs.rom import RomOptions


@dataclass
class Request:
    """What to compute for one design point.  ``convergence``: two further meshes and the Richardson table
    (a study computes those meshes as points of their own and attaches the table with
    :func:`~flexdesign.analysis.convergence.table`); ``nonlinear``: large-deflection statics after the linear
    analysis (also when the description's ``[analysis] nonlinear`` says so; ``steps`` overrides its count);
    ``rom``: reduce the analysed system; ``simulations``: name -> a simulation file's table, run on that ROM
    (files under ``folder``); ``figures`` False: no static or modal figures (``flexdesign rom``: the ROM only);
    ``sensitivities``: every figure's derivative by these parameters (() all the kind's:
    :mod:`~flexdesign.analysis.sensitivity`)."""

    modes: int = 6
    method: str | None = None  # "full" or "superelements" (a stage's default)
    convergence: bool = False
    nonlinear: bool = False
    steps: int | None = None
    rom: RomOptions | None = None
    simulations: dict = field(default_factory=dict)
    figures: bool = True
    sensitivities: tuple | None = None  # parameter keys to differentiate every figure by (() all of them)
    tune: int = 0  # > 0: the simulations' controller tuned for the ROM first (sim.tuning, this many evaluations)
    tune_min_bandwidth: float = 0.0  # Hz: the tuned loop's bandwidth held at least this


@dataclass
class Point:
    """What :func:`compute` computed for one design point."""

    spec: object
    analysis: Analysis | None  # None when only a ROM was asked for
    system: object
    facts: object
    convergence: dict | None = None
    large: object = None  # analysis.nonlinear's NonlinearAnalysis
    reduced: object = None  # rom.model.ReducedModel
    simulations: dict = field(default_factory=dict)  # name -> (trace, metrics)
    sensitivities: object = None  # analysis.sensitivity.Sensitivities
    tuning: tuple | None = None  # (sim.tuning.TuneResult, its experiments) when the request tunes
    rom_file: str | None = None  # the ROM's file name in compute's folder, once saved
    seconds: dict = field(default_factory=dict)  # step -> wall time (s)

    def release(self):
        """The factorisation's memory, once no later step needs it."""
        self.system.release()


def compute(spec, request: Request = Request(), cache=None, progress=None, folder: Path | None = None,
            model=None) -> Point:
    """Compute ``request`` for the description ``spec``; ``progress``: a callable taking a line (what is
    being done now); ``folder``: where the ROM goes (``rom.npz``, the file the simulations read; none: the
    ROM stays in memory); ``model``: the meshed ``spec`` when the caller has it (the monolithic path only)."""
    from .analysis.system import build_system

    t0 = time.perf_counter()
    refine = REFINE_FOR_REDUCTION if request.rom is not None else 0
    sensitivities = None
    if request.figures and request.sensitivities is not None:  # the analysis is the sensitivities' nominal one
        from .analysis import sensitivity

        analysis, sensitivities = sensitivity.compute(spec, list(request.sensitivities), request.modes,
                                                      request.method, cache, progress, refine=refine)
        point = Point(spec, analysis, analysis.system, analysis.facts, sensitivities=sensitivities)
    elif request.figures:
        analysis = analyze(spec, n_modes=request.modes, refine=refine, method=request.method, cache=cache,
                           progress=progress, model=model)
        point = Point(spec, analysis, analysis.system, analysis.facts)
    else:
        system, facts = build_system(spec, {}, refine, request.method, max(request.modes, 6), model, cache)
        point = Point(spec, None, system, facts)
    point.seconds["sensitivities_s" if sensitivities else "analyze_s"] = time.perf_counter() - t0
    if request.convergence:
        _step(point, "convergence_s", progress, "convergence: further meshes", lambda: setattr(
            point, "convergence", mesh_convergence.convergence_study(spec, analysis, n_modes=request.modes,
                                                                     method=request.method, cache=cache)))
    if request.rom is not None:
        _step(point, "rom_s", progress, None, lambda: _reduce(point, request, folder))
    if request.simulations:
        _step(point, "simulations_s", progress, None, lambda: _simulate(point, request, folder, cache))
    if request.nonlinear or spec.analysis.nonlinear:
        from . import geometry

        line = "nonlinear statics" + (" (the stage's monolithic model)" if spec.kind in geometry.LAYOUTS else "")
        _step(point, "nonlinear_s", progress, line, lambda: _nonlinear(point, request))
    return point


def _step(point: Point, name: str, progress, line: str | None, run):
    if progress and line:
        progress(line)
    t0 = time.perf_counter()
    run()
    point.seconds[name] = time.perf_counter() - t0


def _reduce(point: Point, request: Request, folder: Path | None):
    from .rom.build import reduce

    point.reduced = reduce(point.system, request.rom, point.facts.stage, name=point.spec.name)
    if folder is not None:
        point.reduced.save(Path(folder) / "rom.npz")
        point.rom_file = "rom.npz"


def _simulate(point: Point, request: Request, folder: Path | None, cache=None):
    """Each simulation on the point's ROM, saved as ``folder/rom.npz`` (the simulation files name it); ``cache``:
    where a tuning's search outcome is kept (sim.tuning.tune)."""
    from .sim.experiment import simulate
    from .inputs import simulation

    if point.rom_file is None:
        raise ValueError("simulations need a ROM (Request.rom) saved in a folder (compute(..., folder=...))")
    if request.tune:
        return _tuned(point, request, folder, cache)
    for name, data in request.simulations.items():
        s = simulation.parse({**data, "plant": str(Path(folder) / "rom.npz")}, name=name)
        trace, m = simulate(s)
        m["simulation"]["plant"] = "rom.npz"  # the point's own; an absolute path would change with the folder
        point.simulations[name] = (trace, m)


def _tuned(point: Point, request: Request, folder, cache=None):
    """The simulations' controller tuned for the point's ROM (sim.tuning), the simulations those of the tuned loop."""
    from .sim import tuning

    files = [tuning.SimFile(name, {**data, "plant": "rom.npz"}, Path(folder))
             for name, data in request.simulations.items()]
    loaded = tuning.prepare(files)
    result = tuning.tune(loaded, evaluations=request.tune, min_bandwidth=request.tune_min_bandwidth, cache=cache)
    for name, trace in result.traces_after.items():
        result.metrics_after[name]["simulation"]["plant"] = "rom.npz"
        point.simulations[name] = (trace, result.metrics_after[name])
    point.tuning = (result, files)


def _nonlinear(point: Point, request: Request):
    from .analysis import nonlinear

    # the linear analysis' monolithic model is reused; a stage from superelements has none to give
    own = point.system if point.system.monolithic else None
    point.large = nonlinear.run(point.spec, steps=request.steps, problem=own)


def rom_summary(rom, file: str | None) -> dict:
    """``results.json``'s ``rom``: what a point's ROM is (the ROM itself is ``file``, beside it)."""
    return {"file": file, "coordinates": rom.n, "inputs": rom.input_names,
            "frequencies_hz": rom.frequencies_hz()[:12].tolist(),
            **{k: rom.info[k] for k in ("method", "modes_kept", "cutoff_hz", "actuator_stiffness_n_per_m",
                                        "damping_ratio", "checks", "seconds")}}


def results(point: Point, **meta) -> dict:
    """The point's ``results.json``: the analysis' figures, then its convergence table, its large-deflection
    statics, its ROM's summary and its simulations' metrics; ``meta``: further top-level keys the caller owns
    (a study's ``study_point``)."""
    out = dict(point.analysis.results) if point.analysis is not None else {}
    if point.convergence is not None:
        out["convergence"] = point.convergence
    if point.large is not None:
        out.update(point.large.results)
    if point.reduced is not None and point.analysis is not None:
        out["rom"] = rom_summary(point.reduced, point.rom_file)
    if point.simulations:
        out["metrics"] = {name: m for name, (_, m) in point.simulations.items()}
    if point.tuning is not None:  # the tuned loop's metrics are out["metrics"]; the paper's gains' beside them
        out["tune"] = {k: v for k, v in point.tuning[0].to_json().items() if k != "metrics_after"}
    if point.sensitivities is not None:
        out.update(point.sensitivities.results())
    out.update(meta)
    return out
