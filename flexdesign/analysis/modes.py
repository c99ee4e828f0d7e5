"""Mode labels: the dominant direction of each mode's effective mass (the fractions are the system's:
``Problem.effective_mass_fractions`` or a superelement stage's)."""

from __future__ import annotations

import numpy as np

from ..inputs import DOF_NAMES


def label(fractions: np.ndarray) -> str:
    """The dominant direction of a mode: the largest effective-mass fraction."""
    return DOF_NAMES[int(np.argmax(fractions))]
