"""Closed forms of notch flexure hinges, and the exact 1-D beam integrals they approximate.

Coordinates: the hinge axis along x over [-L/2, L/2], the thickness h(x) along y (minimum ``t`` at
x = 0), the width ``b`` along z; bending about z.  The beam integrals (Euler-Bernoulli, Lobontiu's
"Compliant Mechanisms", ch. 2) are what the Paros-Weisbord "exact", Wu-Zhou and Lobontiu closed
forms evaluate for the circular profile; the tests check each closed form against them.

>>> round(rotational_stiffness_exact(Profile("circular", 5e-3, 0.5e-3), 10e-3, 71.7e9), 4)
4.0613
>>> round(paros_weisbord_simplified(5e-3, 0.5e-3, 10e-3, 71.7e9), 4)
4.0096
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Profile:
    """Thickness profile h(x): ``kind`` circular (size = radius R), corner_filleted (size = fillet radius r,
    length = L), elliptical (size = semi-axis along y, length = 2 * semi-axis along x), leaf (length = L)."""

    kind: str
    size: float
    thickness: float
    length: float | None = None

    @property
    def half_length(self) -> float:
        if self.kind == "circular":
            return self.size
        return self.length / 2

    def h(self, x):
        """Local thickness (m) at x (m), |x| <= half_length."""
        x = np.abs(np.asarray(x, float))
        t = self.thickness
        if self.kind == "circular":
            R = self.size
            return t + 2 * (R - np.sqrt(np.clip(R**2 - x**2, 0, None)))
        if self.kind == "elliptical":
            a, by = self.half_length, self.size
            return t + 2 * by * (1 - np.sqrt(np.clip(1 - (x / a) ** 2, 0, None)))
        if self.kind == "corner_filleted":
            r, flat = self.size, self.half_length - self.size
            d = np.clip(x - flat, 0, None)
            return t + 2 * (r - np.sqrt(np.clip(r**2 - d**2, 0, None)))
        if self.kind == "leaf":
            return np.full_like(x, t)
        raise ValueError(f"unknown profile {self.kind!r}")


def _integral(f, profile):
    from scipy.integrate import quad  # here: scipy.integrate is 0.25 s of every start-up

    L2 = profile.half_length
    # split at the profile's kinks so quad sees smooth pieces
    points = [0.0]
    if profile.kind == "corner_filleted":
        points.append(L2 - profile.size)
    value = 0.0
    edges = sorted(set([-L2, L2] + points + [-p for p in points]))
    for lo, hi in zip(edges[:-1], edges[1:]):
        if hi > lo:
            value += quad(f, lo, hi, epsabs=0, epsrel=1e-12, limit=200)[0]
    return value


def compliance_exact(profile: Profile, width: float, youngs_modulus: float, poisson_ratio: float = 0.3) -> dict:
    """1-D beam compliances of the hinge alone, loads at its end x = +L/2, clamped at x = -L/2.

    ``rz_moment`` rotation per moment (rad/(N m)); ``y_force`` deflection per transverse force (m/N,
    bending + Timoshenko shear with 6/5); ``x_force`` elongation per axial force (m/N);
    ``y_moment`` = ``rz_force`` the cross term (rad/N = m/(N m)).
    """
    E, b = youngs_modulus, width
    G = E / (2 * (1 + poisson_ratio))
    L2 = profile.half_length
    EI = lambda x: E * b * profile.h(x) ** 3 / 12  # noqa: E731
    return {
        "rz_moment": _integral(lambda x: 1 / EI(x), profile),
        "y_moment": _integral(lambda x: (L2 - x) / EI(x), profile),
        "y_force": _integral(lambda x: (L2 - x) ** 2 / EI(x) + 1.2 / (G * b * profile.h(x)), profile),
        "x_force": _integral(lambda x: 1 / (E * b * profile.h(x)), profile),
    }


def rotational_stiffness_exact(profile: Profile, width: float, youngs_modulus: float) -> float:
    """Moment per rotation (N m/rad) of the hinge: 1 / int dx / (E I(x))."""
    return 1.0 / compliance_exact(profile, width, youngs_modulus)["rz_moment"]


def paros_weisbord_exact(radius, thickness, width, youngs_modulus) -> float:
    """Paros & Weisbord (1965) closed form of the circular hinge's rotational stiffness (N m/rad).

    With s = R / t:  theta / M = 12 / (E b R^2) * [ 2 s^3 (6 s^2 + 4 s + 1) / ((2 s + 1)(4 s + 1)^2)
    + 12 s^4 (2 s + 1) / (4 s + 1)^(5/2) * arctan(sqrt(4 s + 1)) ]  (Lobontiu, eq. 2.39; it is the
    exact integral for the full circular notch, which the tests check).
    """
    s = radius / thickness
    bracket = (2 * s**3 * (6 * s**2 + 4 * s + 1) / ((2 * s + 1) * (4 * s + 1) ** 2)
               + 12 * s**4 * (2 * s + 1) / (4 * s + 1) ** 2.5 * math.atan(math.sqrt(4 * s + 1)))
    compliance = 12 / (youngs_modulus * width * radius**2) * bracket
    return 1.0 / compliance


def paros_weisbord_simplified(radius, thickness, width, youngs_modulus) -> float:
    """Paros-Weisbord's thin-hinge approximation K = 2 E b t^(5/2) / (9 pi sqrt(R)), N m/rad (t << R)."""
    return 2 * youngs_modulus * width * thickness**2.5 / (9 * math.pi * math.sqrt(radius))
