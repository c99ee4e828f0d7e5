"""notch_hinge: closed forms against the exact 1-D integral, FE per profile, parameter validation."""

import math

import numpy as np
import pytest
from scipy.integrate import quad

from flexdesign import inputs
from flexdesign.formulas import hinges
from flexdesign.analysis.analyze import analyze
from flexdesign.errors import InputError

E_7075 = 71.7e9


def test_reference_values_of_the_circular_hinge():
    # R = 5 mm, t = 0.5 mm, b = 10 mm, E = 71.7 GPa: exact 4.0613 N m/rad, simplified 4.0096 N m/rad
    p = hinges.Profile("circular", 5e-3, 0.5e-3)
    assert hinges.rotational_stiffness_exact(p, 10e-3, E_7075) == pytest.approx(4.0613, abs=5e-5)
    assert hinges.paros_weisbord_simplified(5e-3, 0.5e-3, 10e-3, E_7075) == pytest.approx(4.0096, abs=5e-5)


@pytest.mark.parametrize("t_over_r", [0.05, 0.13, 0.5, 1.0])
def test_paros_weisbord_exact_closed_form_equals_the_integral(t_over_r):
    R, b = 5e-3, 10e-3
    t = t_over_r * R
    # the integral written out independently of flexdesign's Profile class
    h = lambda x: t + 2 * (R - math.sqrt(R**2 - x**2))  # noqa: E731
    direct = 1 / quad(lambda x: 12 / (E_7075 * b * h(x) ** 3), -R, R, epsrel=1e-13, limit=400)[0]
    assert hinges.paros_weisbord_exact(R, t, b, E_7075) == pytest.approx(direct, rel=1e-7)
    assert hinges.rotational_stiffness_exact(hinges.Profile("circular", R, t), b, E_7075) == pytest.approx(direct, rel=1e-7)
    # the simplified form is the thin-hinge limit: good for small t/R only
    if t_over_r <= 0.13:
        assert hinges.paros_weisbord_simplified(R, t, b, E_7075) == pytest.approx(direct, rel=0.02)


def test_leaf_and_limits():
    t, L, b = 0.5e-3, 10e-3, 10e-3
    leaf = hinges.compliance_exact(hinges.Profile("leaf", 0.0, t, L), b, E_7075)
    I = b * t**3 / 12
    assert leaf["rz_moment"] == pytest.approx(L / (E_7075 * I), rel=1e-12)
    assert leaf["x_force"] == pytest.approx(L / (E_7075 * b * t), rel=1e-12)
    # a corner-filleted hinge with vanishing fillets is a leaf; an elliptical one with a = b a circle
    cf = hinges.compliance_exact(hinges.Profile("corner_filleted", 1e-9, t, L), b, E_7075)
    assert cf["rz_moment"] == pytest.approx(leaf["rz_moment"], rel=1e-6)
    ell = hinges.Profile("elliptical", 5e-3, t, 10e-3)
    assert hinges.rotational_stiffness_exact(ell, b, E_7075) == pytest.approx(
        hinges.paros_weisbord_exact(5e-3, t, b, E_7075), rel=1e-9)


PROFILES = {
    "circular": {"radius": "3 mm"},
    "corner_filleted": {"length": "6 mm", "fillet_radius": "1 mm"},
    "elliptical": {"semi_axis_x": "4 mm", "semi_axis_y": "2 mm"},
    "leaf": {"length": "6 mm"},
}


@pytest.mark.parametrize("profile", sorted(PROFILES))
def test_each_profile_meshes_solves_and_sits_near_its_beam_integral(profile):
    s = inputs.parse({"kind": "notch_hinge", "material": "al_7075_t6", "profile": profile, "thickness": "0.4 mm",
                    "width": "1 mm", **PROFILES[profile]})
    r = analyze(s, n_modes=1).results
    a = r["analytic"]["rotational_stiffness_1d_exact"]
    # near plane stress (b/t = 2.5): FE a few % softer than the 1-D integral, never far from it
    assert 0.85 < a["fe_over_analytic"] < 1.02
    assert r["modes"][0]["label"] in ("rz", "y")  # the hinge's compliant direction
    K = np.array(r["references"]["tip"]["stiffness"])
    assert K[0, 0] > 10 * K[1, 1]  # axially stiff, transversely compliant


def test_default_mesh_is_converged_for_the_rotational_stiffness():
    s = inputs.parse({"kind": "notch_hinge", "material": "al_7075_t6", "profile": "circular", "radius": "5 mm",
                    "thickness": "0.5 mm", "width": "2 mm"})
    coarse = analyze(s, n_modes=0).results["analytic"]["rotational_stiffness_1d_exact"]["fe"]
    fine = analyze(s.with_mesh_size(0.1e-3), n_modes=0).results["analytic"]["rotational_stiffness_1d_exact"]["fe"]
    assert coarse == pytest.approx(fine, rel=0.01)


@pytest.mark.parametrize("params,message", [
    ({"profile": "circular", "radius": "-1 mm"}, "notch_hinge.radius: got '-1 mm' (allowed a length (m, or a string with a unit), >= 0.000125 m"),
    ({"profile": "circular", "radius": "0.05 mm"}, "notch_hinge.radius: got '0.05 mm' (allowed a length (m, or a string with a unit), >= 0.000125 m, <= 1 m: thickness / 4)"),
    ({"profile": "corner_filleted", "length": "4 mm", "fillet_radius": "3 mm"}, "notch_hinge.fillet_radius: got '3 mm' (allowed a length (m, or a string with a unit), >= 1e-06 m, <= 0.002 m: length / 2)"),
    ({"profile": "leaf"}, "notch_hinge.length: missing"),
    ({"profile": "hyperbolic"}, "notch_hinge.profile: got 'hyperbolic' (allowed \"circular\", \"corner_filleted\", \"elliptical\" or \"leaf\")"),
    ({"profile": "leaf", "length": "6 mm", "block_height": "0.1 mm"}, "notch_hinge.block_height: got '0.1 mm' (allowed a length (m, or a string with a unit), >= 0.0005 m, <= 1 m: the notch's end height)"),
])
def test_bad_parameters(params, message):
    with pytest.raises(InputError) as err:
        analyze(inputs.parse({"kind": "notch_hinge", "material": "steel", "thickness": "0.5 mm", "width": "2 mm",
                            **params}), n_modes=0)
    assert message in str(err.value)
