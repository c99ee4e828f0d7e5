"""Plants for the closed-loop simulator, advanced exactly over a servo period (zero-order hold).

Every plant offers the one small protocol :func:`flexdesign.sim.loop.run` uses, whatever paper it comes
from: ``discretise(dt)`` (before a run), ``initial_state(reference)`` (``reference``: the trajectory's
value and derivatives at t = 0, or None for at rest at the origin), ``step(x, u, d)`` (one servo period
under the held command u and disturbance d), ``sensors(x)`` and ``sensor_rates(x)``, ``pose(x)`` (the true
platform pose), ``actuator_states(x)`` (position and rate of each actuator: rods, or coil currents), plus
``J`` and ``M_S2P`` (what a controller decouples with), ``actuators`` (the actuators' model),
``coordinates`` (the pose's names and dimensions), ``controllers`` (the controller types it takes, the
first its default) and ``describe()`` (what ``metrics.json`` records of it).

* ``Li2021Nominal`` — the Li et al. (2021) stage as the paper models it: three walking piezo
  actuators x_i / u_i = k_a / (s (T_a s + 1)) (eq. 5, section 4.1), sensors S = J x (eq. 3) and pose
  P = M_S2P S (eq. 2) with the paper's printed J and M_S2P.  The disturbance d(t) of eq. (6) enters each
  actuator's acceleration.
* ``FEPlant`` — the same actuators driving a reduced FE model (``flexdesign rom --inputs displacement``)
  through its ports: each actuator's rod position is the free end of the series spring the ROM carries.
  The sensors and the true pose are the ROM's outputs; J is the ROM's static gain (what a user would
  identify on the real stage) and M_S2P the stage's sensor layout.
* ``FEPiezoPlant`` — piezo stacks (with hysteresis) at an FE plant's ports.
* ``Xiao3PUUNominal`` — the Xiao & Li 3-PUU stage's M q'' + K q = Q_F + f_D with voice coils.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError
from ..reference_data import LI2021_SENSOR_RADIUS, XIAO_3PUU, li2021_j, m_s2p
from ..rom.discrete import zoh
from .actuators import PiezoStackActuators, VoiceCoilActuators, WalkingPiezoActuators

POSE = (("z", "length", "m"), ("rx", "angle", "rad"), ("ry", "angle", "rad"))  # a z-tilt stage's pose
XYZ = (("x", "length", "m"), ("y", "length", "m"), ("z", "length", "m"))
DIMENSION_OF = {"x": ("length", "m"), "y": ("length", "m"), "z": ("length", "m"), "rx": ("angle", "rad"),
                "ry": ("angle", "rad"), "rz": ("angle", "rad")}


def pose_of(reference):
    """The pose at t = 0 of a reference (a trajectory's (value, derivatives...) tuple, or a plain pose)."""
    if reference is None:
        return None
    return np.asarray(reference[0] if isinstance(reference, tuple) else reference, float)


class _LinearPlant:
    """x_{k+1} = Ad x_k + Bu u_k + Bd d_k, the matrices from :meth:`discretise`."""

    n_actuators = 3
    stepped = False  # a nonlinear plant steps itself (and is never run by the compiled loop)
    actuator_units = ("m", "m_s")
    command_unit = "amplifier input (1 = k_a of speed)"
    controllers = ("smc", "pid")
    disturbance_unit = "acceleration"

    def step(self, x, u, d):
        Ad, Bu, Bd = self._discrete
        return Ad @ x + Bu @ u + Bd @ d

    def actuator_states(self, x: np.ndarray):
        a = x[: 2 * self.n_actuators].reshape(-1, 2)
        return a[:, 0], a[:, 1]

    @property
    def linear(self) -> bool:  # the gait's ripple makes the read-out nonlinear
        return not self.actuators.ripple and not self.stepped


@dataclass
class Li2021Nominal(_LinearPlant):
    J: np.ndarray
    M_S2P: np.ndarray
    actuators: WalkingPiezoActuators
    coordinates: tuple = POSE

    @classmethod
    def paper(cls, actuators: WalkingPiezoActuators | None = None):
        return cls(J=li2021_j(), M_S2P=m_s2p(LI2021_SENSOR_RADIUS), actuators=actuators or WalkingPiezoActuators())

    def discretise(self, dt: float):
        A, Bu, Bd = self.actuators.all_continuous()
        Ad, B = zoh(A, np.hstack([Bu, Bd]), dt)
        self._discrete = Ad, B[:, :3], B[:, 3:]
        return self._discrete

    def initial_state(self, reference) -> np.ndarray:
        """At rest on the reference's pose (the actuators' model starts at rest)."""
        x = np.zeros(6)
        if reference is not None:
            x[0::2] = np.linalg.solve(self.M_S2P @ self.J, pose_of(reference))
        return x

    def sensors(self, x: np.ndarray) -> np.ndarray:
        """Sensor readings (m) from the state (the rods, with the gait's ripple)."""
        return self.J @ self.actuators.rod(x[0::2])

    def sensor_rates(self, x: np.ndarray) -> np.ndarray:
        return self.J @ self.actuators.rod_rate(x[0::2], x[1::2])

    def pose(self, x: np.ndarray) -> np.ndarray:
        return self.M_S2P @ self.sensors(x)

    def describe(self) -> dict:
        return {"plant_J": self.J.tolist()}


class FEPlant(_LinearPlant):
    """Walking piezo actuators -> a reduced FE model's displacement inputs; state [actuators; r; r']."""

    def __init__(self, rom, actuators: WalkingPiezoActuators, source: str = "ROM",
                 disturbance_input: str = "acceleration"):
        info = rom.info
        if not all(name.endswith(".displacement") for name in rom.input_names) or len(rom.input_names) != 3:
            raise InputError(f"plant: {source} must have three actuator displacement inputs (flexdesign rom "
                             f"--inputs displacement --actuator-stiffness ...); it has {rom.input_names}")
        for key in ("M_S2P", "pose_outputs", "sensor_outputs"):
            if key not in info:
                raise InputError(f"plant: {source} is not a stage's ROM (no {key}); reduce a z_tilt_stage or "
                                 "another kind with sensors and a platform")
        missing = [n for n in info["pose_outputs"] + info["sensor_outputs"] if n not in rom.output_names]
        if missing:
            raise InputError(f"plant: {source} has no output(s) {missing}")
        self.rom, self.actuators, self.M_S2P = rom, actuators, np.asarray(info["M_S2P"], float)
        self.coordinates = tuple((n.split(".")[-1], *DIMENSION_OF[n.split(".")[-1]]) for n in info["pose_outputs"])
        sensors = [rom.output_names.index(n) for n in info["sensor_outputs"]]
        self.sensor_rows = rom.C[sensors]
        self.pose_rows = rom.C[[rom.output_names.index(n) for n in info["pose_outputs"]]]
        if self.M_S2P.shape != (3, 3):
            raise InputError(f"plant: {source}'s M_S2P is {self.M_S2P.shape}, the controller needs 3 sensors")
        self.J = rom.dc_gain()[sensors]  # static sensor readings per actuator position
        # d of eq. (6) on each actuator's acceleration (m/s^2), or a force on the structure at each port (N):
        # through the series spring k_a a port force f is the rod displaced by f / k_a
        self.disturbance_input = disturbance_input
        self.disturbance_unit = "force" if disturbance_input == "port_force" else "acceleration"
        k_a = info.get("actuator_stiffness_n_per_m")  # one N/m, or one per port (drives of different stiffness)
        self.k_a = None if k_a is None else np.asarray(k_a, float)
        self.source = source
        if disturbance_input == "port_force" and self.k_a is None:
            raise InputError(f"disturbance.input: {source} records no actuator stiffness for port forces")

    def _continuous(self):
        Aa, Bu, Bd = self.actuators.all_continuous()
        Ar, Br = self.rom.A, self.rom.B
        na, nr = Aa.shape[0], Ar.shape[0]
        A = np.zeros((na + nr, na + nr))
        A[:na, :na], A[na:, na:] = Aa, Ar
        A[na:, :na] = Br @ np.kron(np.eye(3), [[1.0, 0.0]])  # the rods' positions drive the springs
        if self.disturbance_input == "port_force":
            return A, np.vstack([Bu, np.zeros((nr, 3))]), np.vstack([np.zeros_like(Bd), Br / self.k_a])
        return A, np.vstack([Bu, np.zeros((nr, 3))]), np.vstack([Bd, np.zeros((nr, 3))])

    def discretise(self, dt: float):
        A, Bu, Bd = self._continuous()
        na = 2 * self.n_actuators
        ripple = np.vstack([np.zeros((na, 3)), self.rom.B])  # the gait's ripple: an extra rod displacement
        Ad, B = zoh(A, np.hstack([Bu, Bd, ripple]), dt)
        self._discrete = Ad, B[:, :3], B[:, 3:6]
        self._ripple = B[:, 6:]
        return self._discrete

    @property
    def stepped(self) -> bool:  # the ripple makes the plant nonlinear
        return bool(self.actuators.ripple)

    def step(self, x: np.ndarray, u: np.ndarray, d: np.ndarray) -> np.ndarray:
        """One servo period, the ripple of the rods' positions held over it."""
        Ad, Bu, Bd = self._discrete
        if not self.actuators.ripple:
            return Ad @ x + Bu @ u + Bd @ d
        smooth = x[0:2 * self.n_actuators:2]
        return Ad @ x + Bu @ u + Bd @ d + self._ripple @ (self.actuators.rod(smooth) - smooth)

    def initial_state(self, reference) -> np.ndarray:
        """At rest on the reference's pose (as the sensors measure it): rods placed by the static J."""
        x = np.zeros(6 + 2 * self.rom.n)
        if reference is not None:
            rods = np.linalg.solve(self.M_S2P @ self.J, pose_of(reference))
            x[0:6:2] = rods
            x[6:6 + self.rom.n] = np.linalg.solve(self.rom.K, self.rom.B_force @ rods)
        return x

    def sensors(self, x: np.ndarray) -> np.ndarray:
        return self.sensor_rows @ x[6:]

    def sensor_rates(self, x: np.ndarray) -> np.ndarray:
        return self.sensor_rows[:, : self.rom.n] @ x[6 + self.rom.n:]

    def pose(self, x: np.ndarray) -> np.ndarray:
        """The platform's true pose (its reference point's working DOFs)."""
        return self.pose_rows @ x[6:]

    def describe(self) -> dict:
        return {"plant_J": self.J.tolist()}


class FEPiezoPlant(FEPlant):
    """Piezo stacks -> a reduced FE model's displacement inputs: each port's rod is the stack's free
    stroke gain (V - h), its series spring the stack's own stiffness (the ROM's actuator stiffness).
    Nonlinear with the hysteresis, so stepped; state [h; r; r'] (V, ROM coordinates)."""

    stepped = True
    controllers = ("pid",)
    command_unit = "stack voltage (V)"
    disturbance_unit = "force"

    def __init__(self, rom, actuators: PiezoStackActuators, source: str = "ROM"):
        # port forces need the series (stack) stiffness: FEPlant refuses a ROM without one
        super().__init__(rom, WalkingPiezoActuators(), source, disturbance_input="port_force")
        self.actuators = actuators
        self._rods, self._speeds, self._V = np.zeros(3), np.zeros(3), np.zeros(3)

    @property
    def linear(self) -> bool:
        return False

    def discretise(self, dt: float):
        rom = self.rom
        self._Ad, B = zoh(rom.A, np.hstack([rom.B, rom.B / self.k_a]), dt)  # rods, and port forces as rods
        self._Bu, self._Bf = B[:, :3], B[:, 3:]
        self._dt = dt
        return self._Ad, self._Bu, self._Bf

    def step(self, x: np.ndarray, V: np.ndarray, f: np.ndarray) -> np.ndarray:
        act = self.actuators
        h_old = x[:3]
        h = act.hysteresis.step(h_old, V - self._V) if act.hysteresis.active else h_old
        self._V = V.copy()
        rods = act.gain * (V - h)
        self._speeds, self._rods = (rods - self._rods) / self._dt, rods
        r = self._Ad @ x[3:] + self._Bu @ rods + self._Bf @ f
        return np.concatenate([h, r])

    def initial_state(self, reference) -> np.ndarray:
        rods = np.zeros(3) if reference is None else np.linalg.solve(self.M_S2P @ self.J, pose_of(reference))
        self._rods, self._V = rods.copy(), rods / self.actuators.gain
        x = np.zeros(3 + 2 * self.rom.n)
        x[3:3 + self.rom.n] = np.linalg.solve(self.rom.K, self.rom.B_force @ rods)
        return x

    def actuator_states(self, x: np.ndarray):
        return self._rods.copy(), self._speeds.copy()

    def sensors(self, x: np.ndarray) -> np.ndarray:
        return self.sensor_rows @ x[3:]

    def sensor_rates(self, x: np.ndarray) -> np.ndarray:
        return self.sensor_rows[:, : self.rom.n] @ x[3 + self.rom.n:]

    def pose(self, x: np.ndarray) -> np.ndarray:
        return self.pose_rows @ x[3:]

    def describe(self) -> dict:
        act = self.actuators
        return {"plant_J": self.J.tolist(),
                "piezo_stack": {"gain_m_per_v": act.gain, "max_voltage_v": act.max_voltage, "stiffness_n_per_m": self.k_a.tolist(),
                                "blocked_force_n": np.asarray(act.blocked_force(self.k_a)).tolist()}}


@dataclass
class Xiao3PUUNominal:
    """M q'' + D q' + K q = B F + f_D (eq. 22; q = platform x, y, z in m): F the voice coils' forces
    along the limbs (Q_F = sum F_i c_3^i, eq. 23: B's columns are the limb directions c_3^i), f_D a
    force disturbance (N).  Nonlinear with the coils' hysteresis, so it is stepped, not discretised: the
    linear part [q, q', i] exactly over ``substeps`` sub-intervals of the servo period, the hysteresis
    state between them.  State [q, q', i, h] (m, m/s, A, A).  The numbers: ``reference_data.XIAO_3PUU``."""

    M: np.ndarray
    D: np.ndarray
    K: np.ndarray
    B: np.ndarray
    actuators: VoiceCoilActuators
    substeps: int = 4
    coordinates: tuple = XYZ
    stepped = True
    linear = False
    controllers = ("tsmc", "open_loop")
    actuator_units = ("A", "A_s")
    command_unit = "coil voltage (V)"
    disturbance_unit = "force"
    _previous: np.ndarray = field(default=None, repr=False)

    @classmethod
    def paper(cls, actuators: VoiceCoilActuators | None = None):
        p = XIAO_3PUU
        k = np.diag(p["stiffness_n_per_m"])
        m = p["mass_kg"] * np.eye(3)
        a = p["limb_angle_rad"]
        B = np.array([[np.cos(phi) * np.cos(a), np.sin(phi) * np.cos(a), np.sin(a)] for phi in p["limb_azimuths_rad"]]).T
        D = 2 * p["damping_ratio"] * np.sqrt(k * m)
        return cls(M=m, D=D, K=k, B=B, actuators=actuators or VoiceCoilActuators())

    @property
    def J(self) -> np.ndarray:  # the sensors read q itself (three capacitive sensors on x, y, z)
        return np.eye(3)

    M_S2P = property(lambda self: np.eye(3))

    def continuous(self):
        """(A, B) of [q, q', i] with inputs [V, h, f_D]."""
        a = self.actuators
        Minv = np.linalg.inv(self.M)
        force = self.B * a.k_f  # N per A of each coil
        A = np.zeros((9, 9))
        A[0:3, 3:6] = np.eye(3)
        A[3:6, 0:3], A[3:6, 3:6], A[3:6, 6:9] = -Minv @ self.K, -Minv @ self.D, Minv @ force
        A[6:9, 3:6] = -a.k_f * self.B.T / a.inductance  # back-EMF: each coil moves at c_3^i . q'
        A[6:9, 6:9] = -a.resistance / a.inductance * np.eye(3)
        Bm = np.zeros((9, 9))
        Bm[6:9, 0:3] = np.eye(3) / a.inductance
        Bm[3:6, 3:6] = -Minv @ force  # the hysteresis takes force away: F = k_f (i - h)
        Bm[3:6, 6:9] = Minv
        return A, Bm

    def discretise(self, dt: float):
        self._Ad, self._Bd = zoh(*self.continuous(), dt / self.substeps)
        self._dt = dt
        return self._Ad, self._Bd

    def step(self, x: np.ndarray, V: np.ndarray, f: np.ndarray) -> np.ndarray:
        """The state one servo period later under voltages V (held) and force disturbance f."""
        lin, h = x[:9].copy(), x[9:].copy()
        bw = self.actuators.hysteresis
        for _ in range(self.substeps):
            i_before = lin[6:9].copy()
            lin = self._Ad @ lin + self._Bd @ np.concatenate([V, h, f])
            if bw.active:
                h = bw.step(h, lin[6:9] - i_before)
        return np.concatenate([lin, h])

    def initial_state(self, reference=None, v=None, a=None) -> np.ndarray:
        """On the reference (q, q', q'' at t = 0: moving with it), with the nominal currents for it, h = 0;
        None: at rest at the origin.  A plain q (and v, a) is accepted too."""
        if reference is None:
            q = np.zeros(3)
        elif isinstance(reference, tuple):
            q, v, a = reference[0], reference[1], reference[2]
        else:
            q = reference
        v = np.zeros(3) if v is None else np.asarray(v, float)
        a = np.zeros(3) if a is None else np.asarray(a, float)
        i = np.linalg.solve(self.B * self.actuators.k_f, self.M @ a + self.D @ v + self.K @ np.asarray(q, float))
        self._previous = i.copy()
        return np.concatenate([q, v, i, np.zeros(3)])

    def feedforward(self, q, v, a, jerk) -> np.ndarray:
        """The nominal inverse model (no hysteresis): the coil voltages that make q(t) (open loop)."""
        act = self.actuators
        force = self.B * act.k_f
        i = np.linalg.solve(force, self.M @ a + self.D @ v + self.K @ q)
        di = np.linalg.solve(force, self.M @ jerk + self.D @ a + self.K @ v)
        return act.inductance * di + act.resistance * i + act.k_f * self.B.T @ v

    def sensors(self, x: np.ndarray) -> np.ndarray:
        return x[0:3].copy()

    def sensor_rates(self, x: np.ndarray) -> np.ndarray:
        return x[3:6].copy()

    def pose(self, x: np.ndarray) -> np.ndarray:
        return x[0:3].copy()

    def currents(self, x: np.ndarray) -> np.ndarray:
        return x[6:9].copy()

    def actuator_states(self, x: np.ndarray):
        """The coil currents and their change over the last servo period (A, A/s)."""
        i = self.currents(x)
        previous = i if self._previous is None else self._previous
        self._previous = i
        return i, (i - previous) / self._dt

    def acceleration(self, x: np.ndarray) -> np.ndarray:
        """q'' (m/s^2) from eq. (22) with the coils' true forces k_f (i - h)."""
        force = self.B * self.actuators.k_f @ (x[6:9] - x[9:])
        return np.linalg.solve(self.M, force - self.K @ x[0:3] - self.D @ x[3:6])

    def describe(self) -> dict:
        bw = self.actuators.hysteresis
        return {"hysteresis": {"A": bw.A, "beta_per_a": bw.beta, "gamma_per_a": bw.gamma}}
