"""SIM.toml -> a runnable simulation (plant, controller, estimator, trajectory, disturbance, claims)."""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..units import pose_to_si, to_si

TOP_KEYS = {"plant", "duration", "servo_period", "seed", "controller", "sensors", "disturbance", "trajectory",
            "actuators", "band", "claims", "model_error", "description", "decoupling", "windows"}
BUILT_IN = ("li2021", "xiao_3puu")
ROM_SUFFIXES = (".npz", ".mat", ".json")
DECOUPLING = ("plant", "paper")  # the controller's J and M_S2P: the plant's own (identified), or the paper's


@dataclass
class SimSpec:
    plant: str
    duration: float
    servo_period: float
    seed: int
    controller: dict
    sensors: dict
    disturbance: dict
    trajectory: dict
    actuators: dict = field(default_factory=dict)
    band: list | None = None
    claims: dict = field(default_factory=dict)
    model_error: dict = field(default_factory=dict)
    name: str = "sim"
    decoupling: str = "plant"
    windows: list = field(default_factory=list)  # s: tracking-error windows [t0, t1), [t1, t2), ...
    source_dir: Path | None = None


def _check(table, allowed, where):
    if not isinstance(table, dict):
        raise InputError(f"{where}: expected a [{where}] table")
    unknown = set(table) - set(allowed)
    if unknown:
        raise InputError(f"{where}: unknown key(s) {sorted(unknown)}; allowed {sorted(allowed)}")


def load(path) -> SimSpec:
    from ..spec import read_toml

    data, _ = read_toml(path, "simulation file")
    return parse(data, name=Path(path).stem, source_dir=Path(path).parent)


def parse(data: dict, name: str = "sim", source_dir: Path | None = None) -> SimSpec:
    """``plant``: "li2021" (the paper's nominal plant) or a ROM file from ``flexdesign rom`` (relative
    paths from the simulation file's folder)."""
    _check(data, TOP_KEYS, "simulation file")
    plant = data.get("plant")
    if not isinstance(plant, str):
        raise InputError(f"plant: expected \"li2021\", \"xiao_3puu\" or a ROM file (.npz, .mat, .json); got {plant!r}")
    if plant not in BUILT_IN:
        if Path(plant).suffix.lower() not in ROM_SUFFIXES:
            raise InputError(f"plant: expected a built-in plant {list(BUILT_IN)} or a ROM file (.npz, .mat, .json) "
                             f"from flexdesign rom; got {plant!r}")
        path = Path(plant) if source_dir is None or Path(plant).is_absolute() else Path(source_dir) / plant
        plant = str(path)
    decoupling = data.get("decoupling", "plant")
    if decoupling not in DECOUPLING:
        raise InputError(f"decoupling: must be one of {list(DECOUPLING)} (the controller's J and M_S2P: the "
                         f"plant's static ones, or the paper's printed ones); got {decoupling!r}")
    duration = to_si(data.get("duration", "0.5 s"), "time", "duration")
    dt = to_si(data.get("servo_period", "0.2 ms"), "time", "servo_period")
    if not dt > 0 or not duration > 0:
        raise InputError(f"servo_period and duration: must be > 0 s, got {dt:g} s and {duration:g} s")
    if dt >= duration:
        raise InputError(f"servo_period: {dt:g} s is not shorter than the duration {duration:g} s")
    seed = data.get("seed", 1)
    if not isinstance(seed, int):
        raise InputError(f"seed: expected a whole number, got {seed!r}")
    tracking = plant == "xiao_3puu"
    ctrl = data.get("controller", {"type": "tsmc" if tracking else "smc"})
    _check(ctrl, {"type", "velocity", "cutoff", "delay_samples", "gamma", "beta", "eta", "lambda", "delta",
                  "process_noise", "kp", "ki", "kd", "notches", "T", "bandwidth", "zeta", "rho", "boundary", "force_noise"},
           "controller")
    types = ("tsmc", "open_loop") if tracking else ("smc", "pid")
    if ctrl.get("type", types[0]) not in types:
        raise InputError(f"controller.type: plant {plant!r} takes {list(types)}; got {ctrl.get('type')!r}")
    sensors = data.get("sensors", {})
    _check(sensors, {"noise_pv", "noise_rms", "quantization", "bandwidth", "gain"}, "sensors")
    if "bandwidth" in sensors and not to_si(sensors["bandwidth"], "frequency", "sensors.bandwidth") > 0:
        raise InputError(f"sensors.bandwidth: must be > 0 Hz, got {sensors['bandwidth']!r}")
    if "gain" in sensors and not (isinstance(sensors["gain"], (int, float)) and sensors["gain"] > 0):
        raise InputError(f"sensors.gain: a number > 0 (1 = calibrated), got {sensors['gain']!r}")
    for key in ("noise_pv", "noise_rms", "quantization"):
        if key in sensors and to_si(sensors[key], "length", f"sensors.{key}") < 0:
            raise InputError(f"sensors.{key}: must be >= 0 m, got {sensors[key]!r}")
    disturbance = data.get("disturbance", {"type": "none"})
    _check(disturbance, {"type", "amplitude", "frequency", "input"}, "disturbance")
    if disturbance.get("input", "acceleration") not in ("acceleration", "port_force"):
        raise InputError(f"disturbance.input: \"acceleration\" (eq. 6's d, m/s^2 on each actuator) or \"port_force\" "
                         f"(N at each port of an FE plant); got {disturbance.get('input')!r}")
    if disturbance.get("input") == "port_force" and (plant in BUILT_IN):
        raise InputError("disturbance.input: port forces act on an FE plant (a ROM file), not on a nominal plant")
    if disturbance.get("type", "none") not in ("none", "constant", "sine"):
        raise InputError(f"disturbance.type: must be none, constant or sine; got {disturbance.get('type')!r}")
    traj = data.get("trajectory")
    if traj is None:
        raise InputError("trajectory: missing [trajectory] table (type = \"step\", start, target, at)")
    _check(traj, {"type", "start", "target", "at", "targets", "times", "offset", "amplitude", "frequency", "centre",
                  "radius", "height", "turns", "file", "start_on"}, "trajectory")
    kinds = ("step", "multi_step", "sine", "helix", "csv")
    if traj.get("type") not in kinds:
        raise InputError(f"trajectory.type: must be one of {list(kinds)}; got {traj.get('type')!r}")
    if traj["type"] == "helix" and not tracking:
        raise InputError("trajectory.type: a helix is a contour in x, y, z: use plant = \"xiao_3puu\"")
    actuators = data.get("actuators", {})
    _check(actuators, {"type", "max_speed", "k_a", "T_a", "k_f", "resistance", "inductance", "max_voltage",
                       "hysteresis", "gain", "ripple", "step_length", "dead_zone"}, "actuators")
    if actuators.get("type", "walking_piezo") not in ("walking_piezo", "piezo_stack"):
        raise InputError(f"actuators.type: \"walking_piezo\" (the Li stage's) or \"piezo_stack\" (an FE plant's ports); "
                         f"got {actuators.get('type')!r}")
    if actuators.get("type") == "piezo_stack":
        if plant in BUILT_IN:
            raise InputError("actuators.type: piezo stacks drive an FE plant (a ROM file with actuator stiffness)")
        if ctrl.get("type", "smc") != "pid":
            raise InputError("controller.type: the SMC's model is the walking piezo actuator; drive piezo stacks "
                             "with type = \"pid\" (kp in V/m)")
        if ctrl.get("velocity") == "kalman":
            raise InputError("controller.velocity: the Kalman observer models the walking piezo actuator; use "
                             "\"lowpass\" or \"backward_difference\" with piezo stacks")
    claims = data.get("claims", {})
    _check(claims, {"settling_time", "accuracy", "tracking"}, "claims")
    windows = [to_si(w, "time", f"windows[{k}]") for k, w in enumerate(data.get("windows", []))]
    if any(b <= a for a, b in zip(windows, windows[1:])):
        raise InputError(f"windows: must increase, got {data['windows']}")
    model_error = data.get("model_error", {})
    _check(model_error, {"J_scale", "T_a_scale", "k_a_scale"}, "model_error")
    band = data.get("band")
    return SimSpec(plant=plant, duration=duration, servo_period=dt, seed=seed, controller=ctrl, sensors=sensors,
                   disturbance=disturbance, trajectory=traj, actuators=actuators,
                   band=pose_to_si(band, "band") if band is not None else None, claims=claims, model_error=model_error,
                   name=name, decoupling=decoupling, windows=windows, source_dir=source_dir)


def build(s: SimSpec):
    """(plant, controller, trajectory, run options, step description, claims in SI)."""
    from .controllers import PID, SlidingMode
    from ..reference_data import LI2021_K_A, LI2021_SENSOR_RADIUS, LI2021_T_A, li2021_j, m_s2p
    from .plants import FEPiezoPlant, FEPlant, Li2021Nominal, WalkingPiezoActuators
    act = {}
    if "max_speed" in s.actuators and s.actuators.get("type") != "piezo_stack":
        act["max_speed"] = to_si(s.actuators["max_speed"], "velocity", "actuators.max_speed")
    if "k_a" in s.actuators:
        act["k_a"] = to_si(s.actuators["k_a"], "velocity", "actuators.k_a")
    if "T_a" in s.actuators:
        act["T_a"] = to_si(s.actuators["T_a"], "time", "actuators.T_a")
    for key, dim in (("ripple", "length"), ("step_length", "length")):
        if key in s.actuators:
            act[key] = to_si(s.actuators[key], dim, f"actuators.{key}")
    if "dead_zone" in s.actuators:
        act["dead_zone"] = float(s.actuators["dead_zone"])
    if any(act.get(k, 0) < 0 for k in ("ripple", "dead_zone")) or act.get("step_length", 1) <= 0:
        raise InputError(f"actuators: ripple and dead_zone must be >= 0 and step_length > 0, got {s.actuators}")
    if s.plant == "li2021":
        plant = Li2021Nominal.paper(**act)
    else:
        if s.actuators.get("type") == "piezo_stack":
            plant = FEPiezoPlant(_rom(s.plant), _piezo_stacks(s.actuators), source=f"ROM file {s.plant!r}",
                                 disturbance_input="port_force")
        else:
            plant = FEPlant(_rom(s.plant), WalkingPiezoActuators(**act), source=f"ROM file {s.plant!r}",
                            disturbance_input=s.disturbance.get("input", "acceleration"))
    me = s.model_error
    J_0, M_c = (plant.J, plant.M_S2P) if s.decoupling == "plant" else (li2021_j(), m_s2p(LI2021_SENSOR_RADIUS))
    J_c = J_0 * float(me.get("J_scale", 1.0))
    cond = np.linalg.cond(J_c)
    if not np.isfinite(cond) or cond > 1e8:
        raise InputError(f"model_error.J_scale / decoupling: the controller's J would be singular (condition "
                         f"number {cond:.3g})")
    closed = np.linalg.eigvals(np.linalg.solve(J_c, plant.J))
    if np.any(closed.real <= 0):
        raise InputError(f"decoupling: J_controller^-1 J_plant has eigenvalue(s) {np.round(closed, 4).tolist()} with "
                         "real part <= 0: the loop would run away; decouple with the plant's own J")
    c = s.controller
    if c.get("type", "smc") == "smc":
        gains = {k: float(c[k]) for k in ("gamma", "beta", "eta", "delta") if k in c}
        if "lambda" in c:
            gains["lam"] = float(c["lambda"])
        if any(v <= 0 for v in gains.values()):
            raise InputError(f"controller: SMC gains must be > 0, got {gains}")
        controller = SlidingMode(**gains, k_a=LI2021_K_A * float(me.get("k_a_scale", 1.0)),
                                 T_a=LI2021_T_A * float(me.get("T_a_scale", 1.0)))
    else:
        if "kp" not in c:
            raise InputError("controller.kp: a PID needs kp (1/m)")
        notches = []
        for k, n in enumerate(c.get("notches", [])):
            _check(n, {"frequency", "q"}, f"controller.notches[{k}]")
            f = to_si(n.get("frequency"), "frequency", f"controller.notches[{k}].frequency")
            q = n.get("q", 5.0)
            if not 0 < f < 0.5 / s.servo_period or not (isinstance(q, (int, float)) and q > 0):
                raise InputError(f"controller.notches[{k}]: need 0 < frequency < Nyquist ({0.5 / s.servo_period:g} Hz) "
                                 f"and q > 0, got {n}")
            notches.append((f, float(q)))
        controller = PID(kp=float(c["kp"]), ki=float(c.get("ki", 0.0)), kd=float(c.get("kd", 0.0)), dt=s.servo_period,
                         notches=tuple(notches))
    trajectory, step = _trajectory(s, pose_to_si)
    disturbance = _disturbance(s.disturbance, "force" if s.disturbance.get("input") == "port_force" else "acceleration")
    options = dict(duration=s.duration, dt=s.servo_period, velocity=c.get("velocity", "backward_difference"),
                   cutoff_hz=to_si(c.get("cutoff", "500 Hz"), "frequency", "controller.cutoff"),
                   delay_samples=int(c.get("delay_samples", 0)), disturbance=disturbance, controller_J=J_c,
                   controller_M_S2P=M_c,
                   seed=s.seed, process_noise=float(c.get("process_noise", 1.0)), **_sensor_options(s.sensors))
    claims = {}
    if "settling_time" in s.claims:
        claims["settling_time"] = to_si(s.claims["settling_time"], "time", "claims.settling_time")
    if "accuracy" in s.claims:
        claims["accuracy"] = pose_to_si(s.claims["accuracy"], "claims.accuracy")
    return plant, controller, trajectory, options, step, claims


def _rom(path: str):
    """A ROM file, read once per version of the file (a study runs several simulations on one ROM)."""
    import os

    try:
        stamp = os.stat(path).st_mtime_ns
    except OSError:
        stamp = None  # the loader names the missing file
    return _rom_cached(path, stamp)


@functools.lru_cache(maxsize=4)
def _rom_cached(path: str, stamp):
    from ..rom.model import load as load_rom

    return load_rom(path)


def _piezo_stacks(a: dict):
    from .actuators import PiezoStackActuators

    options = {}
    if "gain" in a:
        options["gain"] = to_si(a["gain"], "length_per_voltage", "actuators.gain")
    if "max_voltage" in a:
        options["max_voltage"] = to_si(a["max_voltage"], "voltage", "actuators.max_voltage")
    if any(not v > 0 for v in options.values()):
        raise InputError(f"actuators: gain and max_voltage must be > 0, got {a}")
    return PiezoStackActuators(**options, hysteresis=_bouc_wen(a.get("hysteresis", {}), "1/V"))


def _bouc_wen(table: dict, unit: str):
    """[actuators] hysteresis = {A, beta, gamma} (beta, gamma in ``unit``) -> BoucWen, checked."""
    from .actuators import BoucWen

    _check(table, {"A", "beta", "gamma"}, "actuators.hysteresis")
    hysteresis = BoucWen(**{k: float(v) for k, v in table.items()})
    if not 0 <= hysteresis.A <= 1 or hysteresis.beta + hysteresis.gamma < 0:
        raise InputError(f"actuators.hysteresis: need 0 <= A <= 1 and beta + gamma >= 0 ({unit}), got {table}")
    return hysteresis


def lengths_to_si(values, name: str) -> list[float]:
    """Three lengths (the 3-PUU platform's x, y, z), e.g. ``["500 um", "0 um", "0 um"]`` -> m."""
    if not isinstance(values, (list, tuple)) or len(values) != 3:
        raise InputError(f"{name}: expected three lengths [x, y, z], e.g. [\"500 um\", \"0 um\", \"0 um\"]")
    return [to_si(v, "length", f"{name}[{k}]") for k, v in enumerate(values)]


def _trajectory(s: SimSpec, coordinates):
    """(trajectory, step) from [trajectory]; step = (time, start, target) of the last step, or None for a
    contour (sine, helix, table)."""
    from .trajectories import Helix, Sine, Steps, Table

    traj = s.trajectory
    kind = traj["type"]
    if kind in ("step", "multi_step"):
        start = coordinates(traj.get("start", [0, 0, 0]), "trajectory.start")
        if kind == "step":
            targets = [coordinates(traj.get("target"), "trajectory.target")]
            times = [to_si(traj.get("at", 0.0), "time", "trajectory.at")]
        else:
            targets = [coordinates(p, f"trajectory.targets[{k}]") for k, p in enumerate(traj.get("targets", []))]
            times = [to_si(v, "time", f"trajectory.times[{k}]") for k, v in enumerate(traj.get("times", []))]
            if not targets or len(targets) != len(times):
                raise InputError("trajectory.targets: multi_step needs as many targets as times")
        if max(times) >= s.duration:
            raise InputError(f"trajectory: a step at {max(times):g} s is not inside the run ({s.duration:g} s)")
        trajectory = Steps(start=np.array(start), times=times, targets=[np.array(p) for p in targets])
        return trajectory, (times[-1], start if len(targets) == 1 else targets[-2], targets[-1])
    if kind == "sine":
        f = to_si(traj.get("frequency", "1 Hz"), "frequency", "trajectory.frequency")
        if not f > 0:
            raise InputError(f"trajectory.frequency: must be > 0 Hz, got {traj.get('frequency')!r}")
        return Sine(offset=np.array(coordinates(traj.get("offset", [0, 0, 0]), "trajectory.offset")),
                    amplitude=np.array(coordinates(traj.get("amplitude"), "trajectory.amplitude")), frequency_hz=f), None
    if kind == "helix":
        radius = to_si(traj.get("radius", "500 um"), "length", "trajectory.radius")
        height = to_si(traj.get("height", "400 um"), "length", "trajectory.height")
        turns = traj.get("turns", 2)
        if not radius > 0 or not isinstance(turns, (int, float)) or not turns > 0:
            raise InputError(f"trajectory: a helix needs radius > 0 m and turns > 0, got {traj.get('radius')!r}, {turns!r}")
        centre = np.array(coordinates(traj.get("centre", [0, 0, 0]), "trajectory.centre"))
        return Helix(centre=centre, radius=radius, period=s.duration / turns, rise=height / s.duration), None
    # csv: time and three coordinates in SI (s, then m / rad), one header line
    if "file" not in traj:
        raise InputError("trajectory.file: a csv trajectory needs file = \"path.csv\" (columns t, then three coordinates, SI)")
    path = Path(traj["file"]) if s.source_dir is None or Path(traj["file"]).is_absolute() else s.source_dir / traj["file"]
    try:
        table = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    except (OSError, ValueError) as exc:
        raise InputError(f"trajectory.file: cannot read {str(path)!r} as CSV (t, three coordinates): {exc}") from None
    if table.shape[1] != 4 or len(table) < 2 or np.any(np.diff(table[:, 0]) <= 0) or not np.all(np.isfinite(table)):
        raise InputError(f"trajectory.file: {str(path)!r} must have 4 columns (t, three coordinates), >= 2 rows, "
                         "increasing times and finite values")
    return Table(table[:, 0], table[:, 1:]), None


def _sensor_options(sensors: dict) -> dict:
    """[sensors] -> the loops' noise_rms (m; a peak-to-valley figure is ~6 sigma), quantum, bandwidth, gain."""
    if "noise_rms" in sensors:
        noise = to_si(sensors["noise_rms"], "length", "sensors.noise_rms")
    else:
        noise = to_si(sensors.get("noise_pv", 0.0), "length", "sensors.noise_pv") / 6
    return {"noise_rms": noise, "quantum": to_si(sensors.get("quantization", 0.0), "length", "sensors.quantization"),
            "sensor_bandwidth_hz": (to_si(sensors["bandwidth"], "frequency", "sensors.bandwidth")
                                    if "bandwidth" in sensors else None),
            "sensor_gain": float(sensors.get("gain", 1.0))}


def _disturbance(d: dict, dimension: str):
    """d(t): none, constant or sine (three phases 0, 2, 4 rad), amplitude in ``dimension``."""
    if d.get("type", "none") == "none":
        return None
    amp = to_si(d.get("amplitude", 0.0), dimension, "disturbance.amplitude")
    # functions of a time or an array of times (the compiled loop takes them as arrays)
    if d["type"] == "constant":
        return lambda t: np.full(np.shape(t) + (3,), amp)  # noqa: E731
    f = to_si(d.get("frequency", "10 Hz"), "frequency", "disturbance.frequency")
    return lambda t: amp * np.sin(2 * np.pi * f * np.asarray(t)[..., None] + np.array([0.0, 2.0, 4.0]))  # noqa: E731


def build_tracking(s: SimSpec):
    """The 3-PUU stage (``plant = "xiao_3puu"``): (plant, controller or None for the open loop,
    trajectory, run options, claims in SI)."""
    from .actuators import VoiceCoilActuators
    from .controllers import TerminalSlidingMode
    from .plants import Xiao3PUUNominal

    a = s.actuators
    coil = {}
    for key, dim in (("k_f", "force_constant"), ("resistance", "resistance"), ("inductance", "inductance"),
                     ("max_voltage", "voltage")):
        if key in a:
            coil[key] = to_si(a[key], dim, f"actuators.{key}")
            if not coil[key] > 0:
                raise InputError(f"actuators.{key}: must be > 0, got {a[key]!r}")
    plant = Xiao3PUUNominal.paper(VoiceCoilActuators(**coil, hysteresis=_bouc_wen(a.get("hysteresis", {}), "1/A")))
    c = s.controller
    controller = None
    if c.get("type", "tsmc") == "tsmc":
        model = Xiao3PUUNominal.paper(VoiceCoilActuators(**coil))  # the controller knows no hysteresis
        gains = {}
        for key, name, dim in (("T", "T", "time"), ("bandwidth", "bandwidth_hz", "frequency"), ("rho", "rho", "jerk"),
                               ("boundary", "boundary", "acceleration")):
            if key in c:
                gains[name] = to_si(c[key], dim, f"controller.{key}")
        if "zeta" in c:
            gains["zeta"] = float(c["zeta"])
        if any(not v > 0 for v in gains.values()):
            raise InputError(f"controller: TSMC gains must be > 0, got {gains}")
        controller = TerminalSlidingMode(model, **gains)
        if controller.T >= s.duration:
            raise InputError(f"controller.T: the convergence time {controller.T:g} s must be shorter than the run "
                             f"({s.duration:g} s)")
    velocity = c.get("velocity", "observer")
    if velocity not in ("observer", "true"):
        raise InputError(f"controller.velocity: the 3-PUU loop offers \"observer\" and \"true\"; got {velocity!r}")
    trajectory, _ = _trajectory(s, lengths_to_si)
    start = s.trajectory.get("start_on", "reference" if controller is None else "rest")
    if start not in ("rest", "reference"):
        raise InputError(f"trajectory.start_on: \"rest\" (at the origin) or \"reference\"; got {start!r}")
    options = dict(duration=s.duration, dt=s.servo_period, velocity=velocity,
                   delay_samples=int(c.get("delay_samples", 0)), seed=s.seed,
                   disturbance=_disturbance(s.disturbance, "force"), force_noise=float(c.get("force_noise", 1.0)),
                   start=start, **_sensor_options(s.sensors))
    claims = []
    for k, claim in enumerate(s.claims.get("tracking", [])):
        _check(claim, {"window", "max", "name"}, f"claims.tracking[{k}]")
        lo, hi = (to_si(v, "time", f"claims.tracking[{k}].window") for v in claim["window"])
        claims.append({"name": claim.get("name", f"max error {claim['window'][0]}-{claim['window'][1]}"),
                       "window": (lo, hi), "max": to_si(claim["max"], "length", f"claims.tracking[{k}].max")})
    return plant, controller, trajectory, options, claims
