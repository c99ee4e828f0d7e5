"""Plants for the closed-loop simulator, advanced exactly over a servo period (zero-order hold).

Every plant offers the same small interface to :func:`flexdesign.sim.loop.run`: ``discretise(dt)``
(state-space matrices of the whole plant for commands u and actuator disturbances d),
``initial_state(pose)`` (at rest on a pose), ``sensors(x)`` and ``sensor_rates(x)``, ``pose(x)`` (the true platform pose),
``actuator_states(x)`` (position and speed of each actuator), plus ``J`` and ``M_S2P`` (what a
controller decouples with) and ``actuators`` (the controller's actuator model).

* ``Li2021Nominal`` — the Li et al. (2021) stage as the paper models it: three walking piezo
  actuators x_i / u_i = k_a / (s (T_a s + 1)) (eq. 5, k_a = 1810 um/s per unit input, T_a = 0.00049
  s, section 4.1), sensors S = J x (eq. 3) and pose P = M_S2P S (eq. 2) with the paper's printed J
  and M_S2P.  The disturbance d(t) of eq. (6) enters each actuator's acceleration.
* ``FEPlant`` — the same actuators driving a reduced FE model (``flexdesign rom --inputs
  displacement``) through its ports: each actuator's rod position is the free end of the series
  spring the ROM carries (a stiff actuator is a spring in series, not an ideal displacement).  The
  sensors and the true pose are the ROM's outputs; J is the ROM's static gain (what a user would
  identify on the real stage) and M_S2P the stage's sensor layout.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..reference_data import LI2021_SENSOR_RADIUS, li2021_j, m_s2p
from .actuators import PiezoStackActuators, VoiceCoilActuators, WalkingPiezoActuators, zoh  # noqa: F401


class _ActuatorStates:
    n_actuators = 3

    def actuator_states(self, x: np.ndarray):
        a = x[: 2 * self.n_actuators].reshape(-1, 2)
        return a[:, 0], a[:, 1]


@dataclass
class Li2021Nominal(_ActuatorStates):
    J: np.ndarray
    M_S2P: np.ndarray
    actuators: WalkingPiezoActuators

    @classmethod
    def paper(cls, **actuator_options):
        return cls(J=li2021_j(), M_S2P=m_s2p(LI2021_SENSOR_RADIUS), actuators=WalkingPiezoActuators(**actuator_options))

    def discretise(self, dt: float):
        A, Bu, Bd = self.actuators.all_continuous()
        Ad, B = zoh(A, np.hstack([Bu, Bd]), dt)
        return Ad, B[:, :3], B[:, 3:]

    def initial_state(self, pose) -> np.ndarray:
        x = np.zeros(6)
        x[0::2] = np.linalg.solve(self.M_S2P @ self.J, pose)
        return x

    @property
    def linear(self) -> bool:  # the gait's ripple makes the read-out nonlinear
        return not self.actuators.ripple

    def sensors(self, x: np.ndarray) -> np.ndarray:
        """Sensor readings (m) from the state (the rods, with the gait's ripple)."""
        return self.J @ self.actuators.rod(x[0::2])

    def sensor_rates(self, x: np.ndarray) -> np.ndarray:
        return self.J @ self.actuators.rod_rate(x[0::2], x[1::2])

    def pose(self, x: np.ndarray) -> np.ndarray:
        return self.M_S2P @ self.sensors(x)


class FEPlant(_ActuatorStates):
    """Walking piezo actuators -> a reduced FE model's displacement inputs; state [actuators; r; r']."""

    def __init__(self, rom, actuators: WalkingPiezoActuators, source: str = "ROM", disturbance_input: str = "acceleration"):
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
        sensors = [rom.output_names.index(n) for n in info["sensor_outputs"]]
        self.sensor_rows = rom.C[sensors]
        self.pose_rows = rom.C[[rom.output_names.index(n) for n in info["pose_outputs"]]]
        if self.M_S2P.shape != (3, 3):
            raise InputError(f"plant: {source}'s M_S2P is {self.M_S2P.shape}, the controller needs 3 sensors")
        self.J = rom.dc_gain()[sensors]  # static sensor readings per actuator position
        # d of eq. (6) on each actuator's acceleration (m/s^2), or a force on the structure at each port (N):
        # through the series spring k_a a port force f is the rod displaced by f / k_a
        self.disturbance_input = disturbance_input
        self.k_a = info.get("actuator_stiffness_n_per_m")
        if disturbance_input == "port_force" and not self.k_a:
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
        self._discrete = Ad, B[:, :3], B[:, 3:6], B[:, 6:]
        return Ad, B[:, :3], B[:, 3:6]

    @property
    def stepped(self) -> bool:  # the ripple makes the plant nonlinear: stepped, not a matrix update
        return bool(self.actuators.ripple)

    def step(self, x: np.ndarray, u: np.ndarray, d: np.ndarray) -> np.ndarray:
        """One servo period, the ripple of the rods' positions now held over it."""
        Ad, Bu, Bd, Br = self._discrete
        smooth = x[0:2 * self.n_actuators:2]
        return Ad @ x + Bu @ u + Bd @ d + Br @ (self.actuators.rod(smooth) - smooth)

    def initial_state(self, pose) -> np.ndarray:
        """At rest on ``pose`` (z m, rx, ry rad as the sensors measure it): rods placed by the static J."""
        rods = np.linalg.solve(self.M_S2P @ self.J, pose)
        x = np.zeros(6 + 2 * self.rom.n)
        x[0:6:2] = rods
        x[6:6 + self.rom.n] = np.linalg.solve(self.rom.K, self.rom.B_force @ rods)
        return x

    def sensors(self, x: np.ndarray) -> np.ndarray:
        return self.sensor_rows @ x[6:]

    def sensor_rates(self, x: np.ndarray) -> np.ndarray:
        return self.sensor_rows[:, : self.rom.n] @ x[6 + self.rom.n:]

    def pose(self, x: np.ndarray) -> np.ndarray:
        """The platform's true pose (its reference point's z, rx, ry)."""
        return self.pose_rows @ x[6:]


class FEPiezoPlant(FEPlant):
    """Piezo stacks -> a reduced FE model's displacement inputs: each port's rod is the stack's free
    stroke gain (V - h), its series spring the stack's own stiffness (the ROM's actuator stiffness).
    Nonlinear with the hysteresis, so stepped (``step``); state [h; r; r'] (V, ROM coordinates)."""

    n_actuators = 3
    stepped = True

    def __init__(self, rom, actuators: PiezoStackActuators, source: str = "ROM", disturbance_input: str = "port_force"):
        if disturbance_input != "port_force":
            raise InputError("disturbance.input: a piezo-stack FE plant takes port forces (N), not actuator accelerations")
        # port forces need the series (stack) stiffness: FEPlant refuses a ROM without one
        super().__init__(rom, WalkingPiezoActuators(), source, disturbance_input="port_force")
        self.actuators = actuators
        self._rods, self._speeds, self._V = np.zeros(3), np.zeros(3), np.zeros(3)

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

    def initial_state(self, pose) -> np.ndarray:
        rods = np.linalg.solve(self.M_S2P @ self.J, pose)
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

# The Xiao & Li 3-PUU stage (001_467ba3f119a90a0c.txt) prints no masses or stiffnesses; these are
# plausible for its build (a 0.2 kg platform, three 45-deg limbs on 120-deg centres, voice coils with a
# +-500 um range) and are what ``plant = "xiao_3puu"`` uses:
XIAO_3PUU = {
    "mass_kg": 0.35,  # eq. (13): M + 3/4 m_l (0.2 kg + 3/4 x 0.05 kg) plus the P joints' coils, 0.1 kg
    "stiffness_n_per_m": (2.0e4, 2.0e4, 4.0e4),  # x, y, z: 10 N for 500 um laterally
    "damping_ratio": 0.01,  # structural, per axis
    "limb_angle_rad": np.radians(45.0),  # of each limb's c_3 to the base plane
    "limb_azimuths_rad": np.radians([0.0, 120.0, 240.0]),
}


@dataclass
class Xiao3PUUNominal:
    """M q'' + D q' + K q = B F + f_D (eq. 22; q = platform x, y, z in m): F the voice coils' forces
    along the limbs (Q_F = sum F_i c_3^i, eq. 23: B's columns are the limb directions c_3^i), f_D a
    force disturbance (N).  Nonlinear with the coils' hysteresis, so it is stepped (``step``), not
    discretised: the linear part [q, q', i] exactly over ``substeps`` sub-intervals of the servo
    period, the hysteresis state between them.  State [q, q', i, h] (m, m/s, A, A)."""

    M: np.ndarray
    D: np.ndarray
    K: np.ndarray
    B: np.ndarray
    actuators: VoiceCoilActuators
    substeps: int = 4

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

    def initial_state(self, q, v=None, a=None) -> np.ndarray:
        """On q (m) moving at v (m/s), accelerating at a, with the nominal currents for it, h = 0."""
        v = np.zeros(3) if v is None else np.asarray(v, float)
        a = np.zeros(3) if a is None else np.asarray(a, float)
        i = np.linalg.solve(self.B * self.actuators.k_f, self.M @ a + self.D @ v + self.K @ np.asarray(q, float))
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

    def acceleration(self, x: np.ndarray) -> np.ndarray:
        """q'' (m/s^2) from eq. (22) with the coils' true forces k_f (i - h)."""
        force = self.B * self.actuators.k_f @ (x[6:9] - x[9:])
        return np.linalg.solve(self.M, force - self.K @ x[0:3] - self.D @ x[3:6])
