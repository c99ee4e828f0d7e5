"""The closed loop as a design figure: the linearised loop against the time-domain loop, the dynamic error
budget against the simulated steady state, the margins against python-control on scipy's discretisation,
and the tuner's files reproducing what it reports."""

import json

import numpy as np
import pytest
from scipy.signal import cont2discrete

from flexdesign.cli import main
from flexdesign.inputs import simulation as simspec
from flexdesign.sim import linearised, loop, margins
from flexdesign.sim.build import build
from flexdesign.sim.experiment import simulate

STILL = {"plant": "li2021", "duration": "0.2 s", "seed": 4,
         "sensors": {"noise_pv": "11 nm", "bandwidth": "3 kHz"},
         "trajectory": {"type": "step", "start": ["1 um", "0 urad", "0 urad"], "target": ["1 um", "0 urad", "0 urad"],
                        "at": "0.05 s"}}
CONTROLLERS = {
    # eta far above the noise-driven S: tanh(S/eta) = S/eta to 1e-9, the law is linear
    "smc inside its boundary layer": {"type": "smc", "eta": 1e6, "beta": 6e5, "delta": 2e6, "velocity": "lowpass",
                                      "delay_samples": 1},
    "pid with a notch": {"type": "pid", "kp": 1.5e5, "ki": 2e6, "kd": 20.0, "velocity": "lowpass",
                         "notches": [{"frequency": "400 Hz", "q": 4}], "delay_samples": 2},
    "smc, kalman estimate": {"type": "smc", "eta": 1e6, "beta": 6e5, "delta": 2e6, "velocity": "kalman"},
}


@pytest.mark.parametrize("name", list(CONTROLLERS))
def test_linearised_loop_is_the_time_domain_loop(name):
    """A linear law held at its target: the state space's response to the sensors' own noise draws equals the
    simulator's trace (the Python loop for the PID, the compiled kernel for the SMC) sample for sample."""
    s = simspec.parse({**STILL, "controller": CONTROLLERS[name]})
    e = build(s)
    assert np.all(linearised.linearise(e).switching_gain > 0.99)  # the noise leaves S inside the layer
    lin = linearised.state_space(linearised.parts(e))  # tanh at its slope
    trace = loop.run(e.plant, e.controller, e.trajectory, sensors=e.sensors, **e.run_options)
    noise = np.random.default_rng(4).normal(0.0, e.sensors.noise_rms, (len(trace.t), 3))
    lay = linearised._layout(linearised.parts(e))
    z = np.zeros(lay["size"])
    first = e.controller.J_c_inv @ noise[0]  # the first reading: the loops start their differences on it
    est, law = lay["estimator"], lay["law"]
    if e.controller.estimator.method == "kalman":  # the filter starts on the first reading, at rest
        z[est] = np.column_stack([first, np.zeros(3)]).ravel()
    else:
        z[est.start:est.start + 3] = first
    if name.startswith("pid"):
        z[law.start + 3:law.start + 6] = -first  # the PID's previous error
    w = np.zeros(lin.B.shape[1])
    pose = []
    for k in range(len(trace.t)):
        w[lin.columns("noise")] = noise[k]
        pose.append(lin.C[lin.rows["pose"]] @ z + lin.D[lin.rows["pose"]] @ w)
        z = lin.A @ z + lin.B @ w
    deviation = trace.pose - np.array([1e-6, 0.0, 0.0])
    np.testing.assert_allclose(np.array(pose), deviation, atol=1e-6 * np.abs(deviation).max())


def test_budget_predicts_the_simulated_steady_state():
    """The paper's step 2 on the nominal plant: the SMC's switching is statistically linearised (the noise
    drives S far outside its boundary layer); the budget's RMS within 20 % of the simulated RMS per axis."""
    s = simspec.load("examples/li2021_step_2.toml")
    trace, m = simulate(s, budget=True)
    b = m["budget"]
    for axis in ("z", "rx", "ry"):
        assert b["rms"][axis] == pytest.approx(b["simulated"]["rms"][axis], rel=0.2)
        assert sum(b["share"][src][axis] for src in b["share"]) == pytest.approx(1.0, abs=1e-9)
    assert b["switching_slope"][0] < 0.2  # outside the layer: the linear slope would be unstable
    assert "statistically linearised" in b["assumptions"][0]
    # the noise floor: M_S2P of white sensor noise, by hand
    sigma = 11e-9 / 6
    rx_floor = sigma * np.linalg.norm(build(s).controller.M_c[1])
    assert b["noise_floor"]["rms"]["rx"] == pytest.approx(rx_floor, rel=1e-3)


def test_gain_margin_of_a_proportional_loop_against_python_control():
    """A P controller on the walking drive (x/u = k_a / (s (T_a s + 1)), exact ZOH by scipy, a sample of delay):
    the eigenvalue-bisected gain margin and the phase margin against python-control's on the same loop."""
    import control

    kp = 4e5
    s = simspec.parse({"plant": "li2021", "duration": "0.1 s", "controller": {"type": "pid", "kp": kp, "delay_samples": 1},
                       "trajectory": {"type": "step", "target": ["1 um", "0 urad", "0 urad"], "at": "0.01 s"}})
    e = build(s)
    ours = margins.margins(e)
    k_a, T_a, dt = e.plant.actuators.k_a, e.plant.actuators.T_a, 2e-4
    num, den, _ = cont2discrete(([k_a], [T_a, 1.0, 0.0]), dt, method="zoh")
    G = control.tf(np.squeeze(num), den, dt) * control.tf([1], [1, 0], dt)  # the computation delay
    gm, pm, *_ = control.stability_margins(kp * G)
    assert ours.gain_db == pytest.approx(20 * np.log10(gm), abs=0.01)
    assert ours.phase_deg == pytest.approx(pm, abs=0.05)


def test_tune_writes_files_that_reproduce_its_figures(tmp_path, capsys):
    """A short tuning of the paper's step 1 on the nominal plant: better than the paper's gains, the margins
    met on every corner, and the tuned file simulated afresh gives the metrics tune.json reports."""
    out = tmp_path / "tuned"
    assert main(["tune", "examples/li2021_step_1.toml", "--out", str(out), "--evaluations", "25", "-q"]) in (0, None)
    t = json.loads((out / "tune.json").read_text())
    assert set(t) >= {"gains_before", "gains_after", "margins", "metrics_before", "metrics_after"}
    assert set(t["margins"]) >= {"gain_db", "phase_deg", "modulus", "bandwidth_hz"}
    assert t["objective"]["after"] < t["objective"]["before"]
    assert t["margins"]["modulus"] >= 0.5 and t["margins"]["gain_db"] >= 6 and t["margins"]["phase_deg"] >= 30
    again = simulate(simspec.load(out / "li2021_step_1.toml"))[1]
    assert again["steady_state_peak_error"] == pytest.approx(t["metrics_after"]["li2021_step_1"]["steady_state_peak_error"],
                                                             rel=1e-4)
    assert "budget" in t["metrics_after"]["li2021_step_1"]
    assert (out / "loop_gain.png").stat().st_size > 10_000 and (out / "report.md").is_file()
    printed = capsys.readouterr().out
    assert "margins after" in printed
    # the tuned figure re-simulated with two other noise realisations: other draws, the same order of size
    others = t["error_over_claim"]["other_seeds_after"]
    assert len(others) == 2 and all(0.3 < r / t["error_over_claim"]["after"] < 3 for r in others)
    assert all(r != t["error_over_claim"]["after"] for r in others)
    assert "with the seeds + 1000, 2000" in printed


@pytest.mark.parametrize("options, message", [
    (["--evaluations", "0"], "--evaluations"),
    (["--min-bandwidth", "-5 Hz"], "--min-bandwidth"),
    (["--min-bandwidth", "5 m"], "--min-bandwidth"),
])
def test_tune_refuses_bad_options_before_it_searches(tmp_path, capsys, options, message):
    assert main(["tune", "examples/li2021_step_1.toml", "--out", str(tmp_path / "t"), *options]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err
    assert not (tmp_path / "t").exists()


def test_budget_of_a_contour_says_what_it_leaves_out(tmp_path):
    """A sine on the nominal plant: the noise-driven error about the trajectory, its tracking error named as left
    out, and a sine disturbance as a line at its frequency (its RMS through the loop's gain there)."""
    s = simspec.parse({"plant": "li2021", "duration": "0.4 s", "controller": {"velocity": "lowpass"},
                       "sensors": {"noise_pv": "11 nm"},
                       "disturbance": {"type": "sine", "amplitude": "2e-3 m/s^2", "frequency": "30 Hz"},
                       "trajectory": {"type": "sine", "amplitude": ["1 um", "0 urad", "0 urad"], "frequency": "2 Hz"}})
    b = simulate(s, budget=True)[1]["budget"]
    assert any("contour" in a for a in b["assumptions"])
    assert "disturbance (30 Hz)" in b["sources"] and b["sources"]["disturbance (30 Hz)"]["z"] > 0


def test_switching_remnant_against_a_monte_carlo_of_the_relay():
    """Mehler's series for tanh(S/eta) of a Gaussian S (an AR(1) process, sigma 20 um/s = 17 eta, lag-1
    correlation 0.8) against 400 000 samples of it: the equivalent slope, the remnant's variance and its lag-1
    correlation (the remnant is what the budget's largest source is made of)."""
    dt, phi, sigma, eta = 2e-4, 0.8, 20.0, 1.15
    f = linearised.spectral_grid(dt)
    var_w = sigma**2 * (1 - phi**2)
    S = np.zeros((len(f), 3, 3))
    S[:, [0, 1, 2], [0, 1, 2]] = (var_w * dt / np.abs(1 - phi * np.exp(-2j * np.pi * f * dt)) ** 2)[:, None]
    remnant, slope = linearised.remnant_spectrum(S, eta, 1.0, dt)
    R = np.fft.ifft(remnant[:, 0, 0]).real / dt  # correlation by lag
    rng = np.random.default_rng(7)
    x = np.zeros(400_000)
    w = rng.normal(0.0, np.sqrt(var_w), len(x))
    x[0] = rng.normal(0.0, sigma)
    for k in range(1, len(x)):
        x[k] = phi * x[k - 1] + w[k]
    y = np.tanh(x / eta)
    n = np.mean(x * y) / np.var(x) * eta
    r = y - n / eta * x
    assert slope[0] == pytest.approx(n, rel=0.02)
    assert R[0] == pytest.approx(np.var(r), rel=0.02)
    assert R[1] / R[0] == pytest.approx(np.mean(r[1:] * r[:-1]) / np.var(r), abs=0.02)


def test_tune_refuses_files_whose_own_gains_diverge(tmp_path, capsys):
    """The search starts from, and reports against, the files' gains: a loop they drive to infinity is refused
    in one line at the first evaluation (it was an internal error after the whole search)."""
    text = open("examples/li2021_step_1.toml").read().replace('[controller]\n', '[controller]\ngamma = 100000\nlambda = 10000\n')
    (tmp_path / "bad.toml").write_text(text)
    assert main(["tune", str(tmp_path / "bad.toml"), "--out", str(tmp_path / "t"), "--evaluations", "3", "-q"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "controller: the files' own gains make the loop diverge" in err
    assert not (tmp_path / "t").exists()


def test_an_identical_tuning_reuses_its_search_and_computes_its_figures(tmp_path):
    """tune's cache: the same files, plant and budget again skip the search (the gains found before, said so),
    every figure still simulated now (equal to the first run's); another seed is another search."""
    import copy

    from flexdesign.io.cache import Cache
    from flexdesign.sim import tuning

    cache = Cache(tmp_path / "cache")
    files = tuning.load_files(["examples/li2021_step_1.toml"])
    first = tuning.tune(files, evaluations=9, cache=cache)
    again = tuning.tune(tuning.load_files(["examples/li2021_step_1.toml"]), evaluations=9, cache=cache)
    assert not first.search_reused and again.search_reused and again.to_json()["search_reused"]
    assert again.gains_after == first.gains_after and again.evaluations == first.evaluations
    assert any("reused from the cache" in n for n in again.notes)
    name = files[0][0].name
    assert again.metrics_after[name]["steady_state_peak_error"] == first.metrics_after[name]["steady_state_peak_error"]
    assert again.margins_after == first.margins_after
    other = copy.deepcopy(files[0][0].data)
    other["seed"] = int(other.get("seed", 0)) + 1
    changed = tuning.prepare([tuning.SimFile(name, other, files[0][0].source_dir)])
    assert tuning.search_key(changed[0], "smc", 9, 0.0) != tuning.search_key(files[0], "smc", 9, 0.0)
    assert not tuning.tune(changed, evaluations=9, cache=cache).search_reused
