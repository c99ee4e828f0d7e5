"""Isotropic linear-elastic materials: a small built-in library with sources, or inline tables.

All values SI: ``youngs_modulus`` Pa, ``density`` kg/m^3, ``yield_strength`` Pa.
"""

from __future__ import annotations

from dataclasses import dataclass

from .errors import InputError


@dataclass(frozen=True)
class Material:
    name: str
    youngs_modulus: float  # Pa
    poisson_ratio: float  # 1
    density: float  # kg/m^3
    yield_strength: float | None = None  # Pa
    source: str = ""

    @property
    def shear_modulus(self) -> float:
        return self.youngs_modulus / (2.0 * (1.0 + self.poisson_ratio))


LIBRARY: dict[str, Material] = {
    m.name: m
    for m in [
        # AISI 431 martensitic stainless steel, the Li et al. (2021) stage material.  E and density:
        # AK Steel / ASM Handbook Vol. 1 data for type 431; yield: annealed condition (95 ksi).
        # Poisson's ratio is not in the data sheets; 0.28 is the usual value for martensitic grades.
        Material("steel_431", 200e9, 0.28, 7750.0, 655e6,
                 "AISI 431, annealed: ASM Handbook Vol. 1 / AK Steel 431 product data bulletin"),
        # Generic structural steel (the value set of most FE verification benchmarks, e.g. NAFEMS LE1).
        Material("steel", 210e9, 0.3, 7850.0, 250e6, "generic structural steel (NAFEMS benchmark values)"),
        # 7075-T6 aluminium, the usual flexure alloy: ASM Aerospace Specification Metals data sheet.
        Material("al_7075_t6", 71.7e9, 0.33, 2810.0, 503e6, "ASM Aerospace Specification Metals, 7075-T6"),
        # 6061-T6 aluminium: ASM Aerospace Specification Metals data sheet.
        Material("al_6061_t6", 68.9e9, 0.33, 2700.0, 276e6, "ASM Aerospace Specification Metals, 6061-T6"),
        # Ti-6Al-4V annealed: ASM Aerospace Specification Metals data sheet.
        Material("ti_6al_4v", 113.8e9, 0.342, 4430.0, 880e6, "ASM Aerospace Specification Metals, Ti-6Al-4V (Grade 5)"),
        # Spring steel / beryllium copper for flexures: C17200 TH04, Materion data sheet.
        Material("becu_c17200", 131e9, 0.3, 8360.0, 1140e6, "Materion C17200 (TH04 temper)"),
    ]
}


def get_material(name) -> Material:
    """A built-in material by name (an inline ``[material]`` table is read by :mod:`flexdesign.inputs`)."""
    if not isinstance(name, str) or name not in LIBRARY:
        raise InputError(f"material: unknown material {name!r} (allowed {', '.join(sorted(LIBRARY))}, "
                         "or an inline [material] table with E, nu, density)")
    return LIBRARY[name]
