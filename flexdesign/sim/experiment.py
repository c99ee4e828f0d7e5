"""One simulation file, run: the plant, loop and metrics of ``flexdesign simulate`` as one call.

>>> from flexdesign.sim import spec
>>> s = spec.parse({"plant": "li2021", "duration": "0.1 s", "controller": {"velocity": "true"},
...                 "trajectory": {"type": "step", "target": ["1 um", "0 urad", "0 urad"], "at": "0.01 s"}})
>>> trace, m = simulate(s)
>>> round(m["settling_time_s"]["z"] * 1e3)  # ms
29
"""

from __future__ import annotations

from . import loop, metrics
from . import spec as simspec


def simulate(s: simspec.SimSpec):
    """(trace, metrics dict with the keys of ``metrics.json``)."""
    plant, controller, trajectory, options, (step_time, start, target), claims = simspec.build(s)
    trace = loop.run(plant, controller, trajectory, **options)
    m = metrics.step_metrics(trace, step_time, start, target, trajectory.stepped_axes, band=s.band, claims=claims)
    m["units"] = {"length": "m", "angle": "rad", "time": "s", "command": "amplifier input (1 = k_a of speed)"}
    m["simulation"] = {"plant": s.plant, "servo_period_s": s.servo_period, "duration_s": s.duration,
                       "velocity_estimation": options["velocity"], "sensor_noise_rms_m": options["noise_rms"],
                       "seed": s.seed, "controller": type(controller).__name__, "decoupling": s.decoupling,
                       "controller_J": options["controller_J"].tolist(), "plant_J": plant.J.tolist()}
    m["target"] = list(map(float, target))
    return trace, m
