"""The FE plant in the loop: a stage's ROM driven by walking piezo actuators, checked against
python-control's own simulation of the same interconnection, and the study pipeline (analyze ->
ROM -> simulations) that the main job runs."""

import json
import tomllib

import numpy as np
import pytest

from flexdesign.cli import main
from flexdesign.rom.model import load
from flexdesign.sim.plants import FEPlant, WalkingPiezoActuators

from test_stage_kinds import SMALL_STAGE, toml_text

STAGE = {**SMALL_STAGE, "mesh": {"size": "1.2 mm"}}


@pytest.fixture(scope="module")
def study_point(tmp_path_factory):
    """The pipeline study of the small stage: analyze -> ROM (from the same factorisation) -> the Li step."""
    tmp_path = tmp_path_factory.mktemp("pipeline")
    (tmp_path / "stage.toml").write_text(toml_text(STAGE))
    sim = tomllib.loads(open("examples/li2021_step_1.toml").read())
    sim["duration"] = "0.25 s"
    (tmp_path / "step.toml").write_text(toml_text(sim))
    (tmp_path / "study.toml").write_text("""base = "stage.toml"
[analysis]
modes = 4
[rom]
modes = 6
inputs = "displacement"
actuator_stiffness = "20 N/um"
[simulate]
step = "step.toml"
[outputs]
f1 = "modes.0.frequency_hz"
rom_error = "rom.checks.static_gain_relative_error"
settling = "metrics.step.settling_time_s.z"
error_z = "metrics.step.steady_state_peak_error.z"
[report]
paper = { settling = 0.2 }
""")
    assert main(["study", str(tmp_path / "study.toml"), "--out", str(tmp_path / "out")]) == 0
    import csv
    rows = list(csv.DictReader(open(tmp_path / "out" / "results.csv")))
    return tmp_path / "out", rows


@pytest.fixture(scope="module")
def stage_rom(study_point):
    out, rows = study_point
    return load(out / "points" / rows[0]["key"] / "rom.npz")


def test_stage_rom_carries_the_sensor_layout_and_is_exact(stage_rom):
    rom = stage_rom
    assert rom.info["checks"]["static_gain_relative_error"] < 1e-8
    assert rom.info["pose_outputs"] == ["platform.z", "platform.rx", "platform.ry"]
    M = np.array(rom.info["M_S2P"])
    # the sensors see the platform's rigid motion: M_S2P . (sensor gains) = the platform pose, statically
    G = rom.dc_gain()
    S = G[[rom.output_names.index(n) for n in rom.info["sensor_outputs"]]]
    P = G[[rom.output_names.index(n) for n in rom.info["pose_outputs"]]]
    np.testing.assert_allclose(M @ S, P, rtol=1e-6, atol=1e-9 * np.abs(P).max())


def test_fe_plant_discretisation_matches_python_control(stage_rom):
    """Open loop: speed commands through the actuators into the ROM; the plant's exact ZOH steps against
    python-control's: the continuous interconnection (control.series of the actuator and ROM systems),
    discretised by control.c2d and run by forced_response; sensor outputs."""
    import control

    act = WalkingPiezoActuators()
    plant = FEPlant(stage_rom, act)
    dt, n = 2e-4, 200
    rng = np.random.default_rng(3)
    u = rng.uniform(-0.01, 0.01, (n, 3))
    Ad, Bu, _ = plant.discretise(dt)
    x = np.zeros(Ad.shape[0])
    ours = []
    for k in range(n):
        ours.append(plant.sensors(x))
        x = Ad @ x + Bu @ u[k]
    one = control.tf2ss(control.tf([act.k_a], [act.T_a, 1.0, 0.0]))  # x / u = k_a / (s (T_a s + 1))
    actuators = control.append(one, one, one)
    rom = stage_rom.to_control()
    sensors = [rom.output_labels.index(n) for n in stage_rom.info["sensor_outputs"]]
    loop = control.series(actuators, rom[sensors, :])
    t = np.arange(n) * dt
    discrete = control.c2d(loop, dt, method="zoh")  # python-control's (scipy's) own ZOH
    theirs = control.forced_response(discrete, t, u.T).outputs.T
    scale = np.abs(theirs).max()
    assert scale > 0
    np.testing.assert_allclose(np.array(ours), theirs, atol=1e-7 * scale)


def test_pipeline_study_runs_the_li_step_on_the_rom(study_point):
    out, rows = study_point
    assert len(rows) == 1 and rows[0]["status"] == "ok"
    assert float(rows[0]["rom_error"]) < 1e-8
    assert 0 < float(rows[0]["settling"]) < 0.2  # the paper's SMC settles the 2 um step on the FE plant
    folder = out / "points" / rows[0]["key"]
    m = json.loads((folder / "sims" / "step" / "metrics.json").read_text())
    assert m["simulation"]["plant"] == "rom.npz"
    report = (out / "report.md").read_text()
    assert "flexdesign beside the paper" in report and "Simulation `step` on the ROM" in report
    assert "<table" in (out / "report.html").read_text()


def test_port_force_disturbance_is_the_rod_displaced_through_the_spring(stage_rom):
    """A constant force F at port 1 (actuators holding still): the sensors settle at J[:, 0] F / k_a."""
    plant = FEPlant(stage_rom, WalkingPiezoActuators(), disturbance_input="port_force")
    Ad, Bu, Bd = plant.discretise(2e-4)
    x = np.zeros(Ad.shape[0])
    F = np.array([2.0, 0.0, 0.0])  # N
    for _ in range(5000):  # 1 s: the 2 % damped modes ring down
        x = Ad @ x + Bd @ F
    k_a = stage_rom.info["actuator_stiffness_n_per_m"]
    np.testing.assert_allclose(plant.sensors(x), plant.J[:, 0] * F[0] / k_a, rtol=1e-6,
                               atol=1e-6 * np.abs(plant.J[:, 0]).max() * F[0] / k_a)


def test_piezo_stacks_on_the_fe_plant(stage_rom, tmp_path):
    """Voltages held on three stacks (no hysteresis): the sensors settle at J gain V (the stack is the
    ROM's series spring, its free stroke gain V the rod); with hysteresis the same voltage gives less
    (the loading curve), and a PID through the CLI brings a 1 um step in."""
    from flexdesign.sim.actuators import BoucWen, PiezoStackActuators
    from flexdesign.sim.plants import FEPiezoPlant

    V = np.array([10.0, 20.0, -5.0])
    for bw, check in ((BoucWen(), "exact"), (BoucWen(A=0.3, beta=0.02, gamma=0.01), "less")):
        plant = FEPiezoPlant(stage_rom, PiezoStackActuators(gain=0.15e-6, hysteresis=bw))
        plant.discretise(2e-4)
        x = plant.initial_state(np.zeros(3))
        for k in range(5000):
            x = plant.step(x, V * min(1.0, k / 100), np.zeros(3))  # ramped in: the hysteresis sees a path
        expected = plant.J @ (0.15e-6 * V)
        if check == "exact":
            np.testing.assert_allclose(plant.sensors(x), expected, rtol=1e-6)
        else:
            assert np.linalg.norm(plant.sensors(x)) < 0.95 * np.linalg.norm(expected)
    stage_rom.save(tmp_path / "rom.npz")
    (tmp_path / "pid.toml").write_text("""plant = "rom.npz"
duration = "0.3 s"
[actuators]
type = "piezo_stack"
gain = "0.15 um/V"
hysteresis = {A = 0.3, beta = 0.02, gamma = 0.01}
[controller]
type = "pid"
kp = 1e5
ki = 4e8
velocity = "lowpass"
[trajectory]
type = "step"
target = ["1 um", "0 urad", "0 urad"]
at = "0.02 s"
""")
    assert main(["simulate", str(tmp_path / "pid.toml"), "--out", str(tmp_path / "out")]) == 0
    m = json.loads((tmp_path / "out" / "metrics.json").read_text())
    # integral-dominated: the stage's 2 % damped modes put a 25x resonance peak into a proportional loop
    assert m["settling_time_s"]["z"] < 0.15 and m["steady_state_peak_error"]["z"] < 2e-9


def test_gait_ripple_displaces_the_rods_on_the_fe_plant(stage_rom):
    """Actuators held at x (no command): the structure settles on the rods' rippled positions."""
    act = WalkingPiezoActuators(ripple=30e-9, step_length=3e-6)
    plant = FEPlant(stage_rom, act)
    assert plant.stepped
    plant.discretise(2e-4)
    pose = np.array([1e-6, 0.0, 0.0])
    x = plant.initial_state(pose)
    smooth = x[0:6:2].copy()
    for _ in range(5000):
        x = plant.step(x, np.zeros(3), np.zeros(3))
    np.testing.assert_allclose(plant.sensors(x), plant.J @ act.rod(smooth), rtol=1e-6)


@pytest.mark.slow  # 67 s, the suite's longest: make benchmark runs it (the tuner itself: test_closed_loop_design)
def test_a_study_tunes_each_points_controller_for_its_rom(study_point, tmp_path):
    """[simulate] tune = true on the same point: its metrics are the tuned loop's, the paper's gains' beside them
    in tune.metrics_before, the margins met, the tuned file in the point's tune folder."""
    out, _ = study_point
    study = (out.parent / "study.toml").read_text().replace('step = "step.toml"',
                                                            'step = "step.toml"\ntune = true\ntune_evaluations = 12')
    study = study.replace('[outputs]', '[outputs]\nmodulus = "tune.margins.modulus"\n'
                          'paper_error_z = "tune.metrics_before.step.steady_state_peak_error.z"')
    (out.parent / "tuned.toml").write_text(study)
    assert main(["study", str(out.parent / "tuned.toml"), "--out", str(tmp_path / "tuned")]) == 0
    import csv
    row = next(csv.DictReader(open(tmp_path / "tuned" / "results.csv")))
    assert float(row["modulus"]) >= 0.5
    assert float(row["error_z"]) < float(row["paper_error_z"])
    folder = tmp_path / "tuned" / "points" / row["key"]
    assert (folder / "tune" / "step.toml").is_file()
    tuned = json.loads((folder / "results.json").read_text())
    assert tuned["metrics"]["step"]["steady_state_peak_error"]["z"] == pytest.approx(float(row["error_z"]))
