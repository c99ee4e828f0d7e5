"""parallelogram: the two-leaf guide against 2 E b t^3 / L^3; constraint stiffness; validation."""

import numpy as np
import pytest

from flexdesign import inputs
from flexdesign.analysis.analyze import analyze
from flexdesign.errors import InputError

BASE = {"kind": "parallelogram", "material": "al_7075_t6", "length": "20 mm", "thickness": "0.4 mm",
        "leaf_spacing": "10 mm"}


@pytest.mark.parametrize("width,band", [("0.8 mm", (0.97, 1.02)), ("8 mm", (1.02, 1.12))])
def test_working_stiffness_against_fixed_guided_leaves(width, band):
    """Narrow leaves (b/t = 2) ~ beam theory; wide ones (b/t = 20) stiffen towards E / (1 - nu^2) = 1.12."""
    r = analyze(inputs.parse({**BASE, "width": width}), n_modes=1).results
    ratio = r["analytic"]["working_stiffness_two_leaves"]["fe_over_analytic"]
    assert band[0] < ratio < band[1]
    K = np.diag(np.array(r["references"]["stage"]["stiffness"]))
    assert K[0] > 1000 * K[1]  # a guide: stiff along the leaves, compliant across them
    if width == "8 mm":  # a 0.8 mm wide guide rocks out of plane first; a wide one moves in y first
        assert r["modes"][0]["label"] == "y"


def test_overlapping_leaves_refused():
    with pytest.raises(InputError, match="parallelogram.leaf_spacing: the leaves overlap"):
        analyze(inputs.parse({**BASE, "width": "2 mm", "leaf_spacing": "0.6 mm"}), n_modes=0)
