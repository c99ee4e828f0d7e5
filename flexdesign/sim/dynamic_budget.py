"""The dynamic error budget of a step's steady state (``flexdesign simulate FILE --budget``): the power spectral
density of every pose error from each source through the linearised closed loop (:mod:`.linearised`), its
cumulative power spectrum, each source's RMS and share, the total, the expected peak over the steady-state
window, and the noise floor — the error a perfect controller would still show on these sensors.

Sources: each sensor's noise and quantisation (white, one sample per servo period), the sliding mode's
switching remnant (what its tanh adds beyond its equivalent slope, driven by the noise), the disturbance
(a constant or a sine: deterministic, its error through the loop's gain at its frequency); on the 3-PUU's
task-space loop also its tracking error along the trajectory and the coils' hysteresis (deterministic: the
linearised loop stepped along the trajectory, :mod:`.task_loop`).  Deterministic sources that share a cause
are correlated: their total is the RMS of their summed errors, and each one's share is its part of that
total in proportion to its own mean square.  The practice is
Monkhorst's dynamic error budgeting (Jabben; Munnig Schmidt et al., *The Design of High Performance
Mechatronics*, ch. 2): variances add because the sources are independent.

Expected peak: Davenport's for a Gaussian process over a window T, sigma (sqrt(2 ln(2 nu T)) + 0.5772 /
sqrt(2 ln(2 nu T))), nu = sqrt(m2 / m0) / 2 pi its zero-upcrossing rate from the spectrum's moments (both
signs: the peak of |e|).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import linearised

EULER_GAMMA = 0.5772


@dataclass
class DynamicBudget:
    coordinates: list  # the pose's names (z, rx, ry)
    frequencies_hz: np.ndarray  # one-sided, 0 .. f_s / 2
    spectra: dict  # source -> (n_f, 3) one-sided PSD of the true pose's error (SI^2/Hz)
    lines: dict  # deterministic source -> (3,) RMS of its error (SI)
    floor: np.ndarray  # (3,) the noise floor's RMS on the measured pose (SI)
    floor_peak: np.ndarray  # (3,) its expected peak over the window
    window_s: float
    switching_slope: list
    assumptions: list = field(default_factory=list)
    measured_rms: np.ndarray | None = None  # (3,) the measured pose's error RMS (SI)
    # deterministic source -> (n, 3) its true pose error over the window (SI); summed before they are squared
    signals: dict = field(default_factory=dict)

    def rms(self) -> dict:
        """source -> (3,) RMS (SI)."""
        # the trapezoid rule, as the cumulative spectrum and the peak's moments: the plot ends on the total
        out = {s: np.sqrt(np.maximum(np.trapezoid(psd, self.frequencies_hz, axis=0), 0.0))
               for s, psd in self.spectra.items()}
        signals = {s: np.sqrt(np.mean(v**2, axis=0)) for s, v in self.signals.items()}
        return {**out, **self.lines, **signals}

    def _signals_ms(self) -> np.ndarray:
        """(3,) the mean square of the deterministic signals' sum (0 without any)."""
        return np.mean(sum(self.signals.values()) ** 2, axis=0) if self.signals else np.zeros(3)

    def total(self) -> np.ndarray:
        independent = sum(v**2 for s, v in self.rms().items() if s not in self.signals)
        return np.sqrt(independent + self._signals_ms())

    def shares(self) -> dict:
        """source -> (3,) its share of the total's mean square (the signals' sum shared out by their own)."""
        rms, total2 = self.rms(), self.total() ** 2
        own = sum((rms[s] ** 2 for s in self.signals), np.zeros(3))
        scale = np.where(own > 0, self._signals_ms() / np.where(own > 0, own, 1.0), 0.0)
        return {s: np.where(total2 > 0, v**2 * (scale if s in self.signals else 1.0) / np.where(total2 > 0, total2, 1.0),
                            0.0) for s, v in rms.items()}

    def expected_peak(self) -> np.ndarray:
        total_psd = sum(self.spectra.values())
        random = _davenport(self.frequencies_hz, total_psd, self.window_s)
        lines = np.sqrt(2.0) * np.sqrt(sum(v**2 for v in self.lines.values())) if self.lines else 0.0
        signals = np.abs(sum(self.signals.values())).max(axis=0) if self.signals else 0.0
        return random + lines + signals  # a line's peak is its amplitude, sqrt(2) x its RMS

    def window_samples(self) -> np.ndarray:
        """(3,) independent samples of the error in the steady-state window: the window times the spectrum's
        statistical bandwidth (integral S)^2 / integral S^2 — a window's RMS scatters by ~1/sqrt(2 n)."""
        psd = sum(self.spectra.values())
        if np.ndim(psd) < 2:
            return np.full(3, np.inf)
        m0 = np.trapezoid(psd, self.frequencies_hz, axis=0)
        m00 = np.trapezoid(psd**2, self.frequencies_hz, axis=0)
        return np.where(m00 > 0, self.window_s * m0**2 / np.where(m00 > 0, m00, 1.0), np.inf)  # none: no scatter

    def rms_scatter(self) -> np.ndarray:
        """(3,) the relative 1-sigma scatter of a window's simulated RMS about the budget's: the random part's
        1/sqrt(2 n) times its share of the mean square (the deterministic sources do not scatter)."""
        random_ms = sum((np.trapezoid(p, self.frequencies_hz, axis=0) for p in self.spectra.values()), np.zeros(3))
        total_ms = self.total() ** 2
        share = np.where(total_ms > 0, random_ms / np.where(total_ms > 0, total_ms, 1.0), 0.0)
        return share / np.sqrt(2.0 * np.maximum(self.window_samples(), 1e-12))

    def to_json(self, simulated: dict | None = None) -> dict:
        rms, total = self.rms(), self.total()
        by = lambda v: {c: float(x) for c, x in zip(self.coordinates, v)}  # noqa: E731
        out = {"method": "linearised closed loop (sim.linearised), white sources, Davenport peak",
               "assumptions": self.assumptions, "switching_slope": self.switching_slope,
               "rms": by(total), "expected_peak": by(self.expected_peak()),
               "sources": {s: by(v) for s, v in rms.items()},
               "share": {s: by(v) for s, v in self.shares().items()},
               "noise_floor": {"rms": by(self.floor), "expected_peak": by(self.floor_peak),
                               "meaning": "the measured pose's error of a stage held exactly at its target: the "
                                          "sensors' noise through M_S2P"},
               "window_s": self.window_s}
        if self.measured_rms is not None:
            out["rms_measured"] = by(self.measured_rms)
        if simulated:
            n, scatter = self.window_samples(), self.rms_scatter()
            samples = {c: (float(x) if np.isfinite(x) else None) for c, x in zip(self.coordinates, n)}  # null: no
            out["simulated"] = {**simulated, "window_independent_samples": samples,  # random error in the window
                                "rms_scatter": by(scatter)}
            if np.any(scatter > 0.1):
                out["assumptions"] = out["assumptions"] + [
                    f"the simulated window holds only {float(np.min(n)):.3g} independent samples of the random error: its RMS "
                    f"scatters by ~{100 * float(np.max(scatter)):.0f} % about the budget's (lengthen the duration to "
                    "compare)"]
        return out

    def cumulative_rms(self) -> dict:
        """source -> (n_f, 3): the RMS of the error below each frequency (its cumulative power spectrum, sqrt)."""
        from scipy.integrate import cumulative_trapezoid

        out = {s: np.sqrt(cumulative_trapezoid(psd, self.frequencies_hz, axis=0, initial=0.0))
               for s, psd in self.spectra.items()}
        return {**out, **{s: np.sqrt(self._cumulative_ms(v)) for s, v in self.signals.items()}}

    def cumulative_total(self) -> np.ndarray:
        """(n_f, 3): the total's cumulative RMS (the deterministic signals summed before they are squared)."""
        cum = self.cumulative_rms()
        independent = sum((cum[s] ** 2 for s in cum if s not in self.signals), np.zeros((len(self.frequencies_hz), 3)))
        summed = self._cumulative_ms(sum(self.signals.values())) if self.signals else 0.0
        return np.sqrt(independent + summed)

    def _cumulative_ms(self, signal: np.ndarray) -> np.ndarray:
        """(n_f, 3): a signal's mean square below each of the budget's frequencies (its periodogram summed)."""
        n = len(signal)
        X = np.fft.rfft(signal, axis=0)
        power = np.abs(X) ** 2 / n**2
        power[1:(n + 1) // 2] *= 2.0  # one-sided: every bin but 0 and (even n) Nyquist twice
        f = np.fft.rfftfreq(n, 0.5 / self.frequencies_hz[-1])  # the grid ends at f_s / 2
        cum = np.cumsum(power, axis=0)
        return np.column_stack([np.interp(self.frequencies_hz, f, cum[:, i]) for i in range(signal.shape[1])])


def _davenport(f: np.ndarray, psd: np.ndarray, window: float) -> np.ndarray:
    m0 = np.trapezoid(psd, f, axis=0)
    m2 = np.trapezoid(psd * (2 * np.pi * f[:, None]) ** 2, f, axis=0)
    sigma = np.sqrt(np.maximum(m0, 0.0))
    nu = np.sqrt(m2 / np.where(m0 > 0, m0, 1.0)) / (2 * np.pi)
    x = np.sqrt(2 * np.log(np.maximum(2 * nu * window, np.e)))
    return sigma * (x + EULER_GAMMA / x)


def _one_sided(two_sided: np.ndarray) -> np.ndarray:
    """The first half of a discrete-time spectrum on [0, f_s), doubled but at 0 and f_s / 2."""
    half = two_sided[: linearised.FFT_POINTS // 2 + 1].copy()
    half[1:-1] *= 2.0
    return half


def _per_channel(loop, group: str, variance: np.ndarray, output: str) -> list:
    """Each channel's own (white) contribution to the output's PSD: (n_f, 3) per channel."""
    f = linearised.spectral_grid(loop.dt)
    H = loop.frequency_response(f, group, output)
    return [np.abs(H[:, :, j]) ** 2 * variance[j] * loop.dt for j in range(3)]


WHITE_SOURCES = (("noise", "sensor {} noise"), ("quantisation", "sensor {} quantisation"))


def budget(e, loop=None, window_s: float = 0.25, window_start: float | None = None) -> DynamicBudget:
    """The dynamic error budget of experiment ``e`` (:func:`flexdesign.sim.build.build`) about its target (a
    contour: about its trajectory) over the steady-state window of ``window_s`` from ``window_start`` s (the
    window a loop's deterministic sources are taken over; default the experiment's last ``window_s``)."""
    loop = loop or linearised.linearise(e)
    if not loop.stable():
        from ..errors import InputError

        raise InputError("controller: the linearised loop is unstable (a spectral radius >= 1); no steady state to "
                         "budget (allowed: gains whose sampled loop is stable)")
    f = linearised.spectral_grid(loop.dt)[: linearised.FFT_POINTS // 2 + 1]
    spectra, measured = {}, 0.0
    for group, label in WHITE_SOURCES:
        variance = loop.variances[group]
        if not np.any(variance > 0):
            continue
        for j, psd in enumerate(_per_channel(loop, group, variance, "pose")):
            spectra[label.format(j + 1)] = _one_sided(psd)
        measured = measured + sum(_one_sided(p) for p in _per_channel(loop, group, variance, "measured"))
    white_remnant = loop.variances.get("remnant")
    if white_remnant is not None and np.any(white_remnant > 0):  # the task-space law's: white (:mod:`.task_loop`)
        spectra["switching remnant (tsmc)"] = sum(_one_sided(p) for p in _per_channel(loop, "remnant", white_remnant, "pose"))
        measured = measured + sum(_one_sided(p) for p in _per_channel(loop, "remnant", white_remnant, "measured"))
    if loop.remnant is not None:
        H = loop.frequency_response(linearised.spectral_grid(loop.dt), "remnant", "pose")
        psd = np.einsum("fij,fjk,fik->fi", H, loop.remnant, H.conj()).real
        spectra["switching remnant (smc)"] = _one_sided(psd)
        Hm = loop.frequency_response(linearised.spectral_grid(loop.dt), "remnant", "measured")
        measured = measured + _one_sided(np.einsum("fij,fjk,fik->fi", Hm, loop.remnant, Hm.conj()).real)
    lines = _disturbance_lines(e, loop)
    floor_psd = _floor_psd(e, loop, len(f))
    coords = [c[0] for c in e.plant.coordinates]
    measured_rms = np.sqrt(np.trapezoid(measured, f, axis=0)) if np.ndim(measured) else None
    return DynamicBudget(coords, f, spectra, lines, np.sqrt(np.trapezoid(floor_psd, f, axis=0)),
                         _davenport(f, floor_psd, window_s), window_s, [float(s) for s in loop.switching_gain],
                         list(loop.assumptions) + _notes(e, loop), measured_rms,
                         _signals(loop, window_s, window_start))


def _signals(loop, window_s: float, window_start: float | None) -> dict:
    """The loop's deterministic sources over the window: source -> (n, 3) true pose error (SI)."""
    out = {}
    for source, (t, error) in loop.deterministic.items():
        lo = t[-1] + (t[1] - t[0]) - window_s if window_start is None else window_start
        out[source] = error[t >= lo - 1e-12]
    return out


def _floor_psd(e, loop, n_f: int) -> np.ndarray:
    """(n_f, 3) one-sided PSD of M_c (noise + quantisation): white, what the sensors add to a still stage."""
    M_c = e.controller.M_c
    var = loop.variances["noise"] + loop.variances["quantisation"]
    level = 2.0 * loop.dt * (M_c**2 @ var)  # one-sided
    psd = np.tile(level, (n_f, 1))
    psd[0] *= 0.5
    psd[-1] *= 0.5
    return psd


def _disturbance_lines(e, loop) -> dict:
    """A constant or sine disturbance's error: deterministic, through the loop at its frequency (RMS, SI)."""
    spec = e.disturbance
    if spec is None or spec["type"] == "none":
        return {}
    f = 0.0 if spec["type"] == "constant" else spec["frequency"]
    H = loop.frequency_response(np.array([f]), "disturbance", "pose")[0]
    if spec["type"] == "constant":
        return {"disturbance (constant)": np.abs((H @ np.full(3, spec["amplitude"])).real)}
    phases = np.exp(1j * np.array([0.0, 2.0, 4.0]))  # build.disturbance's three phases
    return {f"disturbance ({f:g} Hz)": np.abs(H @ (spec["amplitude"] * phases)) / np.sqrt(2.0)}


def _notes(e, loop) -> list:
    out = []
    if e.step is None and not loop.deterministic:
        out.append("a contour: the budget is the noise-driven error about the trajectory; its own tracking error "
                   "(the loop's finite bandwidth) is not in it")
    return out
