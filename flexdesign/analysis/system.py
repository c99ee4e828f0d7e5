"""The linear system a description is solved as: one monolithic model (:class:`~flexdesign.fe.problem.Problem`)
or, for a stage, its parts' superelements assembled (:mod:`.superelements`), and what the model says of
itself (:class:`Facts`: description, mesh sizes and quality, stage or guider, closed forms)."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError

from .. import geometry
from ..fe import quality
from ..fe.problem import Problem
from ..io.cache import Cache
from . import superelements

METHODS = ("superelements", "full")


@dataclass
class Facts:
    description: str
    mesh_info: dict
    stage: object = None
    guide: object = None
    analytic: dict = field(default_factory=dict)
    worst_jacobian: float = 1.0
    poor_elements: int = 0
    poor_nodes: dict = field(default_factory=dict)  # part name -> nodes of elements too distorted to trust stress
    superelements: superelements.StageFacts | None = None


@dataclass
class Perturbation:
    """What a design perturbation of a nominal model reuses (:mod:`.sensitivity`): the nominal factor and modes
    of a monolithic model (its mesh morphed, the same DOFs), or for a stage a ``provide(spec, part, n_modes) ->
    (superelement, from_cache)`` that gives each part (the nominal one where the part is unchanged)."""

    factor: object = None
    modal_basis: np.ndarray | None = None
    dofmap: object = None  # the nominal model's: the perturbed one must have the same DOFs
    provide: object = None
    candidates: object = None  # stage.Candidates: recorded by the nominal analysis, the perturbed ones' stress nodes


def method_of(spec, method: str | None = None) -> str:
    """``full`` or ``superelements``: the caller's choice (``--full``), else the description's [analysis]."""
    method = method or spec.analysis.method
    return method if spec.kind in geometry.LAYOUTS else "full"


def build_system(spec, timing: dict, refine: int = 0, method: str | None = None, n_modes: int = 6,
                 model=None, cache: Cache | None = None, progress=None, perturb: Perturbation | None = None):
    """(system, facts).  ``model``: the meshed ``spec`` when the caller has it (the full path only);
    ``perturb``: ``spec`` is a design perturbation of a nominal model (:class:`Perturbation`)."""
    t0 = time.perf_counter()
    refuse_mixed_monolithic(spec, method, model)
    if method_of(spec, method) == "superelements" and model is None:
        layout = geometry.layout(spec)
        stage, parts = superelements.assemble(spec, layout, n_modes, cache or Cache(), progress,
                                              provide=perturb.provide if perturb else None)
        stage.timing.update(timing)
        timing["superelements_s"] = time.perf_counter() - t0
        stage.timing = timing
        info = {**layout.mesh_info, "parts": {p["name"]: p for p in parts.parts}}
        return stage, Facts(layout.description, info, layout.stage, None, {}, parts.worst_jacobian,
                            parts.poor_elements, parts.poor_nodes, parts)
    model = geometry.build(spec) if model is None else model
    timing["mesh_s"] = time.perf_counter() - t0
    ratios = quality.jacobian_ratio(model.mesh)
    worst = quality.check_elements(model.mesh, ratios)
    problem = Problem.build(model, spec, timing, refine=refine, progress=progress,
                            nearby=perturb.factor if perturb else None,
                            nominal_dofmap=perturb.dofmap if perturb else None)
    if perturb is not None and perturb.modal_basis is not None:
        problem.modal_basis = perturb.modal_basis
    return problem, Facts(model.description, model.mesh_info, model.stage, model.guide, model.analytic, worst,
                          int((ratios < quality.POOR_ELEMENT).sum()),
                          {"part": quality.poor_element_nodes(model.mesh, ratios)})


def refuse_mixed_monolithic(spec, method: str | None = None, model=None):
    """A stage of mixed materials ([part_material]) is solved from superelements only: its monolithic model (--full,
    the large-deflection statics) has one material."""
    if not spec.part_materials:
        return
    superelements.check_part_materials(spec, geometry.layout(spec))
    if method_of(spec, method) != "superelements" or model is not None:
        raise InputError("part_material: a stage of mixed materials is solved from superelements only (its monolithic "
                         "model, --full, [analysis] method = \"full\" and the large-deflection statics, has one "
                         "material); remove the one or the other")


def poor(facts: Facts, part: str, node: int) -> bool:
    nodes = facts.poor_nodes.get(part)
    return bool(nodes is not None and np.isin(node, nodes))
