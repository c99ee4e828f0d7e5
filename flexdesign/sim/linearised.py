"""The sampled loop of :func:`flexdesign.sim.loop.run`, linearised about a step's target: one discrete state
space z_{k+1} = A z_k + B w_k of the plant, the sensors (gain, bandwidth), the controller's estimator and law,
and the computation delay — for the dynamic error budget (:mod:`.dynamic_budget`), the loop's margins and
the tuner (:mod:`.tuning`).

Inputs w: each sensor's noise and quantisation (white, one sample each servo period), the disturbance on
each actuator and, for margins, the loop broken at each actuator's input.  Outputs: the true pose's and the
measured pose's deviation from the target, the commands, and each actuator's sliding variable (um/s).

Linear, and what is not (said in :attr:`LinearLoop.assumptions`):

* the sliding mode's switching term tanh(S/eta) (and the robustness term's): its slope 1/eta inside the
  boundary layer; where the loop's own noise drives S outside the layer, Booton's equivalent gain for a
  Gaussian S, E[tanh'(S/eta)]/eta (statistical linearisation), iterated with the loop's sigma_S to a fixed
  point (:func:`linearise`);
* the drive's speed limit (a steady state commands little) and dead zone (a nonlinearity that makes small
  commands do nothing: flagged, the budget does not hold);
* the gait's ripple: a stationary rod's ripple is a fixed offset the loop removes.

The actuator-space loop (smc and pid on the Li plant and its FE plants) is linearised here; the 3-PUU's
task-space loop (tsmc) in :mod:`.task_loop`, through the same :class:`LinearLoop`; an open loop is refused by name.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from .controllers import PID, ActuatorSpace, SlidingMode
# the loop's representation, re-exported: callers read one module for a linearised loop, whichever its kind
from .linear_loop import (FFT_POINTS, INPUTS, LinearLoop, columns, fed_back_stable, layout,  # noqa: F401
                          noise_variances, spectral_grid, state_space)

UM = 1e-6
@dataclass
class _Parts:
    """The loop's pieces as matrices and numbers, read from an :class:`Experiment`."""

    Ad: np.ndarray
    Bu: np.ndarray
    Bd: np.ndarray
    Cs: np.ndarray
    Cr: np.ndarray
    Cp: np.ndarray
    J_c_inv: np.ndarray
    M_c: np.ndarray
    sensor_alpha: float
    sensor_gain: float
    estimator: object
    law: object
    delay: int
    dt: float

    def layout(self) -> dict:
        return _layout(self)

    columns_at_once = True  # sample() takes every unit column together (state_space)

    def sample(self, lay: dict, z, w, switching, broken):
        return _sample(self, lay, z, w, switching, broken)


def parts(e):
    """The pieces of experiment ``e``'s loop (:class:`_Parts`, or :mod:`.task_loop`'s for the 3-PUU's tsmc and
    open loop); a loop none of them linearises is refused."""
    from .controllers import OpenLoop, TaskSpace

    c = e.controller
    if isinstance(c, (TaskSpace, OpenLoop)):
        from . import task_loop

        return task_loop.parts(e)
    if not isinstance(c, ActuatorSpace) or not isinstance(c.law, (SlidingMode, PID)):
        raise InputError(f"controller.type: the linearised loop (budget, margins, tuning) covers smc and pid in "
                         f"actuator coordinates, tsmc in task space and the 3-PUU's open loop; this loop is "
                         f"{c.describe().get('controller')} (allowed: smc, pid, tsmc, open_loop)")
    return _actuator_parts(e)


def _actuator_parts(e) -> _Parts:
    from .loop import _linear_rows

    c = e.controller
    plant = e.plant
    if not getattr(plant, "linear", False) and not getattr(plant.actuators, "ripple", 0):
        raise InputError("plant: the linearised loop needs a linear plant (the Li plant or an FE ROM)")
    dt = e.run_options["dt"]
    Ad, Bu, Bd = plant.discretise(dt)
    n = Ad.shape[0]
    rows = [_linear_rows(f, n) for f in (plant.sensors, plant.sensor_rates, plant.pose)]
    return _Parts(Ad, Bu, Bd, *rows, c.J_c_inv, c.M_c, e.sensors.alpha, e.sensors.gain, c.estimator, c.law,
                  e.run_options["delay_samples"], dt)


# -- one sample of each piece, as linear functions of (state, inputs) ------------------------------------------------
def _estimate(p: _Parts, state, xm, u_prev, x):
    """(new state, x_hat, v_hat) of the velocity estimator (:mod:`.estimators`) after one sample; every argument
    a column per case (:func:`_sample`)."""
    est = p.estimator
    if est.method == "true":
        return state, p.J_c_inv @ (p.Cs @ x), p.J_c_inv @ (p.Cr @ x)
    if est.method == "kalman":
        kal = state.reshape(3, 2, -1)  # per axis (position, velocity), per case
        pred = np.einsum("ab,ibk->iak", est.Ad, kal) + u_prev[:, None, :] * est.Bd[:, 0][None, :, None]
        new = pred + (xm - pred[:, 0])[:, None, :] * est.K[:, :, None]
        return new.reshape(6, -1), new[:, 0], new[:, 1]
    prev = state[:3]
    diff = (xm - prev) / p.dt
    if est.method == "backward_difference":
        return xm.copy(), xm, diff
    v = est.alpha * state[3:] + (1 - est.alpha) * diff
    return np.concatenate([xm, v]), xm, v


def _estimator_size(est) -> int:
    return {"true": 0, "kalman": 6, "backward_difference": 3, "lowpass": 6}[est.method]


def _law(p: _Parts, state, e, de, v, switching, remnant):
    """(new state, command u, sliding variable um/s) of the law for the error e = x_d - x_hat and de = -v_hat;
    ``remnant`` (m/s^2): what the switching terms add beyond their equivalent slope."""
    law = p.law
    if isinstance(law, SlidingMode):
        S = de + law.lam * e
        slope = law.gamma + np.asarray(switching)[:, None] * (law.beta + law.delta) / law.eta  # tanh ~ switching S/eta
        return state, (law.T_a / law.k_a) * (slope * S + v / law.T_a + law.lam * de + remnant), S / UM
    integral, prev, d = state[0:3], state[3:6], state[6:9]
    integral = integral + e * law.dt if law.ki else 0.0 * integral  # ki = 0: no integrator left marginal
    a = np.exp(-2 * np.pi * law.derivative_cutoff_hz * law.dt)
    d = a * d + (1 - a) * (e - prev) / law.dt
    u = law.kp * e + law.ki * integral + law.kd * d
    notch_states = []
    for k, (b, a_) in enumerate(law._filters):
        z = state[9 + 6 * k: 15 + 6 * k].reshape(2, 3, -1)
        y = b[0] * u + z[0]
        notch_states.append(np.concatenate([b[1] * u - a_[1] * y + z[1], b[2] * u - a_[2] * y]))
        u = y
    return np.concatenate([integral, e.copy(), d, *notch_states]), u, np.zeros_like(e)


def _law_size(law) -> int:
    return 0 if isinstance(law, SlidingMode) else 9 + 6 * len(law._filters)


def _layout(p: _Parts) -> dict:
    return layout({"plant": p.Ad.shape[0], "sensor": 3, "estimator": _estimator_size(p.estimator),
                   "law": _law_size(p.law), "delay": 3 * p.delay, "applied": 3})


def _sample(p: _Parts, lay: dict, z, w, switching, broken):
    """One servo period of the loop as :func:`flexdesign.sim.kernel.li_loop` runs it, for many cases at once:
    states ``z`` (n, K) and inputs ``w`` (m, K), a column each: (z next (n, K), outputs (12, K))."""
    x = z[lay["plant"]]
    S = p.Cs @ x
    filtered = p.sensor_alpha * z[lay["sensor"]] + (1 - p.sensor_alpha) * p.sensor_gain * S
    y = filtered + w[0:3] + w[3:6]
    xm = p.J_c_inv @ y
    u_prev = z[lay["applied"]]
    est, x_hat, v_hat = _estimate(p, z[lay["estimator"]], xm, u_prev, x)
    law, u, sliding = _law(p, z[lay["law"]], -x_hat, -v_hat, v_hat, switching, w[6:9])
    u_in = np.where(np.asarray(broken)[:, None], w[12:15], u)  # the loop opened at the chosen actuators' inputs
    line = z[lay["delay"]].reshape(-1, 3, z.shape[1])
    applied = line[-1] if p.delay else u_in
    line = np.concatenate([u_in[None], line[:-1]]) if p.delay else line
    x_next = p.Ad @ x + p.Bu @ applied + p.Bd @ w[9:12]
    z_next = np.concatenate([x_next, filtered, est, law, line.reshape(-1, z.shape[1]), applied])
    return z_next, np.concatenate([p.Cp @ x, p.M_c @ y, u, sliding])


HERMITE_TERMS = 41  # Mehler's series of the remnant's correlation, odd terms 3..41


def _expectations(sigma: np.ndarray, eta: float):
    """(b_m = E[tanh(sigma xi / eta) He_m(xi)] / sqrt(m!), m = 0 .. HERMITE_TERMS; E[tanh^2]) for xi ~ N(0, 1),
    a row per sigma: ((len(sigma), HERMITE_TERMS + 1), (len(sigma),)).

    A trapezoid rule on a grid that resolves both the Gaussian to |xi| = 14 and tanh's step (width eta / sigma:
    a relay when the noise is large), with the normalised Hermite functions' stable recurrence (He_m itself
    reaches 1e24 at m = 41): Gauss-Hermite quadrature misses a step narrower than its points' spacing."""
    width = eta / np.asarray(sigma, float)[:, None]
    # 0.007 apart over the Gaussian (m = 41's Hermite function has ~50 points a wavelength), 1000 points over
    # tanh's step: the expectations to 1e-5 of a 14001 + 4001-point grid's, at a seventh of its cost; the two
    # sets merged by sorting (a point in both adds an interval of zero width)
    fixed = np.broadcast_to(np.linspace(-14.0, 14.0, 4001), (len(width), 4001))
    grid = np.sort(np.concatenate([fixed, np.linspace(-25.0, 25.0, 1001)[None] * width], axis=1), axis=1)
    gaps = np.diff(grid, axis=1)
    trapezoid = 0.5 * (np.pad(gaps, ((0, 0), (1, 0))) + np.pad(gaps, ((0, 0), (0, 1))))  # the rule's weights
    weighted = np.exp(-0.5 * grid**2) / np.sqrt(2 * np.pi) * trapezoid
    f = np.tanh(grid / width)
    h = np.zeros((HERMITE_TERMS + 1,) + grid.shape)
    h[0], h[1] = 1.0, grid
    for m in range(1, HERMITE_TERMS):  # h_m = He_m / sqrt(m!)
        h[m + 1] = (grid * h[m] - np.sqrt(m) * h[m - 1]) / np.sqrt(m + 1)
    return np.einsum("mkn,kn->km", h, f * weighted), np.sum(f**2 * weighted, axis=1)


def remnant_spectrum(S_spectrum: np.ndarray, eta: float, gain: float, dt: float):
    """The switching terms' remnant as a cross-spectral density (n_f, 3, 3) ((m/s^2)^2/Hz) and the equivalent
    slopes, from the sliding variables' cross-spectral density ``S_spectrum`` ((um/s)^2/Hz on
    :func:`spectral_grid`) — Gaussian S: by Mehler's formula E[f(S_i) f(S_j)] = sum_m a_m,i a_m,j rho_ij^m / m!,
    the m = 1 term is the equivalent slope's, the rest (odd m >= 3) the remnant, uncorrelated with S."""
    df = 1.0 / (FFT_POINTS * dt)
    R = np.fft.ifft(S_spectrum, axis=0).real * FFT_POINTS * df  # (lags, 3, 3) correlations
    sigma = np.sqrt(np.maximum(np.diagonal(R[0]), 1e-300))
    rho = np.clip(R / np.outer(sigma, sigma)[None], -1.0, 1.0)
    b, total = _expectations(sigma, eta)  # b: a_m / sqrt(m!)
    Rr = np.zeros_like(R)
    power, rho2 = rho**3, rho**2
    for m in range(3, HERMITE_TERMS + 1, 2):
        Rr += np.outer(b[:, m], b[:, m])[None] * power
        power = power * rho2
    Rr[0][np.diag_indices(3)] = total - b[:, 1] ** 2  # the series' rest at lag 0: E[f^2] exactly
    slope = b[:, 1] * eta / sigma  # E[S f(S)] / sigma^2 over tanh's slope at 0 (1 / eta)
    spectrum = np.fft.fft(Rr, axis=0).real / (FFT_POINTS * df) * gain**2
    return spectrum, slope


class _Slopes:
    """The loop at any equivalent slope n, from one loop at ``n_ref``: the switching term's change
    (n - n_ref) (beta + delta) / eta S enters the law where the remnant does (both are added to its command), so the
    loop at n is the reference loop with its remnant input fed back from its sliding output, r = K y_s.  Exact (a
    linear fractional transformation), and a 3 x 3 solve per frequency where a loop per slope cost its state space,
    its eigen-decomposition and every group's response (0.3 s of a tuner's 0.7 s evaluation)."""

    def __init__(self, p: _Parts, variances: dict, n_ref):
        law = p.law
        self.n_ref = np.asarray(n_ref, float).copy()
        self.per_slope = (law.beta + law.delta) / law.eta * UM  # r per unit slope per unit y_s (um/s)
        base = state_space(p, self.n_ref)
        f = spectral_grid(p.dt)
        r, s = base.columns("remnant"), base.rows["sliding"]
        self.A, self.B_r, self.C_s, self.D_sr = base.A, base.B[:, r], base.C[s], base.D[s, r]
        self.G_r = base.frequency_response(f, "remnant", "sliding")
        self.white = sum(((H := base.frequency_response(f, group, "sliding")) * (var * p.dt)[None, None])
                         @ np.swapaxes(H.conj(), 1, 2) for group, var in variances.items() if group != "remnant")

    def _gain(self, n) -> np.ndarray:
        return (np.asarray(n, float) - self.n_ref) * self.per_slope

    def stable(self, n) -> bool:
        return fed_back_stable(self.A, self.B_r, self.C_s, self.D_sr, np.diag(self._gain(n)))

    def sliding_spectrum(self, n, remnant) -> np.ndarray:
        """The sliding variables' cross-spectral density ((um/s)^2/Hz) at slope ``n``, the remnant's spectrum
        ``remnant`` ((m/s^2)^2/Hz; None: none yet) driving it beside the white sources."""
        M = np.linalg.inv(np.eye(3)[None] - self.G_r * self._gain(n)[None, None, :])
        inner = self.white if remnant is None else self.white + self.G_r @ remnant @ np.swapaxes(self.G_r.conj(), 1, 2)
        return (M @ inner @ np.swapaxes(M.conj(), 1, 2)).real


def _fixed_point(p: _Parts, variances: dict, tol: float, max_iterations: int, initial=None):
    """The sliding variables' spectrum consistent with the loop linearised at it (its equivalent slopes and its
    remnant), by damped iteration from a low slope (a stable loop).  Returns (slopes, remnant, converged)."""
    law = p.law
    gain = (law.beta + law.delta) * UM
    n = np.full(3, 1e-3) if initial is None else np.asarray(initial, float).copy()
    slopes = _Slopes(p, variances, n)
    remnant = None
    for _ in range(max_iterations):
        if not slopes.stable(n):
            n = 0.5 * n  # the slope overshot the loop's stability: back off
            continue
        remnant_new, n_new = remnant_spectrum(slopes.sliding_spectrum(n, remnant), law.eta, gain, p.dt)
        done = remnant is not None and np.max(np.abs(np.log(n_new / n))) < tol
        n = n * (n_new / n) ** 0.5  # damped in log n
        remnant = remnant_new if remnant is None else 0.5 * remnant + 0.5 * remnant_new
        if done:
            return n, remnant, True
    return n, remnant, False


def linearise(e, tol: float = 1e-3, max_iterations: int = 60, initial=None) -> LinearLoop:
    """Experiment ``e``'s loop linearised about its target; a sliding mode's switching term statistically
    linearised under the loop's own noise (a fixed point of sigma_S -> equivalent slope -> loop; ``initial``:
    slopes to start from, e.g. a nearby loop's); the task-space loop by :func:`.task_loop.linearise`."""
    p = parts(e)
    if not isinstance(p, _Parts):
        from . import task_loop

        return task_loop.linearise(e, p, tol=tol, max_iterations=max_iterations, initial=initial)
    assumptions = ["the drive's speed limit left out (small steady-state commands)"]
    if getattr(e.plant.actuators, "dead_zone", 0):
        assumptions.append(f"NOT LINEAR: the drive's dead zone ({e.plant.actuators.dead_zone:g}) makes small commands "
                           "do nothing; the budget does not hold")
    if getattr(e.plant.actuators, "ripple", 0):
        assumptions.append("the gait's ripple: a stationary rod's ripple is a fixed offset the loop removes (0 here)")
    if not isinstance(p.law, SlidingMode):
        loop = state_space(p, np.ones(3))
        loop.assumptions, loop.variances = assumptions, noise_variances(e)
        return loop
    variances = noise_variances(e)
    switching, remnant, converged = _fixed_point(p, variances, tol, max_iterations, initial)
    loop = state_space(p, switching)
    if not converged:
        assumptions.append("NOT CONVERGED: the statistical linearisation found no fixed point of sigma_S")
    inside = bool(np.all(switching > 0.9))
    assumptions.insert(0, "the sliding mode inside its boundary layer (tanh(S/eta) ~ S/eta)" if inside else
                       f"the sliding mode's switching statistically linearised: the noise drives S outside the "
                       f"boundary layer, equivalent slope {', '.join(f'{s:.3g}' for s in switching)} of 1/eta")
    loop.assumptions, loop.variances, loop.remnant = assumptions, variances, remnant
    return loop
