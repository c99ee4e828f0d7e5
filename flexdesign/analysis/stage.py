"""What a stage designer reads first, from FE: M_S2P, J, stiffnesses, coupling, full-stroke stress.

``model.stage`` (set by the stage kinds) names the platform reference, the working DOFs (the pose:
z, theta_x, theta_y for the Li stage; x, y, z for the 3-PUU), the constraint DOFs, the pose range
(+- per working DOF) and, optionally, the published numbers to set beside the FE ones.

* ``M_S2P`` — pose per sensor reading: the least-squares inverse of the sensors' rigid-body rows
  restricted to the working DOFs (eq. 1-2 of Li et al. for three sensors on a circle).
* ``J`` — (computed by ``analyze``) sensor readings per unit actuator stroke, others held.
* stiffness — the platform's 6x6 (ports held), its working and constraint diagonals and ratios.
* ``coupling`` — platform motion per unit commanded pose, the command mapped through M_S2P^-1 and
  J^-1 as the controller does: the parasitic DOFs per unit working DOF, and ratios like the
  paper's 1600:1 (z : x).
* ``full_stroke`` — the pose range's corners -> actuator strokes -> peak von Mises stress (where),
  the safety factor against yield, the peak stroke and force per actuator.
"""

from __future__ import annotations

import itertools

import numpy as np

from ..errors import InputError
from ..fe import stress
from ..fe.constraints import DOF_NAMES, rigid_motion_rows


def sensor_to_pose(problem, stage: dict) -> np.ndarray:
    """M_S2P from the sensor layout: reading_i = n_i . (t + theta x (p_i - x_ref)), pose = working DOFs.
    Refuses a layout that does not determine the pose (before anything is solved)."""
    platform = problem.reference(stage["platform"])
    working = list(stage["working"])
    G = np.array([np.array(s.direction) @ rigid_motion_rows(np.array([s.point]), platform.position)[0]
                  for s in problem.sensors])  # (n_sensors, 6) global
    G = G @ platform.to_local.T
    span = max(np.ptp(np.array([s.point for s in problem.sensors]), axis=0).max(), 1e-12)
    scale = np.array([1.0 if d < 3 else span for d in working])  # rotations x a lever arm: like units
    cond = np.linalg.cond(G[:, working] * scale) if len(problem.sensors) >= len(working) else np.inf
    if not np.isfinite(cond) or cond > 1e8:
        raise InputError(f"sensors: they do not determine the pose {[DOF_NAMES[d] for d in working]} (M_S2P "
                         f"would be singular, condition number {cond:.3g}); place them off a line, one per pose DOF")
    return np.linalg.pinv(G[:, working])


def characterise(problem, stage: dict, results: dict, port_fields: list, M_S2P: np.ndarray) -> dict:
    """The stage's figures (``M_S2P`` from :func:`sensor_to_pose`, ``port_fields`` the unit-stroke
    responses in ``problem.ports`` order)."""
    platform = problem.reference(stage["platform"])
    working, constraint = list(stage["working"]), list(stage["constraint"])
    nd = problem.dofmap.n_node_dofs

    J = np.array(results["J"], float)
    out = {"M_S2P": M_S2P.tolist(), "M_S2P_rows": [DOF_NAMES[d] for d in working],
           "M_S2P_columns": [s.name for s in problem.sensors]}

    K6 = np.array(results["references"][platform.name]["stiffness"], float)
    diag = np.diag(K6)
    out["platform_stiffness"] = K6.tolist()
    out["working_stiffness"] = {DOF_NAMES[d]: float(diag[d]) for d in working}
    out["constraint_stiffness"] = {DOF_NAMES[d]: float(diag[d]) for d in constraint}
    ratios = {}
    for c in constraint:
        for w in working:
            if (c < 3) == (w < 3):  # like units only: N/m with N/m, N*m/rad with N*m/rad
                ratios[f"{DOF_NAMES[c]}/{DOF_NAMES[w]}"] = float(diag[c] / diag[w])
    out["stiffness_ratios"] = ratios

    # platform motion per unit actuator stroke (6 x n_ports), then per unit commanded pose
    R = np.column_stack([u[platform.dofs(nd)] for u in port_fields])
    if J.shape[0] != J.shape[1]:
        out["coupling"] = None  # as many sensors as actuators are needed for the controller's J^-1
        return out
    cond_j = np.linalg.cond(J)
    if not np.isfinite(cond_j) or cond_j > 1e8:
        raise InputError(f"J: the actuator->sensor matrix is singular (condition number {cond_j:.3g}): an actuator "
                         "moves nothing the sensors see, or two do the same")
    to_strokes = np.linalg.solve(J, np.linalg.inv(M_S2P))  # J^-1 M_S2P^-1: pose command -> strokes
    per_pose = R @ to_strokes  # (6, n_working): platform DOFs per unit commanded working DOF
    coupling = {}
    for j, w in enumerate(working):
        col = per_pose[:, j]
        entry = {"commanded": DOF_NAMES[w], "achieved": float(col[w]),
                 "parasitic": {DOF_NAMES[c]: float(col[c]) for c in constraint},
                 # commanded : parasitic, for like units only (z : x as the paper's 1600:1)
                 "ratio": {DOF_NAMES[c]: (float(abs(col[w] / col[c])) if col[c] != 0 else None)
                           for c in constraint if (c < 3) == (w < 3)}}
        coupling[DOF_NAMES[w]] = entry
    out["coupling"] = coupling

    # full stroke: the corners of the pose range
    pose_range = np.asarray(stage["pose_range"], float)
    F = np.array([[results["ports"][p.name]["forces_at_ports_n_per_m"][q.name] for p in problem.ports]
                  for q in problem.ports])  # F[k, j]: force at port k per unit stroke of port j
    corners = all_corners(problem, port_fields, to_strokes, pose_range)
    for c in corners:
        c["strokes_m"] = c.pop("amplitudes")
        c["forces_n"] = (F @ np.array(c["strokes_m"])).tolist()
    worst = max(corners, key=lambda c: c["max_von_mises_pa"])
    y = problem.material.yield_strength
    out["full_stroke"] = {
        "pose_range": pose_range.tolist(), "pose_dofs": [DOF_NAMES[d] for d in working],
        "worst_corner": worst, "max_von_mises_pa": worst["max_von_mises_pa"],
        "safety_factor": (y / worst["max_von_mises_pa"]) if y and worst["max_von_mises_pa"] > 0 else None,
        "actuator_stroke_needed_m": float(max(np.abs(c["strokes_m"]).max() for c in corners)),
        "actuator_force_needed_n": float(max(np.abs(c["forces_n"]).max() for c in corners)),
    }
    paper = stage.get("paper")
    if paper:
        out["paper"] = paper
    return out


def all_corners(problem, fields: list, to_amplitudes: np.ndarray, pose_range: np.ndarray) -> list[dict]:
    """Peak von Mises stress at every corner of +- ``pose_range``: the fields (full displacement vectors,
    one per input) combined with amplitudes ``to_amplitudes @ pose``."""
    sig = [stress.nodal_stress(problem.mesh, problem.material, problem.node_displacements(u)) for u in fields]
    corners = []
    for signs in itertools.product((-1.0, 1.0), repeat=len(pose_range)):
        pose = pose_range * np.array(signs)
        a = to_amplitudes @ pose
        vm = stress.von_mises(sum(ak * s for ak, s in zip(a, sig)))
        i = int(np.argmax(vm))
        corners.append({"pose": pose.tolist(), "amplitudes": a.tolist(), "max_von_mises_pa": float(vm[i]),
                        "location_m": problem.mesh.points[i].tolist(), "node": i})
    return corners


def worst_corner(problem, fields: list, to_amplitudes: np.ndarray, pose_range: np.ndarray) -> dict:
    return max(all_corners(problem, fields, to_amplitudes, pose_range), key=lambda c: c["max_von_mises_pa"])
