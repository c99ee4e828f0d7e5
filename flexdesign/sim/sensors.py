"""Capacitive displacement sensors as the loop samples them: gain, bandwidth, noise, quantisation.

Each channel reads ``gain`` x the true value through a first-order low-pass of ``bandwidth_hz`` (the
probe electronics; discretised exactly for a reading that changes once per servo period), adds white
noise (RMS; the papers quote peak-to-valley, ~6 sigma) and rounds to the converter's ``quantum``.
"""

from __future__ import annotations

import numpy as np


class CapacitiveSensors:
    def __init__(self, dt: float, noise_rms: float = 0.0, quantum: float = 0.0, bandwidth_hz: float | None = None,
                 gain: float = 1.0, seed: int = 1):
        self.noise_rms, self.quantum, self.gain = noise_rms, quantum, gain
        self.alpha = 0.0 if not bandwidth_hz else float(np.exp(-2 * np.pi * bandwidth_hz * dt))
        self.rng = np.random.default_rng(seed)
        self.filtered = None

    def read(self, true_values: np.ndarray) -> np.ndarray:
        """One sample of every channel (the true values' unit)."""
        y = self.gain * np.asarray(true_values, float)
        self.filtered = y if self.filtered is None else self.alpha * self.filtered + (1 - self.alpha) * y
        out = self.filtered + (self.rng.normal(0.0, self.noise_rms, y.shape) if self.noise_rms > 0 else 0.0)
        return np.round(out / self.quantum) * self.quantum if self.quantum > 0 else out
