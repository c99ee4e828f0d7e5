"""Beams and plates: the closed-form solutions the verification cases compare with.  SI units.

>>> round(annular_plate_guided_coefficient(0.25), 7)
0.0084554
>>> round(cantilever_tip_deflection(10.0, 0.1, 210e9, 5e-3**4 / 12) * 1e6, 3)
304.762
"""

from __future__ import annotations

import math

import numpy as np

# Fundamental and higher frequency parameters lambda^2 of a clamped circular plate (Leissa,
# "Vibration of Plates", NASA SP-160, 1969, table 2.1): modes (0,1), (1,1), (2,1).
CLAMPED_PLATE_LAMBDA2 = (10.2158, 21.2604, 34.8770)
EULER_BERNOULLI_BETA1 = 1.8751  # first root of cos(x)cosh(x) = -1


def plate_rigidity(youngs_modulus, poisson_ratio, thickness):
    """Flexural rigidity D = E t^3 / (12 (1 - nu^2)), N*m."""
    return youngs_modulus * thickness**3 / (12 * (1 - poisson_ratio**2))


def cantilever_tip_deflection(force, length, youngs_modulus, second_moment):
    """Euler-Bernoulli tip deflection P L^3 / (3 E I), m."""
    return force * length**3 / (3 * youngs_modulus * second_moment)


def cantilever_first_frequency(length, youngs_modulus, second_moment, density, area):
    """Euler-Bernoulli f1 = beta1^2 / (2 pi) sqrt(E I / (rho A L^4)), Hz."""
    return EULER_BERNOULLI_BETA1**2 / (2 * math.pi) * math.sqrt(
        youngs_modulus * second_moment / (density * area * length**4))


def clamped_plate_frequencies(radius, thickness, youngs_modulus, poisson_ratio, density):
    """Kirchhoff frequencies (Hz) of a clamped circular plate, modes (0,1), (1,1), (2,1)."""
    D = plate_rigidity(youngs_modulus, poisson_ratio, thickness)
    return [lam2 / (2 * math.pi * radius**2) * math.sqrt(D / (density * thickness)) for lam2 in CLAMPED_PLATE_LAMBDA2]


def annular_plate_guided_coefficient(ratio_b_over_a: float) -> float:
    """c in delta = c W a^2 / D: annular plate, outer edge clamped, inner edge guided (rigid boss).

    Axisymmetric Kirchhoff solution w = A + B r^2 + C ln r + E r^2 ln r with the shear set by the
    load (E = W / (8 pi D)) and zero slope at both edges; depends on b/a only (both conditions are
    on w and w', so nu drops out).  c -> 1/(16 pi) as b -> 0 (clamped plate, central point load).
    """
    rho = float(ratio_b_over_a)
    if not 0 < rho < 1:
        raise ValueError("b/a must be in (0, 1)")
    a, b = 1.0, rho
    E = 1.0 / (8 * math.pi)  # W = D = 1
    # w'(r) = 2 B r + C / r + E (2 r ln r + r) = 0 at r = a and r = b
    A_mat = np.array([[2 * a, 1 / a], [2 * b, 1 / b]])
    rhs = -E * np.array([2 * a * math.log(a) + a, 2 * b * math.log(b) + b])
    B, C = np.linalg.solve(A_mat, rhs)
    delta = B * (b**2 - a**2) + C * math.log(b / a) + E * (b**2 * math.log(b) - a**2 * math.log(a))
    return float(abs(delta))


def annular_plate_guided_stiffness(outer_radius, inner_radius, thickness, youngs_modulus, poisson_ratio):
    """Axial stiffness W / delta (N/m) of a clamped annular plate with a rigid (guided) centre boss."""
    c = annular_plate_guided_coefficient(inner_radius / outer_radius)
    return plate_rigidity(youngs_modulus, poisson_ratio, thickness) / (c * outer_radius**2)
