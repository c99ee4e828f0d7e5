"""One simulation file, run: plant, controller and loop of ``flexdesign simulate`` as one call, for every plant.

>>> from flexdesign.inputs import simulation
>>> s = simulation.parse({"plant": "li2021", "duration": "0.1 s", "controller": {"velocity": "true"},
...                       "trajectory": {"type": "step", "target": ["1 um", "0 urad", "0 urad"], "at": "0.01 s"}})
>>> trace, m = simulate(s)
>>> round(m["settling_time_s"]["z"] * 1e3)  # ms
29
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from . import build, loop, metrics

def simulate(s, budget: bool = False):
    """(trace, metrics dict with the keys of ``metrics.json``); ``budget``: with the dynamic error budget of its
    steady state (``metrics["budget"]``, :mod:`.dynamic_budget`), the simulated figures beside it."""
    return run(build.build(s), s, budget)


def run(e, s, budget: bool = False):
    """:func:`simulate` on an experiment already built from ``s`` (a tuner builds it once for its claims)."""
    if budget:
        from .linearised import parts

        parts(e)  # a loop the budget cannot linearise is refused before it runs
    with np.errstate(all="ignore"):  # a diverging loop is said below in one line, not by numpy's warnings
        trace = loop.run(e.plant, e.controller, e.trajectory, sensors=e.sensors, **e.run_options)
    _check_finite(trace)
    axes = tuple(c[0] for c in e.plant.coordinates)
    if e.step is None:  # a contour: tracking errors per window
        m = metrics.tracking_metrics(trace, _windows(s), claims=e.claims["tracking"], axes=axes)
    else:
        step_time, start, target = e.step
        m = metrics.step_metrics(trace, step_time, start, target, e.trajectory.stepped_axes, band=build.band(s, e.plant),
                                 claims=e.claims, axes=axes)
        m["target"] = list(map(float, target))
        if s.windows:
            m.update(metrics.tracking_metrics(trace, _windows(s), axes=axes))
    m["units"] = {"length": "m", "angle": "rad", "time": "s", "command": e.plant.command_unit,
                  **({"actuator": "coil current (A)"} if e.plant.actuator_units[0] == "A" else {})}
    m["simulation"] = {"plant": s.plant, "servo_period_s": s.servo_period, "duration_s": s.duration,
                       "sensor_noise_rms_m": e.sensors.noise_rms, "seed": s.seed, "decoupling": s.decoupling,
                       "coordinates": list(axes), "start": e.run_options["start"], "loop": trace.info["loop"],
                       **e.controller.describe(), **e.plant.describe()}
    if budget:
        trace.info["budget"] = error_budget(e, trace, m)  # the spectra, for budget.png and budget.csv
        m["budget"] = trace.info["budget"].to_json(simulated=steady_state(trace, m, axes))
    return trace, m


def error_budget(e, trace, m: dict):
    """The experiment's dynamic error budget over the steady-state window its metrics used."""
    from .dynamic_budget import budget

    lo, hi = m.get("steady_state_window_s", [0.5 * trace.t[-1], trace.t[-1]])
    return budget(e, window_s=float(hi - lo) or float(trace.t[1] - trace.t[0]), window_start=float(lo))


def steady_state(trace, m: dict, axes) -> dict:
    """The simulated steady state the budget predicts: RMS and peak of the true pose's error about the target
    (a contour: about the reference) in the metrics' steady-state window."""
    lo = m.get("steady_state_window_s", [0.5 * trace.t[-1]])[0]
    sel = trace.t >= lo
    target = np.asarray(m["target"]) if "target" in m else trace.reference[sel]
    err = trace.pose[sel] - target
    return {"rms": {a: float(v) for a, v in zip(axes, np.sqrt(np.mean(err**2, axis=0)))},
            "peak": {a: float(v) for a, v in zip(axes, np.abs(err).max(axis=0))},
            "window_s": [float(lo), float(trace.t[-1])]}


def _check_finite(trace):
    """A loop driven out of its models' range (a nonlinear actuator's hysteresis state overflowing, gains that
    destabilise it) ends in nan or inf: refused, naming when, never a metrics.json of nan."""
    for name in ("pose", "actuator", "command"):
        bad = ~np.all(np.isfinite(getattr(trace, name)), axis=1)
        if bad.any():
            t = float(trace.t[int(np.argmax(bad))])
            raise InputError(f"simulation: the loop diverged at t = {t:.6g} s ({name} not finite): the trajectory, the "
                             "controller's gains or the actuator model drive it out of range (allowed a loop that "
                             "stays finite; check trajectory.*, controller.* and actuators.*)")


def _windows(s) -> list[tuple]:
    edges = s.windows or [0.0, s.duration]
    return list(zip(edges[:-1], edges[1:]))
