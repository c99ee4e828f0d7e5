"""The 3-PUU's task-space loop (tsmc) as a design figure: the compiled loop against the Python loop, the
linearised loop against the time-domain loop, the dynamic error budget against the simulated helix, the tuner."""

import json
import tomllib

import numpy as np
import pytest

from flexdesign.cli import main
from flexdesign.inputs import simulation as simspec
from flexdesign.io.fuzz import toml_text
from flexdesign.sim import build, linearised, loop, task_loop
from flexdesign.sim.experiment import simulate
from flexdesign.sim.kernel import linear_response

HELIX = {"plant": "xiao_3puu", "duration": "1 s", "servo_period": "0.2 ms", "seed": 3,
         "sensors": {"noise_rms": "2 nm"},
         "trajectory": {"type": "helix", "radius": "500 um", "height": "400 um", "turns": 2, "start_on": "reference"}}


def _short_helix() -> dict:
    """The paper's helix experiment over 6 s (the same speed: 0.6 turns), T = 2 s, its claim over 3-6 s."""
    data = tomllib.load(open("examples/xiao_helix_tsmc.toml", "rb"))
    data.update(duration="6 s", windows=["0 s", "3 s", "6 s"])
    data["controller"]["T"] = "2 s"
    data["trajectory"]["turns"] = 0.6
    data["claims"] = {"tracking": [{"name": "3-6 s", "window": ["3 s", "6 s"], "max": "0.02 um"}]}
    return data


def test_compiled_task_loop_is_the_python_loop():
    """The numba loop (observer, hysteresis, the finite-time polynomial from rest) against the Python loop."""
    data = _short_helix()
    data.update(duration="0.5 s", windows=["0 s", "0.5 s"])
    data["controller"]["T"] = "0.2 s"
    data["claims"] = {"tracking": [{"name": "all", "window": ["0 s", "0.5 s"], "max": "1 mm"}]}
    s = simspec.parse(data)
    traces = []
    for compiled in (True, False):
        e = build.build(s)
        traces.append(loop.run(e.plant, e.controller, e.trajectory, sensors=e.sensors, compiled=compiled,
                               **e.run_options))
    a, b = traces
    assert a.info["loop"].startswith("compiled") and b.info["loop"] == "python"
    for name in ("pose", "pose_measured", "actuator", "command"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=0, atol=1e-9 * np.abs(getattr(b, name)).max())


@pytest.mark.parametrize("velocity", ["true", "observer"])
def test_linearised_task_loop_is_the_time_domain_loop(velocity):
    """The unit vector held in its layer (phi 1e4 m/s^2: s/(|s| + phi) = s/phi to 2e-4), no hysteresis: the
    state space stepped along the helix with the sensors' own noise draws gives the Python loop's error sample
    for sample (the observer case from the simulator's own start: its q on the first reading, at rest)."""
    controller = {"type": "tsmc", "T": "0.2 ms", "bandwidth": "100 Hz", "rho": "1e5 m/s^3", "boundary": "1e4 m/s^2",
                  "velocity": velocity}
    e = build.build(simspec.parse({**HELIX, "controller": controller}))
    trace = loop.run(e.plant, e.controller, e.trajectory, sensors=e.sensors, compiled=False, **e.run_options)
    p = linearised.parts(e)
    lin = linearised.state_space(p)
    t, reference = task_loop.trajectory_inputs(e)
    lay = p.layout()
    z = task_loop._initial_state(p, lay, e.plant.initial_state(e.trajectory.at(0.0)))
    noise = np.random.default_rng(3).normal(0.0, 2e-9, (len(t), 3))
    if velocity == "observer":
        observer = np.zeros(12)
        observer[[0, 3, 6]] = z[0:3] + noise[0]
        observer[9:12] = z[lay["observer"]][9:12]
        z[lay["observer"]] = observer
    W = np.zeros((len(t), linearised.INPUTS))
    W[:, linearised.columns("reference")] = reference
    W[:, linearised.columns("noise")] = noise
    error = linear_response(lin.A, lin.B, lin.C[lin.rows["pose"]], lin.D[lin.rows["pose"]], z, W)
    simulated = trace.pose - trace.reference
    late = t >= 0.5  # the observer's start (and the first sample's polynomial) left behind
    assert np.abs(simulated[late]).max() > 1e-6  # a loop this soft tracks the helix to microns
    np.testing.assert_allclose(error[late], simulated[late], rtol=0, atol=2e-3 * np.abs(simulated[late]).max())


def test_budget_predicts_the_simulated_helix():
    """Noise, the coils' hysteresis and the loop's finite bandwidth together: the budget's RMS per axis within
    20 % of the simulated steady state's, its shares summing to one, the deterministic sources named."""
    trace, m = simulate(simspec.parse(_short_helix()), budget=True)
    b = m["budget"]
    for axis in ("x", "y", "z"):
        assert b["rms"][axis] == pytest.approx(b["simulated"]["rms"][axis], rel=0.2)
        assert sum(b["share"][src][axis] for src in b["share"]) == pytest.approx(1.0, abs=1e-9)
    assert {"tracking along the trajectory", "coil hysteresis", "switching remnant (tsmc)"} <= set(b["sources"])
    assert b["sources"]["coil hysteresis"]["z"] > b["sources"]["sensor 3 noise"]["z"]
    assert any("statistically linearised" in a for a in b["assumptions"])
    assert not any("tracking error" in a and "not in it" in a for a in b["assumptions"])


def test_open_loop_budget_is_its_hysteresis_and_tune_refuses_it(tmp_path, capsys):
    """No feedback: the budget is the plant under the inverse model's voltages — the ZOH's lag and the coils'
    hysteresis, within 1 % of the simulated error (the hysteresis along the nominal current is the plant's); the
    sensors' noise only on the measured pose.  Nothing to tune: one line naming the key, exit 2, nothing written."""
    data = _short_helix()
    data.pop("controller")
    data["controller"] = {"type": "open_loop"}
    b = simulate(simspec.parse(data), budget=True)[1]["budget"]
    for axis in ("x", "y", "z"):
        assert b["rms"][axis] == pytest.approx(b["simulated"]["rms"][axis], rel=0.01)
        assert b["share"]["coil hysteresis"][axis] > 0.99
        assert b["sources"]["sensor 1 noise"][axis] == 0.0
    assert main(["tune", "examples/xiao_helix_open_loop.toml", "--out", str(tmp_path / "y")]) == 2
    assert "controller.type" in capsys.readouterr().err
    assert not (tmp_path / "y").exists()


@pytest.mark.slow
def test_tune_the_task_space_loop(tmp_path):
    """A short tuning of the short helix: better than the file's gains, and the tuned file simulated afresh
    gives the metrics tune.json reports (its gains in the file's own keys and units)."""
    (tmp_path / "helix.toml").write_text(toml_text(_short_helix()))
    out = tmp_path / "tuned"
    assert main(["tune", str(tmp_path / "helix.toml"), "--out", str(out), "--evaluations", "12", "-q"]) in (0, None)
    t = json.loads((out / "tune.json").read_text())
    assert set(t["gains_after"]) == {"bandwidth", "rho", "boundary", "force_noise"}
    assert t["objective"]["after"] <= t["objective"]["before"]
    again = simulate(simspec.load(out / "helix.toml"))[1]
    assert again["claim_values"]["3-6 s"] == pytest.approx(t["metrics_after"]["helix"]["claim_values"]["3-6 s"], rel=1e-6)
