"""A reduced model's options: the ``[rom]`` table of a study file, and ``flexdesign rom``'s flags (which the CLI
reads into the same keys, so an error names the key the user gave)."""

from __future__ import annotations

from dataclasses import dataclass

from .schema import Choice, Field, Integer, Number, Quantity, Table, Vector, refuse


@dataclass(frozen=True)
class RomOptions:
    method: str = "cb"
    modes: int | None = None  # fixed-interface modes kept (cb); None with no cutoff: 10
    cutoff: float | None = None  # Hz: keep the fixed-interface modes below 2 x cutoff
    damping: float = 0.02  # modal damping ratio
    rayleigh: tuple | None = None  # (alpha 1/s, beta s) instead of modal damping
    inputs: str = "force"
    actuator_stiffness: float | None = None  # N/m in series with each port (inputs = displacement)


# the most fixed-interface modes a ROM keeps (by --modes or a cutoff): past it the model is no longer reduced
# and the Lanczos runs grow without bound
MAX_MODES = 400

ROM = Table("rom", "a reduced model of the analysed part (flexdesign rom's options)", [
    Field("method", Choice(("cb", "guyan")), "cb", "Craig-Bampton, or Guyan (static condensation)"),
    Field("modes", Integer(), None, "fixed-interface modes kept (cb)", minimum=0, maximum=MAX_MODES, default_doc="10"),
    Field("cutoff", Quantity("frequency"), None, "keep every fixed-interface mode below 2 x cutoff: every mode "
          "below it within 0.5 %", minimum=0.0, exclusive=True),
    Field("damping", Number(), 0.02, "modal damping ratio of every ROM mode", minimum=0.0, maximum=0.999999),
    Field("rayleigh", Vector(Number(), 2, ("alpha 1/s", "beta s")), None,
          "Rayleigh damping D = alpha M + beta K instead of modal damping"),
    Field("inputs", Choice(("force", "displacement")), "force",
          "port inputs: forces (N), or actuator displacements through actuator_stiffness"),
    Field("actuator_stiffness", Quantity("stiffness"), None, "the actuator's stiffness in series with each port",
          minimum=0.0, exclusive=True),
])


def options(raw: dict, where: str = "rom") -> RomOptions:
    """A [rom] table (as written: numbers, strings with units; or as :data:`ROM` read it) -> checked
    :class:`RomOptions`."""
    v = ROM.read({k: x for k, x in raw.items() if x is not None}, where)
    if v["modes"] is not None and v["cutoff"] is not None:
        refuse(f"{where}.modes", "give modes or cutoff, not both")
    if v["rayleigh"] is not None and any(x < 0 for x in v["rayleigh"]):
        refuse(f"{where}.rayleigh", f"got {list(v['rayleigh'])}", "alpha, beta >= 0")
    if v["method"] == "guyan":
        v = {**v, "modes": 0, "cutoff": None}
    elif v["modes"] is None and v["cutoff"] is None:
        v = {**v, "modes": 10}
    return RomOptions(**v)
