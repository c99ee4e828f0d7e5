"""The unit of a results.json figure from its key path (a study's output, a sensitivity's or a budget's figure):
what a report's headers and tables print beside the number."""

from __future__ import annotations

import re

# a key path's last part -> its unit, for a table's header (a study's output is named by the user, its path says)
UNIT_SUFFIXES = (("_n_per_m", "N/m"), ("_hz", "Hz"), ("_pa", "Pa"), ("_kg", "kg"), ("_m", "m"), ("_s", "s"),
                 ("_rad", "rad"), ("_n", "N"), ("_v", "V"), ("_gb", "GB"), ("safety_factor", "1"))


def output_unit(path: str) -> str:
    """The unit of a study output from its key path; "" for an expression or a path whose name does not say.

    >>> output_unit("modes.0.frequency_hz"), output_unit("references.tip.stiffness.2.2"), output_unit("J.0.1")
    ('Hz', 'N/m', 'm/m')
    >>> output_unit("references.tip.compliance.3.4"), output_unit("k_z / f1 ** 2")
    ('rad/(N*m)', '')
    >>> output_unit("coupling.z.parasitic.rx"), output_unit("coupling.z.ratio.x"), output_unit("working_stiffness.rx")
    ('rad/m', 'm/m', 'N*m/rad')
    """
    motion = lambda d: "rad" if d.startswith("r") else "m"  # noqa: E731
    coupling = re.fullmatch(r"(?:.*\.)?coupling\.(\w+)\.(parasitic|ratio)\.(\w+)", str(path))
    if coupling:  # a parasitic motion per unit commanded pose DOF; the ratio: the commanded motion per parasitic
        commanded, kind, parasitic = coupling.groups()
        return (f"{motion(parasitic)}/{motion(commanded)}" if kind == "parasitic"
                else f"{motion(commanded)}/{motion(parasitic)}")
    stiffness = re.fullmatch(r"(?:.*\.)?(working|constraint)_stiffness\.(\w+)", str(path))
    if stiffness:
        return "N*m/rad" if stiffness.group(2).startswith("r") else "N/m"
    if re.fullmatch(r"(?:.*\.)?stiffness_ratios\.\S+", str(path)):
        return "1"
    matrix = re.fullmatch(r"(?:.*\.)?(stiffness|compliance|J|M_S2P)\.(\d)\.(\d)", str(path))
    if matrix:  # a 6 x 6 entry by its DOFs (translations 0-2, rotations 3-5); J and M_S2P: m/m and rad/m
        kind, i, j = matrix.group(1), int(matrix.group(2)), int(matrix.group(3))
        if kind == "J":
            return "m/m"
        if kind == "M_S2P":
            return "m/m" if i == 0 else "rad/m"
        force, motion = ("N*m" if i > 2 else "N"), ("rad" if j > 2 else "m")
        return f"{force}/{motion}" if kind == "stiffness" else f"{motion}/({force})" if "*" in force else f"{motion}/{force}"
    last = str(path).rsplit(".", 1)[-1]
    if not re.fullmatch(r"[A-Za-z_][\w]*", last):
        return ""
    return next((unit for suffix, unit in UNIT_SUFFIXES if last.endswith(suffix)), "")
