"""Plants for the closed-loop simulator, advanced exactly over a servo period (zero-order hold).

``Li2021Nominal``: the Li et al. (2021) stage as the paper models it — three walking piezo actuators
x_i / u_i = k_a / (s (T_a s + 1)) (eq. 5, k_a = 1810 um/s per unit input, T_a = 0.00049 s, section
4.1), sensors S = J x (eq. 3) and pose P = M_S2P S (eq. 2) with the paper's printed J and M_S2P.
The disturbance d(t) of eq. (6) enters each actuator's acceleration.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from ..reference_data import LI2021_K_A, LI2021_SENSOR_RADIUS, LI2021_T_A, li2021_j, m_s2p


@dataclass
class WalkingPiezoActuators:
    """n identical actuators x'' = -x'/T_a + (k_a/T_a) u + d; state [x, x'] each (m, m/s)."""

    k_a: float = LI2021_K_A
    T_a: float = LI2021_T_A
    n: int = 3
    max_speed: float | None = None  # m/s: the gait's top speed (saturation of k_a u)

    def discretise(self, dt: float):
        """Exact ZOH matrices for one actuator: x_{k+1} = Ad x_k + Bd u_k + Ed d_k."""
        A = np.array([[0.0, 1.0], [0.0, -1.0 / self.T_a]])
        B = np.array([[0.0, 0.0], [self.k_a / self.T_a, 1.0]])  # columns: u, d
        n = 2
        big = np.zeros((n + 2, n + 2))
        big[:n, :n], big[:n, n:] = A, B
        E = sla.expm(big * dt)
        return E[:n, :n], E[:n, n:n + 1], E[:n, n + 1:n + 2]

    def saturate(self, u: np.ndarray) -> np.ndarray:
        if self.max_speed is None:
            return u
        limit = self.max_speed / self.k_a
        return np.clip(u, -limit, limit)


@dataclass
class Li2021Nominal:
    J: np.ndarray
    M_S2P: np.ndarray
    actuators: WalkingPiezoActuators

    @classmethod
    def paper(cls, **actuator_options):
        return cls(J=li2021_j(), M_S2P=m_s2p(LI2021_SENSOR_RADIUS), actuators=WalkingPiezoActuators(**actuator_options))

    def sensors(self, x: np.ndarray) -> np.ndarray:
        """Sensor readings (m) from the actuator displacements (m)."""
        return self.J @ x

    def pose(self, x: np.ndarray) -> np.ndarray:
        return self.M_S2P @ self.sensors(x)
