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
    k_a: float = LI2021_K_A  # m/s per unit input: the controller's model of the actuator (built from the plant's)
    T_a: float = LI2021_T_A  # s

    def command(self, x_d, v_d, a_d, x, v) -> np.ndarray:
        """u per actuator from reference position/velocity/acceleration and estimates (SI)."""
        from .kernel import smc_law  # the one law, compiled: the fast loop runs it too

        return smc_law((np.asarray(x_d, float) - x) / UM, (np.asarray(v_d, float) - v) / UM,
                       np.asarray(a_d, float) / UM, np.asarray(v, float) / UM, self.gamma, self.beta, self.eta,
                       self.lam, self.delta, self.k_a / UM, self.T_a)

    @property
    def gains(self) -> np.ndarray:
        """gamma, beta, eta, lambda, delta, k_a (m/s per input), T_a: the compiled loop's order."""
        return np.array([self.gamma, self.beta, self.eta, self.lam, self.delta, self.k_a, self.T_a])

    def error_bound(self) -> float:
        """Eq. (24): the ultimate bound on |e| (m) for |d| <= delta in an ideal continuous loop."""
        return float(UM / self.lam * np.sqrt((self.beta + self.delta) * XI * self.eta / self.gamma))


@dataclass
class PID:
    """Parallel PID on the actuator error (SI gains: kp 1/m, ki 1/(m s), kd s/m) with a first-order
    derivative filter (``derivative_cutoff_hz``) and optional notch filters on its output
    (``notches``: (frequency Hz, quality factor) pairs, scipy.signal.iirnotch at the servo rate: what a
    designer puts on a lightly damped structural mode the loop would otherwise excite)."""

    kp: float
    ki: float = 0.0
    kd: float = 0.0
    dt: float = 2e-4
    derivative_cutoff_hz: float = 1000.0
    notches: tuple = ()

    def __post_init__(self):
        from scipy.signal import iirnotch

        self._integral = None
        self._prev = None
        self._d = None
        self._filters = [iirnotch(f, q, fs=1.0 / self.dt) for f, q in self.notches]
        self._states = None

    def command(self, x_d, v_d, a_d, x, v) -> np.ndarray:
        e = np.asarray(x_d) - x
        if self._integral is None:
            self._integral, self._prev, self._d = np.zeros_like(e), e.copy(), np.zeros_like(e)
        self._integral += e * self.dt
        a = np.exp(-2 * np.pi * self.derivative_cutoff_hz * self.dt)
        self._d = a * self._d + (1 - a) * (e - self._prev) / self.dt
        self._prev = e.copy()
        return self._notched(self.kp * e + self.ki * self._integral + self.kd * self._d)

    def _notched(self, u: np.ndarray) -> np.ndarray:
        """Each notch as a direct-form-II transposed biquad, one state pair per channel."""
        if self._states is None:
            self._states = [np.zeros((2, len(u))) for _ in self._filters]
        for (b, a), z in zip(self._filters, self._states):
            y = b[0] * u + z[0]
            z[0] = b[1] * u - a[1] * y + z[1]
            z[1] = b[2] * u - a[2] * y
            u = y
        return u


class FiniteTimePolynomial:
    """p(t) of Xiao & Li's eq. (25), n = 3, per axis: the Taylor polynomial of the initial error
    e(0), e'(0), e''(0), e'''(0) plus t^4 .. t^7 terms whose coefficients (the paper's a_jl) make p and
    its first three derivatives vanish at t = T; p = 0 after T.  With the sliding surface
    sigma = C E - C P(t) this makes sigma(0) = 0 whatever the initial error, so the error follows
    p(t) to zero in the finite time T.

    >>> p = FiniteTimePolynomial(np.array([[1.0], [0.0], [0.0], [0.0]]), 2.0)
    >>> [round(float(v), 12) for v in p.derivatives(0.0)[:, 0]], [round(float(v), 12) for v in p.derivatives(2.0)[:, 0]]
    ([1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0])
    """

    def __init__(self, e0: np.ndarray, T: float):
        from math import factorial

        e0 = np.asarray(e0, float)  # (4, n_axes): e, e', e'', e''' at t = 0
        self.T = float(T)
        coeffs = np.zeros((8, e0.shape[1]))
        for k in range(4):
            coeffs[k] = e0[k] / factorial(k)
        coeffs[4:] = self.maps(self.T)[0] @ coeffs[:4]
        self.coeffs, self.powers = coeffs, np.arange(8)

    @staticmethod
    def maps(T: float) -> tuple[np.ndarray, np.ndarray]:
        """((4, 4) the t^4..t^7 coefficients from the t^0..t^3 ones, (8, 4) the falling factorials j..(j-m+1)):
        p^(m)(T) = 0, m = 0..3, a 4 x 4 system solved once for every axis (and for the compiled loop)."""
        falling = np.array([[_falling(j, m) for m in range(4)] for j in range(8)])
        rows = np.array([[falling[j, m] * T ** (j - m) for j in range(4, 8)] for m in range(4)])
        low = np.array([[falling[j, m] * T ** (j - m) if j >= m else 0.0 for j in range(4)] for m in range(4)])
        return -np.linalg.solve(rows, low), falling

    def derivatives(self, t: float) -> np.ndarray:
        """(4, n_axes): p, p', p'', p''' at t."""
        if t > self.T:
            return np.zeros((4, self.coeffs.shape[1]))
        out = np.zeros((4, self.coeffs.shape[1]))
        for m in range(4):
            for j in range(m, 8):
                out[m] += _falling(j, m) * t ** (j - m) * self.coeffs[j]
        return out


def _falling(j: int, m: int) -> float:
    """j (j - 1) ... (j - m + 1): the m-th derivative's factor of t^j."""
    out = 1.0
    for k in range(m):
        out *= j - k
    return out


@dataclass
class TerminalSlidingMode:
    """The MIMO terminal sliding mode of Xiao & Li (section IV) for the voice-coil 3-PUU stage.

    States x1 = q, x2 = q', x3 = q''; e = q - x_d; sigma = C1 (e - p) + C2 (e' - p') + C3 (e'' - p'')
    (eq. 24, C_i = c_i I).  The coil voltage reaches x3' = q''' (relative degree 3: V -> i -> F -> q''),
    so the law asks for

        q'''_cmd = x_d''' + p''' - C3^-1 C1 (e' - p') - C3^-1 C2 (e'' - p'') - rho s / (|s| + phi),  s = C3^T sigma,

    and inverts the controller's model M q''' = B k_f i' - K q' - D q'' for the coil current's rate,
    V = L i' + R i + k_f B^T q'.  rho (m/s^3) bounds the unmodelled terms (the paper's Q_D + F_D + Gamma
    after M^-1: hysteresis, force disturbances); the unit vector s / |s| is smoothed by ``boundary``
    (phi, m/s^2) because a sampled loop cannot switch infinitely fast.  c_1 = w^2, c_2 = 2 zeta w,
    c_3 = 1 (w = 2 pi ``bandwidth_hz``): on the surface the error obeys e'' + 2 zeta w e' + w^2 e = 0.
    """

    model: object  # the controller's plant model (M, D, K, B, actuators)
    T: float = 10.0  # s: the paper's convergence time
    bandwidth_hz: float = 20.0
    zeta: float = 1.0
    rho: float = 20.0  # m/s^3
    boundary: float = 1e-4  # m/s^2

    def __post_init__(self):
        w = 2 * np.pi * self.bandwidth_hz
        self.c1, self.c2, self.c3 = w**2, 2 * self.zeta * w, 1.0
        self.polynomial = None

    def command(self, t: float, reference, q, v, a, i) -> np.ndarray:
        """Coil voltages (V) from the reference (x_d and three derivatives) and the state estimates (SI)."""
        xd, vd, ad, jd = reference
        e, de, dde = q - xd, v - vd, a - ad
        if self.polynomial is None:  # the first sample fixes p(t): sigma starts at zero
            self.t0 = t
            self.polynomial = FiniteTimePolynomial(np.array([e, de, dde, -jd]), self.T)
        p, dp, ddp, dddp = self.polynomial.derivatives(t - self.t0)
        sigma = self.c1 * (e - p) + self.c2 * (de - dp) + self.c3 * (dde - ddp)
        s = self.c3 * sigma
        jerk = jd + dddp - (self.c1 * (de - dp) + self.c2 * (dde - ddp)) / self.c3 \
            - self.rho * s / (np.linalg.norm(s) + self.boundary)
        m, act = self.model, self.model.actuators
        di = np.linalg.solve(m.B * act.k_f, m.M @ jerk + m.D @ a + m.K @ v)
        return act.inductance * di + act.resistance * i + act.k_f * m.B.T @ v


class Truth:
    """What a controller may read of the plant beyond its sensors, at one sample: the noise-free readings
    and rates (an idealised velocity estimate), and, for a task-space controller, the coil currents."""

    def __init__(self, plant, x):
        self.plant, self.x = plant, x

    def sensors(self):
        return self.plant.sensors(self.x)

    def sensor_rates(self):
        return self.plant.sensor_rates(self.x)

    def pose(self):
        return self.plant.pose(self.x)

    def acceleration(self):
        return self.plant.acceleration(self.x)

    def currents(self):
        return self.plant.currents(self.x)


class ActuatorSpace:
    """The digital controller of Li et al.'s fig. 7: sensor readings -> J_c^-1 (actuator coordinates) ->
    velocity estimate -> a law per actuator (:class:`SlidingMode` or :class:`PID`); the reference through
    M_c^-1 and J_c^-1.  ``J_c``, ``M_c``: the controller's own model of the plant."""

    def __init__(self, law, estimator, J_c: np.ndarray, M_c: np.ndarray):
        self.law, self.estimator, self.J_c, self.M_c = law, estimator, J_c, M_c
        self.J_c_inv = np.linalg.inv(J_c)
        self.to_actuators = self.J_c_inv @ np.linalg.inv(M_c)  # pose -> actuator displacements
        self.u_prev = np.zeros(3)

    def command(self, t, reference, readings, truth: Truth) -> np.ndarray:
        x_meas = self.J_c_inv @ readings
        true_state = None
        if self.estimator.method == "true":  # the controller's coordinates, noise- and lag-free
            true_state = np.column_stack([self.J_c_inv @ truth.sensors(), self.J_c_inv @ truth.sensor_rates()])
        x_hat, v_hat = self.estimator.update(x_meas, self.u_prev, true_state=true_state)
        P, V, A = reference[0], reference[1], reference[2]
        return self.law.command(self.to_actuators @ P, self.to_actuators @ V, self.to_actuators @ A, x_hat, v_hat)

    def applied(self, u: np.ndarray):
        self.u_prev = u

    def measured_pose(self, readings: np.ndarray) -> np.ndarray:
        return self.M_c @ readings

    def describe(self) -> dict:
        return {"controller": type(self.law).__name__, "velocity_estimation": self.estimator.method,
                "controller_J": self.J_c.tolist()}


class TaskSpace:
    """Xiao & Li's loop: the sensors read the platform's x, y, z; an observer (or the true state) gives q,
    q', q''; the :class:`TerminalSlidingMode` law commands the coils."""

    def __init__(self, law: "TerminalSlidingMode", observer, velocity: str):
        self.law, self.observer, self.velocity = law, observer, velocity
        m = law.model
        self.force_per_amp = m.B * m.actuators.k_f

    def command(self, t, reference, readings, truth: Truth) -> np.ndarray:
        i = truth.currents()  # the coils' current sensors
        if self.velocity == "true":
            q, v, a = truth.pose(), truth.sensor_rates(), truth.acceleration()
        else:
            q, v, a = self.observer.update(readings, self.force_per_amp @ i)
        return self.law.command(t, reference, q, v, a, i)

    def applied(self, u):
        pass

    M_c = np.eye(3)  # the sensors read the platform's x, y, z: the measured pose is the readings

    def measured_pose(self, readings: np.ndarray) -> np.ndarray:
        return readings

    def describe(self) -> dict:
        law = self.law
        return {"controller": "TerminalSlidingMode", "velocity_estimation": self.velocity,
                "tsmc": {"T_s": law.T, "bandwidth_hz": law.bandwidth_hz, "zeta": law.zeta, "rho_m_per_s3": law.rho,
                         "boundary_m_per_s2": law.boundary}}


class OpenLoop:
    """No feedback: the voltages of the nominal inverse model of the plant (``model.feedforward``)."""

    M_c = np.eye(3)  # the sensors read the platform's x, y, z

    def __init__(self, model):
        self.model = model

    def command(self, t, reference, readings, truth) -> np.ndarray:
        return self.model.feedforward(*reference)

    def applied(self, u):
        pass

    def measured_pose(self, readings):
        return readings

    def describe(self) -> dict:
        return {"controller": "open loop (nominal inverse model)", "velocity_estimation": "none (open loop)"}
