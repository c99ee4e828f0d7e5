"""Actuators as parts of a stage (flexdesign/drives.py): the [actuator] table, the limits a drive's springs
must reach, the monolithic model against the superelements with the same drives, and the ROM's inputs."""

import numpy as np
import pytest

from flexdesign import inputs
from flexdesign.analysis.analyze import analyze
from flexdesign.drives import DRIVES
from flexdesign.errors import InputError
from flexdesign.rom.build import build_rom

from test_stage_kinds import SMALL_STAGE

STAGE = {**SMALL_STAGE, "mesh": {"size": "1.5 mm"}}


def results(actuator=None, method=None, n_modes=3, **extra):
    data = {**STAGE, **extra, **({"actuator": actuator} if actuator else {})}
    return analyze(inputs.parse(data), n_modes=n_modes, method=method).results


def test_the_actuator_table_takes_the_types_numbers_and_overrides():
    d = inputs.parse({**STAGE, "actuator": {"type": "walking_piezo"}}).drive
    assert d == DRIVES["walking_piezo"]
    d = inputs.parse({**STAGE, "actuator": {"type": "walking_piezo", "lateral_stiffness": "5 N/um",
                                          "roll_stiffness": "3 N*m/rad"}}).drive
    assert d.lateral == (5e6, 5e6) and d.rotational == (3.0, 1500.0, 1500.0) and d.axial == 100e6
    with pytest.raises(InputError, match=r"actuator.type: .*allowed.*walking_piezo"):
        inputs.parse({**STAGE, "actuator": {"type": "voice_coil"}})
    with pytest.raises(InputError, match=r"actuator.axial_stiffness: .*> 0"):
        inputs.parse({**STAGE, "actuator": {"type": "piezo_stack", "axial_stiffness": "-1 N/um"}})
    with pytest.raises(InputError, match=r"actuator.axial_stiffness: .*stiffness"):
        inputs.parse({**STAGE, "actuator": {"type": "piezo_stack", "axial_stiffness": "1 mm"}})


@pytest.fixture(scope="module")
def port_models():
    stiff = {"type": "walking_piezo", "axial_stiffness": "1e9 N/um", "lateral_stiffness": "1e9 N/um",
             "tilt_stiffness": "1e9 N*m/rad", "roll_stiffness": "1e9 N*m/rad"}
    return {name: results(act) for name, act in
            (("default", None), ("pusher", {"type": "pusher"}), ("rigid", {"type": "rigid"}), ("stiff", stiff),
             ("walking_piezo", {"type": "walking_piezo"}))}


def test_drive_limits(port_models):
    """A pusher is the kind's port (push axis held, the rest free); a drive stiff in every DOF is the port held
    in every DOF; the walking piezo's guidance lies between the two, and the stroke it passes on with it."""
    J = {k: np.array(r["J"]) for k, r in port_models.items()}
    assert np.abs(J["pusher"] - J["default"]).max() == 0.0
    assert np.abs(J["stiff"] - J["rigid"]).max() < 1e-5 * np.abs(J["rigid"]).max()
    diagonal = {k: -J[k][0, 0] for k in J}
    assert diagonal["pusher"] < diagonal["walking_piezo"] < diagonal["rigid"]
    # the drive's record in results.json
    port = port_models["walking_piezo"]["ports"]["actuator1"]
    assert port["actuator"]["type"] == "walking_piezo" and port["actuator"]["axial_stiffness_n_per_m"] == 100e6
    # a unit rod stroke through the series spring: the port moves less than the rod (the spring gives)
    assert 0 < port["port_displacement_per_stroke"] < 1


def test_a_drives_series_spring_is_what_a_rigid_port_would_see_through_it(port_models):
    """With only the series spring k (guidance stiff), the stroke the port passes on is k / (k + k_port),
    k_port the stage's stiffness at a rigidly held port: the driven-port force per unit stroke."""
    rigid = port_models["rigid"]["ports"]["actuator1"]
    k_port = rigid["force_per_stroke_n_per_m"]
    k = 100e6
    stiff = results({"type": "walking_piezo", "lateral_stiffness": "1e9 N/um", "tilt_stiffness": "1e9 N*m/rad",
                     "roll_stiffness": "1e9 N*m/rad"})["ports"]["actuator1"]
    assert stiff["port_displacement_per_stroke"] == pytest.approx(k / (k + k_port), rel=1e-4)


@pytest.mark.slow  # 25-45 s: superelements against the monolithic model are also tested in test_superelements
def test_drives_from_superelements_match_the_monolithic_model(port_models):
    se = port_models["walking_piezo"]
    full = results({"type": "walking_piezo"}, method="full")
    for key in ("J", "platform_stiffness"):
        a, b = np.array(se[key], float), np.array(full[key], float)
        assert np.abs(a - b).max() < 1e-7 * np.abs(b).max(), key
    fa = [m["frequency_hz"] for m in se["modes"]]
    fb = [m["frequency_hz"] for m in full["modes"]]
    assert np.allclose(fa, fb, rtol=1e-3)


def test_the_rom_drives_its_ports_through_the_drives_springs(port_models):
    s = inputs.parse({**STAGE, "actuator": {"type": "walking_piezo"}})
    rom = build_rom(s, {"inputs": "displacement", "cutoff": "10 kHz"})
    assert rom.info["actuator_stiffness_n_per_m"] == 100e6 and rom.info["drives"]["actuator1"]["type"] == "walking_piezo"
    sensors = [rom.output_names.index(n) for n in ("S1", "S2", "S3")]
    J = np.array(port_models["walking_piezo"]["J"])
    assert np.abs(rom.dc_gain()[sensors] - J).max() < 1e-7 * np.abs(J).max()
    assert rom.info["checks"]["static_gain_relative_error"] < 1e-8
    with pytest.raises(InputError, match=r"rom.actuator_stiffness: .*drives"):
        build_rom(s, {"inputs": "displacement", "actuator_stiffness": "100 N/um", "cutoff": "10 kHz"})
    with pytest.raises(InputError, match=r"rom.actuator_stiffness: missing"):
        build_rom(inputs.parse(STAGE), {"inputs": "displacement", "cutoff": "10 kHz"})


def test_a_misaligned_actuator_pushes_along_its_own_axis():
    """A drive holding every port DOF moves the port by one unit along its (turned) push axis, so the J column
    at +a and -a averages to cos(a) times the aligned one exactly - and the other columns do not change."""
    a = 0.05
    rigid = {"type": "rigid"}
    J0, Jp, Jm = (np.array(results(rigid, n_modes=0, actuator1={"misalignment": [f"{s * a} rad", "0 rad"]})["J"])
                  for s in (0, 1, -1))
    np.testing.assert_allclose((Jp[:, 0] + Jm[:, 0]) / 2, np.cos(a) * J0[:, 0], rtol=1e-7, atol=1e-10)
    assert np.abs(Jp[:, 0] - J0[:, 0]).max() > 1e-3 * np.abs(J0).max()  # the turn is seen
    np.testing.assert_allclose(Jp[:, 1:], J0[:, 1:], rtol=1e-7, atol=1e-10)


@pytest.mark.slow  # ~15-25 s: make benchmark runs it
def test_misalignment_and_guidance_scatter_agree_between_superelements_and_the_full_model():
    extra = {"actuator1": {"misalignment": ["0.02 rad", "-0.01 rad"], "guidance_scale": 0.5},
             "actuator2": {"guidance_scale": 2.0}}
    se = results({"type": "walking_piezo"}, n_modes=0, **extra)
    full = results({"type": "walking_piezo"}, method="full", n_modes=0, **extra)
    J, Jf = np.array(se["J"]), np.array(full["J"])
    np.testing.assert_allclose(J, Jf, rtol=1e-6, atol=1e-9 * np.abs(Jf).max())
    # scaling every drive's guidance by 2 is the [actuator] table with doubled guidance numbers
    doubled = results({"type": "walking_piezo", "lateral_stiffness": "100 N/um", "tilt_stiffness": "3000 N*m/rad",
                       "roll_stiffness": "40 N*m/rad"}, n_modes=0)
    scaled = results({"type": "walking_piezo"}, n_modes=0,
                     **{f"actuator{i}": {"guidance_scale": 2.0} for i in (1, 2, 3)})
    np.testing.assert_allclose(np.array(scaled["J"]), np.array(doubled["J"]), rtol=1e-10)
    from flexdesign import geometry

    with pytest.raises(InputError, match=r"actuator1.misalignment: .*<= 0.1"):
        geometry.layout(inputs.parse({**STAGE, "actuator1": {"misalignment": ["1 rad", "0 rad"]}}))
