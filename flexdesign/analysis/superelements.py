"""A stage from superelements: each part of its layout meshed, factorised and reduced once (Craig-Bampton
on its interfaces, :func:`flexdesign.fe.substructure.reduce`), cached on disk, and the stage assembled
from the reduced parts (:class:`flexdesign.fe.substructure.AssembledStage`).

Parts that are equal up to where the stage puts them (three levers with no ``[leverN]`` override, three
PUU limbs) share one reduction.  Each part keeps :data:`PART_MODES` fixed-interface modes; the stage's
reported modes are then solved again with only half of every part's modes, and where that moves one by
more than :data:`TRUNCATION_TOLERANCE` the parts are reduced again with twice as many (``results.json``
``superelements.truncation`` says what was checked).  Statics need no modes: the constraint modes are
the exact static answer to loads at the interfaces.

The cache key of a part: what makes it (its kind, parameters and mesh sizes: :attr:`Part.key`), the
material, the element order, the modes kept and flexdesign's version.
"""

from __future__ import annotations

import hashlib
import json
import time
from dataclasses import dataclass, field

import numpy as np

from .. import __version__, geometry
from ..errors import InputError
from ..fe import quality, substructure
from ..fe.mesh import Mesh
from ..fe.problem import REFINE_FOR_REDUCTION, Problem
from ..io.cache import Cache
from ..inputs import PartSpec

PART_MODES = 20  # fixed-interface modes kept per part at first
TRUNCATION_TOLERANCE = 1e-3  # the reported modes may move this much when half of every part's modes go
MAX_PART_MODES = 160


@dataclass
class StageFacts:
    """What the parts say of themselves (mesh quality, sizes) and what each reduction cost."""

    parts: list = field(default_factory=list)  # results.json superelements entries
    worst_jacobian: float = 1.0
    poor_elements: int = 0
    poor_nodes: dict = field(default_factory=dict)  # part name -> nodes of poor elements
    truncation: dict = field(default_factory=dict)


def part_key(spec, part, n_modes: int) -> str:
    m = spec.material_of(part.name)
    payload = {"part": part.key, "material": [m.youngs_modulus, m.poisson_ratio, m.density], "order": spec.mesh.order,
               "modes": n_modes, "version": __version__, "refine": REFINE_FOR_REDUCTION,
               "thermal": 2}  # the parts' thermal basis (superelements before it lack it)
    return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()[:20]


def reduce_part(spec, part, n_modes: int, keep: bool = False) -> substructure.Superelement:
    """Mesh ``part`` in its own frame, check its elements, factorise it with its interfaces free, reduce it.

    ``keep``: the part's factorised problem (its K kept too) and its plan records stay on the superelement
    (``se.problem``, ``se.records``; freed by ``se.problem.release()``) for design perturbations of it
    (:func:`perturbation`)."""
    from ..geometry import morph

    t0 = time.perf_counter()
    with morph.recording() as records:
        model = geometry.build_part(spec, part)
    ratios = quality.jacobian_ratio(model.mesh)
    worst = quality.check_elements(model.mesh, ratios)
    timing = {"mesh_s": time.perf_counter() - t0}
    problem = Problem.build(model, _part_spec(spec, part), timing, refine=REFINE_FOR_REDUCTION, keep_stiffness=keep)
    try:
        se = substructure.reduce(problem, n_modes)
    finally:
        if not keep:
            problem.release()
    if keep:
        se.problem, se.records = problem, records
    se.poor_nodes = quality.poor_element_nodes(model.mesh, ratios)
    se.info |= {"worst_jacobian_ratio": float(worst), "poor_elements": int((ratios < quality.POOR_ELEMENT).sum()),
                "mesh_info": model.mesh_info, "seconds": time.perf_counter() - t0}
    return se


def refactorised(spec, part, se: substructure.Superelement) -> substructure.Superelement:
    """A superelement from the cache made perturbable (:func:`perturbation`) without reducing it again: its part
    meshed and factorised (K kept), its basis over q taken from its own fields (the interfaces' identity, the
    modes' zeros there) -- no constraint-mode or modal solve.  Attached to ``se`` as :func:`reduce_part` would."""
    from ..geometry import morph

    with morph.recording() as records:
        model = geometry.build_part(spec, part)
    same_mesh(Mesh(se.points, se.elements, se.element_type), model.mesh, part.name)
    problem = Problem.build(model, _part_spec(spec, part), refine=REFINE_FOR_REDUCTION)
    substructure.restore_basis(se, problem)
    se.problem, se.records = problem, records
    return se


def _part_spec(spec, part):
    return PartSpec(kind=spec.kind, material=spec.material_of(part.name), params={}, mesh=spec.mesh, name=part.name)


def perturbation(spec, part, kept: substructure.Superelement) -> dict:
    """The first-order change of a kept nominal part (:func:`reduce_part` with ``keep``) when the design moves to
    ``spec`` (:class:`~flexdesign.fe.substructure.Linearisation`): the nominal mesh morphed onto ``part``'s geometry,
    K and M assembled at the moved nodes, nothing factorised."""
    from ..geometry import morph

    with morph.morphing(kept.records):
        model = geometry.build_part(spec, part)
    same_mesh(kept.problem.mesh, model.mesh, part.name)
    quality.check_elements(model.mesh, quality.jacobian_ratio(model.mesh))
    if getattr(kept, "linearisation", None) is None:
        kept.linearisation = substructure.Linearisation(kept, kept.problem)
    problem = Problem.assembled(model, _part_spec(spec, part), nominal_dofmap=kept.problem.dofmap)
    return kept.linearisation.change(problem)


def same_mesh(nominal, perturbed, what: str):
    """A perturbed mesh must be the nominal one with its nodes moved (:mod:`flexdesign.geometry.morph`)."""
    from ..geometry.morph import MorphError

    if nominal.points.shape != perturbed.points.shape or not np.array_equal(nominal.elements, perturbed.elements):
        raise MorphError(f"{what}: the perturbed mesh has other elements than the nominal one")


def superelement(spec, part, n_modes: int, cache: Cache, build=None) -> tuple[substructure.Superelement, bool]:
    """(the part's superelement, whether it came from the cache).  ``build()``: how to make it when it is not
    there (a design sensitivity's nominal part, reduced with its factor kept)."""
    key = part_key(spec, part, n_modes)
    with cache.computing(key):  # a second process needing this part waits here, then reads it
        hit = cache.get(key)
        if hit is not None:
            arrays, meta = hit
            try:
                return substructure.Superelement.from_arrays(arrays, meta), True
            except (KeyError, TypeError, ValueError):
                cache.notes.append(f"cache: ignored an incomplete entry for part {part.name!r}; rebuilt it")
        se = build() if build is not None else reduce_part(spec, part, n_modes)
        cache.put(key, se.arrays(), se.meta())
    return se, False


def check_description(spec, layout):
    """What a stage description may add when it is solved from superelements: loads, springs, fixes, sensors and
    ports on the stage's own points.  Anything on a part's mesh needs the monolithic model."""
    points = {r.name for r in layout.references}
    for what, items in (("fix", spec.fixes), ("load", spec.loads)):
        for k, item in enumerate(items):
            if item.region is not None:
                plural = {"fix": "fixes", "load": "loads"}[what]
                raise InputError(f"{what}[{k}].region: a stage solved from superelements takes {plural} on its "
                                 f"points only ({', '.join(sorted(points))}); solve the whole mesh with --full "
                                 "([analysis] method = \"full\")")
    for k, r in enumerate(spec.references):
        if r.name not in points:
            raise InputError(f"reference[{k}]: a stage solved from superelements has only its own points "
                             f"({', '.join(sorted(points))}); add references with --full ([analysis] method = \"full\")")


def assemble(spec, layout, n_report_modes: int, cache: Cache, progress=None, provide=None) -> tuple:
    """(the assembled stage, StageFacts): every part reduced (or read from the cache) with enough modes that
    the first ``n_report_modes`` stage modes move less than TRUNCATION_TOLERANCE with half of them.
    ``provide(spec, part, n_modes) -> (superelement, from_cache)``: where the parts come from instead (a design
    sensitivity's perturbed stage)."""
    check_description(spec, layout)
    n_modes = PART_MODES
    if provide is None:
        def provide(spec, part, n_modes):
            return superelement(spec, part, n_modes, cache)
    while True:
        stage, facts = _assemble(spec, layout, n_modes, cache, progress, provide)
        if not n_report_modes:
            return stage, facts
        full, _ = stage.modes(n_report_modes)
        half, _ = stage.modes(n_report_modes, keep=[p.element.n_modes // 2 for p in stage.parts])
        change = float(np.max(np.abs(half / full - 1)))
        facts.truncation = {"part_modes": n_modes, "modes_checked": n_report_modes,
                            "change_with_half_the_part_modes": change, "tolerance": TRUNCATION_TOLERANCE}
        if change <= TRUNCATION_TOLERANCE or 2 * n_modes > MAX_PART_MODES:
            if change > TRUNCATION_TOLERANCE:
                raise InputError(f"analysis: the stage's first {n_report_modes} modes still move {100 * change:.2g} % "
                                 f"with half of {n_modes} fixed-interface modes per part; solve it with --full")
            return stage, facts
        n_modes *= 2


def reduction_phases(info: dict) -> dict:
    """What the part's reduction cost, phase by phase (s; for a part from the cache, when it was reduced): mesh,
    assembly, the DOF map's congruence, PARDISO's analysis and numeric factorisation (the floor a reduction is
    measured against: ``benchmarks/superelements.py``), constraint modes, fixed-interface modes, stresses, thermal
    basis."""
    keys = {"mesh": "mesh_s", "assembly": "assembly_s", "dof_map": "reduction_s",
            "factorisation_analysis": "factorization_analysis_s", "factorisation_numeric": "factorization_numeric_s",
            "constraint_modes": "constraint_modes_s", "fixed_interface_modes": "modal_solve_s", "stress": "stress_s",
            "thermal_basis": "thermal_basis_s", "total": "seconds"}
    return {name: float(info[key]) for name, key in keys.items() if isinstance(info.get(key), (int, float))}


def _assemble(spec, layout, n_modes: int, cache: Cache, progress, provide):
    reduced, facts = {}, StageFacts()
    check_part_materials(spec, layout)

    def share(p):  # equal parts of one material share one reduction
        return p.key, spec.material_of(p.name)

    for part in layout.parts:
        t0 = time.perf_counter()
        shared = share(part) in reduced
        if shared:
            se, hit = reduced[share(part)]
            same_as = next(p.name for p in layout.parts if share(p) == share(part))
        else:
            if progress:
                cached = cache.contains(part_key(spec, part, n_modes))
                progress(f"part {part.name}: {'cached' if cached else 'reducing'} ({n_modes} fixed-interface modes)")
            se, hit = provide(spec, part, n_modes)
            reduced[share(part)] = (se, hit)
            same_as = None
        seconds = 0.0 if shared else (time.perf_counter() - t0 if hit else se.info["seconds"])
        facts.worst_jacobian = min(facts.worst_jacobian, se.info["worst_jacobian_ratio"])
        facts.poor_elements += se.info["poor_elements"]
        facts.poor_nodes[part.name] = se.poor_nodes
        facts.parts.append({"name": part.name, "dofs": se.info["dofs"], "nodes": se.info["nodes"],
                            "interface_dofs": se.n_interface, "interfaces": list(se.interfaces),
                            "modes_kept": se.n_modes, "cutoff_hz": se.info["highest_mode_hz"],
                            "seconds_to_reduce": seconds, "cache_hit": bool(hit and not shared),
                            "same_as": same_as, "reduction_phases_s": reduction_phases(se.info)})
    material = spec.material
    points = [substructure.StagePoint(r.name, np.asarray(r.point, float),
                                      None if r.axes is None else np.asarray(r.axes, float), i)
              for i, r in enumerate(layout.references)]
    for point in points:
        point.n_nodes = int(sum(reduced[share(p)][0].interface_nodes[reduced[share(p)][0].interfaces.index(i)]
                                for p in layout.parts for i, target in p.ties.items() if target == point.name))
    placed = [substructure.PlacedPart(p.name, reduced[share(p)][0], p.rotation, p.offset, p.ties,
                                      spec.material_of(p.name)) for p in layout.parts]
    masses = {name: np.asarray(m(material) if callable(m) else m, float) for name, m in layout.lumped_masses.items()}
    lumped = {name: np.asarray(k, float) for name, k in layout.lumped_springs.items()}
    from ..fe.ports import drive_ports

    sensors = _merged(spec.sensors, layout.sensors)
    ports = _merged(spec.ports, layout.ports)
    driven = drive_ports(ports, spec.drive, list(spec.fixes) if spec.fixes else list(layout.fixes))
    fixes, springs = driven.fixes, list(spec.springs) + list(driven.springs)
    names = {p.name for p in points}
    for what, items in (("fix", fixes), ("load", spec.loads), ("spring", springs), ("sensor", sensors),
                        ("port", ports)):
        for item in items:
            if getattr(item, "reference", None) and item.reference not in names:
                raise InputError(f"{what}.reference: unknown reference {item.reference!r} (allowed "
                                 f"{', '.join(sorted(names))})")
    stage = substructure.AssembledStage(points, placed, material, masses, lumped, springs, fixes, list(spec.loads),
                                        sensors, ports, driven.series, driven.drives)
    return stage, facts


def check_part_materials(spec, layout):
    """[part_material] names parts of this stage (its monolithic model and other kinds have one material)."""
    if not spec.part_materials:
        return
    names = [p.name for p in layout.parts] if layout is not None else []
    for name, _ in spec.part_materials:
        if name not in names:
            raise InputError(f"part_material.{name}: not a part of this stage (allowed "
                             f"{', '.join(names) if names else 'none: kind ' + repr(spec.kind) + ' is not a stage'})")


def _merged(own, defaults):
    names = {item.name for item in own}
    return list(own) + [d for d in defaults if d.name not in names]


__all__ = ["PART_MODES", "StageFacts", "assemble", "part_key", "reduce_part"]
