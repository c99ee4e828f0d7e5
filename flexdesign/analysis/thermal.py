"""``results.json`` ``thermal``: the static response to the description's ``[thermal]`` temperature change.

Two states of the linear system (:meth:`~flexdesign.fe.system.LinearSystem.thermal_response`): the stated field
(uniform ``delta_t`` plus ``gradient``) and 1 K uniform, from which

* ``references.<name>.displacement`` — the six DOFs under the stated field (m, rad, the reference's axes), and
  ``drift_per_kelvin`` under 1 K uniform (m/K, rad/K);
* ``sensors.<name>`` — each sensor's reading under the stated field and per kelvin (m, m/K);
* ``max_von_mises_pa`` and where — the thermal stress (zero where the part may expand freely), beside
  ``max_von_mises_integration_points_pa`` and a ``warning`` where the nodal peak is a zero-energy mode's;
* ``centre`` — a stage's platform's (a guider's boss's) thermal centre: the point of the platform's plane
  (normal to its local z) whose lateral drift under 1 K uniform is least, and that drift; None where the platform
  does not turn about its axis (every point then drifts laterally alike: ``lateral_drift_m_per_k`` says how much).

What the model assumes is said in ``assumptions``: a rigid reference's body expands uniformly at the
temperature of its point (:mod:`flexdesign.fe.thermal`), springs (the actuators) do not expand.
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from ..fe import stress
from ..fe import thermal as fe_thermal
from ..fe.thermal import Temperature

CENTRE_REACH = 10.0  # a centre farther than this many times the model's size is "none"
SPURIOUS = 3.0  # a nodal peak this many times the integration points' is a zero-energy mode's (warning)
TURNING = 1e-6  # a platform turning less than this x alpha (rad/K) about its axis does not turn (round-off)


def figures(spec, system, facts) -> dict | None:
    if spec.thermal is None:
        return None
    t = spec.thermal
    stated = Temperature(t.delta_t, t.gradient, t.origin, t.expansion)
    unit = Temperature(1.0, expansion=t.expansion)
    names = {r.name: r.coupling for r in system.references}
    for name, _ in t.expansion:
        if names.get(name) != "rigid":
            raise InputError(f"thermal.expansion.{name}: not a rigid reference of the model (allowed "
                             f"{', '.join(n for n, c in names.items() if c == 'rigid') or 'none'})")
    u, u1 = system.thermal_response(stated), system.thermal_response(unit)
    S = system.sensor_rows()
    out = {"delta_t_k": t.delta_t, "gradient_k_per_m": list(t.gradient), "origin_m": list(t.origin),
           "material_thermal_expansion_per_k": system.material.thermal_expansion,
           "references": {ref.name: {"displacement": u[system.reference_dofs(ref)].tolist(),
                                     "drift_per_kelvin": u1[system.reference_dofs(ref)].tolist()}
                          for ref in system.references},
           "sensors": {s.name: {"reading_m": float(row @ u), "reading_per_kelvin_m_per_k": float(row @ u1)}
                       for s, row in zip(system.sensors, S)},
           "assumptions": _assumptions(system) + (
               ["the large-deflection statics ([analysis] nonlinear) do not include the temperature"]
               if spec.analysis.nonlinear else [])}
    fields = system.thermal_fields(u, stated)
    out.update(_peak(fields, system.thermal_stresses(u, stated)))
    out["max_von_mises_integration_points_pa"] = max(
        fe_thermal.integration_point_peak(f.mesh, material, f.displacement, stated.at(f.mesh.points))
        for f, material in zip(fields, system.part_materials))
    if out["max_von_mises_pa"] > SPURIOUS * out["max_von_mises_integration_points_pa"]:
        out["warning"] = (f"the nodal thermal stress peak ({out['max_von_mises_pa'] / 1e6:.4g} MPa) is "
                          f"{out['max_von_mises_pa'] / out['max_von_mises_integration_points_pa']:.3g} x the integration "
                          "points' (where the stiffness is exact): a zero-energy mode of the reduced-integration hex20 "
                          "(a coarse mesh, e.g. one element through a section) is excited; refine [mesh] size before "
                          "trusting the thermal stress")
    about = facts.stage.platform if facts.stage else facts.guide.reference if facts.guide else None
    if about is not None:
        size = float(np.ptp(np.vstack([f.mesh.points for f in fields]), axis=0).max())
        out["centre"] = centre(system, system.reference(about), u1, size)
    return out


def _peak(fields, stresses) -> dict:
    peaks = stress.peak_per_part(stresses)
    k = max(range(len(peaks)), key=lambda k: peaks[k][0])
    (peak, i), f = peaks[k], fields[k]
    out = {"max_von_mises_pa": peak, "max_von_mises_location_m": f.mesh.points[i].tolist(),
           "max_displacement_m": float(max(np.linalg.norm(g.displacement, axis=1).max() for g in fields))}
    if len(fields) > 1:
        out["max_von_mises_part"] = f.name
    return out


def centre(system, ref, u1: np.ndarray, size: float) -> dict:
    """The point of ``ref``'s plane (through it, normal to its local z) whose lateral drift per kelvin is least
    (``size``: the model's, m)."""
    A = np.asarray(ref.to_local, float)[:3, :3]  # rows: the reference's axes
    motion = u1[system.reference_dofs(ref)]
    t, theta = A.T @ motion[:3], A.T @ motion[3:]  # global
    ex, ey = A[0], A[1]
    # drift at x_ref + a ex + b ey: t + theta x (a ex + b ey); its lateral part (along ex, ey) made least
    G = np.column_stack([np.cross(theta, ex), np.cross(theta, ey)])
    lateral = np.vstack([ex, ey])
    Gl, tl = lateral @ G, lateral @ t
    out = {"reference": ref.name, "lateral_drift_at_reference_m_per_k": float(np.linalg.norm(tl))}
    alpha = system.material.thermal_expansion
    if np.linalg.norm(theta @ A[2]) < TURNING * alpha or np.linalg.cond(Gl) > 1e12:
        return {**out, "point_m": None, "why": "the platform does not turn about its axis: every point of it drifts "
                                             "laterally alike"}
    ab = np.linalg.solve(Gl, -tl)
    if np.linalg.norm(ab) > CENTRE_REACH * size:
        return {**out, "point_m": None, "why": f"the least-drift point lies {np.linalg.norm(ab):.3g} m away, beyond "
                                             f"{CENTRE_REACH:g} x the model's size: the drift is a lateral translation"}
    point = np.asarray(ref.position, float) + ab[0] * ex + ab[1] * ey
    return {**out, "point_m": point.tolist(), "drift_there_m_per_k": (t + np.cross(theta, point - ref.position)).tolist()}


def _assumptions(system) -> list[str]:
    notes = ["linear thermoelasticity from the as-made state; the material's expansion coefficient is constant",
             "held DOFs (the base, the actuators' push axes) stay at their as-made positions: the base does not "
             "expand"]
    if any(r.coupling == "rigid" for r in system.references):
        notes.append("a rigid reference's body expands uniformly at the temperature of its point (the material's "
                     "coefficient unless thermal.expansion names another)")
    if getattr(system, "drives", None) or getattr(system, "series", None):
        notes.append("springs and actuators do not expand (their own drift is not in these figures)")
    return notes
