"""Fatigue: Goodman on a notch hinge's cycle against its closed-form stress; cycles, data and refusals."""

import math
import tomllib

import numpy as np
import pytest

from flexdesign import inputs
from flexdesign.analysis.analyze import analyze
from flexdesign.analysis.fatigue import goodman, signed_von_mises
from flexdesign.errors import InputError
from flexdesign.formulas import hinges
from flexdesign.materials import LIBRARY

R, T, B = 5e-3, 0.5e-3, 0.5e-3  # a narrow hinge: plane stress in the neck, as the beam formula assumes
SE, SUT = 159e6, 572e6  # 7075-T6: ASM's fatigue strength (5e8 cycles) and ultimate strength, written out here


def parse(text: str):
    return inputs.parse(tomllib.loads(text))


def hinge(cycle: str, loading: str):
    return parse(f"""
kind = "notch_hinge"
material = "al_7075_t6"
profile = "circular"
radius = "{R * 1e3} mm"
thickness = "{T * 1e3} mm"
width = "{B * 1e3} mm"
[analysis]
cycle = {cycle}
{loading}
""")


def closed_form_peak(moment):
    """The neck's peak bending stress: 6 M / (b t^2) times the circular notch's Kt = (1 + t / 2R)^(9/20)
    (Pilkey, Peterson's Stress Concentration Factors; Lobontiu, Compliant Mechanisms, eq. 2.60)."""
    return (1 + T / (2 * R)) ** 0.45 * 6 * moment / (B * T**2)


def goodman_closed_form(alternating, mean):
    return 1 / (alternating / SE + max(mean, 0.0) / SUT)


def test_goodman_and_signed_von_mises_by_hand():
    s = np.array([[100e6, 0, 0, 0, 0, 0], [-100e6, 0, 0, 0, 0, 0], [0, 0, 0, 0, 0, 50e6]])
    assert signed_von_mises(s) == pytest.approx([100e6, -100e6, math.sqrt(3) * 50e6])
    n = goodman(np.array([50e6, 50e6, 0.0]), np.array([100e6, -100e6, -10e6]), SE, SUT)
    assert n[0] == pytest.approx(1 / (50 / 159 + 100 / 572))
    assert n[1] == pytest.approx(159 / 50)  # a compressive mean earns nothing
    assert np.isinf(n[2])


def test_moment_cycle_matches_the_closed_form_goodman_line():
    # M from -0.5 to 1 times 4 mN*m: alternating 0.75 M, mean 0.25 M; the tension side's mean is tensile
    M = 0.004
    a = analyze(hinge("{min = -0.5, max = 1.0}", f'[[load]]\nreference = "tip"\nmoment = [0, 0, {M}]'), n_modes=0)
    f = a.results["fatigue"]
    peak = closed_form_peak(M)
    assert a.results["stress"]["max_von_mises_pa"] == pytest.approx(peak, rel=0.01)
    assert f["safety_factor"] == pytest.approx(goodman_closed_form(0.75 * peak, 0.25 * peak), rel=0.01)
    spot = f["hot_spots"][0]
    assert spot["mean_signed_von_mises_pa"] > 0 and spot["location_m"][1] < 0  # M about +z: tension at -y
    # the compression side is a hot spot of its own, its mean gets no credit: Se / sigma_a
    other = next(s for s in f["hot_spots"] if s["location_m"][1] > 0)
    assert other["safety_factor"] == pytest.approx(SE / other["alternating_von_mises_pa"], rel=1e-9)
    assert f["cycle"] == {"min": -0.5, "max": 1.0, "of": "the file's loads"}
    assert "warning" not in f  # 196 MPa: elastic, below 7075-T6's 503 MPa


def test_a_cycle_beyond_yield_says_goodman_does_not_hold():
    """Three times the moment: the neck's 590 MPa passes the 503 MPa yield (Langer's line), and the factor says so."""
    a = analyze(hinge("{min = 0.0, max = 1.0}", '[[load]]\nreference = "tip"\nmoment = [0, 0, 0.012]'), n_modes=0)
    assert "beyond the yield strength 503 MPa" in a.results["fatigue"]["warning"]


def test_rotation_about_a_mean_matches_the_closed_form():
    # the tip rotated between 0.25 and 1 of 0.02 rad (about a mean of 0.0125 rad, +- 0.0075 rad): the moment from
    # the exact 1-D integral's stiffness, which the FE of a narrow hinge is 3.6 % softer than (notch_hinge's text)
    theta = 0.02
    loading = ('[[fix]]\nregion = "base"\n[[fix]]\nreference = "tip"\ndofs = ["rz"]\n'
               f'displacement = ["{theta} rad"]')
    a = analyze(hinge("{min = 0.25, max = 1.0}", loading), n_modes=0)
    K = hinges.rotational_stiffness_exact(hinges.Profile("circular", R, T), B, LIBRARY["al_7075_t6"].youngs_modulus)
    peak = closed_form_peak(K * theta)
    expected = goodman_closed_form(0.375 * peak, 0.625 * peak)
    f = a.results["fatigue"]
    assert f["safety_factor"] == pytest.approx(expected, rel=0.05)
    # and exactly the Goodman line through the FE's own peak stress
    fe_peak = a.results["stress"]["max_von_mises_pa"]
    assert f["safety_factor"] == pytest.approx(goodman_closed_form(0.375 * fe_peak, 0.625 * fe_peak), rel=2e-3)


def test_full_stroke_of_a_loaded_part_is_applied_and_removed():
    a = analyze(hinge('"full_stroke"', '[[load]]\nreference = "tip"\nmoment = [0, 0, 0.004]'), n_modes=0)
    f = a.results["fatigue"]
    peak = a.results["stress"]["max_von_mises_pa"]
    assert f["cycle"]["min"] == 0 and f["cycle"]["max"] == 1
    assert f["safety_factor"] == pytest.approx(goodman_closed_form(peak / 2, peak / 2), rel=2e-3)
    assert a.results["material"]["endurance_limit_pa"] == SE


def test_no_data_and_no_load_say_so():
    unloaded = analyze(hinge('"full_stroke"', ""), n_modes=0).results["fatigue"]
    assert unloaded["safety_factor"] is None and "no load case" in unloaded["reason"]
    spec = parse("""
kind = "box"
length = "40 mm"
width = "4 mm"
height = "4 mm"
[material]
E = "200 GPa"
nu = 0.3
density = "7800 kg/m^3"
[[fix]]
region = "xmin"
[[load]]
region = "xmax"
force = ["0 N", "0 N", "10 N"]
""")
    f = analyze(spec, n_modes=0).results["fatigue"]
    assert f["safety_factor"] is None and "endurance_limit" in f["reason"]


@pytest.mark.parametrize("cycle, message", [
    ("{min = 1.0, max = 0.5}", "is not below max"),
    ("{min = 0, max = 20}", "analysis.cycle.max"),
    ('"half"', "analysis.cycle"),
    ("{min = 0}", "analysis.cycle"),
])
def test_bad_cycles_are_refused_naming_the_key(cycle, message):
    with pytest.raises(InputError, match=message):
        hinge(cycle, "")


def test_every_library_material_has_sourced_fatigue_and_expansion_data():
    for m in LIBRARY.values():
        assert m.endurance_limit < m.ultimate_strength and m.endurance_cycles >= 1e6
        assert m.fatigue_source and 5e-6 < m.thermal_expansion < 30e-6
        assert m.yield_strength <= m.ultimate_strength
