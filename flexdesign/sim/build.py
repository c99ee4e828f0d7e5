"""A :class:`~flexdesign.inputs.simulation.SimSpec` -> an :class:`Experiment`: the plant (from :data:`PLANTS`, or
a ROM file), the controller built from the plant it controls (its actuators' model, its J and M_S2P,
scaled by ``[model_error]``), the trajectory in the plant's coordinates, the sensors, the run's options.
One path for every plant: each plant says which controllers it takes (``plant.controllers``)."""

from __future__ import annotations

import functools
import os
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..memory import check_memory
from ..reference_data import LI2021_SENSOR_RADIUS, LI2021_SMC, li2021_j, m_s2p
from ..inputs.schema import Field, Quantity, refuse
from ..inputs.simulation import CONTROLLER_COMMON, CONTROLLER_KEYS
from .actuators import BoucWen, PiezoStackActuators, VoiceCoilActuators, WalkingPiezoActuators
from .controllers import PID, ActuatorSpace, OpenLoop, SlidingMode, TaskSpace, TerminalSlidingMode
from .estimators import FORCE_NOISE, DisturbanceObserver, VelocityEstimator
from .plants import FEPiezoPlant, FEPlant, Li2021Nominal, Xiao3PUUNominal
from .sensors import CapacitiveSensors
from .trajectories import Helix, Sine, Steps, Table

TRACE_BYTES_PER_STEP = 6 * 3 * 8 + 8  # the trace's arrays (reference, pose, measured, actuator, rate, command, t)


@dataclass
class Experiment:
    plant: object
    controller: object
    trajectory: object
    sensors: CapacitiveSensors
    run_options: dict  # duration, dt, delay_samples, disturbance, start (flexdesign.sim.loop.run)
    step: tuple | None  # (time, start, target) of the last step, or None for a contour
    claims: dict  # settling_time s, accuracy (SI coordinates), tracking [{name, window, max}]
    disturbance: dict | None = None  # type, amplitude (SI: the plant's disturbance unit), frequency Hz


def build(s) -> Experiment:
    _check_memory(s)
    plant = make_plant(s)
    kind = s.controller.type or plant.controllers[0]
    if kind not in plant.controllers:
        refuse("controller.type", f"plant {_plant_name(s)!r} takes {list(plant.controllers)}; got {kind!r}")
    traj, step = trajectory(s, plant)
    sensors = make_sensors(s)
    start = s.trajectory.start_on or ("rest" if kind == "tsmc" else "reference")
    controller = make_controller(s, plant, kind, sensors)
    if isinstance(controller.law if hasattr(controller, "law") else None, TerminalSlidingMode) and \
            controller.law.T >= s.duration:
        refuse("controller.T", f"the convergence time {controller.law.T:g} s must be shorter than the run "
               f"({s.duration:g} s)")
    options = {"duration": s.duration, "dt": s.servo_period, "delay_samples": s.controller.delay_samples,
               "disturbance": disturbance(s.disturbance, plant.disturbance_unit), "start": start}
    return Experiment(plant, controller, traj, sensors, options, step, claims(s, plant),
                      disturbance_spec(s.disturbance, plant.disturbance_unit))


def _plant_name(s) -> str:
    return s.plant if s.plant in ("li2021", "xiao_3puu") else f"ROM file {s.plant!r}"


def _check_memory(s):
    steps = s.duration / s.servo_period
    check_memory(int(steps * TRACE_BYTES_PER_STEP), f"a run of {steps:.3g} servo periods",
                 "the trace's arrays", key="duration", advice="shorten the duration or lengthen the servo_period")


# -- plants ------------------------------------------------------------------------------------
def make_plant(s):
    a = s.actuators
    if s.plant == "xiao_3puu":
        return Xiao3PUUNominal.paper(voice_coils(a, with_hysteresis=True))
    if a.type == "piezo_stack":
        if s.plant == "li2021":
            refuse("actuators.type", "piezo stacks drive an FE plant (a ROM file with actuator stiffness)")
        if s.disturbance.input != "port_force" and s.disturbance.type != "none":
            refuse("disturbance.input", "a piezo-stack FE plant takes port forces (N), not actuator accelerations")
        return FEPiezoPlant(_rom(s.plant), piezo_stacks(a), source=f"ROM file {s.plant!r}")
    walking = walking_piezo(a)
    if s.plant == "li2021":
        if s.disturbance.input == "port_force":
            refuse("disturbance.input", "port forces act on an FE plant (a ROM file), not on a nominal plant")
        return Li2021Nominal.paper(walking)
    return FEPlant(_rom(s.plant), walking, source=f"ROM file {s.plant!r}", disturbance_input=s.disturbance.input)


def walking_piezo(a: dict) -> WalkingPiezoActuators:
    """The Li et al. WPA, eq. 5 (k_a, T_a: the paper's unless given), with the gait's imperfections."""
    given = {k: getattr(a, k) for k in ("k_a", "T_a", "max_speed", "dead_zone", "ripple", "step_length") if getattr(a, k) is not None}
    return WalkingPiezoActuators(**given)


def voice_coils(a: dict, with_hysteresis: bool) -> VoiceCoilActuators:
    given = {k: getattr(a, k) for k in ("k_f", "resistance", "inductance", "max_voltage") if getattr(a, k) is not None}
    return VoiceCoilActuators(**given, hysteresis=bouc_wen(a.hysteresis) if with_hysteresis else BoucWen())


def piezo_stacks(a: dict) -> PiezoStackActuators:
    given = {k: getattr(a, k) for k in ("gain", "max_voltage") if getattr(a, k) is not None}
    return PiezoStackActuators(**given, hysteresis=bouc_wen(a.hysteresis))


def bouc_wen(table: dict | None) -> BoucWen:
    if not table:
        return BoucWen()
    h = BoucWen(A=table.A, beta=table.beta, gamma=table.gamma)
    if h.beta + h.gamma < 0:
        refuse("actuators.hysteresis", f"got {table}", "0 <= A <= 1 and beta + gamma >= 0")
    return h


def _rom(path: str):
    """A ROM file, read once per version of the file (a study runs several simulations on one ROM)."""
    try:
        stamp = os.stat(path).st_mtime_ns
    except OSError:
        stamp = None  # the loader names the missing file
    return _rom_cached(path, stamp)


@functools.lru_cache(maxsize=4)
def _rom_cached(path: str, stamp):
    from ..rom.model import load as load_rom

    return load_rom(path)


# -- controllers -------------------------------------------------------------------------------
def make_controller(s, plant, kind: str, sensors: CapacitiveSensors):
    """The controller of type ``kind`` (its entry in :data:`CONTROLLER_BUILDERS`), its [controller] keys checked
    against the type's own (``spec.simulation.CONTROLLER_KEYS``)."""
    given = set(s.raw.get("controller") or {})
    foreign = sorted(given - set(CONTROLLER_COMMON) - set(CONTROLLER_KEYS[kind]))
    if foreign:
        owners = {k: [t for t, keys in CONTROLLER_KEYS.items() if k in keys] for k in foreign}
        refuse(f"controller.{foreign[0]}", f"a key of {' / '.join(owners[foreign[0]]) or 'no controller'}, but this "
               f"controller is {kind}", f"for {kind}: {', '.join(CONTROLLER_COMMON + CONTROLLER_KEYS[kind])}")
    return CONTROLLER_BUILDERS[kind](s, plant, sensors)


def _open_loop(s, plant, sensors):
    return OpenLoop(Xiao3PUUNominal.paper(voice_coils(s.actuators, with_hysteresis=False)))


def _terminal_sliding_mode(s, plant, sensors):
    c = s.controller
    model = Xiao3PUUNominal.paper(voice_coils(s.actuators, with_hysteresis=False))  # knows no hysteresis
    gains = {name: getattr(c, key) for key, name in (("T", "T"), ("bandwidth", "bandwidth_hz"), ("rho", "rho"),
                                            ("boundary", "boundary"), ("zeta", "zeta")) if getattr(c, key) is not None}
    velocity = c.velocity or "observer"
    if velocity not in ("observer", "true"):
        refuse("controller.velocity", f"got {velocity!r}", "\"observer\" or \"true\" (the 3-PUU loop)")
    observer = DisturbanceObserver(model, s.servo_period, sensors.noise_rms,
                                   c.force_noise if c.force_noise is not None else FORCE_NOISE)
    return TaskSpace(TerminalSlidingMode(model, **gains), observer, velocity)


def _sliding_mode(s, plant, sensors):
    c, me, act = s.controller, s.model_error, plant.actuators
    if not isinstance(act, WalkingPiezoActuators):
        refuse("controller.type", "the SMC's model is the walking piezo actuator; drive piezo stacks with "
               "type = \"pid\" (kp in V/m)")
    gains = {key: getattr(c, key) if getattr(c, key) is not None else LI2021_SMC[key]
             for key in ("gamma", "beta", "eta", "delta")}
    gains["lam"] = c.lambda_ if c.lambda_ is not None else LI2021_SMC["lam"]
    # the controller's model of the actuators: the plant's, as far off as [model_error] says
    law = SlidingMode(**gains, k_a=act.k_a * me.k_a_scale, T_a=act.T_a * me.T_a_scale)
    return _actuator_space(s, plant, sensors, law)


def _pid(s, plant, sensors):
    c = s.controller
    if c.kp is None:
        refuse("controller.kp", "missing (a PID needs kp, 1/m)")
    notches = []
    for k, n in enumerate(c.notches or []):
        if not n.frequency < 0.5 / s.servo_period:
            refuse(f"controller.notches[{k}].frequency", f"got {n['frequency']:g} Hz",
                   f"< the Nyquist frequency {0.5 / s.servo_period:g} Hz")
        notches.append((n.frequency, n.q))
    law = PID(kp=c.kp, ki=c.ki, kd=c.kd, dt=s.servo_period, notches=tuple(notches))
    return _actuator_space(s, plant, sensors, law)


def _actuator_space(s, plant, sensors, law):
    """A per-actuator law (smc, pid) in the paper's actuator coordinates: decoupled by the controller's J and
    M_S2P, with its velocity estimator."""
    c, me, act = s.controller, s.model_error, plant.actuators
    J_0, M_c = (plant.J, plant.M_S2P) if s.decoupling == "plant" else (li2021_j(), m_s2p(LI2021_SENSOR_RADIUS))
    J_c = J_0 * me.J_scale
    cond = np.linalg.cond(J_c)
    if not np.isfinite(cond) or cond > 1e8:
        refuse("model_error.J_scale", f"the controller's J would be singular (condition number {cond:.3g})")
    closed = np.linalg.eigvals(np.linalg.solve(J_c, plant.J))
    if np.any(closed.real <= 0):
        refuse("decoupling", f"J_controller^-1 J_plant has eigenvalue(s) {np.round(closed, 4).tolist()} with real "
               "part <= 0: the loop would run away; decouple with the plant's own J")
    velocity = c.velocity or "backward_difference"
    if velocity == "observer":
        refuse("controller.velocity", "got 'observer'", "backward_difference, lowpass, kalman or true")
    if velocity == "kalman" and not isinstance(act, WalkingPiezoActuators):
        refuse("controller.velocity", "the Kalman observer models the walking piezo actuator; use \"lowpass\" or "
               "\"backward_difference\" with piezo stacks")
    # the Kalman estimate's noises: the sensors' in actuator coordinates (J_c^-1 of them), and a random
    # acceleration the size of the disturbance bound the sliding mode is designed for (delta, um/s^2 -> m/s^2)
    channel_noise = sensors.noise_rms * np.linalg.norm(np.linalg.inv(J_c), axis=1)
    delta = (law.delta if isinstance(law, SlidingMode) else LI2021_SMC["delta"]) * 1e-6
    estimator = VelocityEstimator(velocity, s.servo_period, 3, cutoff_hz=c.cutoff,
                                  plant_matrices=act.discretise(s.servo_period) if velocity == "kalman" else None,
                                  noise_rms=channel_noise,
                                  process_noise=c.process_noise if c.process_noise is not None else delta)
    return ActuatorSpace(law, estimator, J_c, M_c)


# a controller type -> its builder (s, plant, sensors) -> controller; its keys: spec.simulation.CONTROLLER_KEYS
CONTROLLER_BUILDERS = {"smc": _sliding_mode, "pid": _pid, "tsmc": _terminal_sliding_mode, "open_loop": _open_loop}


def make_sensors(s) -> CapacitiveSensors:
    """[sensors] -> the loop's sensors (noise RMS: a peak-to-valley figure is ~6 sigma)."""
    x = s.sensors
    noise = x.noise_rms if x.noise_rms is not None else (x.noise_pv or 0.0) / 6
    return CapacitiveSensors(s.servo_period, noise, x.quantization, x.bandwidth, x.gain, s.seed)


# -- references, disturbances, claims -------------------------------------------------------------
def coordinates(values, plant, where: str) -> np.ndarray:
    """Three values in the plant's pose (z m, theta_x rad, theta_y rad; or x, y, z m)."""
    names = [c[0] for c in plant.coordinates]
    if not isinstance(values, (list, tuple)) or len(values) != 3:
        refuse(where, f"got {values!r}", f"three values [{', '.join(names)}] (the plant's pose)")
    return np.array([Field(name, Quantity(dim)).read(v, f"{where}[{k}]")
                     for k, (v, (name, dim, _)) in enumerate(zip(values, plant.coordinates))])


def trajectory(s, plant):
    """(trajectory, step) from [trajectory]; step = (time, start, target) of the last step, or None for a
    contour (sine, helix, table)."""
    traj = s.trajectory
    kind = traj.type
    zero = [0, 0, 0]
    if kind in ("step", "multi_step"):
        start = coordinates(traj.start or zero, plant, "trajectory.start")
        if kind == "step":
            if traj.target is None:
                refuse("trajectory.target", "missing (a step goes somewhere)")
            targets, times = [coordinates(traj.target, plant, "trajectory.target")], [traj.at]
        else:
            targets = [coordinates(p, plant, f"trajectory.targets[{k}]") for k, p in enumerate(traj.targets or [])]
            times = traj.times or []
            if not targets or len(targets) != len(times):
                refuse("trajectory.targets", "multi_step needs as many targets as times")
        if max(times) >= s.duration:
            refuse("trajectory", f"a step at {max(times):g} s is not inside the run ({s.duration:g} s)")
        return (Steps(start=start, times=list(times), targets=targets),
                (times[-1], start if len(targets) == 1 else targets[-2], targets[-1]))
    if kind == "sine":
        if traj.amplitude is None:
            refuse("trajectory.amplitude", "missing (a sine's size per coordinate)")
        return Sine(offset=coordinates(traj.offset or zero, plant, "trajectory.offset"),
                    amplitude=coordinates(traj.amplitude, plant, "trajectory.amplitude"),
                    frequency_hz=traj.frequency), None
    if kind == "helix":
        if [c[1] for c in plant.coordinates] != ["length"] * 3:
            refuse("trajectory.type", "a helix is a contour in x, y, z: use plant = \"xiao_3puu\"")
        centre = coordinates(traj.centre or zero, plant, "trajectory.centre")
        return Helix(centre=centre, radius=traj.radius, period=s.duration / traj.turns,
                     rise=traj.height / s.duration), None
    return _table(s), None


def _table(s) -> Table:
    """csv: time and three coordinates in SI (s, then m / rad), one header line."""
    traj = s.trajectory
    if traj.file is None:
        refuse("trajectory.file", "missing (a csv trajectory needs file = \"path.csv\": columns t, then three "
               "coordinates, SI)")
    path = Path(traj.file) if s.source_dir is None or Path(traj.file).is_absolute() else s.source_dir / traj.file
    try:
        with warnings.catch_warnings():  # an empty file: numpy's own warning; the refusal below says it
            warnings.simplefilter("ignore", UserWarning)
            table = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    except (OSError, ValueError) as exc:
        raise InputError(f"trajectory.file: cannot read {str(path)!r} as CSV (t, three coordinates): "
                         f"{str(exc).splitlines()[0]}") from None
    if table.shape[1] != 4 or len(table) < 2 or np.any(np.diff(table[:, 0]) <= 0) or not np.all(np.isfinite(table)):
        refuse("trajectory.file", f"{str(path)!r} is not t and three coordinates",
               "4 columns, >= 2 rows, increasing times, finite values")
    # a table that does not span the run would hold its end values without a word: refused instead
    t0, t1 = float(table[0, 0]), float(table[-1, 0])
    if t0 > 0 or t1 < s.duration:
        refuse("trajectory.file", f"{str(path)!r} spans {t0:g} .. {t1:g} s but the run lasts 0 .. {s.duration:g} s",
               f"a table from t <= 0 s to t >= {s.duration:g} s, or a duration <= {t1:g} s")
    return Table(table[:, 0], table[:, 1:])


def disturbance(d: dict, dimension: str):
    """d(t): none, constant or sine (three phases 0, 2, 4 rad), amplitude in ``dimension``; functions of a
    time or an array of times (the compiled loop takes them as arrays)."""
    if d.type == "none":
        return None
    amp = Field("amplitude", Quantity(dimension)).read(d.amplitude, "disturbance.amplitude")
    if d.type == "constant":
        return lambda t: np.full(np.shape(t) + (3,), amp)  # noqa: E731
    f = d.frequency
    return lambda t: amp * np.sin(2 * np.pi * f * np.asarray(t)[..., None] + np.array([0.0, 2.0, 4.0]))  # noqa: E731


def disturbance_spec(d, dimension: str) -> dict:
    """[disturbance] in SI: what :func:`disturbance` makes a function of, for the linearised loop's budget."""
    if d.type == "none":
        return {"type": "none"}
    amp = Field("amplitude", Quantity(dimension)).read(d.amplitude, "disturbance.amplitude")
    return {"type": d.type, "amplitude": float(amp), "frequency": d.frequency}


def claims(s, plant) -> dict:
    out = {"tracking": []}
    c = s.claims
    if c.settling_time is not None:
        out["settling_time"] = c.settling_time
    if c.accuracy is not None:
        out["accuracy"] = coordinates(c.accuracy, plant, "claims.accuracy")
    for k, claim in enumerate(c.tracking or []):
        lo, hi = claim.window
        if not hi > lo:
            refuse(f"claims.tracking[{k}].window", f"got {list(claim['window'])}", "from < to")
        out["tracking"].append({"name": claim.name or f"max error {lo:g}-{hi:g} s", "window": (lo, hi),
                                "max": claim.max})
    return out


def band(s, plant):
    return None if s.band is None else coordinates(s.band, plant, "band")


__all__ = ["Experiment", "band", "build", "coordinates"]
