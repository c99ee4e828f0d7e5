"""Modal quantities at a reference point: participation, effective-mass fractions, labels."""

from __future__ import annotations

import numpy as np

from ..fe.constraints import DOF_NAMES, rigid_motion_rows


def rigid_vectors(problem, about: np.ndarray) -> np.ndarray:
    """(n_full, 6) unit rigid motions about ``about``, zero on prescribed DOFs (they do not move)."""
    nd = problem.dofmap.n_node_dofs
    R = np.zeros((problem.dofmap.n_full, 6))
    R[:nd] = rigid_motion_rows(problem.mesh.points, about).reshape(-1, 6)
    for ref in problem.references:
        rd = ref.dofs(nd)
        R[rd[:3]] = rigid_motion_rows(ref.position[None], about)[0]
        R[rd[3:], 3:] = np.eye(3)
        R[rd] = ref.to_local @ R[rd]
    R[problem.dofmap.prescribed] = 0.0
    return R


def effective_mass_fractions(problem, shapes: np.ndarray, about: np.ndarray) -> np.ndarray:
    """(n_modes, 6) effective mass of each mode / mass (or inertia about ``about``) of the moving DOFs."""
    R = rigid_vectors(problem, about)
    MR = problem.M @ R
    gamma = shapes.T @ MR  # participation factors (shapes are M-normalised)
    total = np.einsum("ij,ij->j", R, MR)
    return gamma**2 / np.where(total > 0, total, np.inf)


def label(fractions: np.ndarray) -> str:
    """The dominant direction of a mode: the largest effective-mass fraction."""
    return DOF_NAMES[int(np.argmax(fractions))]
