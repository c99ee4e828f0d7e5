"""The Python API: the CLI's verbs as functions for notebooks and scripts (python-control's way: thin calls,
typed results), reached as ``flexdesign.analyze``, ``flexdesign.rom``, ``flexdesign.simulate`` and
``flexdesign.study``.  Each takes a file's path or its table as a dict, and dotted overrides the way a study
sets parameters (``**{"mesh.size": "4 mm"}`` or ``length="80 mm"``); each result's ``to_dict()`` is the JSON
its CLI verb writes, and ``write(folder)`` writes that verb's folder.

>>> import flexdesign
>>> a = flexdesign.analyze("geometry/cantilever.toml", modes=2, **{"mesh.size": "5 mm"})
>>> a.frequencies_hz.shape, a.to_dict()["modes"][0]["label"]
((2,), 'y')
>>> bool(a.stiffness("tip")[2, 2] > 0)   # N/m: the 6 x 6 stiffness at the tip reference
True
>>> s = flexdesign.simulate("examples/li2021_step_2.toml", duration="0.1 s")
>>> s.trace.pose.shape[1], sorted(s.metrics["steady_state_peak_error"])
(3, ['rx', 'ry', 'z'])
"""

from __future__ import annotations

import copy
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import InputError


def _table(source, what: str, read) -> tuple[dict, Path | None, str]:
    """(the file's table, its folder, its name) of a path or a dict."""
    if isinstance(source, dict):
        return copy.deepcopy(source), None, str(source.get("name") or what)
    path = Path(source)
    data = read(path)
    return data, path.parent.resolve(), path.stem


def _as_json(data: dict) -> dict:
    """``data`` as its JSON file holds it (numpy numbers and arrays as numbers and lists)."""
    from .io.output import json_text

    return json.loads(json_text(data))


def _with(data: dict, overrides: dict) -> dict:
    from .inputs.study import with_parameters

    return with_parameters(data, overrides, "override") if overrides else data


@dataclass
class AnalysisResult:
    """One design point analysed: ``results`` is ``results.json``; ``point`` the pipeline's point (the FE model,
    its fields and solves) for further work; ``source`` the file or table it came from."""

    results: dict
    point: object
    source: str

    def to_dict(self) -> dict:
        """``results.json``, as the CLI writes it (JSON numbers and lists)."""
        return _as_json(self.results)

    @property
    def frequencies_hz(self) -> np.ndarray:
        """The modes' frequencies (Hz), lowest first."""
        return np.array([m["frequency_hz"] for m in self.results.get("modes", [])])

    @property
    def mass_kg(self) -> float:
        return float(self.results["mass_kg"])

    def stiffness(self, reference: str) -> np.ndarray:
        """The 6 x 6 stiffness at ``reference`` (N/m, N/rad, N*m/m, N*m/rad; DOFs x y z rx ry rz)."""
        refs = self.results.get("references", {})
        if reference not in refs:
            raise InputError(f"reference: {reference!r} is not one of this result's ({', '.join(refs) or 'none'})")
        return np.array(refs[reference]["stiffness"])

    def write(self, folder, pictures: bool | None = None, vtu: bool | None = None) -> Path:
        """What ``flexdesign analyze --out folder`` writes (the folder replaced as a whole); ``pictures``,
        ``vtu``: None as the CLI's default (:func:`flexdesign.report.files.field_files`)."""
        from .io.output import replaced_directory
        from .report.files import write_analyze_folder

        folder = Path(folder)
        with replaced_directory(folder, "analyze") as tmp:
            write_analyze_folder(tmp, self.point, self.results, self.source, pictures=pictures, vtu=vtu)
        return folder

    def summary(self) -> str:
        """The lines ``flexdesign analyze`` prints."""
        from .report import text

        return text.summary(self.results)


def _description(source, overrides: dict):
    from . import inputs
    from .inputs.files import read_description

    data, folder, name = _table(source, "description", lambda p: read_description(p)[0])
    return inputs.description.parse(_with(data, overrides), source_dir=folder, name=name), name


def analyze(source, *, modes: int = 6, convergence: bool = False, nonlinear: bool = False,
            steps: int | None = None, sensitivities=None, full: bool = False, cache=None, progress=None,
            **overrides) -> AnalysisResult:
    """``flexdesign analyze`` (the CLI calls this): a description file's path (or its table) analysed;
    ``sensitivities``: the parameters (dotted names) whose design sensitivities to add, () for every one;
    ``cache``: a :class:`flexdesign.io.cache.Cache` (default the user's); ``progress``: a callable taking a line;
    ``overrides``: dotted keys set on the description first."""
    from . import pipeline
    from .io.cache import Cache

    if steps is not None and steps < 1:
        raise InputError(f"analysis.steps: got {steps} (allowed a whole number >= 1)")
    spec, name = _description(source, overrides)
    request = pipeline.Request(modes=modes, method="full" if full else None, convergence=convergence,
                               nonlinear=nonlinear or steps is not None, steps=steps,
                               sensitivities=tuple(sensitivities) if sensitivities is not None else None)
    point = pipeline.compute(spec, request, cache if cache is not None else Cache(), progress)
    return AnalysisResult(pipeline.results(point), point, str(source) if not isinstance(source, dict) else name)


def rom(source, *, cutoff_hz: float | None = None, inputs: str | None = None, damping: float | None = None,
        method: str | None = None, **overrides):
    """``flexdesign rom``: the reduced-order model of a description (its state space: ``.A``, ``.B``, ``.C``,
    ``.D``, ``.save(path)`` in any of its formats); options as the CLI's."""
    from . import pipeline
    from .inputs.rom import options as rom_options
    from .io.cache import Cache

    spec, _ = _description(source, overrides)
    raw = {k: v for k, v in (("cutoff", cutoff_hz), ("inputs", inputs), ("damping", damping), ("method", method))
           if v is not None}
    return pipeline.compute(spec, pipeline.Request(figures=False, rom=rom_options(raw)), Cache()).reduced


@dataclass
class SimulationResult:
    """One closed-loop experiment: ``trace`` (:class:`flexdesign.sim.loop.Trace`, SI) and ``metrics``
    (``metrics.json``)."""

    trace: object
    metrics: dict
    name: str

    def to_dict(self) -> dict:
        """``metrics.json``, as the CLI writes it."""
        return _as_json(self.metrics)

    def write(self, folder) -> Path:
        """What ``flexdesign simulate --out folder`` writes."""
        from .io.output import replaced_directory
        from .report.sim_plots import write_simulation

        folder = Path(folder)
        with replaced_directory(folder, "simulate") as tmp:
            write_simulation(tmp, self.name, self.trace, self.metrics)
        return folder


def simulate(source, *, budget: bool = False, **overrides) -> SimulationResult:
    """``flexdesign simulate``: a simulation file's path (or its table) run; ``budget``: with its dynamic error
    budget (``metrics["budget"]``)."""
    from .inputs import simulation
    from .inputs.files import read_toml
    from .sim.experiment import simulate as run

    data, folder, name = _table(source, "sim", lambda p: read_toml(p, "simulation file")[0])
    spec = simulation.parse(_with(data, overrides), name=name, source_dir=folder)
    trace, metrics = run(spec, budget=budget)
    return SimulationResult(trace, metrics, name)


def study(path, out, *, workers: int = 1, resume: bool = False):
    """``flexdesign study``: a study file run into the folder ``out`` (its points, results.csv, report); returns
    the study's result (``.rows``: one dict per point, ``.failed``)."""
    from .studies import run as studies

    spec = studies.load(path)
    return studies.run(spec, Path(out), workers=workers, resume=resume)
