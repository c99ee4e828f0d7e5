"""The linearised sampled loop's one representation, :class:`LinearLoop` (z_{k+1} = A z_k + B w_k, y = C z + D w),
its input groups and output rows, and the builder that makes it from any loop's parts one servo period at a
time (:func:`state_space`): :mod:`.linearised` (the actuator-space loop) and :mod:`.task_loop` (the 3-PUU's
task-space loop) each give the parts, the budget, margins and tuner read the result alike."""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np

# the input groups and their widths: three channels each but the reference (x_d, v_d, a_d, j_d, three each),
# which with the coils' hysteresis (A) only the task-space loop models (:mod:`.task_loop`)
GROUPS = {"noise": 3, "quantisation": 3, "remnant": 3, "disturbance": 3, "break": 3, "hysteresis": 3, "reference": 12}
INPUTS = sum(GROUPS.values())


@dataclass
class LinearLoop:
    A: np.ndarray
    B: np.ndarray  # columns: GROUPS x three channels
    C: np.ndarray  # rows: pose (3), measured pose (3), command (3), sliding variable um/s (3)
    D: np.ndarray
    dt: float  # s
    switching_gain: np.ndarray  # per actuator: tanh's equivalent slope over its slope at 0 (1: inside the layer)
    assumptions: list = field(default_factory=list)
    variances: dict = field(default_factory=dict)  # input group -> each channel's white variance (SI^2)
    remnant: np.ndarray | None = None  # the switching remnant's cross-spectral density on spectral_grid
    # deterministic source -> (t s, (n, 3) true pose error SI): the loop's response along the trajectory
    deterministic: dict = field(default_factory=dict)
    _resolvents: dict = field(default_factory=dict, repr=False, compare=False)  # the last grid's 1 / (z - w)

    def columns(self, group: str) -> slice:
        return columns(group)

    rows = {"pose": slice(0, 3), "measured": slice(3, 6), "command": slice(6, 9), "sliding": slice(9, 12)}

    def stable(self) -> bool:
        return bool(np.max(np.abs(self._modal[0])) < 1.0)  # the eigenvalues the responses use next

    @functools.cached_property
    def _modal(self):
        """(eigenvalues, C V, V^-1 B) of the whole loop: one eigen-decomposition for every group and frequency."""
        w, V = np.linalg.eig(self.A)
        try:  # LU; a singular V (a defective A) by least squares, and the probes in frequency_response judge it
            VB = np.linalg.solve(V, self.B)
        except np.linalg.LinAlgError:
            VB = np.linalg.lstsq(V, self.B, rcond=None)[0]
        return w, self.C @ V, VB

    def frequency_response(self, f_hz: np.ndarray, group: str, output: str) -> np.ndarray:
        """(n_f, 3, 3) complex: output per input at each frequency (Hz), z = exp(j 2 pi f dt)."""
        c, r = self.columns(group), self.rows[output]
        z = np.exp(2j * np.pi * np.asarray(f_hz) * self.dt)
        w, CV, VB = self._modal
        # sum_k CV[i, k] VB[k, j] / (z - w_k): one product of the (n_f, n) resolvent with the (n, 9) outer products
        outer = (CV[r].T[:, :, None] * VB[:, c][:, None, :]).reshape(len(w), -1)
        out = (self._resolvent(z) @ outer).reshape(len(z), r.stop - r.start, c.stop - c.start)
        out += self.D[r, c][None]
        probe = np.unique(np.linspace(0, len(z) - 1, 9).astype(int))
        exact = self._solved(z[probe], c, r)
        if np.max(np.abs(out[probe] - exact)) <= 1e-5 * max(np.max(np.abs(exact)), 1e-300):
            return out  # the eigen-decomposition is good to 1e-5 at the probes (spectra need 1e-3)
        for k in range(0, len(z), 256):  # (nearly) defective: solves, in chunks
            out[k:k + 256] = self._solved(z[k:k + 256], c, r)
        return out

    def _resolvent(self, z: np.ndarray) -> np.ndarray:
        """1 / (z - w_k) on the frequencies z, kept for the next group's response on the same grid (a spectrum
        takes several groups' responses on one grid)."""
        key = (len(z), complex(z[0]), complex(z[-1])) if len(z) else (0,)
        if self._resolvents.get("key") != key:
            self._resolvents.update(key=key, value=1.0 / (z[:, None] - self._modal[0][None, :]))
        return self._resolvents["value"]

    def _solved(self, z: np.ndarray, c: slice, r: slice) -> np.ndarray:
        eye = np.eye(len(self.A))
        X = np.linalg.solve(z[:, None, None] * eye[None] - self.A[None],
                            np.broadcast_to(self.B[:, c], (len(z),) + self.B[:, c].shape))
        return self.C[r][None] @ X + self.D[r, c][None]


def fed_back_stable(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, K: np.ndarray) -> bool:
    """Whether the sampled loop z+ = A z + B w, y = C z + D w is stable with its inputs fed back, w = K y:
    the spectral radius of A + B K (I - D K)^-1 C below 1 (eigenvalues only)."""
    closed = A + B @ K @ np.linalg.solve(np.eye(len(K)) - D @ K, C)
    return bool(np.max(np.abs(np.linalg.eigvals(closed))) < 1.0)


def layout(sizes: dict) -> dict:
    """The state's slices, in the order of ``sizes`` (name -> length), and its ``size``."""
    out, at = {}, 0
    for name, n in sizes.items():
        out[name] = slice(at, at + n)
        at += n
    out["size"] = at
    return out


def columns(group: str) -> slice:
    """The input columns of ``group`` in B and D."""
    at = 0
    for name, width in GROUPS.items():
        if name == group:
            return slice(at, at + width)
        at += width
    raise KeyError(group)


def state_space(p, switching=np.ones(3), broken=(False, False, False)) -> LinearLoop:
    """The loop's matrices, column by column (every piece is linear: exact, not a finite difference); ``p``
    any parts with ``layout()`` and ``sample()`` (one servo period: (z next, outputs))."""
    lay = p.layout()
    n, m = lay["size"], INPUTS
    broken = np.asarray(broken, bool)
    if getattr(p, "columns_at_once", False):  # one call with every unit column of (z, w)
        eye = np.eye(n + m)
        z_next, y = p.sample(lay, eye[:n], eye[n:], switching, broken)
        return LinearLoop(z_next[:, :n], z_next[:, n:], y[:, :n], y[:, n:], p.dt, np.asarray(switching, float))
    zero_w, zero_z = np.zeros(m), np.zeros(n)
    cols_z = [p.sample(lay, col, zero_w, switching, broken) for col in np.eye(n)]
    cols_w = [p.sample(lay, zero_z, col, switching, broken) for col in np.eye(m)]
    A = np.column_stack([c[0] for c in cols_z])
    C = np.column_stack([c[1] for c in cols_z])
    B = np.column_stack([c[0] for c in cols_w])
    D = np.column_stack([c[1] for c in cols_w])
    return LinearLoop(A, B, C, D, p.dt, np.asarray(switching, float))


def noise_variances(e) -> dict:
    """Per input group, each channel's white variance (m^2): the sensors' noise and their quantum's q^2/12."""
    return {"noise": np.full(3, e.sensors.noise_rms**2), "quantisation": np.full(3, e.sensors.quantum**2 / 12.0),
            "remnant": None}


FFT_POINTS = 4096  # the discrete-time spectra's grid over [0, f_s): 1.2 Hz at 5 kHz


def spectral_grid(dt: float) -> np.ndarray:
    """The frequencies (Hz) of the discrete-time spectra: [0, f_s) in FFT_POINTS steps."""
    return np.arange(FFT_POINTS) / (FFT_POINTS * dt)
