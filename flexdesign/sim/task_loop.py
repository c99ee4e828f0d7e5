"""The 3-PUU's task-space loop (Xiao & Li's terminal sliding mode, :class:`~.controllers.TaskSpace`) linearised
about its trajectory, as the same :class:`~.linear_loop.LinearLoop` the actuator-space loop gives: the dynamic
error budget, the margins and the tuner then read it alike.

One servo period as :func:`flexdesign.sim.loop.run` steps it: the sensors (gain, bandwidth) plus noise and
quantum, the extended-state observer (or the true state), the law with the finite-time polynomial spent
(t > T: p = 0), the computation delay, the plant's [q, q', i] held over the period (exact ZOH), the coils'
hysteresis and the force disturbance as inputs.  The reference (x_d, v_d, a_d, j_d) is an input too, so
the loop's own tracking error along the trajectory is a source of the budget, not left out.

Linear, and what is not (said in :attr:`LinearLoop.assumptions`):

* the law's smoothed unit vector rho s / (|s| + phi): its slope rho / phi times an equivalent gain g,
  E[|s|^2 phi / (|s| + phi)] / E[|s|^2] over the loop's own s (its deterministic part along the trajectory
  plus its Gaussian noise part; statistical linearisation, iterated to a fixed point); the rest of the unit
  vector is the "switching remnant", white, of the variance the same samples give;
* the coils' Bouc-Wen hysteresis: the current's hysteresis h along the loop's own (linear) current, iterated
  with it, fed to the loop as an input (the small-signal force gain is the nominal k_f);
* the voltage limit (a steady state commands far less).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import linear_loop
from .linear_loop import LinearLoop, columns

HYSTERESIS_PASSES = 3  # h along the current, the current under h: 3 passes change h by < 1e-3 on the helix
GAIN_SAMPLES = 16  # Gaussian draws of the noise part of s per sampled time, for the equivalent gain


@dataclass
class TaskParts:
    """The task-space loop's pieces as matrices and numbers, read from an experiment."""

    Ad: np.ndarray  # the plant's [q, q', i] over one servo period, inputs [V, h, f_D]
    Bd: np.ndarray
    plant_accel: tuple  # (M, D, K, B k_f) of the plant: the true acceleration when the law reads the truth
    M: np.ndarray  # the controller's model
    D: np.ndarray
    K: np.ndarray
    force: np.ndarray  # the model's B k_f (N per A)
    coil: tuple  # (L H, R ohm, k_f, B) of the model's coils
    law: object  # TerminalSlidingMode
    observer: object | None  # DisturbanceObserver, None when the law reads the true state
    sensor_alpha: float
    sensor_gain: float
    delay: int
    dt: float

    def layout(self) -> dict:
        return linear_loop.layout({"plant": 9, "sensor": 3, "observer": 12 if self.observer is not None else 0,
                                   "delay": 3 * self.delay})

    def sample(self, lay: dict, z, w, switching, broken):
        """One servo period: (z next, outputs [pose - x_d, measured - x_d, coil voltages V, s m/s^2])."""
        x = z[lay["plant"]]
        q, v, i = x[0:3], x[3:6], x[6:9]
        h, f_d = w[columns("hysteresis")], w[columns("disturbance")]
        xd, vd, ad, jd = w[columns("reference")].reshape(4, 3)
        filtered = self.sensor_alpha * z[lay["sensor"]] + (1 - self.sensor_alpha) * self.sensor_gain * q
        y = filtered + w[columns("noise")] + w[columns("quantisation")]
        force = self.force @ i
        observed, (qh, vh, ah) = self._estimate(z[lay["observer"]], y, force, x, h)
        law = self.law
        s = law.c3 * (law.c1 * (qh - xd) + law.c2 * (vh - vd) + law.c3 * (ah - ad))
        jerk = jd - (law.c1 * (vh - vd) + law.c2 * (ah - ad)) / law.c3 \
            - np.asarray(switching) * (law.rho / law.boundary) * s + w[columns("remnant")]
        L, R, k_f, B = self.coil
        V = L * np.linalg.solve(self.force, self.M @ jerk + self.D @ ah + self.K @ vh) + R * i + k_f * B.T @ vh
        u_in = np.where(broken, w[columns("break")], V)
        line = z[lay["delay"]].reshape(-1, 3)
        applied = line[-1] if self.delay else u_in
        line = np.vstack([u_in[None], line[:-1]]) if self.delay else line
        x_next = self.Ad @ x + self.Bd @ np.concatenate([applied, h, f_d])
        return (np.concatenate([x_next, filtered, observed, line.ravel()]),
                np.concatenate([q - xd, y - xd, V, s]))

    def _estimate(self, state, y, force, x, h):
        """(observer's next state, (q, q', q'') the law reads): :class:`~.estimators.DisturbanceObserver`'s
        update, or the plant's true state and acceleration."""
        if self.observer is None:
            M, D, K, Bk = self.plant_accel
            return state, (x[0:3], x[3:6], np.linalg.solve(M, Bk @ (x[6:9] - h) - K @ x[0:3] - D @ x[3:6]))
        ob = self.observer
        st, u_prev = state[:9].reshape(3, 3), state[9:12]
        new = np.array([ob.Ad[a] @ st[a] + ob.Bd[a] * u_prev[a] for a in range(3)])
        new = new + np.array([ob.gains[a] * (y[a] - new[a, 0]) for a in range(3)])
        qh, vh, dh = new[:, 0], new[:, 1], new[:, 2]
        return np.concatenate([new.ravel(), force]), (qh, vh, np.linalg.solve(self.M, force - self.K @ qh - self.D @ vh + dh))


@dataclass
class OpenLoopParts:
    """The 3-PUU under its nominal inverse model (:class:`~.controllers.OpenLoop`): no feedback, so the loop is
    the plant driven by the reference's voltages — its error the ZOH's lag and the hysteresis, the sensors'
    noise only on the measured pose."""

    Ad: np.ndarray
    Bd: np.ndarray
    M: np.ndarray  # the inverse model's
    D: np.ndarray
    K: np.ndarray
    force: np.ndarray
    coil: tuple
    sensor_alpha: float
    sensor_gain: float
    dt: float
    delay: int = 0
    observer: object | None = None

    def layout(self) -> dict:
        return linear_loop.layout({"plant": 9, "sensor": 3, "observer": 0, "delay": 0})

    def sample(self, lay: dict, z, w, switching, broken):
        x = z[lay["plant"]]
        xd, vd, ad, jd = w[columns("reference")].reshape(4, 3)
        filtered = self.sensor_alpha * z[lay["sensor"]] + (1 - self.sensor_alpha) * self.sensor_gain * x[0:3]
        y = filtered + w[columns("noise")] + w[columns("quantisation")]
        L, R, k_f, B = self.coil
        i = np.linalg.solve(self.force, self.M @ ad + self.D @ vd + self.K @ xd)
        di = np.linalg.solve(self.force, self.M @ jd + self.D @ ad + self.K @ vd)
        V = np.where(broken, w[columns("break")], L * di + R * i + k_f * B.T @ vd)
        x_next = self.Ad @ x + self.Bd @ np.concatenate([V, w[columns("hysteresis")], w[columns("disturbance")]])
        return np.concatenate([x_next, filtered]), np.concatenate([x[0:3] - xd, y - xd, V, np.zeros(3)])


def parts(e):
    """:class:`TaskParts` of a tsmc loop, :class:`OpenLoopParts` of the open loop."""
    from ..rom.discrete import zoh
    from .controllers import OpenLoop

    c, plant = e.controller, e.plant
    if isinstance(c, OpenLoop):
        A, Bm = plant.continuous()
        m, act = c.model, c.model.actuators
        return OpenLoopParts(*zoh(A, Bm, e.run_options["dt"]), m.M, m.D, m.K, m.B * act.k_f,
                             (act.inductance, act.resistance, act.k_f, m.B), e.sensors.alpha, e.sensors.gain,
                             e.run_options["dt"])
    A, Bm = plant.continuous()
    Ad, Bd = zoh(A, Bm, e.run_options["dt"])
    m = c.law.model
    act = m.actuators
    return TaskParts(Ad, Bd, (plant.M, plant.D, plant.K, plant.B * plant.actuators.k_f), m.M, m.D, m.K,
                     m.B * act.k_f, (act.inductance, act.resistance, act.k_f, m.B), c.law,
                     c.observer if c.velocity != "true" else None, e.sensors.alpha, e.sensors.gain,
                     e.run_options["delay_samples"], e.run_options["dt"])


# -- the loop along its trajectory: the deterministic sources ------------------------------------------------------
def _initial_state(p: TaskParts, lay: dict, plant_state: np.ndarray) -> np.ndarray:
    """The loop on the reference at t = 0: the plant on it with its nominal currents, the sensor settled, the
    observer on the plant's q, q' (no disturbance estimate), the delay line empty."""
    z = np.zeros(lay["size"])
    z[lay["plant"]] = plant_state[:9]
    z[lay["sensor"]] = p.sensor_gain * plant_state[:3]
    if p.observer is not None:
        ob = z[lay["observer"]]
        ob[:9] = np.column_stack([plant_state[0:3], plant_state[3:6], np.zeros(3)]).ravel()
        ob[9:12] = p.force @ plant_state[6:9]
        z[lay["observer"]] = ob
    return z


def trajectory_inputs(e) -> tuple[np.ndarray, np.ndarray]:
    """(t (n,) s, (n, 12) the reference's x_d, v_d, a_d, j_d at every servo sample)."""
    from .trajectories import derivatives

    dt = e.run_options["dt"]
    t = np.arange(int(round(e.run_options["duration"] / dt))) * dt
    return t, derivatives(e.trajectory, t).reshape(len(t), 12)


def along_trajectory(e, p: TaskParts, loop: LinearLoop, reference: np.ndarray, variances: dict) -> dict:
    """The loop's responses along the trajectory: {"tracking", "hysteresis": (n, 3) true pose errors (m), "s":
    (n, 3) the law's s without the white sources, "h": (n, 3) A}.  The hysteresis h is the Bouc-Wen response to
    the current it is the hysteresis of (iterated): the current along the trajectory plus its dither under the
    white sources (one seeded draw) — the dither shakes a rate-independent hysteresis loop down, so h along the
    smooth current alone would be several times too large."""
    from .kernel import bouc_wen_path, linear_response

    lay = p.layout()
    z0 = _initial_state(p, lay, e.plant.initial_state(e.trajectory.at(0.0)))
    n = len(reference)
    W = np.zeros((n, linear_loop.INPUTS))
    W[:, columns("reference")] = reference
    rows = np.vstack([loop.C[loop.rows["pose"]], loop.C[loop.rows["sliding"]], np.eye(lay["size"])[6:9]])
    drows = np.vstack([loop.D[loop.rows["pose"]], loop.D[loop.rows["sliding"]], np.zeros((3, loop.D.shape[1]))])
    smooth = linear_response(loop.A, loop.B, rows, drows, z0, W)
    bw = e.plant.actuators.hysteresis
    h = np.zeros((n, 3))
    if bw.active:
        dithered = W.copy()
        rng = np.random.default_rng(0)
        for group, var in variances.items():
            dithered[:, columns(group)] = rng.standard_normal((n, 3)) * np.sqrt(var)
        current = linear_response(loop.A, loop.B, rows, drows, z0, dithered)[:, 6:9]
        for _ in range(HYSTERESIS_PASSES):
            h = bouc_wen_path(current, bw.A, bw.beta, bw.gamma)
            dithered[:, columns("hysteresis")] = h
            current = linear_response(loop.A, loop.B, rows, drows, z0, dithered)[:, 6:9]
    W[:, columns("hysteresis")] = h
    out = linear_response(loop.A, loop.B, rows, drows, z0, W) if bw.active else smooth
    return {"tracking": smooth[:, 0:3], "hysteresis": out[:, 0:3] - smooth[:, 0:3], "s": out[:, 3:6], "h": h}


def equivalent_gain(s_det: np.ndarray, noise_cov: np.ndarray, phi: float, seed: int = 0) -> tuple[float, np.ndarray]:
    """(g, the remnant's per-channel variance (m/s^3 per rho)^2 ...): for s = s_det + n, n ~ N(0, noise_cov),
    g = E[|s|^2 phi / (|s| + phi)] / E[|s|^2] — the least-squares slope of s / (|s| + phi) on s / phi — and the
    variance of what that slope leaves, s / (|s| + phi) - g s / phi, per channel (times rho^2 for m/s^3)."""
    rng = np.random.default_rng(seed)
    L = np.linalg.cholesky(noise_cov + 1e-30 * np.eye(3))
    s = s_det[:, None, :] + rng.standard_normal((len(s_det), GAIN_SAMPLES, 3)) @ L.T
    s = s.reshape(-1, 3)
    norm = np.linalg.norm(s, axis=1)
    g = float(np.sum(norm**2 * phi / (norm + phi)) / max(np.sum(norm**2), 1e-300))
    rest = s / (norm + phi)[:, None] - g * s / phi
    return g, np.var(rest, axis=0)


def _noise_covariance(loop: LinearLoop, variances: dict) -> np.ndarray:
    """The covariance (3, 3) of s under the white sources (noise, quantisation, the remnant)."""
    f = linear_loop.spectral_grid(loop.dt)
    df = f[1] - f[0]
    out = np.zeros((3, 3))
    for group, var in variances.items():
        if var is None or not np.any(var > 0):
            continue
        H = loop.frequency_response(f, group, "sliding")
        out += ((H * (var * loop.dt)[None, None]) @ np.swapaxes(H.conj(), 1, 2)).real.sum(axis=0) * df
    return out


def _open_loop(e, p: OpenLoopParts) -> LinearLoop:
    """The open loop along its trajectory: exact but for the hysteresis (along the reference's own current)."""
    loop = linear_loop.state_space(p)
    loop.variances = linear_loop.noise_variances(e)
    t, reference = trajectory_inputs(e)
    loop.deterministic = _deterministic(e, t, along_trajectory(e, p, loop, reference, {}))
    loop.assumptions = ["open loop: the sensors' noise reaches the measured pose only; the voltage limit left out"]
    if e.plant.actuators.hysteresis.active:
        loop.assumptions.append("the coils' hysteresis: Bouc-Wen along the nominal current, an input to the plant")
    return loop


def _deterministic(e, t: np.ndarray, responses: dict) -> dict:
    """:attr:`LinearLoop.deterministic` from :func:`along_trajectory`'s responses: source -> (t, error)."""
    out = {"tracking along the trajectory": (t, responses["tracking"])}
    if e.plant.actuators.hysteresis.active:
        out["coil hysteresis"] = (t, responses["hysteresis"])
    return out


def linearise(e, p, tol: float = 1e-3, max_iterations: int = 60, initial=None) -> LinearLoop:
    """The task-space loop linearised about its trajectory: the unit vector's equivalent gain g a fixed point
    of the loop's own s (deterministic along the trajectory's second half, plus the noise's), damped in log g;
    the open loop as it is (:func:`_open_loop`)."""
    if isinstance(p, OpenLoopParts):
        return _open_loop(e, p)
    law = p.law
    variances = linear_loop.noise_variances(e)
    variances["remnant"] = np.zeros(3)
    t, reference = trajectory_inputs(e)
    window = t >= 0.5 * t[-1]  # the steady state the budget is taken over (the metrics' second half)
    g = float(np.atleast_1d(initial)[0]) if initial is not None else 1.0
    converged, responses = False, None
    for _ in range(max_iterations):
        loop = linear_loop.state_space(p, np.full(3, g))
        if not loop.stable():
            g *= 0.5
            continue
        responses = along_trajectory(e, p, loop, reference, variances)
        g_new, rest = equivalent_gain(responses["s"][window][::10], _noise_covariance(loop, variances), law.boundary)
        variances["remnant"] = rest * law.rho**2
        done = abs(np.log(g_new / g)) < tol
        g = g * (g_new / g) ** 0.5
        if done:
            converged = True
            break
    loop = linear_loop.state_space(p, np.full(3, g))
    loop.variances = dict(variances)
    loop.assumptions = [
        (f"the law's unit vector rho s/(|s| + phi) statistically linearised over the loop's own s: equivalent gain "
         f"{g:.3g} of rho/phi; what it leaves (the switching remnant) white"),
        "the voltage limit left out (the steady state commands far less)"]
    if e.plant.actuators.hysteresis.active:
        loop.assumptions.append("the coils' hysteresis: Bouc-Wen along the loop's own linear current, an input to "
                                "the loop (small-signal force gain the nominal k_f)")
    if not converged:
        loop.assumptions.append("NOT CONVERGED: the statistical linearisation found no fixed point of the "
                                "unit vector's gain")
    if responses is not None:  # again at the damped g the loop is built with
        loop.deterministic = _deterministic(e, t, along_trajectory(e, p, loop, reference, variances))
    return loop
