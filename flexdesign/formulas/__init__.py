"""Closed forms flexdesign sets beside its FE: beams, plates (:mod:`.elastic`), notch hinges
(:mod:`.hinges`), and :class:`ClosedForm`, the value a geometry kind attaches to its part.  SI units
throughout; nothing here knows of meshes or results."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable


@dataclass(frozen=True)
class ClosedForm:
    """A closed-form value for a part, to print beside the FE figure it predicts.

    ``compute(material) -> value`` in SI.  The FE figure it predicts: ``fe_stiffness`` = (reference,
    DOF) of the stiffness diagonal (other DOFs held), or ``fe_moment_stiffness`` = (reference, DOF) of
    1 / compliance diagonal (other DOFs free: a pure moment or force, as the 1-D integrals assume).
    """

    formula: str
    unit: str
    compute: Callable
    fe_stiffness: tuple | None = None
    fe_moment_stiffness: tuple | None = None
    fe_value: Callable | None = None  # results dict -> the FE figure, for anything else
