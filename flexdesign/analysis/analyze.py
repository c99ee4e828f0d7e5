"""``flexdesign analyze``: one description -> stiffness, modes, stresses, probes (a results dict).

Returns plain data (JSON-ready, SI units) plus the fields for VTU output; writing is the CLI's job.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from .. import __version__, geometry
from ..errors import InputError
from ..fe import quality, stress
from ..fe.constraints import DOF_NAMES
from ..fe.problem import Problem
from . import analytic, guidance, stage
from . import modes as modal

UNITS = {
    "length": "m", "displacement": "m (rotations rad)", "stress": "Pa", "frequency": "Hz", "mass": "kg",
    "stiffness": "N/m, N/rad, N*m/rad (6x6, DOF order x y z rx ry rz)",
    "compliance": "m/N, m/(N*m), rad/(N*m) (6x6, DOF order x y z rx ry rz)", "time": "s",
}


@dataclass
class Analysis:
    results: dict
    problem: Problem
    u_full: np.ndarray | None = None
    nodal_stress: np.ndarray | None = None
    mode_shapes: np.ndarray | None = None
    fields: dict = field(default_factory=dict)


def _matrix(a):
    return [[None if not np.isfinite(v) else float(v) for v in row] for row in np.asarray(a)]


def analyze(spec, n_modes: int = 6, timing: dict | None = None, model=None, refine: int = 0) -> Analysis:
    """``model``: the meshed ``spec`` when the caller has it already (geometry.build(spec)); ``refine``:
    see :meth:`Problem.build` (a reduced model built from this analysis needs REFINE_FOR_REDUCTION)."""
    timing = {} if timing is None else timing
    if n_modes < 0:
        raise InputError(f"--modes: must be >= 0, got {n_modes}")
    t0 = time.perf_counter()
    model = geometry.build(spec) if model is None else model
    timing["mesh_s"] = time.perf_counter() - t0
    mesh = model.mesh
    ratios = quality.jacobian_ratio(mesh)
    worst_jacobian = quality.check_elements(mesh, ratios)
    poor_nodes = quality.poor_element_nodes(mesh, ratios)

    problem = Problem.build(model, spec, timing, refine=refine)
    # a sensor layout that cannot give the pose fails here, before anything is solved
    M_S2P = stage.sensor_to_pose(problem, model.stage) if model.stage and problem.sensors else None
    results = {
        "flexdesign_version": __version__,
        "name": spec.name,
        "kind": spec.kind,
        "description": model.description,
        "units": UNITS,
        "material": {"name": spec.material.name, "youngs_modulus_pa": spec.material.youngs_modulus,
                     "poisson_ratio": spec.material.poisson_ratio, "density_kg_m3": spec.material.density,
                     "yield_strength_pa": spec.material.yield_strength, "source": spec.material.source},
        "mesh": {"nodes": int(mesh.n_nodes), "elements": int(len(mesh.elements)),
                 "dofs": int(problem.dofmap.n_free), "element": mesh.element_type,
                 "worst_jacobian_ratio": worst_jacobian,
                 "poor_elements": int((ratios < quality.POOR_ELEMENT).sum()),
                 **{k: v for k, v in model.mesh_info.items()}},
        "mass_kg": problem.total_mass,
    }

    # static solve under the file's loads (and prescribed displacements)
    t0 = time.perf_counter()
    loaded = bool(np.any(problem.f) or np.any(problem.dofmap.g))
    u_full = problem.solve_static() if loaded else np.zeros(problem.dofmap.n_full)
    u_nodes = problem.node_displacements(u_full)
    s_nodes = stress.nodal_stress(mesh, spec.material, u_nodes) if loaded else np.zeros((mesh.n_nodes, 6))
    vm = stress.von_mises(s_nodes)
    timing["static_s"] = time.perf_counter() - t0

    refs = {}
    for ref in problem.references:
        C = problem.compliance(ref)
        free = ~problem.dofmap.prescribed[ref.dofs(problem.dofmap.n_node_dofs)]
        K6 = np.full((6, 6), np.nan)
        sub = C[np.ix_(free, free)]
        if free.any():
            cond = np.linalg.cond(sub)
            if cond > 1e14:
                raise InputError(f"reference {ref.name!r}: its compliance matrix is singular (condition number "
                                 f"{cond:.2e}); a DOF of the point is not held by the model")
            K6[np.ix_(free, free)] = np.linalg.inv(sub)
        refs[ref.name] = {
            "coupling": ref.coupling,
            "point_m": ref.position.tolist(),
            "nodes": int(len(ref.nodes)),
            "stiffness": _matrix(K6),
            "compliance": _matrix(C),
            "displacement": u_full[ref.dofs(problem.dofmap.n_node_dofs)].tolist(),
        }
    results["references"] = refs
    port_results, port_fields = _ports_and_sensors(problem, u_full)
    results.update(port_results)
    if model.stage and problem.ports and problem.sensors:
        results.update(stage.characterise(problem, model.stage, results, port_fields, M_S2P))

    if model.guide:
        results["guidance"] = guidance.characterise(problem, model.guide, results)
        fs = results["guidance"]["full_stroke"]
        fs["at_poor_element"] = bool(np.isin(fs["worst_corner"]["node"], poor_nodes))

    locator = stress.PointLocator(mesh) if spec.probes else None
    probes = {}
    for p in spec.probes:
        e, xi = locator.locate(np.array(p.point), p.name)
        probes[p.name] = {
            "point_m": list(p.point),
            "displacement": locator.interpolate(e, xi, u_nodes).tolist(),
            "stress": stress.voigt_to_tensor(locator.interpolate(e, xi, s_nodes)).tolist(),
            "von_mises_pa": float(stress.von_mises(locator.interpolate(e, xi, s_nodes))),
        }
    results["probes"] = probes
    i_max = int(np.argmax(vm))
    results["stress"] = {
        "loaded": loaded,
        "max_von_mises_pa": float(vm[i_max]),
        "max_von_mises_node": i_max,
        "max_von_mises_location_m": mesh.points[i_max].tolist(),
        "safety_factor": (spec.material.yield_strength / float(vm[i_max])
                          if loaded and spec.material.yield_strength and vm[i_max] > 0 else None),
        "recovery": "nodal average of element-node stresses",
        # a peak on an element with Jacobian ratio < 0.05 is the mesh's, not the part's
        "at_poor_element": bool(np.isin(i_max, poor_nodes)),
    }
    results["max_displacement_m"] = float(np.linalg.norm(u_nodes, axis=1).max())
    results["analytic"] = analytic.compare(model.analytic, spec.material, results)

    shapes = None
    if n_modes > 0:
        freqs, shapes = problem.modes(n_modes)
        if problem.references:
            about, about_name = problem.references[0].position, problem.references[0].name
        else:
            about, about_name = _centre_of_mass(mesh), "centre_of_mass"
        fractions = modal.effective_mass_fractions(problem, shapes, about)
        results["modes"] = [
            {"mode": k + 1, "frequency_hz": float(f), "label": modal.label(fr),
             "effective_mass_fraction": {d: float(v) for d, v in zip(DOF_NAMES, fr)}}
            for k, (f, fr) in enumerate(zip(freqs, fractions))
        ]
        results["modal_reference"] = {"name": about_name, "point_m": np.asarray(about).tolist()}
        if model.guide:
            results["guidance"]["first_parasitic_mode"] = guidance.first_parasitic_mode(
                results["modes"], results["guidance"]["constraint_dofs"])
    else:
        results["modes"] = []
    timing["total_s"] = sum(v for k, v in timing.items() if k.endswith("_s") and k != "total_s")
    results["timing"] = timing
    return Analysis(results=results, problem=problem, u_full=u_full, nodal_stress=s_nodes, mode_shapes=shapes)


def _ports_and_sensors(problem, u_full) -> dict:
    """Sensor readings under the file's loads, and per actuator port: the response to a unit stroke
    (every reference's six DOFs, every sensor), the actuator force per unit stroke.  With both,
    ``J`` (sensors x ports, m/m): sensor reading per unit actuator displacement, others held."""
    out = {}
    S = problem.sensor_rows()
    nd = problem.dofmap.n_node_dofs
    if problem.sensors:
        out["sensors"] = {s.name: {"reference": s.reference, "point_m": list(s.point), "direction": list(s.direction),
                                   "reading_m": float(row @ u_full)} for s, row in zip(problem.sensors, S)}
    ports = {}
    columns = []
    fields = []
    for k, port in enumerate(problem.ports):
        u, forces = problem.port_response(port)
        fields.append(u)
        ref = problem.reference(port.reference)
        ports[port.name] = {
            "reference": port.reference, "point_m": ref.position.tolist(),
            "axis": (ref.to_local[0, :3]).tolist(),
            "force_per_stroke_n_per_m": float(forces[k]),
            "forces_at_ports_n_per_m": {p.name: float(f) for p, f in zip(problem.ports, forces)},
            "response": {r.name: u[r.dofs(nd)].tolist() for r in problem.references},
            "sensors": {s.name: float(row @ u) for s, row in zip(problem.sensors, S)},
        }
        columns.append(S @ u)
    if ports:
        out["ports"] = ports
    if ports and problem.sensors:
        out["J"] = _matrix(np.column_stack(columns))
        out["J_rows"] = [s.name for s in problem.sensors]
        out["J_columns"] = [p.name for p in problem.ports]
    return out, fields


def _centre_of_mass(mesh):
    from ..fe.assembly import jacobians

    et = mesh.etype
    x, w = et.quadrature(et.mass_order)
    N, _ = et.shape(x)
    _, det, _ = jacobians(mesh.points, mesh.elements, et.name, x)
    pts = np.einsum("qn,enk->eqk", N, mesh.points[mesh.elements])
    weight = det * w
    return (pts * weight[..., None]).sum(axis=(0, 1)) / weight.sum()
