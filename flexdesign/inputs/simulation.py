"""Simulation files (TOML) -> :class:`SimSpec`: the plant, the digital controller and its estimator, the
sensors, the actuators, the reference, disturbances and claims, each table declared once.

Coordinates (a trajectory's start, targets, offsets; a band; accuracy claims) are three values in the
plant's pose: [z, theta_x, theta_y] for the Li stage and a z-tilt stage's ROM, [x, y, z] for the 3-PUU
stage; they are read when the plant is known (:func:`flexdesign.sim.build.build`), with the same one-line
errors.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from .files import read_toml
from .schema import (REQUIRED, Anything, Choice, Field, Integer, ListOf, Nested, Number, Quantity, Table, Text, Vector,
                     record, refuse)

BUILT_IN = ("li2021", "xiao_3puu")
# each controller type and the [controller] keys it reads beyond CONTROLLER_COMMON (a key of another type is
# refused, not ignored); its builder is flexdesign.sim.build.CONTROLLER_BUILDERS[type]
CONTROLLER_KEYS = {"smc": ("gamma", "beta", "eta", "lambda", "delta", "process_noise"),
                   "pid": ("kp", "ki", "kd", "notches", "process_noise"),
                   "tsmc": ("T", "bandwidth", "zeta", "rho", "boundary", "force_noise"),
                   "open_loop": ()}
CONTROLLER_COMMON = ("type", "velocity", "cutoff", "delay_samples")
CONTROLLERS = tuple(CONTROLLER_KEYS)
VELOCITY = ("backward_difference", "lowpass", "kalman", "true", "observer")
TRAJECTORIES = ("step", "multi_step", "sine", "helix", "csv")
COORDINATES = ListOf(Anything("a length or an angle"), min_items=3)


def positive(key, dimension, default, doc, **kw) -> Field:
    return Field(key, Quantity(dimension), default, doc, minimum=0.0, exclusive=True, **kw)


def gain(key, doc, default=None) -> Field:
    return Field(key, Number(), default, doc, minimum=0.0, exclusive=True)


NOTCH = Table("notches", "a notch filter on the PID's output (scipy.signal.iirnotch at the servo rate)", [
    positive("frequency", "frequency", REQUIRED, "its centre frequency (below the Nyquist frequency)"),
    gain("q", "its quality factor", 5.0),
])

CONTROLLER = Table("controller", "the digital controller: its law, gains and state estimator", [
    Field("type", Choice(CONTROLLERS), None, "smc (Li et al. eq. 7-11) or pid on the Li stage and its FE plants; "
          "tsmc (Xiao & Li's terminal sliding mode) or open_loop on the 3-PUU", default_doc="the plant's"),
    Field("velocity", Choice(VELOCITY), None, "the velocity estimate: backward_difference, lowpass, kalman or true "
          "(smc, pid); observer or true (tsmc)", default_doc="backward_difference; tsmc: observer"),
    positive("cutoff", "frequency", "500 Hz", "the lowpass velocity estimate's cutoff"),
    Field("delay_samples", Integer(), 0, "computation delay, in servo periods", minimum=0, maximum=1000),
    gain("gamma", "SMC reaching gain (1/s)", None), gain("beta", "SMC switching gain (um/s^2)", None),
    gain("eta", "SMC boundary layer (um/s)", None), gain("lambda", "SMC sliding-surface slope (1/s)", None),
    gain("delta", "SMC robustness gain (um/s^2): the disturbance bound", None),
    Field("process_noise", Number(), None, "Kalman velocity estimate: the random acceleration's RMS per servo "
          "period (m/s^2)", minimum=0.0, exclusive=True, default_doc="the SMC's delta (0.02 m/s^2 for the paper's)"),
    Field("kp", Number(), None, "PID proportional gain (1/m)"),
    Field("ki", Number(), 0.0, "PID integral gain (1/(m s))"),
    Field("kd", Number(), 0.0, "PID derivative gain (s/m)"),
    Field("notches", Nested(NOTCH, many=True), None, "PID notch filters"),
    positive("T", "time", None, "TSMC: the finite convergence time of p(t)"),
    positive("bandwidth", "frequency", None, "TSMC: the sliding surface's bandwidth"),
    gain("zeta", "TSMC: the surface's damping ratio", None),
    positive("rho", "jerk", None, "TSMC: the switching gain (bounds the unmodelled terms)"),
    positive("boundary", "acceleration", None, "TSMC: the switching's boundary layer"),
    gain("force_noise", "TSMC observer: how fast the lumped force disturbance wanders (N/sqrt(s))", None),
])

SENSORS = Table("sensors", "the capacitive sensors as the loop samples them", [
    Field("noise_pv", Quantity("length"), None, "peak-to-valley noise (~6 sigma)", minimum=0.0, default_doc="0 m"),
    Field("noise_rms", Quantity("length"), None, "RMS noise (instead of noise_pv)", minimum=0.0),
    Field("quantization", Quantity("length"), 0.0, "the converter's quantum", minimum=0.0),
    positive("bandwidth", "frequency", None, "first-order probe electronics", default_doc="none"),
    gain("gain", "calibration gain (1 = calibrated)", 1.0),
])

DISTURBANCE = Table("disturbance", "a disturbance on every actuator", [
    Field("type", Choice(("none", "constant", "sine")), "none", "its shape"),
    Field("amplitude", Anything("an acceleration (m/s^2) or, with input = port_force, a force (N)"), 0.0,
          "its size"),
    positive("frequency", "frequency", "10 Hz", "a sine's frequency (phases 0, 2, 4 rad)"),
    Field("input", Choice(("acceleration", "port_force")), "acceleration",
          "eq. 6's d on each actuator's acceleration, or a force at each port of an FE plant"),
])

TRAJECTORY = Table("trajectory", "the reference: three coordinates of the plant's pose and their derivatives", [
    Field("type", Choice(TRAJECTORIES), REQUIRED, "its shape"),
    Field("start", COORDINATES, None, "step, multi_step: where it starts", default_doc="[0, 0, 0]"),
    Field("target", COORDINATES, None, "step: where it goes"),
    Field("at", Quantity("time"), 0.0, "step: when", minimum=0.0),
    Field("targets", ListOf(COORDINATES), None, "multi_step: the targets"),
    Field("times", ListOf(Quantity("time")), None, "multi_step: when each is commanded"),
    Field("offset", COORDINATES, None, "sine: its centre", default_doc="[0, 0, 0]"),
    Field("amplitude", COORDINATES, None, "sine: per coordinate"),
    positive("frequency", "frequency", "1 Hz", "sine: its frequency"),
    Field("centre", COORDINATES, None, "helix: its centre", default_doc="[0, 0, 0]"),
    positive("radius", "length", "500 um", "helix: radius (Xiao & Li: 500 um)"),
    Field("height", Quantity("length"), "400 um", "helix: rise over the run (Xiao & Li: 400 um)"),
    gain("turns", "helix: turns over the run", 2),
    Field("file", Text("a CSV file"), None, "csv: t and three coordinates (SI), one header line; the "
          "times must span the run (from <= 0 s to >= duration: a shorter table is refused, not held)"),
    Field("start_on", Choice(("rest", "reference")), None, "rest: at rest at the origin; reference: on the "
          "reference at t = 0 (moving with it where the plant can)", default_doc="reference; tsmc: rest"),
])

HYSTERESIS = Table("hysteresis", "Bouc-Wen hysteresis dh = A dx - beta |dx| h - gamma dx |h|", [
    Field("A", Number(), 1.0, "", minimum=0.0, maximum=1.0),
    Field("beta", Number(), 0.0, "(1/A for voice coils, 1/V for piezo stacks)"),
    Field("gamma", Number(), 0.0, "(beta + gamma >= 0)"),
])

ACTUATORS = Table("actuators", "the actuators' model", [
    Field("type", Choice(("walking_piezo", "piezo_stack")), "walking_piezo",
          "walking piezo drives (Li et al.), or piezo stacks at an FE plant's ports"),
    positive("max_speed", "velocity", None, "walking piezo: top speed (saturation)", default_doc="none"),
    positive("k_a", "velocity", None, "walking piezo: speed per unit input (eq. 5)", default_doc="the paper's 1810 um/s"),
    positive("T_a", "time", None, "walking piezo: inertial constant (eq. 5)", default_doc="the paper's 0.49 ms"),
    Field("dead_zone", Number(), 0.0, "walking piezo: commands below it move nothing (unit input)", minimum=0.0),
    Field("ripple", Quantity("length"), 0.0, "walking piezo: the gait's position ripple", minimum=0.0),
    positive("step_length", "length", "3 um", "walking piezo: the gait's step"),
    positive("k_f", "force_constant", None, "voice coil force constant", default_doc="5 N/A"),
    positive("resistance", "resistance", None, "voice coil resistance", default_doc="2 ohm"),
    positive("inductance", "inductance", None, "voice coil inductance", default_doc="2 mH"),
    positive("max_voltage", "voltage", None, "voice coil or stack voltage limit", default_doc="24 V; stack 150 V"),
    positive("gain", "length_per_voltage", None, "piezo stack free stroke per volt", default_doc="0.15 um/V"),
    Field("hysteresis", Nested(HYSTERESIS), None, "Bouc-Wen hysteresis of the force (coils) or stroke (stacks)"),
])

TRACKING_CLAIM = Table("tracking", "a tracking-error claim over a window", [
    Field("name", Text(), None, "its name", default_doc="max error t0-t1"),
    Field("window", Vector(Quantity("time"), 2, ("from", "to")), REQUIRED, "the window"),
    Field("max", Quantity("length"), REQUIRED, "the largest error claimed", minimum=0.0),
])

CLAIMS = Table("claims", "a paper's claims, judged on the run", [
    positive("settling_time", "time", None, "every stepped axis settles within"),
    Field("accuracy", COORDINATES, None, "steady-state peak error per coordinate"),
    Field("tracking", Nested(TRACKING_CLAIM, many=True), None, "tracking-error claims"),
])

MODEL_ERROR = Table("model_error", "the controller's model against the plant", [
    gain("J_scale", "the controller's J = J_scale x the plant's", 1.0),
    gain("T_a_scale", "its actuator T_a = T_a_scale x the plant's", 1.0),
    gain("k_a_scale", "its actuator k_a = k_a_scale x the plant's", 1.0),
])

SIMULATION = Table("simulation", "a closed-loop simulation", [
    Field("plant", Text("li2021, xiao_3puu or a ROM file"), REQUIRED,
          "the nominal Li et al. plant, the nominal Xiao & Li 3-PUU, or a stage's ROM file (.npz .mat .json)"),
    Field("description", Text(), None, "a line for the reports"),
    positive("duration", "time", "0.5 s", "the run"),
    positive("servo_period", "time", "0.2 ms", "the controller's sample time (< duration)"),
    Field("seed", Integer(), 1, "the sensor noise's random seed"),
    Field("decoupling", Choice(("plant", "paper")), "plant",
          "the controller's J and M_S2P: the plant's static ones, or the paper's printed ones"),
    Field("windows", ListOf(Quantity("time")), None, "tracking-error windows' edges (increasing)"),
    Field("band", COORDINATES, None, "the settling band per coordinate", default_doc="2 % of each step"),
    Field("controller", Nested(CONTROLLER), None, "the controller"),
    Field("sensors", Nested(SENSORS), None, "the sensors"),
    Field("actuators", Nested(ACTUATORS), None, "the actuators"),
    Field("disturbance", Nested(DISTURBANCE), None, "a disturbance"),
    Field("trajectory", Nested(TRAJECTORY), REQUIRED, "the reference"),
    Field("claims", Nested(CLAIMS), None, "claims to judge"),
    Field("model_error", Nested(MODEL_ERROR), None, "the controller's model error"),
])


# the tables' values as typed records (s.controller.kp, s.trajectory.type), not plain dicts
Notch, Controller, Sensors, Disturbance, Trajectory, Hysteresis, Actuators, TrackingClaim, Claims, ModelError = (
    record(t) for t in (NOTCH, CONTROLLER, SENSORS, DISTURBANCE, TRAJECTORY, HYSTERESIS, ACTUATORS, TRACKING_CLAIM,
                        CLAIMS, MODEL_ERROR))


@dataclass
class SimSpec:
    plant: str
    duration: float
    servo_period: float
    seed: int
    controller: Controller  # CONTROLLER's keys (converted; None where absent)
    sensors: Sensors
    disturbance: Disturbance
    trajectory: Trajectory
    actuators: Actuators = field(default_factory=lambda: ACTUATORS.read({}))
    band: list | None = None  # raw coordinates (read with the plant's pose)
    claims: Claims = field(default_factory=lambda: CLAIMS.read({}))
    model_error: ModelError = field(default_factory=lambda: MODEL_ERROR.read({}))
    name: str = "sim"
    decoupling: str = "plant"
    windows: list = field(default_factory=list)  # s: tracking-error windows [t0, t1), [t1, t2), ...
    source_dir: Path | None = None
    raw: dict = field(default_factory=dict)  # the file as written (a study replaces its plant)


def load(path) -> SimSpec:
    data, _ = read_toml(path, "simulation file")
    return parse(data, name=Path(path).stem, source_dir=Path(path).parent)


def parse(data: dict, name: str = "sim", source_dir: Path | None = None) -> SimSpec:
    """``plant``: a built-in plant or a ROM file from ``flexdesign rom`` (relative to the file's folder)."""
    v = SIMULATION.read(data, "")
    plant = v["plant"]
    if plant not in BUILT_IN:
        if not Path(plant).suffix:  # a misspelt built-in; a file's format is the ROM reader's to judge
            refuse("plant", f"got {plant!r}", f"a built-in plant {list(BUILT_IN)} or a ROM file (.npz, .mat, .json) "
                   "from flexdesign rom")
        path = Path(plant) if source_dir is None or Path(plant).is_absolute() else Path(source_dir) / plant
        plant = str(path)
    if v["servo_period"] >= v["duration"]:
        refuse("servo_period", f"{v['servo_period']:g} s is not shorter than the duration {v['duration']:g} s")
    windows = v["windows"] or []
    if any(b <= a for a, b in zip(windows, windows[1:])):
        refuse("windows", f"got {data['windows']}", "increasing times")
    empty = lambda table: table.read({})  # noqa: E731  (an absent table: its defaults)
    return SimSpec(plant=plant, duration=v["duration"], servo_period=v["servo_period"], seed=v["seed"],
                   controller=v["controller"] or empty(CONTROLLER), sensors=v["sensors"] or empty(SENSORS),
                   disturbance=v["disturbance"] or empty(DISTURBANCE), trajectory=v["trajectory"],
                   actuators=v["actuators"] or empty(ACTUATORS), band=v["band"], claims=v["claims"] or empty(CLAIMS),
                   model_error=v["model_error"] or empty(MODEL_ERROR), name=name, decoupling=v["decoupling"],
                   windows=windows, source_dir=source_dir, raw=dict(data))
