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

# section 4.1 of seeds/000_5120a9f167896cf2.txt (units: um, urad)
LI2021_RADIUS = 173.75e-3  # m: what the printed M_S2P implies
LI2021_K_A = 1810e-6  # m/s per unit input
LI2021_T_A = 0.00049  # s


def m_s2p(radius: float) -> np.ndarray:
    """Eq. (2): pose [Z (m), theta_x (rad), theta_y (rad)] from three sensor readings (m).

    >>> np.round(m_s2p(173.75e-3)[1:], 6).tolist()  # rad/m = urad/um: the paper's printed rows 2 and 3
    [[-3.83693, 1.918465, 1.918465], [0.0, -3.322879, 3.322879]]
    """
    r = radius
    return np.array([[1 / 3, 1 / 3, 1 / 3],
                     [-2 / (3 * r), 1 / (3 * r), 1 / (3 * r)],
                     [0.0, -1 / (np.sqrt(3) * r), 1 / (np.sqrt(3) * r)]])


def li2021_j(rho: float = 0.9704, ratio: float = 0.4) -> np.ndarray:
    """The paper's J: a rigid platform on three supports, each sensor opposite its actuator at ``rho``
    of the actuator radius, each lever passing on ``ratio`` of the stroke:
    J_ii = ratio (1 - 2 rho) / 3, J_ij = ratio (1 + rho) / 3 (eigenvalues 0.400, -0.388, -0.388)."""
    J = np.full((3, 3), ratio * (1 + rho) / 3)
    np.fill_diagonal(J, ratio * (1 - 2 * rho) / 3)
    return J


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
        return cls(J=li2021_j(), M_S2P=m_s2p(LI2021_RADIUS), actuators=WalkingPiezoActuators(**actuator_options))

    def sensors(self, x: np.ndarray) -> np.ndarray:
        """Sensor readings (m) from the actuator displacements (m)."""
        return self.J @ x

    def pose(self, x: np.ndarray) -> np.ndarray:
        return self.M_S2P @ self.sensors(x)
