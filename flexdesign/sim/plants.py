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
import scipy.linalg as sla

from ..errors import InputError
from ..reference_data import LI2021_K_A, LI2021_SENSOR_RADIUS, LI2021_T_A, li2021_j, m_s2p


def zoh(A: np.ndarray, B: np.ndarray, dt: float):
    """Exact zero-order-hold discretisation: (Ad, Bd) with x_{k+1} = Ad x_k + Bd u_k."""
    n, m = B.shape
    big = np.zeros((n + m, n + m))
    big[:n, :n], big[:n, n:] = A, B
    E = sla.expm(big * dt)
    return E[:n, :n], E[:n, n:]


@dataclass
class WalkingPiezoActuators:
    """n identical actuators x'' = -x'/T_a + (k_a/T_a) u + d; state [x, x'] each (m, m/s)."""

    k_a: float = LI2021_K_A
    T_a: float = LI2021_T_A
    n: int = 3
    max_speed: float | None = None  # m/s: the gait's top speed (saturation of k_a u)

    def continuous(self):
        """(A, B) of one actuator: state [x, x'], inputs [u, d]."""
        return np.array([[0.0, 1.0], [0.0, -1.0 / self.T_a]]), np.array([[0.0, 0.0], [self.k_a / self.T_a, 1.0]])

    def discretise(self, dt: float):
        """Exact ZOH matrices for one actuator: x_{k+1} = Ad x_k + Bd u_k + Ed d_k."""
        Ad, Bd = zoh(*self.continuous(), dt)
        return Ad, Bd[:, :1], Bd[:, 1:]

    def all_continuous(self):
        """(A, B_u, B_d) of all n actuators, state [x_1, x_1', x_2, ...]."""
        A, B = self.continuous()
        eye = np.eye(self.n)
        return np.kron(eye, A), np.kron(eye, B[:, :1]), np.kron(eye, B[:, 1:])

    def saturate(self, u: np.ndarray) -> np.ndarray:
        if self.max_speed is None:
            return u
        limit = self.max_speed / self.k_a
        return np.clip(u, -limit, limit)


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

    def sensors(self, x: np.ndarray) -> np.ndarray:
        """Sensor readings (m) from the state."""
        return self.J @ x[0::2]

    def sensor_rates(self, x: np.ndarray) -> np.ndarray:
        return self.J @ x[1::2]

    def pose(self, x: np.ndarray) -> np.ndarray:
        return self.M_S2P @ self.sensors(x)


class FEPlant(_ActuatorStates):
    """Walking piezo actuators -> a reduced FE model's displacement inputs; state [actuators; r; r']."""

    def __init__(self, rom, actuators: WalkingPiezoActuators, source: str = "ROM"):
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

    def _continuous(self):
        Aa, Bu, Bd = self.actuators.all_continuous()
        Ar, Br = self.rom.A, self.rom.B
        na, nr = Aa.shape[0], Ar.shape[0]
        A = np.zeros((na + nr, na + nr))
        A[:na, :na], A[na:, na:] = Aa, Ar
        A[na:, :na] = Br @ np.kron(np.eye(3), [[1.0, 0.0]])  # the rods' positions drive the springs
        return A, np.vstack([Bu, np.zeros((nr, 3))]), np.vstack([Bd, np.zeros((nr, 3))])

    def discretise(self, dt: float):
        A, Bu, Bd = self._continuous()
        Ad, B = zoh(A, np.hstack([Bu, Bd]), dt)
        return Ad, B[:, :3], B[:, 3:]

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
