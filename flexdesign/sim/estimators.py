"""Velocity (and position) estimates from sampled sensor readings, one channel per actuator.

The paper does not say how its DSP obtained x' for eq. (11); the choice matters with 11 nm of
sensor noise at 5 kHz (a backward difference turns it into ~50 um/s of velocity noise), so all of
these are offered:

* ``backward_difference`` — (x_k - x_{k-1}) / dt;
* ``lowpass`` — that difference through a first-order low-pass (``cutoff_hz``);
* ``kalman`` — a steady-state Kalman filter per actuator on its own model (states x, x'; the commanded
  speed a known input).  Process noise: a random acceleration held over each servo period, of RMS
  ``process_noise`` (m/s^2), by default the disturbance bound the sliding mode is designed for (its delta,
  eq. 9: 0.02 m/s^2 for the paper's gains); measurement noise: each actuator coordinate's, J_c^-1 of the
  sensors' (for the paper's J about 2.55 x the sensor sigma, the rows' norms of J^-1).  The old default,
  a white acceleration of unit intensity, was 3 500 x delta per sample and made the estimate worse than a
  backward difference;
* ``true`` — the plant's own velocity (an idealised loop, for comparison).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla

from ..errors import InputError

METHODS = ("backward_difference", "lowpass", "kalman", "true")


class VelocityEstimator:
    def __init__(self, method: str, dt: float, n: int, cutoff_hz: float = 500.0, plant_matrices=None,
                 noise_rms=0.0, process_noise: float = 0.02):
        """``noise_rms``: the measurement noise per channel (m; a number for all of them)."""
        if method not in METHODS:
            raise InputError(f"controller.velocity: must be one of {list(METHODS)}, got {method!r}")
        if method == "lowpass" and not cutoff_hz > 0:
            raise InputError(f"controller.cutoff: must be > 0 Hz, got {cutoff_hz!r}")
        self.method, self.dt, self.n = method, dt, n
        self.alpha = np.exp(-2 * np.pi * cutoff_hz * dt)
        self.prev = None
        self.v = np.zeros(n)
        if method == "kalman":
            Ad, Bd, Ed = plant_matrices
            self.Ad, self.Bd = Ad, Bd
            Q = np.outer(Ed[:, 0], Ed[:, 0]) * process_noise**2  # an acceleration held over the period
            C = np.array([[1.0, 0.0]])
            gains = []
            for sigma in np.broadcast_to(np.asarray(noise_rms, float), (n,)):
                R = np.array([[max(float(sigma), 1e-12) ** 2]])
                P = sla.solve_discrete_are(Ad.T, C.T, Q + 1e-30 * np.eye(2), R)
                gains.append((P @ C.T @ np.linalg.inv(C @ P @ C.T + R))[:, 0])
            self.K = np.array(gains)  # (n, 2) steady-state gains
            self.state = None

    def update(self, x_measured: np.ndarray, u_previous: np.ndarray, true_state=None):
        """(position, velocity) estimates after a new sample (m, m/s)."""
        if self.method == "true":
            return true_state[:, 0].copy(), true_state[:, 1].copy()
        if self.method == "kalman":
            if self.state is None:
                self.state = np.column_stack([x_measured, np.zeros(self.n)])
            predicted = self.state @ self.Ad.T + np.outer(u_previous, self.Bd[:, 0])
            innovation = x_measured - predicted[:, 0]
            self.state = predicted + innovation[:, None] * self.K
            return self.state[:, 0].copy(), self.state[:, 1].copy()
        if self.prev is None:
            self.prev = x_measured.copy()
        diff = (x_measured - self.prev) / self.dt
        self.prev = x_measured.copy()
        if self.method == "backward_difference":
            self.v = diff
        else:
            self.v = self.alpha * self.v + (1 - self.alpha) * diff
        return x_measured.copy(), self.v.copy()


FORCE_NOISE = 1.0  # N/sqrt(s): the observer's default for how fast its lumped force wanders


class DisturbanceObserver:
    """Position, velocity and acceleration of q from sampled positions and the known coil forces: a
    steady-state Kalman filter per axis on q'' = (u - k q - c q' + d) / m with a random-walk force d
    (the extended-state observer of model-based sliding-mode control: d lumps the hysteresis, the
    model's errors and the disturbances, so the acceleration estimate has no hysteresis bias).
    ``force_noise`` (N/sqrt(s)): how fast d may wander; with the sensor noise it sets the bandwidth."""

    def __init__(self, model, dt: float, noise_rms: float, force_noise: float = FORCE_NOISE):
        from ..rom.discrete import zoh

        self.model, self.dt = model, dt
        self.gains, self.Ad, self.Bd = [], [], []
        for axis in range(3):
            m, k, c = model.M[axis, axis], model.K[axis, axis], model.D[axis, axis]
            A = np.array([[0.0, 1.0, 0.0], [-k / m, -c / m, 1.0 / m], [0.0, 0.0, 0.0]])
            Ad, Bd = zoh(A, np.array([[0.0], [1.0 / m], [0.0]]), dt)
            Q = np.diag([0.0, 1e-18, force_noise**2 * dt])
            R = np.array([[max(noise_rms, 1e-12) ** 2]])
            C = np.array([[1.0, 0.0, 0.0]])
            P = sla.solve_discrete_are(Ad.T, C.T, Q + 1e-30 * np.eye(3), R)
            self.gains.append((P @ C.T @ np.linalg.inv(C @ P @ C.T + R))[:, 0])
            self.Ad.append(Ad), self.Bd.append(Bd[:, 0])
        self.state = None
        self.u_prev = None

    def update(self, q_measured: np.ndarray, force: np.ndarray):
        """(q, q', q'') estimates after a sample; ``force`` the coil forces on q now (N, B k_f i)."""
        if self.state is None:
            self.state = np.column_stack([q_measured, np.zeros(3), np.zeros(3)])
            u_prev = force
        else:
            u_prev = self.u_prev
        for axis in range(3):
            x = self.Ad[axis] @ self.state[axis] + self.Bd[axis] * u_prev[axis]
            self.state[axis] = x + self.gains[axis] * (q_measured[axis] - x[0])
        self.u_prev = force.copy()
        m = self.model
        q, v, d = self.state[:, 0], self.state[:, 1], self.state[:, 2]
        a = np.linalg.solve(m.M, force - m.K @ q - m.D @ v + d)
        return q.copy(), v.copy(), a
