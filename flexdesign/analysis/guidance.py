"""What a guider designer compares: working vs constraint stiffness, parasitic motion, the first
parasitic mode, the stress over the working range.

``model.guide`` (:class:`~flexdesign.geometry.model.Guide`, set by ``diaphragm_guider`` and
``notch_guider``) names the guided reference (the boss), its motion (working DOFs z, theta_x, theta_y:
what the guider lets move; constraint DOFs x, y, theta_z: what it must hold) and the working range
(``stroke``: +- z m, theta_x rad, theta_y rad).

* ``working_stiffness`` / ``constraint_stiffness`` — the boss's 6x6 stiffness diagonal (N/m, N*m/rad);
  ``stiffness_ratios`` constraint / working for like units (``x/z``, ``rz/rx``);
* ``parasitic`` — per unit working displacement under a working load alone (the other DOFs free):
  the constraint DOFs' motion (m/m, rad/m, ...) and ``z_to_lateral`` = z : sqrt(x^2 + y^2), the ratio
  the Li et al. paper quotes as 1600 : 1 for its stage;
* ``full_stroke`` — the peak von Mises stress over the corners of the working range (the boss moved
  to +- stroke in each working DOF at once, constraint DOFs free);
* ``first_parasitic_mode`` — the lowest computed mode whose dominant effective mass (about the boss)
  is a constraint DOF and at least ``PARASITIC_FRACTION`` of the moving mass (local membrane modes
  carry next to none and say nothing about guidance); None with ``above_hz`` if no computed mode is.
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from ..inputs import DOF_NAMES
from .stage import all_corners, safety_factor

PARASITIC_FRACTION = 0.01


def characterise(system, guide, stiffness: np.ndarray, compliance: np.ndarray, fatigue=None,
                 candidates=None) -> dict:
    """The figures of ``results.json`` ``guidance``, from the guided reference's 6x6 stiffness and compliance
    (``fatigue``, a :class:`~.fatigue.Fatigue`, is given every corner's stress; ``candidates``: see
    :class:`~.stage.Candidates`)."""
    ref = system.reference(guide.reference)
    working, constraint = list(guide.motion.working), list(guide.motion.constraint)
    held = [DOF_NAMES[d] for d in working if system.prescribed[system.reference_dofs(ref)[d]]]
    if held:
        raise InputError(f"fix: the guider's working DOFs {held} of reference {ref.name!r} are held; its guidance "
                         "figures (stiffness ratios, parasitic motion, full stroke) need them free (allowed: a [[fix]] "
                         "on its constraint DOFs x, y, rz only)")
    diag = np.diag(stiffness)
    C = compliance
    out = {"reference": ref.name, "working_dofs": [DOF_NAMES[d] for d in working],
           "constraint_dofs": [DOF_NAMES[d] for d in constraint],
           "working_stiffness": {DOF_NAMES[d]: float(diag[d]) for d in working},
           "constraint_stiffness": {DOF_NAMES[d]: float(diag[d]) for d in constraint},
           "stiffness_ratios": {f"{DOF_NAMES[c]}/{DOF_NAMES[w]}": float(diag[c] / diag[w])
                                for c in constraint for w in working if (c < 3) == (w < 3)}}
    parasitic = {DOF_NAMES[w]: {DOF_NAMES[d]: float(C[d, w] / C[w, w]) for d in range(6) if d != w} for w in working}
    if 2 in working:
        lateral = float(np.hypot(C[0, 2], C[1, 2]))
        parasitic["z_to_lateral"] = float(C[2, 2] / lateral) if lateral > 0 else None
    out["parasitic"] = parasitic

    # the working range: boss displacements -> loads through the working block of the compliance
    U = system.load_states(ref)[:, working]
    to_loads = np.linalg.inv(C[np.ix_(working, working)])
    pose_range = np.asarray(guide.stroke, float)
    corners = all_corners(system, [U[:, j] for j in range(len(working))], to_loads, pose_range, fatigue, candidates)
    corner = max(corners, key=lambda c: c["max_von_mises_pa"])
    corner["loads"] = corner.pop("amplitudes")  # N, N*m on the working DOFs
    out["full_stroke"] = {"pose_range": pose_range.tolist(), "pose_dofs": out["working_dofs"],
                          "worst_corner": corner, "max_von_mises_pa": corner["max_von_mises_pa"],
                          "safety_factor": safety_factor(corners)}
    return out


def first_parasitic_mode(modes: list[dict], constraint_dofs: list[str]) -> dict:
    """The lowest mode dominated by a constraint DOF (see the module text), or None and the range searched."""
    for m in modes:
        fractions = m["effective_mass_fraction"]
        if m["label"] in constraint_dofs and fractions[m["label"]] >= PARASITIC_FRACTION:
            return {"mode": m["mode"], "frequency_hz": m["frequency_hz"], "label": m["label"],
                    "effective_mass_fraction": fractions[m["label"]], "searched_modes": len(modes)}
    return {"mode": None, "frequency_hz": None, "searched_modes": len(modes),
            "above_hz": modes[-1]["frequency_hz"] if modes else None}
