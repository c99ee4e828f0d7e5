"""Digital controllers, one per actuator, in the actuator coordinates of the paper's fig. 7.

``SlidingMode`` is eq. (7)-(11) of Li et al. (2021): S = e' + lambda e, reaching law
-gamma S - beta tanh(S/eta), robustness term delta tanh(S/eta),

    u = T_a/k_a (gamma S + beta tanh(S/eta)) + T_a/k_a (x_d'' + x'/T_a + lambda (x_d' - x') + delta tanh(S/eta)).

The paper's gains act on errors in micrometres (its DSP worked in um: eta = 1.15 is a sliding-
variable scale in um/s, k_a = 1810 um/s per unit input), so the law is evaluated in um here and the
gains keep the paper's numbers; inputs and outputs of :meth:`command` are SI.

>>> c = SlidingMode()
>>> round(c.error_bound() * 1e9, 3)  # eq. (24): (1/lambda) sqrt((beta + delta) xi eta / gamma), in nm
43.017
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..reference_data import LI2021_K_A, LI2021_SMC, LI2021_T_A

UM = 1e-6
XI = 0.2785  # Lemma 1: the root of x = exp(-(x + 1))


@dataclass
class SlidingMode:
    gamma: float = LI2021_SMC["gamma"]  # the paper's gains (section 4.1)
    beta: float = LI2021_SMC["beta"]
    eta: float = LI2021_SMC["eta"]
    lam: float = LI2021_SMC["lam"]
    delta: float = LI2021_SMC["delta"]
    k_a: float = LI2021_K_A  # m/s per unit input, the controller's model of the actuator
    T_a: float = LI2021_T_A  # s

    def command(self, x_d, v_d, a_d, x, v) -> np.ndarray:
        """u per actuator from reference position/velocity/acceleration and estimates (SI)."""
        e = (np.asarray(x_d) - x) / UM
        de = (np.asarray(v_d) - v) / UM
        S = de + self.lam * e
        k_a = self.k_a / UM
        switch = np.tanh(S / self.eta)
        return (self.T_a / k_a) * (self.gamma * S + self.beta * switch) + (self.T_a / k_a) * (
            np.asarray(a_d) / UM + (v / UM) / self.T_a + self.lam * de + self.delta * switch)

    def error_bound(self) -> float:
        """Eq. (24): the ultimate bound on |e| (m) for |d| <= delta in an ideal continuous loop."""
        return float(UM / self.lam * np.sqrt((self.beta + self.delta) * XI * self.eta / self.gamma))


@dataclass
class PID:
    """Parallel PID on the actuator error (SI gains: kp 1/m, ki 1/(m s), kd s/m) with a first-order
    derivative filter (``derivative_cutoff_hz``)."""

    kp: float
    ki: float = 0.0
    kd: float = 0.0
    dt: float = 2e-4
    derivative_cutoff_hz: float = 1000.0

    def __post_init__(self):
        self._integral = None
        self._prev = None
        self._d = None

    def command(self, x_d, v_d, a_d, x, v) -> np.ndarray:
        e = np.asarray(x_d) - x
        if self._integral is None:
            self._integral, self._prev, self._d = np.zeros_like(e), e.copy(), np.zeros_like(e)
        self._integral += e * self.dt
        a = np.exp(-2 * np.pi * self.derivative_cutoff_hz * self.dt)
        self._d = a * self._d + (1 - a) * (e - self._prev) / self.dt
        self._prev = e.copy()
        return self.kp * e + self.ki * self._integral + self.kd * self._d
