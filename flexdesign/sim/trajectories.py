"""Pose references (z m, theta_x rad, theta_y rad) with their first two derivatives."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Steps:
    """Piecewise-constant: ``start`` before ``times[0]``, then ``targets[k]`` from ``times[k]``."""

    start: np.ndarray
    times: list
    targets: list

    def __call__(self, t: float):
        p = np.asarray(self.start, float)
        for when, target in zip(self.times, self.targets):
            if t >= when:
                p = np.asarray(target, float)
        return p, np.zeros(3), np.zeros(3)

    @property
    def stepped_axes(self) -> np.ndarray:
        """True for each axis that some step moves."""
        moved = np.zeros(3, bool)
        previous = np.asarray(self.start, float)
        for target in self.targets:
            moved |= ~np.isclose(np.asarray(target, float), previous, rtol=0, atol=1e-15)
            previous = np.asarray(target, float)
        return moved


@dataclass
class Sine:
    """offset + amplitude sin(2 pi f t) per axis."""

    offset: np.ndarray
    amplitude: np.ndarray
    frequency_hz: float

    def __call__(self, t: float):
        w = 2 * np.pi * self.frequency_hz
        a = np.asarray(self.amplitude, float)
        return (np.asarray(self.offset, float) + a * np.sin(w * t), a * w * np.cos(w * t), -a * w**2 * np.sin(w * t))

    stepped_axes = None
