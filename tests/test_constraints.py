"""DOF map, couplings, ground springs and the refusal of unconstrained models."""

import numpy as np
import pytest

from flexdesign import inputs
from flexdesign.analysis.analyze import analyze
from flexdesign.errors import InputError

BAR = {"kind": "box", "material": "steel", "length": "40 mm", "width": "4 mm", "height": "4 mm"}


def _parse(**extra):
    return inputs.parse({**BAR, **extra})


@pytest.mark.parametrize("fixes,named", [
    ([], "6: translation x, translation y, translation z, rotation about x, rotation about y, rotation about z"),
    # z held on one end face: x, y, rz, and rotation about a y axis lying in that face (z and ry combined)
    ([{"region": "xmin", "dofs": ["z"]}], "4: translation x, translation y, rotation about z, ("),
    ([{"region": "xmin", "dofs": ["x", "y"]}], "1: translation z;"),
])
def test_unconstrained_model_is_refused_naming_the_motions(fixes, named):
    with pytest.raises(InputError) as err:
        analyze(_parse(fix=fixes), n_modes=2)
    assert "not constrained" in str(err.value)
    assert named in str(err.value)


def test_rigid_and_averaging_couplings_bracket_the_tip_stiffness():
    """RBE2 stiffens the tip face, RBE3 does not: the rigid tip is stiffer in torsion, equal in bending."""
    k = {}
    for coupling in ("rigid", "averaging"):
        r = analyze(_parse(fix=[{"region": "xmin"}],
                           reference=[{"name": "tip", "region": "xmax", "coupling": coupling}]), n_modes=0).results
        k[coupling] = np.array(r["references"]["tip"]["stiffness"])
    assert k["rigid"][0, 0] > k["averaging"][0, 0]
    assert k["rigid"][3, 3] > k["averaging"][3, 3]
    assert k["rigid"][2, 2] == pytest.approx(k["averaging"][2, 2], rel=0.02)
    for K in k.values():  # symmetric, positive definite
        np.testing.assert_allclose(K, K.T, rtol=1e-6, atol=1e-9 * np.abs(K).max())
        assert np.all(np.linalg.eigvalsh(K) > 0)


def test_springs_hold_a_floating_part():
    """A bar held only by ground springs at a rigid reference: the spring sets the compliance exactly."""
    k_spring = 1e3
    r = analyze(_parse(reference=[{"name": "c", "region": "body", "coupling": "rigid"}],
                       spring=[{"reference": "c", "stiffness": [k_spring] * 3 + [10.0] * 3}]), n_modes=0).results
    K = np.array(r["references"]["c"]["stiffness"])
    np.testing.assert_allclose(np.diag(K), [k_spring] * 3 + [10.0] * 3, rtol=1e-7)


def test_prescribed_reference_displacement():
    r = analyze(_parse(fix=[{"region": "xmin"}, {"reference": "tip", "dofs": ["z"], "displacement": ["10 um"]}],
                       reference=[{"name": "tip", "region": "xmax", "coupling": "rigid"}]), n_modes=0).results
    assert r["references"]["tip"]["displacement"][2] == pytest.approx(10e-6, rel=1e-12)
    assert r["stress"]["max_von_mises_pa"] > 0


def test_fixing_an_averaging_reference_is_refused():
    with pytest.raises(InputError, match="averaging"):
        analyze(_parse(fix=[{"region": "xmin"}, {"reference": "tip", "dofs": ["z"]}],
                       reference=[{"name": "tip", "region": "xmax", "coupling": "averaging"}]), n_modes=0)


def test_node_both_fixed_and_rigidly_coupled_is_refused():
    with pytest.raises(InputError, match="cannot be both"):
        analyze(_parse(fix=[{"region": "body"}], reference=[{"name": "tip", "region": "xmax"}]), n_modes=0)
