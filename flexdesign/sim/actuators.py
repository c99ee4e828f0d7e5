"""Actuator models: what turns a controller's command into motion or force.

* ``WalkingPiezoActuators`` — the Li et al. (2021) walking piezo actuator as the paper models it,
  x / u = k_a / (s (T_a s + 1)) (eq. 5): a speed command, saturating at the gait's top speed; it holds
  its position when stopped (so an FE plant sees it as a stiff spring in series).
* ``VoiceCoilActuators`` — electromagnetic (voice-coil) drives of the Xiao & Li 3-PUU stage: coil
  voltage V in, force F = k_f (i - h) out, L di/dt = V - R i - k_f v (back-EMF, v the drive's speed),
  with an optional Bouc-Wen hysteresis h of the current-to-force map (magnetic hysteresis of the
  iron circuit; the paper blames "serious hysteresis" of its actuators for its open-loop error):
  dh = A di - beta |di| h - gamma di |h| (n = 1; loop amplitude A / (beta + gamma), in A).
* ``PiezoStackActuators`` — piezo stacks driving an FE plant's ports: free stroke gain (V - h) with a
  Bouc-Wen hysteresis h of the voltage, in series with the structure through the stack's stiffness
  (the ROM's actuator stiffness); blocked force = stiffness x gain x max voltage.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..reference_data import LI2021_K_A, LI2021_T_A
from ..rom.discrete import zoh


@dataclass
class WalkingPiezoActuators:
    """n identical actuators x'' = -x'/T_a + (k_a/T_a) u + d; state [x, x'] each (m, m/s).

    The walking gait's imperfections, both off by default: ``dead_zone`` (unit input: commands smaller
    than it move nothing, larger ones lose it - the legs' stiction) and ``ripple`` (m): the rod's
    position deviates by ripple sin(2 pi x / step_length) from the smooth x (each ~3 um step of the
    gait hands the load from one leg pair to the other)."""

    k_a: float = LI2021_K_A
    T_a: float = LI2021_T_A
    n: int = 3
    max_speed: float | None = None  # m/s: the gait's top speed (saturation of k_a u)
    dead_zone: float = 0.0
    ripple: float = 0.0  # m
    step_length: float = 3e-6  # m

    def rod(self, x: np.ndarray) -> np.ndarray:
        """The rods' positions from the smooth actuator positions x (the gait's ripple on them)."""
        return x + self.ripple * np.sin(2 * np.pi * x / self.step_length) if self.ripple else x

    def rod_rate(self, x: np.ndarray, v: np.ndarray) -> np.ndarray:
        return v * (1 + self.ripple * 2 * np.pi / self.step_length * np.cos(2 * np.pi * x / self.step_length)) \
            if self.ripple else v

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

    @property
    def speed_limit(self) -> float:
        """The top speed as a unit input (inf without one)."""
        return self.max_speed / self.k_a if self.max_speed else np.inf

    def saturate(self, u: np.ndarray) -> np.ndarray:
        """The drive's input map: the dead zone, then the speed limit."""
        if self.dead_zone:
            u = np.sign(u) * np.maximum(np.abs(u) - self.dead_zone, 0.0)
        return np.clip(u, -self.speed_limit, self.speed_limit) if self.max_speed else u



@dataclass
class BoucWen:
    """Rate-independent hysteresis h(i) per channel (n = 1), stepped with the input's increments."""

    A: float = 1.0
    beta: float = 0.0  # 1/A
    gamma: float = 0.0  # 1/A

    @property
    def active(self) -> bool:
        return self.beta != 0.0 or self.gamma != 0.0 or self.A != 1.0

    def step(self, h: np.ndarray, di: np.ndarray) -> np.ndarray:
        return h + self.A * di - self.beta * np.abs(di) * h - self.gamma * di * np.abs(h)

    def amplitude(self) -> float:
        """The saturated loop half-width A / (beta + gamma) (in the input's unit)."""
        return self.A / (self.beta + self.gamma) if self.beta + self.gamma > 0 else np.inf


@dataclass
class VoiceCoilActuators:
    """n voice coils: force constant ``k_f`` (N/A, also the back-EMF constant V s/m), coil ``resistance``
    (ohm) and ``inductance`` (H), voltage limit ``max_voltage`` (V, None for none), hysteresis
    ``hysteresis`` of the force on the current (Bouc-Wen, in A; inactive by default)."""

    k_f: float = 5.0
    resistance: float = 2.0
    inductance: float = 2e-3
    max_voltage: float | None = 24.0
    hysteresis: BoucWen = field(default_factory=BoucWen)
    n: int = 3

    def saturate(self, V: np.ndarray) -> np.ndarray:
        return V if self.max_voltage is None else np.clip(V, -self.max_voltage, self.max_voltage)


@dataclass
class PiezoStackActuators:
    """n piezo stacks: ``gain`` (m/V of free stroke), ``max_voltage`` (V, both signs), ``hysteresis`` of
    the stroke on the voltage (Bouc-Wen, in V: free stroke = gain (V - h))."""

    gain: float = 0.15e-6
    max_voltage: float = 150.0
    hysteresis: BoucWen = field(default_factory=BoucWen)
    n: int = 3

    saturate = VoiceCoilActuators.saturate  # +- max_voltage

    def blocked_force(self, stiffness: float) -> float:
        """N: what the stack pushes against an infinitely stiff structure at ``max_voltage``."""
        return stiffness * self.gain * self.max_voltage

