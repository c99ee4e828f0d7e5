"""Isotropic linear-elastic materials: a small built-in library with sources, or inline tables.

All values SI: ``youngs_modulus`` Pa, ``density`` kg/m^3, ``yield_strength`` Pa, ``ultimate_strength`` Pa,
``endurance_limit`` Pa (fully reversed stress amplitude the material survives for ``endurance_cycles``: a
data sheet's fatigue strength of polished, unnotched specimens -- no surface, size or reliability factor
applied), ``thermal_expansion`` 1/K (mean linear coefficient near room temperature).
Where a data sheet gives no fatigue strength, the steels' estimate Se' = 0.5 Sut (Sut <= 1400 MPa; 700 MPa
above: Shigley's Mechanical Engineering Design, eq. 6-8) is used and its source says so.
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
    ultimate_strength: float | None = None  # Pa
    endurance_limit: float | None = None  # Pa, fully reversed amplitude at endurance_cycles
    endurance_cycles: float | None = None  # cycles the endurance limit holds for
    thermal_expansion: float | None = None  # 1/K
    fatigue_source: str = ""

    @property
    def shear_modulus(self) -> float:
        return self.youngs_modulus / (2.0 * (1.0 + self.poisson_ratio))


LIBRARY: dict[str, Material] = {
    m.name: m
    for m in [
        # AISI 431 martensitic stainless steel, the Li et al. (2021) stage material.  E and density:
        # AK Steel / ASM Handbook Vol. 1 data for type 431; yield and UTS: annealed condition (ASTM A276 bar,
        # 655 / 862 MPa); expansion 10.2e-6/K (0-100 C, the same data).  Poisson's ratio is not in the data
        # sheets; 0.28 is the usual value for martensitic grades.
        Material("steel_431", 200e9, 0.28, 7750.0, 655e6,
                 "AISI 431, annealed: ASM Handbook Vol. 1 / AK Steel 431 product data bulletin",
                 ultimate_strength=862e6, endurance_limit=431e6, endurance_cycles=1e6, thermal_expansion=10.2e-6,
                 fatigue_source="estimate Se' = 0.5 Sut (Shigley eq. 6-8) from Sut 862 MPa (ASTM A276, annealed)"),
        # Generic structural steel (the value set of most FE verification benchmarks, e.g. NAFEMS LE1);
        # Sut 400 MPa and 12e-6/K: ASTM A36's minimum and the usual expansion of carbon steel.
        Material("steel", 210e9, 0.3, 7850.0, 250e6, "generic structural steel (NAFEMS benchmark values)",
                 ultimate_strength=400e6, endurance_limit=200e6, endurance_cycles=1e6, thermal_expansion=12e-6,
                 fatigue_source="estimate Se' = 0.5 Sut (Shigley eq. 6-8) from Sut 400 MPa (ASTM A36 minimum)"),
        # 7075-T6 aluminium, the usual flexure alloy: ASM Aerospace Specification Metals data sheet.
        Material("al_7075_t6", 71.7e9, 0.33, 2810.0, 503e6, "ASM Aerospace Specification Metals, 7075-T6",
                 ultimate_strength=572e6, endurance_limit=159e6, endurance_cycles=5e8, thermal_expansion=23.6e-6,
                 fatigue_source="ASM data sheet: fatigue strength 159 MPa at 5e8 cycles (R. R. Moore, reversed)"),
        # 6061-T6 aluminium: ASM Aerospace Specification Metals data sheet.
        Material("al_6061_t6", 68.9e9, 0.33, 2700.0, 276e6, "ASM Aerospace Specification Metals, 6061-T6",
                 ultimate_strength=310e6, endurance_limit=96.5e6, endurance_cycles=5e8, thermal_expansion=23.6e-6,
                 fatigue_source="ASM data sheet: fatigue strength 96.5 MPa at 5e8 cycles (R. R. Moore, reversed)"),
        # Ti-6Al-4V annealed: ASM Aerospace Specification Metals data sheet.
        Material("ti_6al_4v", 113.8e9, 0.342, 4430.0, 880e6, "ASM Aerospace Specification Metals, Ti-6Al-4V (Grade 5)",
                 ultimate_strength=950e6, endurance_limit=510e6, endurance_cycles=1e7, thermal_expansion=8.6e-6,
                 fatigue_source="ASM data sheet: fatigue strength 510 MPa at 1e7 cycles, unnotched (Kt = 1)"),
        # Spring steel / beryllium copper for flexures: C17200 TH04, Materion data sheet.
        Material("becu_c17200", 131e9, 0.3, 8360.0, 1140e6, "Materion C17200 (TH04 temper)",
                 ultimate_strength=1310e6, endurance_limit=275e6, endurance_cycles=1e8, thermal_expansion=17.5e-6,
                 fatigue_source="Materion C17200 data: fatigue strength 275 MPa at 1e8 cycles (reversed bending), "
                                "the range's lower end"),
        # Spring steel 51CrV4 (EN 10089, quenched and tempered): its minimum Rp0.2 and Rm; the handbooks'
        # 12e-6/K of low-alloy steels.
        Material("spring_steel_51crv4", 206e9, 0.3, 7800.0, 1200e6,
                 "EN 10089 51CrV4 (1.8159), quenched and tempered: minimum Rp0.2 1200 MPa, Rm 1350 MPa",
                 ultimate_strength=1350e6, endurance_limit=675e6, endurance_cycles=1e6, thermal_expansion=12e-6,
                 fatigue_source="estimate Se' = 0.5 Sut (Shigley eq. 6-8) from Rm 1350 MPa (EN 10089 minimum)"),
    ]
}


def get_material(name) -> Material:
    """A built-in material by name (an inline ``[material]`` table is read by :mod:`flexdesign.inputs`)."""
    if not isinstance(name, str) or name not in LIBRARY:
        raise InputError(f"material: unknown material {name!r} (allowed {', '.join(sorted(LIBRARY))}, "
                         "or an inline [material] table with E, nu, density)")
    return LIBRARY[name]
