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
    if s.plant == "xiao_3puu":
        return _simulate_tracking(s)
    plant, controller, trajectory, options, step, claims = simspec.build(s)
    trace = loop.run(plant, controller, trajectory, **options)
    if step is None:  # a contour: tracking errors per window
        m = metrics.tracking_metrics(trace, _windows(s), claims=[], axes=metrics.AXES)
    else:
        step_time, start, target = step
        m = metrics.step_metrics(trace, step_time, start, target, trajectory.stepped_axes, band=s.band, claims=claims)
        m["target"] = list(map(float, target))
        if s.windows:
            m.update(metrics.tracking_metrics(trace, _windows(s), axes=metrics.AXES))
    m["units"] = {"length": "m", "angle": "rad", "time": "s", "command": "amplifier input (1 = k_a of speed)"}
    m["simulation"] = {"plant": s.plant, "servo_period_s": s.servo_period, "duration_s": s.duration,
                       "velocity_estimation": options["velocity"], "sensor_noise_rms_m": options["noise_rms"],
                       "seed": s.seed, "controller": type(controller).__name__, "decoupling": s.decoupling,
                       "controller_J": options["controller_J"].tolist(), "plant_J": plant.J.tolist(),
                       "loop": trace.info["loop"]}
    if s.actuators.get("type") == "piezo_stack":
        act = plant.actuators
        m["simulation"]["piezo_stack"] = {"gain_m_per_v": act.gain, "max_voltage_v": act.max_voltage,
                                          "stiffness_n_per_m": plant.k_a, "blocked_force_n": act.blocked_force(plant.k_a)}
    return trace, m


def _windows(s) -> list[tuple]:
    edges = s.windows or [0.0, s.duration]
    return list(zip(edges[:-1], edges[1:]))


def _simulate_tracking(s: simspec.SimSpec):
    """The Xiao & Li 3-PUU stage: voice coils, TSMC or the open loop, a contour."""
    plant, controller, trajectory, options, claims = simspec.build_tracking(s)
    trace = loop.run_tracking(plant, controller, trajectory, **options)
    m = metrics.tracking_metrics(trace, _windows(s), claims=claims)
    m["units"] = {"length": "m", "time": "s", "command": "coil voltage (V)", "actuator": "coil current (A)"}
    bw = plant.actuators.hysteresis
    m["simulation"] = {"plant": s.plant, "servo_period_s": s.servo_period, "duration_s": s.duration,
                       "controller": type(controller).__name__ if controller else "open loop (nominal inverse model)",
                       "velocity_estimation": trace.info["velocity"], "sensor_noise_rms_m": options["noise_rms"],
                       "seed": s.seed, "start": options["start"],
                       "hysteresis": {"A": bw.A, "beta_per_a": bw.beta, "gamma_per_a": bw.gamma}}
    if controller is not None:
        m["simulation"]["tsmc"] = {"T_s": controller.T, "bandwidth_hz": controller.bandwidth_hz, "zeta": controller.zeta,
                                   "rho_m_per_s3": controller.rho, "boundary_m_per_s2": controller.boundary}
    return trace, m
