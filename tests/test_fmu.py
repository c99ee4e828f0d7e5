"""ROMs into other people's controller tests: the FMU (validated and simulated by fmpy against
python-control on the same ROM), discrete time at a servo rate, frequency responses."""

import numpy as np
import pytest

from flexdesign import inputs
from flexdesign.cli import main
from flexdesign.rom.build import build_rom
from flexdesign.rom.model import load

fmpy = pytest.importorskip("fmpy")
validate_fmu = pytest.importorskip("fmpy.validation").validate_fmu  # a submodule fmpy does not import itself

BEAM = {"kind": "box", "material": "steel", "length": "200 mm", "width": "10 mm", "height": "2 mm",
        "mesh": {"size": "4 mm", "element": "hex"}, "fix": [{"region": "xmin"}],
        "reference": [{"name": "tip", "region": "xmax", "point": ["200 mm", "5 mm", "1 mm"]}],
        "sensor": [{"name": "S", "reference": "tip", "point": ["200 mm", "5 mm", "1 mm"], "direction": [0, 0, 1]}]}
T, DT = 0.05, 1e-4


@pytest.fixture(scope="module")
def rom():
    return build_rom(inputs.parse(BEAM), modes=4)


def _step(rom, discrete=False):
    """python-control's response of sensor S to a unit step of the tip's z force."""
    import control

    sys = rom.to_control()
    t = np.arange(0, T + DT / 2, DT)
    k = rom.input_names.index("tip.z.force")
    u = np.zeros((len(rom.input_names), len(t)))
    u[k] = 1.0
    return t, control.forced_response(sys, t, u).outputs[rom.output_names.index("S")]


def _fmu_step(path, fmi_type=None):
    signal = np.array([(0.0, 1.0), (T, 1.0)], dtype=[("time", float), ("tip.z.force", float)])
    return fmpy.simulate_fmu(str(path), fmi_type=fmi_type, start_time=0, stop_time=T, output_interval=DT, step_size=DT,
                             input=signal, output=["S"], relative_tolerance=1e-10)


def test_fmu_validates_and_matches_python_control(rom, tmp_path):
    path = tmp_path / "beam.fmu"
    built = rom.save(path)
    assert built["binary"] and built["fmi_types"] == ["ModelExchange", "CoSimulation"]
    assert validate_fmu(str(path)) == []
    md = fmpy.read_model_description(str(path))
    inputs = {v.name: v for v in md.modelVariables if v.causality == "input"}
    assert set(inputs) == set(rom.input_names) and inputs["tip.z.force"].unit == "N"
    assert {v.name: v.unit for v in md.modelVariables if v.causality == "output"}["tip.rx"] == "rad"
    t, reference = _step(rom)
    for fmi_type in ("CoSimulation", "ModelExchange"):
        result = _fmu_step(path, fmi_type)
        y = np.interp(t, result["time"], result["S"])
        assert np.abs(y - reference).max() < 1e-6 * np.abs(reference).max(), fmi_type
    import zipfile
    names = zipfile.ZipFile(path).namelist()
    assert any(n.startswith("sources/") and n.endswith(".c") for n in names)  # recompile elsewhere


def test_discrete_rom_at_the_servo_rate(rom, tmp_path):
    d = rom.discretised(DT)
    for ext in ("npz", "mat", "json"):
        d.save(tmp_path / f"d.{ext}")
        back = load(tmp_path / f"d.{ext}")
        assert back.sample_time == pytest.approx(DT)
        np.testing.assert_allclose(back.discrete_matrices()[0], d.discrete_matrices()[0], rtol=1e-12, atol=1e-15)
    with np.load(tmp_path / "d.npz") as z:
        assert {"Ad", "Bd", "Cd", "Dd", "sample_time"} <= set(z.files)
    sys = d.to_control()
    assert sys.dt == pytest.approx(DT)
    path = tmp_path / "d.fmu"
    assert d.save(path)["fmi_types"] == ["CoSimulation"]
    assert validate_fmu(str(path)) == []
    t, reference = _step(d)
    result = _fmu_step(path)
    y = np.interp(t, result["time"], result["S"])
    assert np.abs(y - reference).max() < 1e-9 * np.abs(reference).max()
    # the sampled response is the continuous one at the samples (zero-order hold on a step)
    _, continuous = _step(rom)
    assert np.abs(reference - continuous).max() < 1e-6 * np.abs(continuous).max()


def test_rom_cli_writes_fmu_and_bode(write_toml, tmp_path, capsys):
    from test_stage_kinds import toml_text

    path = tmp_path / "beam.toml"
    path.write_text(toml_text({k: v for k, v in BEAM.items() if not isinstance(v, list)})
                    + '\n[[fix]]\nregion = "xmin"\n[[reference]]\nname = "tip"\nregion = "xmax"\n')
    assert main(["rom", str(path), "--out", str(tmp_path / "r.fmu"), "--modes", "4", "--bode", str(tmp_path / "bode"),
                 "--discrete", "0.2 ms"]) == 0
    out = capsys.readouterr().out
    assert "discrete time: zero-order hold at 0.0002 s" in out and "ROM against the full FE model" in out
    assert (tmp_path / "bode" / "bode.png").stat().st_size > 20_000
    # one figure per input; the beam's tip force along x barely moves y, z and the rotations (below 1e-9 of its
    # largest response): not drawn, and said
    per_input = sorted(p.name for p in (tmp_path / "bode").glob("bode_*.png"))
    assert len(per_input) == 6 and "bode_tip_x_force.png" in per_input
    assert "not drawn (below 1e-09 of the input's largest response" in out
    header = (tmp_path / "bode" / "frf.csv").read_text().splitlines()[0]
    assert header.startswith("frequency_hz,tip.x/tip.x.force magnitude")
    reference = (tmp_path / "bode" / "frf_reference.csv").read_text().splitlines()
    assert len(reference) == 7  # a header and six frequencies


def test_plain_fmpy_model_exchange_runs_on_a_stiff_rom(tmp_path):
    """20 modes reach ~150 kHz: with no default experiment, fmpy's CVode gave up ("mxstep steps taken") at a
    1 s stop time; the FMU's default experiment (stop time, tolerance) lets a plain simulate_fmu run, and its
    Model Exchange answer is the exact Co-Simulation one."""
    stiff = build_rom(inputs.parse(BEAM), modes=20)
    path = tmp_path / "stiff.fmu"
    stiff.save(path)
    experiment = fmpy.read_model_description(str(path)).defaultExperiment
    assert float(experiment.tolerance) == pytest.approx(1e-6) and float(experiment.stopTime) > 0
    signal = np.array([(0.0, 1.0), (10.0, 1.0)], dtype=[("time", float), ("tip.z.force", float)])
    me = fmpy.simulate_fmu(str(path), fmi_type="ModelExchange", input=signal, output=["S"])
    cs = fmpy.simulate_fmu(str(path), fmi_type="CoSimulation", input=signal, output=["S"])
    assert me["time"][-1] == pytest.approx(float(experiment.stopTime))
    y = np.interp(cs["time"], me["time"], me["S"])
    assert np.abs(y - cs["S"]).max() < 1e-3 * np.abs(cs["S"]).max()


def test_a_nan_input_is_an_error_the_fmu_says(rom, tmp_path, capsys):
    """A NaN input was taken (fmi2OK) and every later output was NaN: now fmi2Error with a logged message
    (fmpy's default logger prints it), the FMU keeping its last value."""
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi2 import FMU2Slave

    path = tmp_path / "beam.fmu"
    rom.save(path)
    md = fmpy.read_model_description(str(path))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=fmpy.extract(str(path)),
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="nan")
    fmu.instantiate(loggingOn=True)
    refs = {v.name: v.valueReference for v in md.modelVariables}
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    fmu.setReal([refs["tip.z.force"]], [1.0])
    fmu.doStep(0.0, 1e-4)
    with pytest.raises(FMICallException):
        fmu.setReal([refs["tip.z.force"]], [float("nan")])
    assert "fmi2SetReal: value nan" in capsys.readouterr().out
    fmu.doStep(1e-4, 1e-4)
    assert np.isfinite(fmu.getReal([refs["S"]])[0]) and fmu.getReal([refs["tip.z.force"]])[0] == 1.0
    fmu.terminate()
    fmu.freeInstance()
