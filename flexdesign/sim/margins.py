"""Robustness of the linearised loop (:mod:`.linearised`): gain and phase margins loop-at-a-time at each
actuator's input (the others closed): the gain margin from the sampled loop's eigenvalues with that loop's
gain scaled (up or down), the phase margin at the loop gain's crossovers,
the modulus margin 1/max|S| with S the input sensitivity (I + L)^-1 of the three loops together (its largest
singular value), and the sensitivity bandwidth — the lowest frequency where an actuator's |S| reaches -3 dB.

:func:`robust` evaluates them on the plant's corners — each actuator gain and time constant +-20 %, J +-5 %
(the sensors' gain: J x) — with the controller unchanged, and keeps the worst: what a tuned controller must
hold (issue: modulus >= 0.5, i.e. |S| <= 6 dB; gain margin >= 6 dB; phase margin >= 30 deg).
"""

from __future__ import annotations

import copy
import dataclasses
import itertools
from dataclasses import dataclass

import numpy as np

from . import linearised
from .linear_loop import fed_back_stable

REQUIRED = {"gain_db": 6.0, "phase_deg": 30.0, "modulus": 0.5}
CORNERS = {"k_a": (0.8, 1.2), "T_a": (0.8, 1.2), "J": (0.95, 1.05)}
GRID_POINTS = 2000


@dataclass
class Margins:
    gain_db: float  # the smallest over the actuators' loops (inf: no phase crossover)
    phase_deg: float
    modulus: float  # 1 / max over frequency of the input sensitivity's largest singular value
    bandwidth_hz: float  # the smallest actuator's sensitivity bandwidth
    stable: bool
    corner: dict | None = None  # the plant's scaling where the worst margin was found

    def to_json(self) -> dict:
        return {k: (None if isinstance(v, float) and not np.isfinite(v) else v)
                for k, v in dataclasses.asdict(self).items()}

    def met(self) -> bool:
        return self.stable and all(getattr(self, k) >= v for k, v in REQUIRED.items())

    def shortfall(self) -> float:
        """How far the margins fall short of REQUIRED, relative (0 when met; 10 when unstable)."""
        if not self.stable:
            return 10.0
        return float(sum(max(0.0, 1.0 - getattr(self, k) / v) for k, v in REQUIRED.items()))


def frequency_grid(dt: float) -> np.ndarray:
    return np.logspace(-1, np.log10(0.499 / dt), GRID_POINTS)


def margins(e, switching=None) -> Margins:
    """The margins of experiment ``e``'s loop, linearised with ``switching`` (the sliding mode's equivalent
    slopes; linearised here if not given)."""
    if switching is None:
        switching = linearised.linearise(e).switching_gain
    p = linearised.parts(e)
    if not linearised.state_space(p, switching).stable():
        return Margins(-np.inf, -np.inf, 0.0, 0.0, False)
    f = frequency_grid(p.dt)
    gm, pm = [], []
    for i in range(3):
        broken = linearised.state_space(p, switching, broken=np.arange(3) == i)
        gm.append(_gain_margin_db(broken, i))
        pm.append(_phase_margin_deg(_loop_gain(broken, f, i)))
    figures = _modulus_and_bandwidth(f, _input_sensitivity(_all_broken(p, switching), f))
    return Margins(float(min(gm)), float(min(pm)), *figures, True)


def _loop_gain(broken: linearised.LinearLoop, f: np.ndarray, i: int) -> np.ndarray:
    """L at actuator i's input of the loop broken there, the others closed (negative feedback: L = -u_i / u_in)."""
    return -broken.frequency_response(f, "break", "command")[:, i, i]


def _all_broken(p, switching) -> linearised.LinearLoop:
    return linearised.state_space(p, switching, broken=np.ones(3, bool))


def _input_sensitivity(broken: linearised.LinearLoop, f: np.ndarray) -> np.ndarray:
    """(n_f, 3, 3): S = (I + L)^-1 with L the three loops broken at the actuators' inputs together."""
    L = -broken.frequency_response(f, "break", "command")
    return np.linalg.inv(np.eye(3)[None] + L)


def _modulus_and_bandwidth(f: np.ndarray, S: np.ndarray) -> tuple[float, float]:
    """1 / max over frequency of S's largest singular value; the smallest actuator's sensitivity bandwidth."""
    gram = np.swapaxes(S.conj(), 1, 2) @ S  # its largest eigenvalue: sigma_max^2 (a batched SVD costs 3x)
    return (1.0 / float(np.sqrt(np.max(np.linalg.eigvalsh(gram)))),
            min(_bandwidth(f, np.abs(S[:, i, i])) for i in range(3)))


def _gain_margin_db(broken: linearised.LinearLoop, i: int, limit: float = 1e3) -> float:
    """The smallest gain change on actuator i's loop (up or down) that makes the sampled loop unstable, in dB:
    the closed loop's eigenvalues with the loop's gain scaled by k, bisected in log k (exact, no crossover
    interpolation; inf where no k within 1/limit .. limit destabilises)."""
    b = broken.B[:, broken.columns("break")][:, i]
    c = broken.C[broken.rows["command"]][i]

    def stable(k):
        return np.max(np.abs(np.linalg.eigvals(broken.A + k * np.outer(b, c)))) < 1.0

    out = np.inf
    for direction in (1.0, -1.0):
        ks = np.exp(direction * np.linspace(0.0, np.log(limit), 21)[1:])
        bad = next((k for k in ks if not stable(k)), None)
        if bad is None:
            continue
        lo, hi = np.log(bad / np.exp(direction * np.log(limit) / 20)), np.log(bad)
        for _ in range(14):  # the step 0.35 in ln k halved to 2e-5: 2e-4 dB
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if stable(np.exp(mid)) else (lo, mid)
        out = min(out, abs(20 * np.log10(np.exp(hi))))
    return float(out)


def _phase_margin_deg(L: np.ndarray) -> float:
    """The smallest angular distance from -180 deg of L at its gain crossovers (|L| = 1, interpolated)."""
    mag = np.log(np.abs(L))
    crossings = np.flatnonzero(np.sign(mag[:-1]) != np.sign(mag[1:]))
    if not len(crossings):
        return float(np.inf)
    out = np.inf
    for k in crossings:
        t = mag[k] / (mag[k] - mag[k + 1])
        phase = np.degrees(np.angle(L[k] * (L[k + 1] / L[k]) ** t))
        distance = abs(((phase + 180.0) + 180.0) % 360.0 - 180.0)
        out = min(out, distance)
    return float(out)


def _bandwidth(f: np.ndarray, S: np.ndarray) -> float:
    """The lowest frequency where |S| reaches 1/sqrt(2) (interpolated in log f)."""
    above = np.flatnonzero(S >= 1 / np.sqrt(2))
    if not len(above):
        return float(f[-1])
    k = above[0]
    if k == 0:
        return float(f[0])
    x0, x1, y0, y1 = np.log(f[k - 1]), np.log(f[k]), S[k - 1], S[k]
    return float(np.exp(x0 + (1 / np.sqrt(2) - y0) * (x1 - x0) / (y1 - y0)))


# an actuator model's (gain, time constant) fields, the corners' k_a and T_a: a walking drive's speed gain and
# lag; a voice coil's force constant (its back-EMF with it) and inductance (L/R); a piezo stack's stroke gain
# (no lag: its time-constant corners are the nominal plant again)
CORNER_FIELDS = {"WalkingPiezoActuators": ("k_a", "T_a"), "VoiceCoilActuators": ("k_f", "inductance"),
                 "PiezoStackActuators": ("gain", None)}


def corner(e, k_a: float = 1.0, T_a: float = 1.0, J: float = 1.0):
    """Experiment ``e`` with its plant's actuators' gain and time constant and its J scaled (the controller,
    built for the nominal plant, unchanged)."""
    out = copy.copy(e)
    out.plant = copy.copy(e.plant)
    act = e.plant.actuators
    gain, lag = CORNER_FIELDS[type(act).__name__]
    scaled = {gain: getattr(act, gain) * k_a, **({lag: getattr(act, lag) * T_a} if lag else {})}
    out.plant.actuators = dataclasses.replace(act, **scaled)
    out.sensors = copy.copy(e.sensors)
    out.sensors.gain = e.sensors.gain * J
    return out


def corner_list() -> list:
    """The nominal plant and every corner, as (k_a, T_a, J) scales."""
    return [(1.0, 1.0, 1.0)] + list(itertools.product(*CORNERS.values()))


def modulus(e, switching) -> tuple[float, float]:
    """(modulus margin, sensitivity bandwidth Hz) alone ((0, 0) for an unstable loop): the search's cheap figures.
    One loop, broken at the three actuators' inputs: closing it (u_in = u) is the closed loop whose stability counts."""
    p = linearised.parts(e)
    broken = _all_broken(p, switching)
    cols, rows = broken.columns("break"), broken.rows["command"]
    if not fed_back_stable(broken.A, broken.B[:, cols], broken.C[rows], broken.D[rows, cols], np.eye(3)):
        return 0.0, 0.0
    f = frequency_grid(p.dt)
    return _modulus_and_bandwidth(f, _input_sensitivity(broken, f))


def loop_responses(e, loop: linearised.LinearLoop) -> dict:
    """The first actuator's loop gain L (others closed), and S, T of the three loops (diagonal), on the grid."""
    p = linearised.parts(e)
    f = frequency_grid(p.dt)
    S = _input_sensitivity(_all_broken(p, loop.switching_gain), f)
    T = np.eye(3)[None] - S
    first = linearised.state_space(p, loop.switching_gain, broken=np.arange(3) == 0)
    return {"frequency_hz": f, "L": _loop_gain(first, f, 0), "S": np.array([S[:, i, i] for i in range(3)]).T,
            "T": np.array([T[:, i, i] for i in range(3)]).T}


def robust(e, loop: linearised.LinearLoop | None = None) -> Margins:
    """The worst margins over the plant's corners (and the nominal plant), the controller linearised once on
    the nominal plant (its switching slopes held: the plant scatters, the controller is what it is)."""
    switching = (loop or linearised.linearise(e)).switching_gain
    worst = None
    for scales in corner_list():
        m = margins(corner(e, *scales), switching=switching)
        gain, lag = CORNER_FIELDS[type(e.plant.actuators).__name__]
        m.corner = {f"actuators.{gain}": scales[0], **({f"actuators.{lag}": scales[1]} if lag else {}),
                    "J": scales[2]}  # the scales, named by the plant's own actuator model
        if worst is None or m.shortfall() > worst.shortfall() or (
                m.shortfall() == worst.shortfall() and m.modulus < worst.modulus):
            worst = m
        if not m.stable:
            break
    return worst
