"""``flexdesign analyze``: one description -> stiffness, modes, stresses, probes, a stage's J and coupling.

:func:`analyze` computes (each step a function below, on whichever linear system the description is solved
as: :mod:`.system`); :mod:`.results` writes the plain, JSON-ready results dict (SI units) from what it
computed; writing files is the CLI's job.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError
from ..fe.problem import LONG_WORK_DOFS
from ..fe import stress
from ..fe.system import LinearSystem
from . import guidance, results, stage, thermal
from .fatigue import Fatigue
from . import modes as modal
from .system import Facts, build_system


@dataclass
class Static:
    """The state under the description's loads and prescribed values, per part: fields and nodal stress."""

    state: np.ndarray
    fields: list  # PartField per part
    stress: list  # (n_nodes, 6) Pa per part
    loaded: bool


@dataclass
class Modes:
    frequencies: np.ndarray  # Hz
    shapes: np.ndarray  # over the system's state, M-normalised
    fractions: np.ndarray  # (n_modes, 6) effective mass
    about: np.ndarray
    about_name: str


@dataclass
class Analysis:
    spec: object
    system: LinearSystem  # a Problem, or a stage assembled from superelements
    facts: Facts
    static: Static
    references: dict  # name -> (compliance 6x6, stiffness 6x6 with NaN where held)
    ports: list  # (state, forces at every port) per port, in system.ports order
    stage: dict | None = None  # the stage's figures (analysis.stage)
    guidance: dict | None = None
    probes: dict = field(default_factory=dict)
    modes: Modes | None = None
    fatigue: dict | None = None  # results.json "fatigue" (analysis.fatigue)
    thermal: dict | None = None  # results.json "thermal" (analysis.thermal), with a [thermal] table
    results: dict = field(default_factory=dict)

    @property
    def mode_shapes(self):
        return None if self.modes is None else self.modes.shapes

    @property
    def problem(self):  # the name of the system before stages were solved from superelements
        return self.system


def analyze(spec, n_modes: int = 6, timing: dict | None = None, model=None, refine: int = 0,
            method: str | None = None, cache=None, progress=None, perturb=None) -> Analysis:
    """``model``: the meshed ``spec`` when the caller has it (the monolithic path); ``refine``: see
    :meth:`Problem.build` (a reduced model built from this analysis needs REFINE_FOR_REDUCTION); ``method``:
    ``full`` or ``superelements`` (a stage's default, [analysis] method); ``perturb``: a design perturbation
    of a nominal model (:class:`~flexdesign.analysis.system.Perturbation`, :mod:`.sensitivity`)."""
    timing = {} if timing is None else timing
    if n_modes < 0:
        raise InputError(f"analysis.modes: got {n_modes} (allowed a whole number >= 0)")
    system, facts = build_system(spec, timing, refine, method, n_modes, model, cache, progress, perturb)
    # a sensor layout that cannot give the pose fails here, before anything else is solved
    M_S2P = stage.sensor_to_pose(system, facts.stage) if facts.stage and system.sensors else None
    t0 = time.perf_counter()
    a = Analysis(spec, system, facts, solve_static(system), reference_figures(system), port_figures(system))
    timing["static_s"] = time.perf_counter() - t0
    over_range = Fatigue.for_cycle(system.material, spec.analysis.cycle, working_range=True)
    candidates = perturb.candidates if perturb is not None else None  # where a perturbed peak can be
    if facts.stage and system.ports and system.sensors:
        J = transmission(system, a.ports)
        forces = np.array([[f[k] for _, f in a.ports] for k in range(len(system.ports))])
        a.stage = stage.characterise(system, facts.stage, J, a.references[facts.stage.platform][1],
                                     [u for u, _ in a.ports], forces, M_S2P, over_range, candidates)
    if facts.guide:
        C, K6 = a.references[facts.guide.reference]
        a.guidance = guidance.characterise(system, facts.guide, K6, C, None if over_range.parts else over_range,
                                           candidates)
    a.fatigue = fatigue_figures(spec, system, a.static, over_range)
    a.thermal = thermal.figures(spec, system, facts)
    a.probes = probe_figures(spec, a.static)
    if n_modes > 0:
        if progress and not facts.superelements and len(system.prescribed) >= LONG_WORK_DOFS:
            progress(f"modal solve ({n_modes} modes)")
        a.modes = modal_figures(system, n_modes)
    timing["total_s"] = sum(v for k, v in timing.items() if k.endswith("_s") and k != "total_s")
    a.results = results.write(a, timing)
    return a


def solve_static(system) -> Static:
    loaded = system.loaded
    u = system.solve_static() if loaded else np.zeros(len(system.prescribed))
    fields = system.fields(u)
    sig = system.part_stresses(u) if loaded else [np.zeros((f.mesh.n_nodes, 6)) for f in fields]
    return Static(u, fields, sig, loaded)


def fatigue_figures(spec, system, static: Static, over_range: Fatigue) -> dict:
    """``fatigue``: over the working range where a stage or guider has one, else over the file's loads."""
    if over_range.parts or not over_range.has_data:
        return over_range.result()
    if not static.loaded:
        return {**over_range.result(), "reason": "no load case: the file has no loads and the kind no working range",
                "cycle": None}
    on_loads = Fatigue.for_cycle(system.material, spec.analysis.cycle, working_range=False)
    for f, s in zip(static.fields, static.stress):
        on_loads.add(f, s)
    return on_loads.result()


def reference_figures(system) -> dict:
    """Every reference's 6x6 compliance and stiffness (its free DOFs; NaN where held)."""
    out = {}
    for ref in system.references:
        C = system.compliance(ref)
        free = ~system.prescribed[system.reference_dofs(ref)]
        K6 = np.full((6, 6), np.nan)
        if free.any():
            sub = C[np.ix_(free, free)]
            cond = np.linalg.cond(sub)
            if cond > 1e14:
                raise InputError(f"reference {ref.name!r}: its compliance matrix is singular (condition number "
                                 f"{cond:.2e}); a DOF of the point is not held by the model")
            K6[np.ix_(free, free)] = np.linalg.inv(sub)
        out[ref.name] = (C, K6)
    return out


def port_figures(system) -> list:
    return [system.port_response(p) for p in system.ports]


def transmission(system, ports: list) -> np.ndarray:
    """J (sensors x ports, m/m): sensor reading per unit actuator displacement, others held."""
    S = system.sensor_rows()
    return np.column_stack([S @ u for u, _ in ports])


def probe_figures(spec, static: Static) -> dict:
    """Displacement and stress interpolated at each probe point, in whichever part holds it."""
    out = {}
    locators = {}
    for p in spec.probes:
        found = None
        for k, f in enumerate(static.fields):
            locator = locators.setdefault(k, stress.PointLocator(f.mesh))
            try:
                found = (k, *locator.locate(np.array(p.point), p.name))
                break
            except InputError:
                if k == len(static.fields) - 1:
                    raise
        k, e, xi = found
        loc, s_nodes = locators[k], static.stress[k]
        s = loc.interpolate(e, xi, s_nodes)
        out[p.name] = {"point_m": list(p.point), "displacement": loc.interpolate(e, xi, static.fields[k].displacement).tolist(),
                       "stress": stress.voigt_to_tensor(s).tolist(), "von_mises_pa": float(stress.von_mises(s))}
    return out


def modal_figures(system, n_modes: int) -> Modes:
    freqs, shapes = system.modes(n_modes)
    if system.references:
        about, about_name = system.references[0].position, system.references[0].name
    else:
        about, about_name = _centre_of_mass(system.at_rest()[0].mesh), "centre_of_mass"
    return Modes(freqs, shapes, system.effective_mass_fractions(shapes, about), np.asarray(about), about_name)


def _centre_of_mass(mesh):
    from ..fe.assembly import jacobians

    et = mesh.etype
    x, w = et.quadrature(et.mass_order)
    N, _ = et.shape(x)
    _, det, _ = jacobians(mesh.points, mesh.elements, et.name, x)
    pts = np.einsum("qn,enk->eqk", N, mesh.points[mesh.elements])
    weight = det * w
    return (pts * weight[..., None]).sum(axis=(0, 1)) / weight.sum()


__all__ = ["Analysis", "Modes", "Static", "analyze", "modal", "solve_static"]
