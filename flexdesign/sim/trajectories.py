"""References for the loop: three coordinates (the Li stage's pose z m, theta_x rad, theta_y rad, or
the 3-PUU platform's x, y, z in m) with their derivatives.

``trajectory(t)`` gives (value, first, second derivative); ``trajectory.at(t)`` adds the third (a
relative-degree-3 controller, the terminal sliding mode of a voltage-driven voice coil, needs it).
"""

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

    def at(self, t: float):
        return (*self(t), np.zeros(3))

    def sample(self, t: np.ndarray):
        """(value, first, second derivative) at every time of ``t``: (n, 3) arrays."""
        p = np.tile(np.asarray(self.start, float), (len(t), 1))
        for when, target in zip(self.times, self.targets):
            p[t >= when] = np.asarray(target, float)
        return p, np.zeros_like(p), np.zeros_like(p)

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

    def at(self, t: float):
        w = 2 * np.pi * self.frequency_hz
        a = np.asarray(self.amplitude, float)
        s, c = np.sin(w * t), np.cos(w * t)
        return np.asarray(self.offset, float) + a * s, a * w * c, -a * w**2 * s, -a * w**3 * c

    def __call__(self, t: float):
        return self.at(t)[:3]

    def sample(self, t: np.ndarray):
        return tuple(np.asarray(v) for v in self.at(np.asarray(t)[:, None])[:3])

    stepped_axes = None


@dataclass
class Helix:
    """x = r cos(2 pi t / period), y = r sin(2 pi t / period), z = rise t (from the centre ``centre``):
    the Xiao & Li contouring test (radius 500 um, height 400 um)."""

    centre: np.ndarray
    radius: float
    period: float
    rise: float  # m/s

    def at(self, t: float):
        w = 2 * np.pi / self.period
        r = self.radius
        c, s = np.cos(w * t), np.sin(w * t)
        p = np.asarray(self.centre, float) + np.array([r * c, r * s, self.rise * t])
        return (p, np.array([-r * w * s, r * w * c, self.rise]), np.array([-r * w**2 * c, -r * w**2 * s, 0.0]),
                np.array([r * w**3 * s, -r * w**3 * c, 0.0]))

    def __call__(self, t: float):
        return self.at(t)[:3]

    def sample(self, t: np.ndarray):
        w, r = 2 * np.pi / self.period, self.radius
        c, s = np.cos(w * t), np.sin(w * t)
        zero, rise = np.zeros_like(t), np.full_like(t, self.rise)
        p = np.asarray(self.centre, float) + np.column_stack([r * c, r * s, self.rise * t])
        return p, np.column_stack([-r * w * s, r * w * c, rise]), np.column_stack([-r * w**2 * c, -r * w**2 * s, zero])

    def derivatives(self, t: np.ndarray) -> np.ndarray:
        """(n, 4, 3): position, velocity, acceleration and jerk at every time of ``t`` (what ``at`` gives)."""
        p, v, a = self.sample(t)
        jerk = -(2 * np.pi / self.period) ** 2 * v  # the circle's: -w^2 v in x, y; the rise is steady
        jerk[:, 2] = 0.0
        return np.stack([p, v, a, jerk], axis=1)

    stepped_axes = None


class Table:
    """A reference read from a table (time, three coordinates), interpolated by a cubic spline (its
    derivatives are the spline's); held at the last row after the table ends."""

    stepped_axes = None

    def __init__(self, t: np.ndarray, values: np.ndarray):
        from scipy.interpolate import CubicSpline

        self.t_end = float(t[-1])
        self.spline = CubicSpline(t, values, axis=0)  # not-a-knot: the samples' own slope at the ends

    def at(self, t: float):
        if t > self.t_end:
            return (np.asarray(self.spline(self.t_end)),) + (np.zeros(3),) * 3
        return tuple(np.asarray(self.spline(t, nu)) for nu in range(4))

    def __call__(self, t: float):
        return self.at(t)[:3]

    def sample(self, t: np.ndarray):
        inside = np.minimum(t, self.t_end)
        p, v, a = (np.asarray(self.spline(inside, nu)) for nu in range(3))
        v[t > self.t_end], a[t > self.t_end] = 0.0, 0.0
        return p, v, a


def derivatives(trajectory, t: np.ndarray) -> np.ndarray:
    """(n, 4, 3): a trajectory's position, velocity, acceleration and jerk at the times ``t`` (s)."""
    if hasattr(trajectory, "derivatives"):
        return trajectory.derivatives(np.asarray(t, float))
    return np.array([np.stack(trajectory.at(tk)) for tk in t])
