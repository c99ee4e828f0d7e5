"""Closed-loop simulator: exact discretisation, the SMC error bound, the paper's step, the CLI."""

import json

import numpy as np
import pytest
from scipy.signal import cont2discrete

from flexdesign.cli import main
from flexdesign.errors import InputError
from flexdesign.sim.build import build
from flexdesign.inputs import simulation as simspec
from flexdesign.sim.controllers import ActuatorSpace, SlidingMode
from flexdesign.sim.estimators import VelocityEstimator
from flexdesign.sim.loop import run
from flexdesign.sim.sensors import CapacitiveSensors
from flexdesign.reference_data import li2021_j, m_s2p
from flexdesign.sim.plants import Li2021Nominal, WalkingPiezoActuators
from flexdesign.sim.trajectories import Steps

MINIMAL = """plant = "li2021"
duration = "0.5 s"
servo_period = "0.2 ms"
seed = 1
[controller]
type = "smc"
velocity = "backward_difference"
[sensors]
noise_pv = "11 nm"
[disturbance]
type = "none"
[trajectory]
type = "step"
start = ["0 um", "0 urad", "0 urad"]
target = ["2 um", "0 urad", "0 urad"]
at = "0.01 s"
"""


def test_zero_order_hold_matches_scipy():
    act = WalkingPiezoActuators()
    Ad, Bu, Bd = act.discretise(2e-4)
    A = np.array([[0.0, 1.0], [0.0, -1 / act.T_a]])
    B = np.array([[0.0, 0.0], [act.k_a / act.T_a, 1.0]])
    Ad2, Bd2, *_ = cont2discrete((A, B, np.eye(2), np.zeros((2, 2))), 2e-4, method="zoh")
    np.testing.assert_allclose(Ad, Ad2, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(np.hstack([Bu, Bd]), Bd2, rtol=1e-12, atol=1e-18)


def test_paper_matrices():
    M = m_s2p(173.75e-3)
    np.testing.assert_allclose(M[1], [-3.836930, 1.918465, 1.918465], atol=5e-7)  # urad/um, section 4.1
    np.testing.assert_allclose(M[2], [0.0, -3.322879, 3.322879], atol=5e-7)
    np.testing.assert_allclose(sorted(np.linalg.eigvals(li2021_j()).real), [-0.38816, -0.38816, 0.4], atol=1e-5)


def test_smc_error_stays_inside_eq24_bound_in_an_ideal_loop():
    """Continuous-like loop (1 us steps, true velocity, exact model) with |d| <= delta: after the
    reaching phase |e| <= (1/lambda) sqrt((beta + delta) xi eta / gamma) = 43 nm (eq. 24)."""
    plant = Li2021Nominal.paper()
    law = SlidingMode()
    ctrl = ActuatorSpace(law, VelocityEstimator("true", 1e-6, 3), plant.J, plant.M_S2P)
    delta = law.delta * 1e-6  # m/s^2
    traj = Steps(start=np.zeros(3), times=[0.001], targets=[np.array([1e-6, 0.0, 0.0])])
    tr = run(plant, ctrl, traj, 0.08, 1e-6, sensors=CapacitiveSensors(1e-6),
             disturbance=lambda t: 0.95 * delta * np.sign(np.sin(2 * np.pi * 50 * t + np.array([0, 2, 4]))))
    target_x = np.linalg.solve(plant.M_S2P @ plant.J, [1e-6, 0, 0])
    e = np.abs(tr.actuator - target_x)[tr.t > 0.05]
    bound = law.error_bound()
    assert e.max() <= bound
    assert e.max() > 0.05 * bound  # the disturbance does push the error: the check is not vacuous


def test_paper_step_on_the_nominal_plant(write_toml, tmp_path, capsys):
    path = write_toml(MINIMAL + '[claims]\nsettling_time = "0.2 s"\n', name="step.toml")
    assert main(["simulate", str(path), "--out", str(tmp_path / "run")]) == 0
    m = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert 0 < m["settling_time_s"]["z"] < 0.2 and m["claim_met"]["settling_time"]
    assert m["settling_time_s"]["rx"] is None and m["band"]["z"] == pytest.approx(0.04e-6)
    for key in ("steady_state_peak_error", "steady_state_peak_error_measured", "peak_command", "chattering"):
        assert key in m
    header = (tmp_path / "run" / "trace.csv").read_text().splitlines()[0]
    assert header.startswith("t_s,ref_z_m") and (tmp_path / "run" / "pose.png").stat().st_size > 10_000


@pytest.mark.parametrize("change,message", [
    ('servo_period = "1 s"', "servo_period: 1 s is not shorter than the duration"),
    ('plant = "other"', "plant: got 'other' \\(allowed a built-in plant \\[.li2021., .xiao_3puu.\\] or a ROM file"),
    ('decoupling = "ideal"', "decoupling: got 'ideal' \\(allowed \"plant\" or \"paper\"\\)"),
    ('seed = "fast"', "seed: expected a whole number, got 'fast'"),
])
def test_bad_simulation_files(change, message):
    key = change.split(" = ")[0]
    lines = MINIMAL.splitlines()
    text = "\n".join(change if line.startswith(key + " =") else line for line in lines)
    if not any(line.startswith(key + " =") for line in lines):
        text = change + "\n" + text
    with pytest.raises(InputError, match=message):
        import tomllib
        simspec.parse(tomllib.loads(text))


def test_negative_noise_refused():
    import tomllib
    with pytest.raises(InputError, match=r"sensors.noise_pv: got '-1 nm' \(allowed a length \(m, or a string with a unit\), >= 0 m\)"):
        simspec.parse(tomllib.loads(MINIMAL.replace('"11 nm"', '"-1 nm"')))


def test_pid_notch_removes_its_frequency_and_passes_dc():
    """The PID's notch (scipy.signal.iirnotch) on a sine at the notch frequency: the output dies out;
    at DC it is the plain gain."""
    from flexdesign.sim.controllers import PID

    dt, f0 = 2e-4, 175.0
    pid = PID(kp=1.0, dt=dt, notches=((f0, 5.0),))
    t = np.arange(20000) * dt
    out = np.array([pid.command(np.array([np.sin(2 * np.pi * f0 * tk)]), 0, 0, np.zeros(1), 0)[0] for tk in t])
    assert np.abs(out[-2000:]).max() < 1e-3
    dc = PID(kp=2.0, dt=dt, notches=((f0, 5.0),))
    assert [dc.command(np.ones(1), 0, 0, np.zeros(1), 0)[0] for _ in range(5000)][-1] == pytest.approx(2.0, rel=1e-6)


def test_sensor_bandwidth_lags_a_step_like_a_first_order_filter():
    from flexdesign.sim.sensors import CapacitiveSensors

    dt, fc = 2e-4, 100.0
    s = CapacitiveSensors(dt, bandwidth_hz=fc)
    s.read(np.zeros(3))
    y = [s.read(np.ones(3))[0] for _ in range(10)]
    tau = 1 / (2 * np.pi * fc)
    assert y[-1] == pytest.approx(1 - np.exp(-10 * dt / tau), rel=1e-12)


@pytest.mark.parametrize("velocity", ["backward_difference", "lowpass", "kalman", "true"])
def test_compiled_loop_is_the_python_loop(velocity):
    """The numba kernel against the Python loop (itself checked against python-control's ZOH and the
    eq. 24 bound) with every option on: noise, sensor bandwidth, delay, saturation, a disturbance."""
    from flexdesign.sim import loop

    s = simspec.parse({"plant": "li2021", "duration": "0.1 s", "controller": {"velocity": velocity, "delay_samples": 1},
                       "sensors": {"noise_pv": "11 nm", "bandwidth": "2 kHz", "quantization": "0.1 nm"},
                       "actuators": {"max_speed": "0.5 mm/s", "dead_zone": 0.02},
                       "disturbance": {"type": "sine", "amplitude": "1e-3 m/s^2", "frequency": "20 Hz"},
                       "trajectory": {"type": "step", "target": ["20 um", "1 urad", "0 urad"], "at": "0.01 s"}})
    e = build(s)
    compiled = loop.run(e.plant, e.controller, e.trajectory, sensors=e.sensors, **e.run_options)
    assert np.abs(compiled.actuator_speed).max() == pytest.approx(0.5e-3, rel=0.01)  # the limit binds

    class Calls:  # a trajectory without sample(): the Python loop
        stepped_axes = e.trajectory.stepped_axes

        def at(self, t):
            return e.trajectory.at(t)

    e = build(s)
    python = loop.run(e.plant, e.controller, Calls(), sensors=e.sensors, **e.run_options)
    assert (compiled.info["loop"], python.info["loop"]) == ("compiled (numba)", "python")
    for a, b in ((compiled.pose, python.pose), (compiled.command, python.command),
                 (compiled.pose_measured, python.pose_measured), (compiled.actuator, python.actuator)):
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-12 * np.abs(b).max())


def test_walking_gait_ripple_and_dead_zone():
    """The rods carry ripple sin(2 pi x / step) on the smooth position (the sensors see J of it), and a
    command inside the dead zone moves nothing."""
    act = WalkingPiezoActuators(ripple=20e-9, step_length=3e-6, dead_zone=0.05)
    plant = Li2021Nominal(J=np.eye(3), M_S2P=np.eye(3), actuators=act)
    x = np.zeros(6)
    x[0::2] = [0.75e-6, 1.5e-6, 2.0e-6]
    np.testing.assert_allclose(plant.sensors(x) - x[0::2], 20e-9 * np.sin(2 * np.pi * x[0::2] / 3e-6), atol=1e-18)
    assert plant.linear is False
    np.testing.assert_array_equal(act.saturate(np.array([0.04, -0.04, 0.3])), [0.0, 0.0, 0.25])


def test_a_duration_beyond_the_memory_is_refused_before_it_runs(tmp_path, capsys):
    """duration = 1e9 s at 0.2 ms: 5e12 servo periods would need ~0.8 PB of trace - one line naming the
    duration and both memory figures, nothing allocated, nothing written."""
    import re
    import time
    from pathlib import Path

    text = (Path(__file__).parent.parent / "examples" / "li2021_step_1.toml").read_text()
    path = tmp_path / "long.toml"
    path.write_text(re.sub(r'duration = "[^"]*"', 'duration = "1e9 s"', text))
    t0 = time.perf_counter()
    code = main(["simulate", str(path), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and time.perf_counter() - t0 < 10
    assert len(err.splitlines()) == 1 and re.match(r"flexdesign: error: duration: .*needs about .* GB.* free", err), err
    assert not (tmp_path / "out").exists()


def test_each_controller_is_one_entry_and_refuses_another_ones_keys():
    """A controller type's keys (spec.simulation.CONTROLLER_KEYS) and its builder (sim.build.CONTROLLER_BUILDERS)
    are one entry each; a gain of another type (a PID's kp on the SMC) was silently ignored, now refused."""
    from flexdesign.errors import InputError
    from flexdesign.sim.build import CONTROLLER_BUILDERS, build
    from flexdesign.inputs import simulation as simspec

    assert set(CONTROLLER_BUILDERS) == set(simspec.CONTROLLER_KEYS) == set(simspec.CONTROLLERS)
    data = {"plant": "li2021", "duration": "0.05 s", "controller": {"type": "smc", "kp": 3.0},
            "trajectory": {"type": "step", "target": ["1 um", "0 urad", "0 urad"]}}
    with pytest.raises(InputError, match=r"controller.kp: a key of pid, but this controller is smc"):
        build(simspec.parse(data))
    build(simspec.parse({**data, "controller": {"type": "smc", "gamma": 100.0}}))
