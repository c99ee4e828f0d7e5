"""Lumped rigid bodies: 6 x 6 mass matrices about a reference point.

For u = t + theta x (x - p), the kinetic energy of a rigid body gives
M = [[m I, -m [c]x], [m [c]x, I_p]], c = centre of mass - p, I_p = I_c + m (|c|^2 I - c c^T).

>>> M = disc_mass_matrix(7750.0, 0.1, 0.02)
>>> round(float(M[0, 0]), 4), round(float(M[5, 5] / (M[0, 0] * 0.1**2 / 2)), 12)
(4.8695, 1.0)
"""

from __future__ import annotations

import numpy as np

from ..fe.constraints import skew


def mass_matrix(mass: float, inertia_centre: np.ndarray, centre_from_point: np.ndarray) -> np.ndarray:
    """6x6 mass (kg, kg*m^2) about a point, from the mass, the 3x3 inertia about the centre of mass and
    the centre's position relative to the point (m)."""
    c = np.asarray(centre_from_point, float)
    S = skew(c)[0]
    M = np.zeros((6, 6))
    M[:3, :3] = mass * np.eye(3)
    M[:3, 3:] = -mass * S
    M[3:, :3] = mass * S
    M[3:, 3:] = np.asarray(inertia_centre, float) + mass * (c @ c * np.eye(3) - np.outer(c, c))
    return M


def disc_mass_matrix(density: float, radius: float, height: float, about_z: float = 0.0) -> np.ndarray:
    """A solid cylinder (axis z), about the point on its axis ``about_z`` above its centre."""
    m = density * np.pi * radius**2 * height
    I = np.diag([m * (3 * radius**2 + height**2) / 12] * 2 + [m * radius**2 / 2])
    return mass_matrix(m, I, np.array([0.0, 0.0, -about_z]))
