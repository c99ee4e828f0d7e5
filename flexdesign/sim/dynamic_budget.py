"""The dynamic error budget of a step's steady state (``flexdesign simulate FILE --budget``): the power spectral
density of every pose error from each source through the linearised closed loop (:mod:`.linearised`), its
cumulative power spectrum, each source's RMS and share, the total, the expected peak over the steady-state
window, and the noise floor — the error a perfect controller would still show on these sensors.

Sources: each sensor's noise and quantisation (white, one sample per servo period), the sliding mode's
switching remnant (what its tanh adds beyond its equivalent slope, driven by the noise), the disturbance
(a constant or a sine: deterministic, its error through the loop's gain at its frequency).  The practice is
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

    def rms(self) -> dict:
        """source -> (3,) RMS (SI)."""
        # the trapezoid rule, as the cumulative spectrum and the peak's moments: the plot ends on the total
        out = {s: np.sqrt(np.maximum(np.trapezoid(psd, self.frequencies_hz, axis=0), 0.0))
               for s, psd in self.spectra.items()}
        return {**out, **self.lines}

    def total(self) -> np.ndarray:
        return np.sqrt(sum(v**2 for v in self.rms().values()))

    def expected_peak(self) -> np.ndarray:
        total_psd = sum(self.spectra.values())
        random = _davenport(self.frequencies_hz, total_psd, self.window_s)
        lines = np.sqrt(2.0) * np.sqrt(sum(v**2 for v in self.lines.values())) if self.lines else 0.0
        return random + lines  # a line's peak is its amplitude, sqrt(2) x its RMS

    def window_samples(self) -> np.ndarray:
        """(3,) independent samples of the error in the steady-state window: the window times the spectrum's
        statistical bandwidth (integral S)^2 / integral S^2 — a window's RMS scatters by ~1/sqrt(2 n)."""
        psd = sum(self.spectra.values())
        if np.ndim(psd) < 2:
            return np.full(3, np.inf)
        m0 = np.trapezoid(psd, self.frequencies_hz, axis=0)
        m00 = np.trapezoid(psd**2, self.frequencies_hz, axis=0)
        return self.window_s * m0**2 / np.where(m00 > 0, m00, np.inf)

    def to_json(self, simulated: dict | None = None) -> dict:
        rms, total = self.rms(), self.total()
        by = lambda v: {c: float(x) for c, x in zip(self.coordinates, v)}  # noqa: E731
        out = {"method": "linearised closed loop (sim.linearised), white sources, Davenport peak",
               "assumptions": self.assumptions, "switching_slope": self.switching_slope,
               "rms": by(total), "expected_peak": by(self.expected_peak()),
               "sources": {s: by(v) for s, v in rms.items()},
               "share": {s: by(np.where(total > 0, v**2 / np.where(total > 0, total, 1) ** 2, 0.0))
                         for s, v in rms.items()},
               "noise_floor": {"rms": by(self.floor), "expected_peak": by(self.floor_peak),
                               "meaning": "the measured pose's error of a stage held exactly at its target: the "
                                          "sensors' noise through M_S2P"},
               "window_s": self.window_s}
        if self.measured_rms is not None:
            out["rms_measured"] = by(self.measured_rms)
        if simulated:
            n = self.window_samples()
            scatter = 1.0 / np.sqrt(2.0 * np.maximum(n, 1e-12))
            out["simulated"] = {**simulated, "window_independent_samples": by(n), "rms_scatter": by(scatter)}
            if np.any(scatter > 0.1):
                out["assumptions"] = out["assumptions"] + [
                    f"the simulated window holds only {float(np.min(n)):.3g} independent samples of the error: its RMS "
                    f"scatters by ~{100 * float(np.max(scatter)):.0f} % about the budget's (lengthen the duration to "
                    "compare)"]
        return out

    def cumulative_rms(self) -> dict:
        """source -> (n_f, 3): the RMS of the error below each frequency (its cumulative power spectrum, sqrt)."""
        from scipy.integrate import cumulative_trapezoid

        return {s: np.sqrt(cumulative_trapezoid(psd, self.frequencies_hz, axis=0, initial=0.0))
                for s, psd in self.spectra.items()}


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


def budget(e, loop=None, window_s: float = 0.25) -> DynamicBudget:
    """The dynamic error budget of experiment ``e`` (:func:`flexdesign.sim.build.build`) about its target."""
    loop = loop or linearised.linearise(e)
    if not loop.stable():
        from ..errors import InputError

        raise InputError("controller: the linearised loop is unstable (a spectral radius >= 1); no steady state to "
                         "budget (allowed: gains whose sampled loop is stable)")
    f = linearised.spectral_grid(loop.dt)[: linearised.FFT_POINTS // 2 + 1]
    spectra, measured = {}, 0.0
    for group, label in (("noise", "sensor {} noise"), ("quantisation", "sensor {} quantisation")):
        variance = loop.variances[group]
        if not np.any(variance > 0):
            continue
        for j, psd in enumerate(_per_channel(loop, group, variance, "pose")):
            spectra[label.format(j + 1)] = _one_sided(psd)
        measured = measured + sum(_one_sided(p) for p in _per_channel(loop, group, variance, "measured"))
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
                         list(loop.assumptions) + _notes(e), measured_rms)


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


def _notes(e) -> list:
    out = []
    if e.step is None:
        out.append("a contour: the budget is the noise-driven error about the trajectory; its own tracking error "
                   "(the loop's finite bandwidth) is not in it")
    return out
