"""Velocity (and position) estimates from sampled sensor readings, one channel per actuator.

The paper does not say how its DSP obtained x' for eq. (11); the choice matters with 11 nm of
sensor noise at 5 kHz (a backward difference turns it into ~50 um/s of velocity noise), so all of
these are offered:

* ``backward_difference`` — (x_k - x_{k-1}) / dt;
* ``lowpass`` — that difference through a first-order low-pass (``cutoff_hz``);
* ``kalman`` — a steady-state Kalman filter on the actuator model itself (states x, x'; the
  commanded speed is a known input; process noise on the acceleration, ``process_noise`` m/s^2 RMS);
* ``true`` — the plant's own velocity (an idealised loop, for comparison).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla

from ..errors import InputError

METHODS = ("backward_difference", "lowpass", "kalman", "true")


class VelocityEstimator:
    def __init__(self, method: str, dt: float, n: int, cutoff_hz: float = 500.0, plant_matrices=None,
                 noise_rms: float = 0.0, process_noise: float = 1.0):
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
            Q = np.outer(Ed[:, 0], Ed[:, 0]) * process_noise**2 / dt  # white acceleration noise
            R = np.array([[max(noise_rms, 1e-12) ** 2]])
            C = np.array([[1.0, 0.0]])
            P = sla.solve_discrete_are(Ad.T, C.T, Q + 1e-30 * np.eye(2), R)
            self.K = P @ C.T @ np.linalg.inv(C @ P @ C.T + R)  # (2, 1) steady-state gain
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
            self.state = predicted + np.outer(innovation, self.K[:, 0])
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
