"""``flexdesign tune``: a controller's gains and its velocity estimator's settings tuned for the plant its
simulation files name, against those files' claims.

Objective: the worst ratio of the true pose's steady-state peak error to the file's accuracy claim over the
experiments (each file one, its own seed: the time-domain simulation is the judge), plus penalties for a
settling time beyond a file's claim and for robustness short of the issue's margins on the plant's corners
(each actuator gain and time constant +-20 %, J +-5 %: :mod:`.margins`).  During the search the robustness is
the modulus margin alone (1/max|S| over the corners, the three loops together): a modulus margin m bounds the
gain margin below by 1/(1 - m) and the phase margin by 2 asin(m/2), so the search asks for 0.52 (6.4 dB,
30.1 deg); the found gains' full margins (gain and phase loop-at-a-time) are then checked on every corner.

Search: scipy's Nelder-Mead in the logarithms of the gains, within bounds, from the files' own gains and a
seed with the sliding mode's switching amplitude cut tenfold (the budget's finding on the Li loop: the
switching remnant driven by the velocity estimate's noise is most of the error) — the better start is
refined, and restarted from its best point with a fresh simplex while evaluations remain and a restart
still improves it.  The 3-PUU's tsmc is tuned the same way: its sliding surface's bandwidth, its switching gain rho and
boundary layer phi, and its observer's force noise (the observer's bandwidth), the margins on its corners
(each coil's force constant and inductance +-20 %, the sensors' gain +-5 %).
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError
from . import build, experiment, linearised, margins
from .controllers import TerminalSlidingMode
from .estimators import FORCE_NOISE

SEARCH_MODULUS = 0.52


@dataclass(frozen=True)
class Gain:
    key: str  # its [controller] key
    low: float  # bounds, in the key's unit
    high: float
    doc_unit: str  # the unit the value is in (the schema's)
    unit: str = ""  # a quantity's unit as the file writes it ("Hz"); "" for a plain number


# controller type -> its tuned gains; velocity estimate -> its tuned setting (a registry, not if-branches)
GAINS = {
    "smc": (Gain("gamma", 1.0, 1e5, "1/s"), Gain("beta", 1.0, 1e7, "um/s^2"), Gain("eta", 1e-3, 1e3, "um/s"),
            Gain("lambda", 1.0, 1e4, "1/s"), Gain("delta", 1.0, 1e7, "um/s^2")),
    "pid": (Gain("kp", 1.0, 1e9, "1/m"), Gain("ki", 1e-3, 1e12, "1/(m s)"), Gain("kd", 1e-6, 1e6, "s/m")),
    "tsmc": (Gain("bandwidth", 1.0, 2000.0, "Hz", "Hz"), Gain("rho", 1e-3, 1e6, "m/s^3", "m/s^3"),
             Gain("boundary", 1e-6, 1e3, "m/s^2", "m/s^2")),
}
ESTIMATOR_GAINS = {"lowpass": Gain("cutoff", 5.0, 2400.0, "Hz", "Hz"),
                   "kalman": Gain("process_noise", 1e-6, 1e2, "m/s^2"),
                   "observer": Gain("force_noise", 1e-6, 1e4, "N/sqrt(s)")}
# the estimates each law reads: the SMC the velocity (and a Kalman's position), the PID only a Kalman's position,
# the TSMC its observer's q, q', q''
ESTIMATORS_READ = {"smc": ("lowpass", "kalman"), "pid": ("kalman",), "tsmc": ("observer",)}
# the builders' defaults of the tuned keys a file may leave out (SI): the law's own and its observer's
TSMC_DEFAULTS = {"bandwidth": TerminalSlidingMode.bandwidth_hz, "rho": TerminalSlidingMode.rho,
                 "boundary": TerminalSlidingMode.boundary, "force_noise": FORCE_NOISE}


def gain_units(kind: str) -> dict:
    return {g.key: g.doc_unit for g in GAINS[kind] + tuple(ESTIMATOR_GAINS.values())}


@dataclass
class SimFile:
    """One simulation file of a tuning (an experiment): its raw table (rewritten with the gains) and its folder."""

    name: str
    data: dict
    source_dir: object


@dataclass
class TuneResult:
    controller: str
    gains_before: dict
    gains_after: dict
    margins_before: dict
    margins_after: dict
    metrics_before: dict  # file stem -> metrics.json (with its budget)
    metrics_after: dict
    objective_before: float
    objective_after: float
    error_over_claim_before: float  # the worst error over its claim alone (no penalties)
    error_over_claim_after: float
    evaluations: int
    seconds: float
    traces_before: dict = field(default_factory=dict)
    traces_after: dict = field(default_factory=dict)
    loops: dict = field(default_factory=dict)  # "before"/"after" -> (frequencies Hz, L, S, T) of the first file
    notes: list = field(default_factory=list)
    search_reused: bool = False  # the gains from an identical earlier search (tune's cache), the figures computed now
    other_realisations: dict = field(default_factory=dict)  # "before"/"after" -> error over claim at OTHER_SEEDS

    def to_json(self) -> dict:
        return {"controller": self.controller, "gains_before": self.gains_before, "gains_after": self.gains_after,
                "margins": self.margins_after, "margins_before": self.margins_before,
                "margins_required": {**margins.REQUIRED, "corners": margins.CORNERS},
                "objective": {"meaning": "worst steady-state peak error of the true pose over its accuracy claim, "
                                         "over the experiments (plus penalties: settling, margins)",
                              "before": self.objective_before, "after": self.objective_after},
                "error_over_claim": {"meaning": "worst steady-state peak error of the true pose over its accuracy "
                                                "claim over the experiments (1: on the claim)",
                                     "before": self.error_over_claim_before, "after": self.error_over_claim_after,
                                     "other_seeds_before": self.other_realisations.get("before"),
                                     "other_seeds_after": self.other_realisations.get("after"),
                                     "other_seeds": list(OTHER_SEEDS)},
                "metrics_before": self.metrics_before, "metrics_after": self.metrics_after,
                "evaluations": self.evaluations, "seconds": self.seconds, "search_reused": self.search_reused,
                "notes": self.notes}


def gains_of(s, e, kind: str, tuned: tuple) -> dict:
    """The tuned keys' values (SI) a parsed file gives, with the builder's defaults where it leaves one out; a
    PID on a file of another type is seeded by loop shaping (:func:`_pid_seed`)."""
    from ..reference_data import LI2021_SMC

    c = s.controller
    given = {g.key: getattr(c, "lambda_" if g.key == "lambda" else g.key, None) for g in tuned}
    if kind == "pid" and (s.controller.type != "pid" or given.get("kp") is None):
        given.update(_pid_seed(e))
    defaults = {**LI2021_SMC, "lambda": LI2021_SMC["lam"], "cutoff": 500.0, "ki": 0.0, "kd": 0.0,
                "process_noise": (given.get("delta") or LI2021_SMC["delta"]) * 1e-6, **TSMC_DEFAULTS}
    return {g.key: float(given[g.key] if given.get(g.key) is not None else defaults[g.key]) for g in tuned}


def _pid_seed(e) -> dict:
    """Loop shaping on the walking drive x/u = k_a / s: a proportional crossover at 30 Hz (kp k_a = w_c), the
    integral's corner a decade below, the derivative's a decade above."""
    wc = 2 * np.pi * 30.0
    kp = wc / e.plant.actuators.k_a
    return {"kp": kp, "ki": kp * wc / 10, "kd": kp / (10 * wc)}


def with_gains(data: dict, kind: str, gains: dict) -> dict:
    """The file's table with its [controller] of type ``kind`` carrying ``gains`` (a quantity with its unit)."""
    out = copy.deepcopy(data)
    c = dict(out.get("controller") or {})
    c["type"] = kind
    units = {g.key: g.unit for g in GAINS[kind] + tuple(ESTIMATOR_GAINS.values())}
    for key, value in gains.items():
        c[key] = f"{value:.6g} {units[key]}" if units.get(key) else float(f"{value:.6g}")
    out["controller"] = c
    return out


def tuned_file(ex: SimFile, kind: str, gains: dict, folder) -> dict:
    """The file's table with the tuned gains, its paths (a ROM, a trajectory table) made relative to ``folder``
    where the tuned file is written."""
    import os
    from pathlib import Path

    from ..inputs.simulation import BUILT_IN

    out = with_gains(ex.data, kind, gains)
    here = Path(ex.source_dir or ".")

    def moved(path):
        return path if Path(path).is_absolute() else os.path.relpath((here / path).resolve(), Path(folder).resolve())

    if out.get("plant") not in BUILT_IN:
        out["plant"] = moved(out["plant"])
    if (out.get("trajectory") or {}).get("file"):
        out["trajectory"] = {**out["trajectory"], "file": moved(out["trajectory"]["file"])}
    return out


def _parse(ex: SimFile, data: dict):
    from ..inputs import simulation

    return simulation.parse(data, name=ex.name, source_dir=ex.source_dir)


def _tuned(kind: str, velocity: str) -> tuple:
    return GAINS[kind] + ((ESTIMATOR_GAINS[velocity],) if velocity in ESTIMATORS_READ[kind] else ())


def objective_terms(metrics: dict, claims: dict) -> tuple[float, float]:
    """(worst error over its claim, settling shortfall) of one file's metrics and its experiment's claims."""
    ratio, settle = 0.0, 0.0
    accuracy = claims.get("accuracy")
    if accuracy is not None and "steady_state_peak_error" in metrics:
        errors = metrics["steady_state_peak_error"]
        ratio = max(errors[a] / acc for a, acc in zip(errors, accuracy))
    for claim in claims.get("tracking", []):
        ratio = max(ratio, metrics["claim_values"][claim["name"]] / claim["max"])
    limit = claims.get("settling_time")
    if limit is not None:
        for axis in metrics.get("stepped_axes", []):
            st = metrics["settling_time_s"][axis]
            settle += 1.0 if st is None else max(0.0, st / limit - 1.0)
    return ratio, settle


@dataclass
class Evaluation:
    value: float  # the penalised objective
    ratio: float
    settling: float
    modulus: float  # the worst over the plant's corners (search: modulus alone)
    loop: linearised.LinearLoop | None  # the first file's, linearised (None: a loop that diverged)
    runs: list  # (experiment, spec, trace, metrics) per file


def evaluate(files: list, kind: str, gains: dict, switching=None, budget: bool = False,
             min_bandwidth: float = 0.0) -> Evaluation:
    """Every file simulated with ``gains``; the first one's loop linearised (warm-started at ``switching``)
    for the modulus margin over the plant's corners (and the sensitivity bandwidth, held >= ``min_bandwidth``
    Hz on each corner when given)."""
    simulated = _simulated(files, kind, gains, budget)
    if simulated is None:  # the loop diverged: the worst there is
        return Evaluation(1e6, math.inf, math.inf, 0.0, None, [])
    runs, ratio, settle = simulated
    e0 = runs[0][0]
    loop = linearised.linearise(e0, initial=switching)
    figures = [margins.modulus(margins.corner(e0, *c), loop.switching_gain) for c in margins.corner_list()]
    worst, bandwidth = min(m for m, _ in figures), min(b for _, b in figures)
    penalty = 10.0 * settle + 10.0 * max(0.0, SEARCH_MODULUS - worst) / SEARCH_MODULUS
    if min_bandwidth:
        penalty += 10.0 * max(0.0, 1.0 - bandwidth / min_bandwidth)
    return Evaluation(ratio + penalty, ratio, settle, worst, loop, runs)


def _simulated(files: list, kind: str, gains: dict, budget: bool = False):
    """(runs, worst error over claim, settling shortfall) of every file simulated with ``gains``; None when a
    loop diverges."""
    runs, ratio, settle = [], 0.0, 0.0
    for ex in files:
        s = _parse(ex, with_gains(ex.data, kind, gains))
        e = build.build(s)
        try:
            trace, m = experiment.run(e, s, budget=budget)
        except InputError:
            return None
        r, st = objective_terms(m, e.claims)
        ratio, settle = max(ratio, r), settle + st
        runs.append((e, s, trace, m))
    return runs, ratio, settle


OTHER_SEEDS = (1000, 2000)  # added to each file's seed: the noise realisations a result is re-simulated with


def other_realisations(files: list, kind: str, gains: dict) -> list:
    """The worst error over its claim with each file's noise seed moved by each of OTHER_SEEDS (None: diverged).
    The loop's steady state is chaotic where the noise drives the sliding variable outside its boundary layer
    (on the designed stage's ROM a 1e-9 change of the plant moves the simulated peak by 4.5 %: the trajectories
    part after 0.12 s), so a single simulation's peak is one draw; these are two more."""
    out = []
    for offset in OTHER_SEEDS:
        moved = [SimFile(ex.name, {**ex.data, "seed": int(ex.data.get("seed", 0)) + offset}, ex.source_dir)
                 for ex in files]
        simulated = _simulated(moved, kind, gains)
        out.append(None if simulated is None else simulated[1])
    return out


def _seeds(kind: str, gains: dict) -> list[dict]:
    seeds = [gains]
    if kind == "smc":  # the switching amplitude cut tenfold (its remnant is most of the error on the Li loop)
        seeds.append({**gains, "beta": gains["beta"] / 10, "delta": gains["delta"] / 10})
    return seeds


def tune(loaded, evaluations: int = 150, progress=None, min_bandwidth: float = 0.0, cache=None) -> TuneResult:
    """Tune one controller for the plant of the files :func:`load_files` read (one plant, one controller);
    ``min_bandwidth`` (Hz): the loop's sensitivity bandwidth held at least this on every corner; ``cache``
    (:class:`flexdesign.io.cache.Cache`): the search's outcome (the gains it found, its evaluations) kept under a
    key of all it depends on (:func:`search_key`), so an identical tuning again skips the search — every figure
    (simulations, budgets, margins) is still computed with the gains, and the result says they were reused."""
    import time

    t0 = time.perf_counter()
    files, kind, velocity, first = loaded
    tuned = _tuned(kind, velocity)
    before = gains_of(*first, kind, tuned)
    key = search_key(files, kind, evaluations, min_bandwidth) if cache is not None else None
    hit = cache.get(key, "tuning") if key else None
    reused = hit is not None and set(hit[1].get("gains", ())) == {g.key for g in tuned}
    if reused:
        after, count = {k: float(v) for k, v in hit[1]["gains"].items()}, int(hit[1]["evaluations"])
    else:
        after, count = _search(files, kind, tuned, before, evaluations, progress, min_bandwidth)
        if key:
            cache.put(key, {}, {"gains": after, "evaluations": count}, "tuning")
    out = _result(files, kind, before, after, count, time.perf_counter() - t0)
    out.search_reused = reused
    if reused:
        out.notes.append(f"the search's outcome reused from the cache (an identical earlier tuning: the same files, "
                         f"plant, budget and code; {count} evaluations then); every figure computed now with its gains")
    if min_bandwidth:
        out.notes.append(f"asked: bandwidth >= {min_bandwidth:g} Hz on every corner; found {out.margins_after['bandwidth_hz']:.3g} Hz")
    return out


def _search(files, kind, tuned, before, evaluations, progress, min_bandwidth) -> tuple[dict, int]:
    """(the gains found, evaluations used): Nelder-Mead in the gains' logarithms from each seed, restarted."""
    from scipy.optimize import minimize

    lo, hi = np.log([g.low for g in tuned]), np.log([g.high for g in tuned])
    count, cache = [0], {"switching": None}

    def f(logs):
        logs = np.clip(logs, lo, hi)
        count[0] += 1
        ev = evaluate(files, kind, {g.key: float(np.exp(v)) for g, v in zip(tuned, logs)}, cache["switching"],
                      min_bandwidth=min_bandwidth)
        if count[0] == 1 and ev.loop is None:  # the files' own gains: the "before" the result is measured against
            raise InputError("controller: the files' own gains make the loop diverge (flexdesign simulate says "
                             "when); tune starts from them and reports against them (allowed gains whose loop stays "
                             "finite)")
        if ev.loop is not None:
            cache["switching"] = ev.loop.switching_gain
        if progress and count[0] % 10 == 0:
            progress(f"evaluation {count[0]}: objective {ev.value:.4g} (error/claim {ev.ratio:.3g}, modulus "
                     f"{ev.modulus:.3g})")
        return ev.value

    starts = [np.log([max(min(seed[g.key], g.high), g.low) for g in tuned]) for seed in _seeds(kind, before)]
    values = [f(x) for x in starts]
    best, best_value = starts[int(np.argmin(values))], min(values)
    while evaluations - count[0] > len(tuned) + 1:  # restarted from the best with a fresh simplex while it lasts:
        # a collapsed simplex stops Nelder-Mead early, on a penalty's edge as often as at an optimum
        res = minimize(f, best, method="Nelder-Mead", bounds=list(zip(lo, hi)),
                       options={"maxfev": evaluations - count[0], "xatol": 1e-3, "fatol": 1e-4,
                                "initial_simplex": _simplex(best, lo, hi)})
        if res.fun >= best_value - 1e-4 * abs(best_value):
            break  # the restart found nothing better: converged
        best, best_value = res.x, res.fun
    return {g.key: float(np.exp(v)) for g, v in zip(tuned, np.clip(best, lo, hi))}, count[0]


def search_key(files: list, kind: str, evaluations: int, min_bandwidth: float) -> str:
    """A search's cache key: the files' tables, the contents of the files they name (the plant's arrays, a
    trajectory table), the controller, the budget, and this package's simulation code, file readers and the
    paper's constants (their sources' bytes: a changed simulator is another search)."""
    import hashlib
    import json
    from pathlib import Path

    from ..io.cache import sources_digest

    h = hashlib.sha256(json.dumps({"kind": kind, "evaluations": evaluations, "min_bandwidth": min_bandwidth,
                                   "files": [[ex.name, ex.data] for ex in files]}, sort_keys=True, default=str).encode())
    h.update(sources_digest("sim/*.py", "inputs/*.py", "reference_data.py", "units.py"))
    for ex in files:
        for name in (ex.data.get("plant"), (ex.data.get("trajectory") or {}).get("file")):
            path = Path(ex.source_dir or ".") / str(name) if isinstance(name, str) else None
            if path is not None and path.is_file():
                h.update(_contents(path))
    return h.hexdigest()[:20]


def _contents(path) -> bytes:
    """A file's bytes; an .npz's arrays' (its zip members carry their writing time), a JSON text in it without
    its timings (a ROM's ``info`` says how long it took)."""
    import json

    def untimed(value):
        if isinstance(value, dict):
            return {k: untimed(v) for k, v in value.items() if k != "seconds"}
        return [untimed(v) for v in value] if isinstance(value, list) else value

    if not str(path).endswith(".npz"):
        return path.read_bytes()
    out = []
    with np.load(path, allow_pickle=False) as z:
        for k in sorted(z.files):
            a = z[k]
            if a.dtype.kind == "U" and a.ndim == 0:
                try:
                    a = np.array(json.dumps(untimed(json.loads(str(a))), sort_keys=True))
                except ValueError:
                    pass
            out.append(k.encode() + np.ascontiguousarray(a).tobytes())
    return b"".join(out)


def _simplex(x0: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Nelder-Mead's first simplex: each gain x3 (one step in log, inside its bounds)."""
    out = [x0]
    for k in range(len(x0)):
        x = x0.copy()
        x[k] = x[k] + math.log(3.0) if x[k] + math.log(3.0) <= hi[k] else x[k] - math.log(3.0)
        out.append(np.clip(x, lo, hi))
    return np.array(out)


def load_files(paths: list, controller: str | None = None):
    """(experiments, controller type, velocity estimate, (spec, experiment) of the first): the files read and
    checked, sharing one plant, controller type and velocity estimate."""
    from pathlib import Path

    from ..inputs.files import read_toml

    return prepare([SimFile(Path(p).stem, read_toml(p, "simulation file")[0], Path(p).parent) for p in paths],
                   controller)


def prepare(experiments: list, controller: str | None = None):
    """:func:`load_files` on experiments already read (a study's point: its files with the point's ROM)."""
    files, plants, kinds, velocities, built = [], set(), set(), set(), []
    for ex in experiments:
        s = _parse(ex, ex.data)
        e = build.build(s)  # every file checked (plant, controller, claims) before any search
        kind = controller or s.controller.type or e.plant.controllers[0]
        if kind not in GAINS:  # before the claims: an open loop has nothing to tune, whatever it claims
            raise InputError(f"controller.type: tune covers {sorted(GAINS)}; {ex.name} is {kind!r}")
        kinds.add(kind)
        plants.add(s.plant)
        velocities.add(e.controller.estimator.method if hasattr(e.controller, "estimator")
                       else getattr(e.controller, "velocity", None))
        if e.claims.get("accuracy") is None and not e.claims.get("tracking"):
            raise InputError(f"claims.accuracy: {ex.name} states no accuracy claim to tune against (allowed: a file "
                             "with [claims] accuracy or tracking)")
        files.append(ex)
        built.append((s, e))
    if len(plants) > 1 or len(kinds) > 1 or len(velocities) > 1:
        raise InputError(f"tune: the files must share one plant, controller type and velocity estimate (got plants "
                         f"{sorted(plants)}, controllers {sorted(kinds)}, velocity {sorted(map(str, velocities))})")
    kind = kinds.pop()
    linearised.parts(built[0][1])  # a plant the margins cannot linearise is refused before the search
    if len({f.name for f in files}) < len(files):
        raise InputError("tune: two files share a name; each experiment is keyed by its file's stem")
    return files, kind, velocities.pop(), built[0]


def _result(files: list, kind: str, before: dict, after: dict, count: int, seconds: float) -> TuneResult:
    """Both gain sets simulated with their budgets, their full margins on every corner, the first file's loop."""
    out = {}
    for label, gains in (("before", before), ("after", after)):
        ev = evaluate(files, kind, gains, budget=True)
        e0 = ev.runs[0][0]
        out[label] = (ev, margins.robust(e0, ev.loop), margins.loop_responses(e0, ev.loop))
    (eb, mb, lb), (ea, ma, la) = out["before"], out["after"]
    notes = []
    if not ma.met():
        notes.append("the tuned gains miss a required margin on some corner of the plant (see margins)")
    if all((ex.data.get("disturbance") or {}).get("type", "none") == "none" for ex in files) and ma.bandwidth_hz < 10:
        notes.append(f"no disturbance in the files: the loop is tuned against the sensors' noise alone (bandwidth "
                     f"{ma.bandwidth_hz:.3g} Hz after, {mb.bandwidth_hz:.3g} Hz before); add a [disturbance] to tune "
                     "against one, or ask for a bandwidth (flexdesign tune --min-bandwidth)")
    if ea.ratio > 1.0:
        notes.append(f"the tuned controller does not meet every accuracy claim (worst error/claim {ea.ratio:.3g})")
    others = {"before": other_realisations(files, kind, before), "after": other_realisations(files, kind, after)}
    notes += _realisation_notes(ea.ratio, others["after"])
    return TuneResult(kind, before, after, mb.to_json(), ma.to_json(),
                      {ex.name: r[3] for ex, r in zip(files, eb.runs)}, {ex.name: r[3] for ex, r in zip(files, ea.runs)},
                      eb.value, ea.value, eb.ratio, ea.ratio, count, seconds,
                      {ex.name: r[2] for ex, r in zip(files, eb.runs)}, {ex.name: r[2] for ex, r in zip(files, ea.runs)},
                      {"before": lb, "after": la}, notes, other_realisations=others)


def _realisation_notes(ratio: float, others: list) -> list:
    """A note when the tuned figure moves by more than 10 % with another noise realisation."""
    found = [r for r in others if r is not None]
    if len(found) < len(others):
        return ["the tuned loop diverged under another noise realisation (seed + "
                f"{', '.join(str(o) for o, r in zip(OTHER_SEEDS, others) if r is None)}): it is not robust to its noise"]
    spread = max(abs(r / ratio - 1.0) for r in found) if ratio > 0 else 0.0
    if spread <= 0.10:
        return []
    fitted = all(r > ratio for r in found)
    return [f"the tuned worst error over its claim is {ratio:.3g} with the files' seeds and "
            f"{', '.join(f'{r:.3g}' for r in found)} with the seeds + {', '.join(map(str, OTHER_SEEDS))}: one "
            f"simulation's peak is one draw of the noise-driven steady state"
            + (", and the search fitted the files' own draws (another realisation does worse)" if fitted else "")
            + "; expect this scatter between realisations, and between runs whose plants differ in their last digits"]
