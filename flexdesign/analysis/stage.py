"""What a stage designer reads first, from FE: M_S2P, J, stiffnesses, coupling, full-stroke stress.

``model.stage`` (:class:`~flexdesign.geometry.model.Stage`, set by the stage kinds) names the platform
reference, the motion (working DOFs: the pose, z theta_x theta_y for the Li stage, x y z for the 3-PUU;
constraint DOFs), the pose range (+- per working DOF) and, optionally, a paper's numbers to set beside.

* ``M_S2P`` — pose per sensor reading: the least-squares inverse of the sensors' rigid-body rows
  restricted to the working DOFs (eq. 1-2 of Li et al. for three sensors on a circle).
* ``J`` — sensor readings per unit actuator stroke, others held (from the port responses).
* stiffness — the platform's 6x6 (ports held), its working and constraint diagonals and ratios.
* ``coupling`` — platform motion per unit commanded pose, the command mapped through M_S2P^-1 and
  J^-1 as the controller does: the parasitic DOFs per unit working DOF, and ratios like the
  paper's 1600:1 (z : x).
* ``full_stroke`` — the pose range's corners -> actuator strokes -> peak von Mises stress (where, in
  which part), the safety factor against yield, the peak stroke and force per actuator.

Everything works on a linear *system*: a :class:`~flexdesign.fe.problem.Problem` or a stage assembled
from superelements (:class:`~flexdesign.fe.substructure.AssembledStage`).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..fe import stress
from ..fe.constraints import rigid_motion_rows
from ..inputs import DOF_NAMES


def sensor_to_pose(system, stage) -> np.ndarray:
    """M_S2P from the sensor layout: reading_i = n_i . (t + theta x (p_i - x_ref)), pose = working DOFs.
    Refuses a layout that does not determine the pose (before anything is solved)."""
    platform = system.reference(stage.platform)
    working = list(stage.motion.working)
    G = np.array([np.array(s.direction) @ rigid_motion_rows(np.array([s.point]), platform.position)[0]
                  for s in system.sensors])  # (n_sensors, 6) global
    G = G @ platform.to_local.T
    span = max(np.ptp(np.array([s.point for s in system.sensors]), axis=0).max(), 1e-12)
    scale = np.array([1.0 if d < 3 else span for d in working])  # rotations x a lever arm: like units
    cond = np.linalg.cond(G[:, working] * scale) if len(system.sensors) >= len(working) else np.inf
    if not np.isfinite(cond) or cond > 1e8:
        raise InputError(f"sensors: they do not determine the pose {[DOF_NAMES[d] for d in working]} (M_S2P "
                         f"would be singular, condition number {cond:.3g}); place them off a line, one per pose DOF")
    return np.linalg.pinv(G[:, working])


def characterise(system, stage, J: np.ndarray, platform_stiffness: np.ndarray, port_fields: list,
                 port_forces: np.ndarray, M_S2P: np.ndarray, fatigue=None, candidates=None) -> dict:
    """The stage's figures (the keys of ``results.json``): ``port_fields`` the unit-stroke states and
    ``port_forces[k, j]`` the force at port k per unit stroke of port j, in ``system.ports`` order;
    ``fatigue`` (a :class:`~.fatigue.Fatigue`) is given every corner's stress; ``candidates``: see
    :class:`Candidates`."""
    platform = system.reference(stage.platform)
    working, constraint = list(stage.motion.working), list(stage.motion.constraint)
    diag = np.diag(platform_stiffness)
    out = {"M_S2P": M_S2P.tolist(), "M_S2P_rows": [DOF_NAMES[d] for d in working],
           "M_S2P_columns": [s.name for s in system.sensors],
           "platform_stiffness": platform_stiffness.tolist(),
           "working_stiffness": {DOF_NAMES[d]: float(diag[d]) for d in working},
           "constraint_stiffness": {DOF_NAMES[d]: float(diag[d]) for d in constraint},
           "stiffness_ratios": {f"{DOF_NAMES[c]}/{DOF_NAMES[w]}": float(diag[c] / diag[w])
                                for c in constraint for w in working if (c < 3) == (w < 3)}}  # like units only
    if J.shape[0] != J.shape[1]:
        out["coupling"] = None  # as many sensors as actuators are needed for the controller's J^-1
        return out
    cond_j = np.linalg.cond(J)
    if not np.isfinite(cond_j) or cond_j > 1e8:
        raise InputError(f"J: the actuator->sensor matrix is singular (condition number {cond_j:.3g}): an actuator "
                         "moves nothing the sensors see, or two do the same")
    to_strokes = np.linalg.solve(J, np.linalg.inv(M_S2P))  # J^-1 M_S2P^-1: pose command -> strokes
    R = np.column_stack([u[system.reference_dofs(platform)] for u in port_fields])  # platform per unit stroke
    out["coupling"] = coupling(R @ to_strokes, working, constraint)
    out["full_stroke"] = full_stroke(system, port_fields, port_forces, to_strokes, np.asarray(stage.pose_range, float),
                                     working, fatigue, candidates)
    if stage.paper:
        out["paper"] = stage.paper
    return out


def coupling(per_pose: np.ndarray, working: list, constraint: list) -> dict:
    """Platform DOFs per unit commanded working DOF (6 x n_working) -> parasitic motions and ratios
    (commanded : parasitic, like units only: z : x as the paper's 1600:1)."""
    out = {}
    for j, w in enumerate(working):
        col = per_pose[:, j]
        out[DOF_NAMES[w]] = {"commanded": DOF_NAMES[w], "achieved": float(col[w]),
                             "parasitic": {DOF_NAMES[c]: float(col[c]) for c in constraint},
                             "ratio": {DOF_NAMES[c]: (float(abs(col[w] / col[c])) if col[c] != 0 else None)
                                       for c in constraint if (c < 3) == (w < 3)}}
    return out


def full_stroke(system, port_fields, port_forces, to_strokes, pose_range, working, fatigue=None,
                candidates=None) -> dict:
    corners = all_corners(system, port_fields, to_strokes, pose_range, fatigue, candidates)
    for c in corners:
        c["strokes_m"] = c.pop("amplitudes")
        c["forces_n"] = (port_forces @ np.array(c["strokes_m"])).tolist()
    worst = max(corners, key=lambda c: c["max_von_mises_pa"])
    return {"pose_range": pose_range.tolist(), "pose_dofs": [DOF_NAMES[d] for d in working],
            "worst_corner": worst, "max_von_mises_pa": worst["max_von_mises_pa"],
            "safety_factor": safety_factor(corners),
            "actuator_stroke_needed_m": float(max(np.abs(c["strokes_m"]).max() for c in corners)),
            "actuator_force_needed_n": float(max(np.abs(c["forces_n"]).max() for c in corners))}


def safety_factor(corners: list) -> float | None:
    """Against yield over the corners: the least of yield / peak over every part (parts of other materials each
    against their own yield); None where a part's material has no yield strength or nothing is stressed."""
    values = [c["utilisation"] for c in corners]
    if None in values:
        return None
    worst = max(values)
    return 1.0 / worst if np.isfinite(worst) and worst > 0 else None


@dataclass
class Candidates:
    """Where a full stroke's peak stress and fatigue's weakest node can be after a small design change (a
    sensitivity's step, 1e-4 of a parameter, moves a stress by about 1e-4 of itself): the nodes whose nominal
    von Mises over the corners is within ``band`` of their part's peak, or whose fatigue factor is within ``band``
    of their part's least.  The nominal analysis records them (every full stroke it runs, until :meth:`use`); a
    perturbed one then recovers its corners' stresses at those nodes only -- every figure the same, the rest of
    each part left unevaluated (a perturbed result's other corners' peaks and its hot spots' patches are over
    these nodes only)."""

    band: float = 0.02
    nodes: dict | None = None  # part name -> node indices
    recording: bool = True  # the nominal analysis finds them (all its full strokes); the perturbed ones use them

    def record(self, peaks: dict, fatigue=None):
        """From the nominal corners: ``peaks`` part name -> each node's largest von Mises over them."""
        nodes = dict(self.nodes or {})
        near_peak = [(name, np.flatnonzero(vm >= (1.0 - self.band) * vm.max())) for name, vm in peaks.items()]
        weakest = list((fatigue.weakest(self.band) if fatigue is not None else {}).items())
        for name, idx in near_peak + weakest:
            nodes[name] = np.union1d(nodes.get(name, []), idx).astype(int)
        self.nodes = nodes

    def use(self):
        """The nominal analysis is done (every full stroke it ran recorded): the perturbed ones look only here."""
        self.recording = False


def all_corners(system, states: list, to_amplitudes: np.ndarray, pose_range: np.ndarray, fatigue=None,
                candidates: Candidates | None = None) -> list[dict]:
    """Peak von Mises stress at every corner of +- ``pose_range``: the states (one per input) combined with
    amplitudes ``to_amplitudes @ pose``, part by part (``part`` names where the peak is); each corner's
    stress also goes to ``fatigue``.  ``candidates``: recorded here on a nominal design, the only nodes looked
    at on a perturbed one (:class:`Candidates`)."""
    per_part = [system.at_rest()] if states else [[]]  # the parts' meshes
    materials = system.part_materials
    recording = candidates is not None and candidates.recording
    at = candidates.nodes if candidates is not None and not recording else None
    sig = system.stresses(states, global_axes=False, nodes=at)  # [state][part] -> nodal stress: invariants only
    signs = np.array(list(itertools.product((-1.0, 1.0), repeat=len(pose_range))))
    poses = signs * pose_range
    amplitudes = poses @ to_amplitudes.T  # (corner, state)
    stacked = [np.stack([s[k] for s in sig]) for k in range(len(per_part[0]))]  # part -> (state, node, 6)
    nodes = [None if at is None else at.get(f.name) for f in per_part[0]]
    peaks = {}
    corners = []
    for pose, a in zip(poses, amplitudes):
        best, utilisation = None, 0.0
        for k, (f, material) in enumerate(zip(per_part[0], materials)):
            corner_stress = np.tensordot(a, stacked[k], axes=1)  # a corner is linear in the states' stresses
            vm = stress.von_mises(corner_stress)
            if fatigue is not None:
                fatigue.add(f, corner_stress, pose.tolist(), material, von_mises=vm, nodes=nodes[k])
            if recording:
                peaks[f.name] = np.maximum(peaks.get(f.name, 0.0), vm)
            i = int(np.argmax(vm))
            y = material.yield_strength
            utilisation = None if utilisation is None or not y else max(utilisation, float(vm[i]) / y)
            if best is None or vm[i] > best[0]:
                best = (float(vm[i]), f, i if nodes[k] is None else int(nodes[k][i]))
        peak, f, i = best
        corner = {"pose": pose.tolist(), "amplitudes": a.tolist(), "max_von_mises_pa": peak,
                  "location_m": f.mesh.points[i].tolist(), "node": i, "utilisation": utilisation}
        if len(per_part[0]) > 1:
            corner["part"] = f.name
        corners.append(corner)
    if recording and peaks:
        candidates.record(peaks, fatigue)
    return corners
