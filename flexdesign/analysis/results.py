"""The results dict of an analysis (``results.json``): plain data, SI units, from what :func:`analyze` computed.

Keys: ``mesh``, ``references.<name>.stiffness|compliance|displacement``, ``sensors``, ``ports``, ``J``,
a stage's ``M_S2P``, ``platform_stiffness``, ``working_stiffness``, ``constraint_stiffness``,
``stiffness_ratios``, ``coupling``, ``full_stroke``; a guider's ``guidance``; ``probes``, ``stress``,
``analytic``, ``modes``, ``modal_reference``, ``timing``; a stage solved from superelements
``superelements``.
"""

from __future__ import annotations

import numpy as np

from .. import __version__
from ..fe import stress
from ..inputs import DOF_NAMES
from . import analytic, guidance
from . import modes as modal
from ..fe.ports import describe as describe_drive
from .system import poor

UNITS = {
    "length": "m", "displacement": "m (rotations rad)", "stress": "Pa", "frequency": "Hz", "mass": "kg",
    "stiffness": "N/m, N/rad, N*m/rad (6x6, DOF order x y z rx ry rz)",
    "compliance": "m/N, m/(N*m), rad/(N*m) (6x6, DOF order x y z rx ry rz)", "time": "s",
}


# every top-level key a results.json of an analysis can hold (a study checks its outputs' key paths
# against these when it loads); tests/test_trust.py checks a real analysis writes no other
KEYS = frozenset({
    "flexdesign_version", "name", "kind", "description", "units", "material", "mesh", "mass_kg", "references",
    "sensors", "ports", "J", "J_rows", "J_columns", "M_S2P", "M_S2P_rows", "M_S2P_columns", "platform_stiffness",
    "working_stiffness", "constraint_stiffness", "stiffness_ratios", "coupling", "full_stroke", "paper", "guidance",
    "probes", "stress", "max_displacement_m", "analytic", "modes", "modal_reference", "modes_by_label",
    "superelements", "timing", "convergence", "nonlinear", "stroke", "sensitivities", "elasticities", "sensitivity",
    "fatigue", "thermal"})


def matrix(a) -> list:
    return [[None if not np.isfinite(v) else float(v) for v in row] for row in np.asarray(a)]


def write(a, timing: dict) -> dict:
    """The results dict of analysis ``a`` (an :class:`~flexdesign.analysis.analyze.Analysis`)."""
    spec, system, facts = a.spec, a.system, a.facts
    m = spec.material
    out = {"flexdesign_version": __version__, "name": spec.name, "kind": spec.kind, "description": facts.description,
           "units": UNITS,
           "material": {"name": m.name, "youngs_modulus_pa": m.youngs_modulus, "poisson_ratio": m.poisson_ratio,
                        "density_kg_m3": m.density, "yield_strength_pa": m.yield_strength, "source": m.source,
                        "ultimate_strength_pa": m.ultimate_strength, "endurance_limit_pa": m.endurance_limit,
                        "endurance_cycles": m.endurance_cycles, "thermal_expansion_per_k": m.thermal_expansion,
                        "fatigue_source": m.fatigue_source or None,
                        **({"parts": {name: {"name": pm.name, "youngs_modulus_pa": pm.youngs_modulus,
                                             "poisson_ratio": pm.poisson_ratio, "density_kg_m3": pm.density,
                                             "yield_strength_pa": pm.yield_strength,
                                             "thermal_expansion_per_k": pm.thermal_expansion, "source": pm.source}
                                      for name, pm in spec.part_materials}} if spec.part_materials else {})},
           "mesh": {**system.mesh_summary(), "worst_jacobian_ratio": facts.worst_jacobian,
                    "poor_elements": facts.poor_elements, **facts.mesh_info},
           "mass_kg": system.total_mass}
    u = a.static.state
    out["references"] = {ref.name: {"coupling": ref.coupling, "point_m": np.asarray(ref.position).tolist(),
                                    "nodes": int(len(ref.nodes)), "stiffness": matrix(a.references[ref.name][1]),
                                    "compliance": matrix(a.references[ref.name][0]),
                                    "displacement": u[system.reference_dofs(ref)].tolist()}
                         for ref in system.references}
    out.update(ports_and_sensors(system, u, a.ports))
    if a.stage:
        out.update(a.stage)
    if a.guidance:
        g = dict(a.guidance)
        fs = g["full_stroke"]
        fs["at_poor_element"] = poor(facts, fs["worst_corner"].get("part", "part"), fs["worst_corner"]["node"])
        out["guidance"] = g
    out["probes"] = a.probes
    out["stress"] = peak_stress(a)
    out["fatigue"] = a.fatigue
    if a.thermal is not None:
        out["thermal"] = a.thermal
    out["max_displacement_m"] = float(max(np.linalg.norm(f.displacement, axis=1).max() for f in a.static.fields))
    out["analytic"] = analytic.compare(facts.analytic, m, out)
    out["modes"] = []
    if a.modes is not None:
        out["modes"] = [{"mode": k + 1, "frequency_hz": float(f), "label": modal.label(fr),
                         "effective_mass_fraction": {d: float(v) for d, v in zip(DOF_NAMES, fr)}}
                        for k, (f, fr) in enumerate(zip(a.modes.frequencies, a.modes.fractions))]
        out["modal_reference"] = {"name": a.modes.about_name, "point_m": a.modes.about.tolist()}
        # the first mode of each label (Hz): what a study constrains ("modes_by_label.z")
        out["modes_by_label"] = {}
        for mode in out["modes"]:
            out["modes_by_label"].setdefault(mode["label"], mode["frequency_hz"])
        if facts.guide:
            out["guidance"]["first_parasitic_mode"] = guidance.first_parasitic_mode(
                out["modes"], out["guidance"]["constraint_dofs"])
    if facts.superelements is not None:
        out["superelements"] = {"parts": facts.superelements.parts, "truncation": facts.superelements.truncation,
                                "method": "Craig-Bampton per part (interfaces: rigid reference points; "
                                          "fixed-interface modes by block Lanczos), stage assembled from them"}
    out["timing"] = timing
    return out


def ports_and_sensors(system, u: np.ndarray, ports: list) -> dict:
    """Sensor readings under the file's loads, and per actuator port: the response to a unit stroke
    (every reference's six DOFs, every sensor), the actuator force per unit stroke.  With both,
    ``J`` (sensors x ports, m/m): sensor reading per unit actuator displacement, others held."""
    out = {}
    S = system.sensor_rows()
    if system.sensors:
        out["sensors"] = {s.name: {"reference": s.reference, "point_m": list(s.point), "direction": list(s.direction),
                                   "reading_m": float(row @ u)} for s, row in zip(system.sensors, S)}
    entries = {}
    for k, (port, (state, forces)) in enumerate(zip(system.ports, ports)):
        ref = system.reference(port.reference)
        entries[port.name] = {
            "reference": port.reference, "point_m": np.asarray(ref.position).tolist(),
            "axis": ref.to_local[0, :3].tolist(),
            "force_per_stroke_n_per_m": float(forces[k]),
            "actuator": describe_drive(system.drives.get(port.name)),
            "port_displacement_per_stroke": float(state[system.port_dof(port)]),
            "forces_at_ports_n_per_m": {p.name: float(f) for p, f in zip(system.ports, forces)},
            "response": {r.name: state[system.reference_dofs(r)].tolist() for r in system.references},
            "sensors": {s.name: float(row @ state) for s, row in zip(system.sensors, S)}}
    if entries:
        out["ports"] = entries
        if system.sensors:
            out["J"] = matrix(np.column_stack([S @ state for state, _ in ports]))
            out["J_rows"] = [s.name for s in system.sensors]
            out["J_columns"] = [p.name for p in system.ports]
    return out


def peak_stress(a) -> dict:
    """The peak nodal von Mises stress under the loads: where (which part), its safety factor."""
    peaks = stress.peak_per_part(a.static.stress)
    k = max(range(len(peaks)), key=lambda k: peaks[k][0])  # the first part of the largest
    (peak, i), f = peaks[k], a.static.fields[k]
    # against each part's own yield (a stage's parts of other materials)
    ratios = [p / m.yield_strength if m.yield_strength else None for (p, _), m in zip(peaks, a.system.part_materials)]
    worst = None if None in ratios else max(ratios)
    out = {"loaded": a.static.loaded, "max_von_mises_pa": peak, "max_von_mises_node": i,
           "max_von_mises_location_m": f.mesh.points[i].tolist(),
           "safety_factor": (1 / worst if a.static.loaded and worst and worst > 0 else None),
           "recovery": "nodal average of element-node stresses",
           # a peak on an element with Jacobian ratio < 0.05 is the mesh's, not the part's
           "at_poor_element": poor(a.facts, f.name, i)}
    if len(a.static.fields) > 1:
        out["max_von_mises_part"] = f.name
    return out
