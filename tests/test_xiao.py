"""The Xiao & Li 3-PUU loop: voice-coil plant, finite-time polynomial, terminal sliding mode, contours."""

import numpy as np
import pytest

from flexdesign.cli import main
from flexdesign.errors import InputError
from flexdesign.sim.actuators import BoucWen, VoiceCoilActuators
from flexdesign.sim.controllers import FiniteTimePolynomial, OpenLoop, TaskSpace, TerminalSlidingMode
from flexdesign.sim.estimators import DisturbanceObserver
from flexdesign.sim.experiment import simulate
from flexdesign.sim.loop import run
from flexdesign.sim.plants import Xiao3PUUNominal
from flexdesign.sim.sensors import CapacitiveSensors
from flexdesign.sim.trajectories import Helix
from flexdesign.inputs import simulation as simspec


def test_constant_voltage_settles_on_ohms_law_and_hookes_law():
    """V held: i = V / R, F = k_f i along the limbs, q = K^-1 B F (the back-EMF dies with the motion)."""
    plant = Xiao3PUUNominal.paper()
    plant.discretise(2e-4)
    x = plant.initial_state(np.zeros(3))
    V = np.array([1.0, -0.5, 0.25])
    for _ in range(40000):  # 8 s: the 1 % damped modes ring down
        x = plant.step(x, V, np.zeros(3))
    act = plant.actuators
    i = V / act.resistance
    assert plant.currents(x) == pytest.approx(i, rel=1e-9)
    assert plant.pose(x) == pytest.approx(np.linalg.solve(plant.K, plant.B @ (act.k_f * i)), rel=1e-4)


def test_finite_time_polynomial_meets_its_boundary_conditions():
    rng = np.random.default_rng(3)
    e0 = rng.normal(size=(4, 3))
    p = FiniteTimePolynomial(e0, 7.0)
    assert p.derivatives(0.0) == pytest.approx(e0, abs=1e-12)
    assert np.abs(p.derivatives(7.0)).max() < 1e-9 * np.abs(e0).max() * 7.0**3
    h = 1e-5  # p' is the derivative of p
    assert (p.derivatives(3.0 + h)[0] - p.derivatives(3.0 - h)[0]) / (2 * h) == pytest.approx(p.derivatives(3.0)[1],
                                                                                             rel=1e-6)


def _helix(period=1.0):
    return Helix(centre=np.zeros(3), radius=50e-6, period=period, rise=20e-6)


def test_ideal_terminal_sliding_mode_follows_p_to_zero_at_T():
    """True states, no noise, no hysteresis: sigma stays ~0, so the error is p(t) and vanishes at T."""
    plant = Xiao3PUUNominal.paper()
    controller = TerminalSlidingMode(Xiao3PUUNominal.paper(), T=0.3)
    loop = TaskSpace(controller, DisturbanceObserver(controller.model, 2e-4, 0.0), "true")
    trace = run(plant, loop, _helix(), duration=0.6, dt=2e-4, sensors=CapacitiveSensors(2e-4), start="rest")
    e = trace.pose - trace.reference
    p = np.array([controller.polynomial.derivatives(t)[0] for t in trace.t])
    assert np.abs(e[0]).max() == pytest.approx(50e-6, rel=1e-6)  # starts at rest, 50 um off the helix
    assert np.abs(e - p).max() < 0.02 * 50e-6  # follows p(t)
    assert np.abs(e[trace.t > 0.3]).max() < 1e-8  # and is gone after T (to 2e-4: the 5 kHz ZOH, the boundary layer)


def test_open_loop_error_comes_from_the_hysteresis():
    plant = Xiao3PUUNominal.paper()
    clean = run(plant, OpenLoop(plant), _helix(), duration=1.0, dt=2e-4, sensors=CapacitiveSensors(2e-4))
    # the nominal inverse model is the plant: what is left is the ZOH's half-sample lag, |v| dt / 2
    speed = np.hypot(2 * np.pi * 50e-6 / 1.0, 20e-6)
    error = np.linalg.norm(clean.pose - clean.reference, axis=1)
    assert error[-1] == pytest.approx(speed * 2e-4 / 2, rel=0.02)  # once the start's small transient is gone
    assert error.max() < 2 * speed * 2e-4 / 2
    hysteretic = Xiao3PUUNominal.paper(VoiceCoilActuators(hysteresis=BoucWen(A=0.3, beta=0.5, gamma=0.1667)))
    worse = run(hysteretic, OpenLoop(plant), _helix(), duration=1.0, dt=2e-4, sensors=CapacitiveSensors(2e-4))
    assert np.abs(worse.pose - worse.reference).max() > 1e-6


def test_helix_example_runs_through_the_cli(tmp_path):
    data = simspec.load("examples/xiao_helix_tsmc.toml")
    assert data.plant == "xiao_3puu" and data.controller.type == "tsmc"
    sim = tmp_path / "short.toml"
    sim.write_text(open("examples/xiao_helix_tsmc.toml").read().replace('duration = "20 s"', 'duration = "1 s"')
                   .replace('T = "10 s"', 'T = "0.5 s"').replace('"9.9 s", "10 s", "20 s"', '"0.5 s", "1 s"')
                   .replace('["9.9 s", "10 s"]', '["0.45 s", "0.5 s"]').replace('["10 s", "20 s"]', '["0.5 s", "1 s"]')
                   .replace('radius = "500 um"', 'radius = "50 um"').replace('height = "400 um"', 'height = "40 um"'))
    assert main(["simulate", str(sim), "--out", str(tmp_path / "out")]) == 0
    import json
    m = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert set(m["claim_met"]) == {"at 10 s (9.9-10 s)", "10-20 s"}
    assert m["max_tracking_error"]["0.5-1 s"] < 1e-6
    assert (tmp_path / "out" / "contour.png").is_file()


def test_csv_trajectory_matches_the_sine_it_samples(tmp_path):
    """A sine written to CSV and read back (cubic spline) drives the Li loop as the sine itself does."""
    t = np.linspace(0, 0.2, 2001)
    z = 1e-6 * np.sin(2 * np.pi * 10 * t)
    np.savetxt(tmp_path / "ref.csv", np.column_stack([t, z, 0 * t, 0 * t]), delimiter=",", header="t,z,rx,ry",
               comments="")
    base = {"plant": "li2021", "duration": "0.2 s", "controller": {"velocity": "true"}, "windows": ["0 s", "0.2 s"]}
    a = simulate(simspec.parse({**base, "trajectory": {"type": "csv", "file": "ref.csv"}}, source_dir=tmp_path))[1]
    b = simulate(simspec.parse({**base, "trajectory": {"type": "sine", "amplitude": ["1 um", "0 urad", "0 urad"],
                                                       "frequency": "10 Hz"}}))[1]
    assert a["max_tracking_error"]["0-0.2 s"] == pytest.approx(b["max_tracking_error"]["0-0.2 s"], rel=1e-3)


@pytest.mark.parametrize("data,message", [
    ({"plant": "li2021", "trajectory": {"type": "helix"}}, "a helix is a contour in x, y, z"),
    ({"plant": "xiao_3puu", "duration": "5 s", "controller": {"type": "tsmc", "T": "10 s"},
      "trajectory": {"type": "helix"}}, "controller.T: the convergence time 10 s must be shorter"),
    ({"plant": "xiao_3puu", "controller": {"type": "smc"}, "trajectory": {"type": "helix"}},
     r"controller.type: plant 'xiao_3puu' takes \['tsmc', 'open_loop'\]"),
    ({"plant": "xiao_3puu", "controller": {"type": "open_loop"}, "actuators": {"hysteresis": {"A": 2.0}},
      "trajectory": {"type": "helix"}}, r"actuators.hysteresis.A: got 2.0 \(allowed a number, >= 0, <= 1\)"),
    ({"plant": "xiao_3puu", "controller": {"type": "open_loop"}, "trajectory": {"type": "csv", "file": "nope.csv"}},
     "trajectory.file: cannot read"),
    ({"plant": "xiao_3puu", "actuators": {"resistance": "-2 ohm"}, "trajectory": {"type": "helix"}},
     r"actuators.resistance: got '-2 ohm' \(allowed a resistance \(ohm, or a string with a unit\), > 0 ohm\)"),
    ({"plant": "li2021", "controller": {"gamma": "fast"}, "trajectory": {"type": "step", "target": [0, 0, 0]}},
     "controller.gamma: expected a number, got 'fast'"),
    ({"plant": "li2021", "controller": {"delay_samples": "two"}, "trajectory": {"type": "step", "target": [0, 0, 0]}},
     "controller.delay_samples: expected a whole number, got 'two'"),
])
def test_bad_tracking_files_are_refused(data, message, tmp_path):
    with pytest.raises(InputError, match=message):
        s = simspec.parse(data, source_dir=tmp_path)
        simulate(s)
