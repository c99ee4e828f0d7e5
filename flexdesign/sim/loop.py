"""The sampled loop, one for every plant and controller: sensors -> the digital controller (its estimator,
decoupling and law) -> delay -> the actuators' input limits (ZOH) -> the plant, stepped exactly over each
servo period (:mod:`.plants`' protocol).

The Li et al. loop on a linear plant (walking piezo actuators, the sliding-mode law in actuator
coordinates) and Xiao & Li's task-space loop (the terminal sliding mode on the 3-PUU) run as compiled
functions (:mod:`.kernel`, the same steps), which :func:`run` uses whenever it can (``compiled=False``: the
Python loop, the reference they are tested against) and names in ``trace.info["loop"]``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .controllers import ActuatorSpace, FiniteTimePolynomial, SlidingMode, TaskSpace, TerminalSlidingMode, Truth
from .sensors import CapacitiveSensors


@dataclass
class Trace:
    t: np.ndarray  # (N,) s
    reference: np.ndarray  # (N, 3) the plant's pose coordinates (z m, theta_x rad, theta_y rad; or x y z m)
    pose: np.ndarray  # (N, 3) true
    pose_measured: np.ndarray  # (N, 3)
    actuator: np.ndarray  # (N, 3) m (rods), or A (coil currents)
    actuator_speed: np.ndarray  # (N, 3) m/s, or A/s
    command: np.ndarray  # (N, 3) controller output (a unit input of the amplifier, or V)
    info: dict = field(default_factory=dict)


def run(plant, controller, trajectory, duration: float, dt: float, sensors: CapacitiveSensors,
        delay_samples: int = 0, disturbance=None, start: str = "reference", compiled: bool = True) -> Trace:
    """``start``: "reference" (on the trajectory at t = 0) or "rest" (at rest at the origin)."""
    plant.discretise(dt)
    n_steps = int(round(duration / dt))
    reference0 = trajectory.at(0.0)
    if (compiled and plant.linear and isinstance(controller, ActuatorSpace) and isinstance(controller.law, SlidingMode)
            and hasattr(trajectory, "sample") and start == "reference"):
        return _compiled(plant, controller, trajectory, duration, dt, sensors, delay_samples, disturbance)
    if compiled and isinstance(controller, TaskSpace) and isinstance(controller.law, TerminalSlidingMode) \
            and controller.law.polynomial is None:
        return _compiled_task(plant, controller, trajectory, duration, dt, sensors, delay_samples, disturbance, start)
    x = plant.initial_state(reference0 if start == "reference" else None)
    pending = [np.zeros(3)] * delay_samples
    out = {k: np.zeros((n_steps, 3)) for k in ("reference", "pose", "pose_measured", "actuator", "speed", "command")}
    t = np.arange(n_steps) * dt
    act = plant.actuators
    for k in range(n_steps):
        readings = sensors.read(plant.sensors(x))
        rods, speeds = plant.actuator_states(x)
        reference = trajectory.at(t[k])
        u = controller.command(t[k], reference, readings, Truth(plant, x))
        pending.append(u)
        u_apply = act.saturate(pending.pop(0))
        d = np.zeros(3) if disturbance is None else disturbance(t[k])
        out["reference"][k], out["pose"][k] = reference[0], plant.pose(x)
        out["pose_measured"][k], out["actuator"][k], out["speed"][k] = controller.measured_pose(readings), rods, speeds
        out["command"][k] = u
        x = plant.step(x, u_apply, d)
        controller.applied(u_apply)
    return Trace(t=t, reference=out["reference"], pose=out["pose"], pose_measured=out["pose_measured"],
                 actuator=out["actuator"], actuator_speed=out["speed"], command=out["command"],
                 info={"servo_period_s": dt, "noise_rms_m": sensors.noise_rms, "loop": "python", "start": start})


def _sampled(f, t: np.ndarray) -> np.ndarray:
    """f at every time of ``t`` as an (n, 3) array: at once where f takes arrays, else time by time."""
    try:
        values = np.asarray(f(t), float)
        if values.shape == (len(t), 3):
            return values
    except (ValueError, TypeError):
        pass
    return np.array([f(tk) for tk in t], float)


def _linear_rows(f, n: int) -> np.ndarray:
    """The matrix of a linear read-out of the state (f(x) for every unit vector)."""
    return np.column_stack([f(e) for e in np.eye(n)])


def _compiled(plant, controller: ActuatorSpace, trajectory, duration, dt, sensors, delay_samples, disturbance) -> Trace:
    """The same loop as :func:`run`, in :func:`flexdesign.sim.kernel.li_loop`: inputs as arrays."""
    from .kernel import METHOD_CODES, li_loop

    Ad, Bu, Bd = plant._discrete
    est = controller.estimator
    n_steps = int(round(duration / dt))
    t = np.arange(n_steps) * dt
    P, V, A = trajectory.sample(t)
    to_actuators = controller.to_actuators
    refs = np.stack([P @ to_actuators.T, V @ to_actuators.T, A @ to_actuators.T], axis=1)
    dist = np.zeros((n_steps, 3)) if disturbance is None else _sampled(disturbance, t)
    # the noise stream of CapacitiveSensors.read, drawn at once (same generator, same order)
    noise = sensors.rng.normal(0.0, sensors.noise_rms, (n_steps, 3)) if sensors.noise_rms > 0 else np.zeros((n_steps, 3))
    x0 = plant.initial_state(trajectory.at(0.0))
    n = len(x0)
    rows = [_linear_rows(f, n) for f in (plant.sensors, plant.sensor_rates, plant.pose,
                                         lambda x: plant.actuator_states(x)[0], lambda x: plant.actuator_states(x)[1])]
    act = plant.actuators
    kalman = est.method == "kalman"
    out = [np.zeros((n_steps, 3)) for _ in range(5)]
    c = np.ascontiguousarray  # one array layout: one compiled specialisation of the kernel
    li_loop(c(Ad), c(Bu), c(Bd), *map(c, rows), c(x0), c(controller.J_c_inv), c(controller.M_c), c(refs), c(dist),
            c(noise), float(sensors.quantum), float(sensors.alpha), float(sensors.gain), METHOD_CODES[est.method],
            float(est.alpha), float(dt), c(est.Ad) if kalman else np.zeros((2, 2)),
            c(est.Bd[:, 0]) if kalman else np.zeros(2), c(est.K) if kalman else np.zeros((3, 2)),
            c(controller.law.gains), int(delay_samples), float(act.speed_limit), float(act.dead_zone), *out)
    pose, meas, rods, speeds, command = out
    return Trace(t=t, reference=P, pose=pose, pose_measured=meas, actuator=rods, actuator_speed=speeds,
                 command=command, info={"servo_period_s": dt, "noise_rms_m": sensors.noise_rms,
                                        "loop": "compiled (numba)", "start": "reference"})


def _compiled_task(plant, controller: TaskSpace, trajectory, duration, dt, sensors, delay_samples, disturbance,
                   start) -> Trace:
    """The same loop as :func:`run` for the 3-PUU's terminal sliding mode, in :func:`.kernel.tsmc_loop`."""
    from .kernel import tsmc_loop
    from .trajectories import derivatives

    law, n_steps = controller.law, int(round(duration / dt))
    t = np.arange(n_steps) * dt
    refs = derivatives(trajectory, t)
    dist = np.zeros((n_steps, 3)) if disturbance is None else _sampled(disturbance, t)
    noise = sensors.rng.normal(0.0, sensors.noise_rms, (n_steps, 3)) if sensors.noise_rms > 0 else np.zeros((n_steps, 3))
    x0 = plant.initial_state(trajectory.at(0.0) if start == "reference" else None)
    Ad, Bd = plant._Ad, plant._Bd
    m, ob, bw, act = law.model, controller.observer, plant.actuators.hysteresis, plant.actuators
    use_observer = controller.velocity != "true"
    poly_map, falling = FiniteTimePolynomial.maps(law.T)
    force = m.B * m.actuators.k_f
    c = np.ascontiguousarray
    out = [np.zeros((n_steps, 3)) for _ in range(5)]
    tsmc_loop(c(Ad), c(Bd), int(plant.substeps), c(x0), c(refs), c(dist), c(noise), float(sensors.quantum),
              float(sensors.alpha), float(sensors.gain), use_observer,
              c(np.array(ob.Ad)) if use_observer else np.zeros((3, 3, 3)),
              c(np.array(ob.Bd)) if use_observer else np.zeros((3, 3)),
              c(np.array(ob.gains)) if use_observer else np.zeros((3, 3)),
              c(np.stack([m.M, m.D, m.K, force])), c(np.stack([plant.M, plant.D, plant.K, plant.B * act.k_f])),
              c(np.linalg.inv(force)), np.array([m.actuators.inductance, m.actuators.resistance]),
              np.array([law.c1, law.c2, law.c3, law.rho, law.boundary]), c(poly_map), c(falling), float(law.T),
              float(dt), np.array([bw.A, bw.beta, bw.gamma]), bool(bw.active), int(delay_samples),
              float(act.max_voltage or 0.0), *out, coeffs := np.zeros((8, 3)))
    # the law left as the Python loop leaves it: p(t) fixed by the first sample's errors and their derivatives
    law.t0, law.polynomial = 0.0, FiniteTimePolynomial(coeffs[:4] * np.array([1.0, 1.0, 2.0, 6.0])[:, None], law.T)
    pose, meas, currents, rates, command = out
    return Trace(t=t, reference=refs[:, 0], pose=pose, pose_measured=meas, actuator=currents, actuator_speed=rates,
                 command=command, info={"servo_period_s": dt, "noise_rms_m": sensors.noise_rms,
                                        "loop": "compiled (numba)", "start": start})
