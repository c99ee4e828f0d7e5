"""The sampled loop of Li et al.'s fig. 7: sensors -> J^-1 -> estimator -> SMC per actuator -> ZOH
-> actuators -> plant -> sensors; references through M_S2P^-1 and J^-1.

The plant is advanced exactly over each servo period (its ZOH discretisation); the controller
uses its own model of J (``controller_J``) and of the actuators, which may differ from the plant's.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .controllers import SlidingMode
from .estimators import VelocityEstimator
from .sensors import CapacitiveSensors


@dataclass
class Trace:
    t: np.ndarray  # (N,) s
    reference: np.ndarray  # (N, 3) pose: z m, theta_x rad, theta_y rad
    pose: np.ndarray  # (N, 3) true
    pose_measured: np.ndarray  # (N, 3)
    actuator: np.ndarray  # (N, 3) m
    actuator_speed: np.ndarray  # (N, 3) m/s
    command: np.ndarray  # (N, 3) controller output (unit input of the amplifier)
    info: dict = field(default_factory=dict)


def run(plant, controller, trajectory, duration: float, dt: float, velocity: str = "backward_difference",
        cutoff_hz: float = 500.0, noise_rms: float = 0.0, quantum: float = 0.0, delay_samples: int = 0,
        disturbance=None, controller_J=None, controller_M_S2P=None, seed: int = 1,
        process_noise: float = 1.0, sensor_bandwidth_hz: float | None = None, sensor_gain: float = 1.0) -> Trace:
    sensors = CapacitiveSensors(dt, noise_rms, quantum, sensor_bandwidth_hz, sensor_gain, seed)
    act = plant.actuators
    Ad, Bu, Bd = plant.discretise(dt)
    J_c = plant.J if controller_J is None else controller_J
    M_c = plant.M_S2P if controller_M_S2P is None else controller_M_S2P
    J_c_inv = np.linalg.inv(J_c)
    to_actuators = J_c_inv @ np.linalg.inv(M_c)  # pose -> actuator displacements (controller's view)
    n_steps = int(round(duration / dt))
    est = VelocityEstimator(velocity, dt, 3, cutoff_hz=cutoff_hz,
                            plant_matrices=act.discretise(dt) if velocity == "kalman" else None,
                            noise_rms=noise_rms, process_noise=process_noise)
    stepped = getattr(plant, "stepped", False)  # a nonlinear plant (hysteresis, gait ripple) steps itself
    if (not stepped and getattr(plant, "linear", True) and isinstance(controller, SlidingMode)
            and hasattr(trajectory, "sample")):
        return _compiled(plant, controller, trajectory, duration, dt, est, sensors, Ad, Bu, Bd, J_c_inv, M_c,
                         to_actuators, delay_samples, disturbance, velocity, noise_rms, seed)
    p0, _, _ = trajectory(0.0)
    x = plant.initial_state(p0)  # at rest on the start pose
    pending = [np.zeros(3)] * delay_samples
    u_prev = np.zeros(3)
    out = {k: np.zeros((n_steps, 3)) for k in ("reference", "pose", "pose_measured", "actuator", "speed", "command")}
    t = np.arange(n_steps) * dt
    for k in range(n_steps):
        S = plant.sensors(x)
        S_meas = sensors.read(S)
        x_meas = J_c_inv @ S_meas
        rods, speeds = plant.actuator_states(x)
        # "true": a noise-free, lag-free measurement of the controller's coordinates J_c^-1 S and their rate
        x_hat, v_hat = est.update(x_meas, u_prev, true_state=np.column_stack([J_c_inv @ S,
                                                                               J_c_inv @ plant.sensor_rates(x)]))
        P_d, V_d, A_d = trajectory(t[k])
        u = controller.command(to_actuators @ P_d, to_actuators @ V_d, to_actuators @ A_d, x_hat, v_hat)
        pending.append(u)
        u_apply = act.saturate(pending.pop(0))
        d = np.zeros(3) if disturbance is None else disturbance(t[k])
        out["reference"][k], out["pose"][k] = P_d, plant.pose(x)
        out["pose_measured"][k], out["actuator"][k], out["speed"][k] = M_c @ S_meas, rods, speeds
        out["command"][k] = u
        x = plant.step(x, u_apply, d) if stepped else Ad @ x + Bu @ u_apply + Bd @ d
        u_prev = u_apply
    return Trace(t=t, reference=out["reference"], pose=out["pose"], pose_measured=out["pose_measured"],
                 actuator=out["actuator"], actuator_speed=out["speed"], command=out["command"],
                 info={"servo_period_s": dt, "velocity": velocity, "noise_rms_m": noise_rms, "seed": seed,
                       "loop": "python"})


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


def _compiled(plant, controller, trajectory, duration, dt, est, sensors, Ad, Bu, Bd, J_c_inv, M_c, to_actuators,
              delay_samples, disturbance, velocity, noise_rms, seed) -> Trace:
    """The same loop as :func:`run`, in :func:`flexdesign.sim.kernel.li_loop`: inputs as arrays."""
    from .kernel import METHOD_CODES, li_loop

    n_steps = int(round(duration / dt))
    t = np.arange(n_steps) * dt
    P, V, A = trajectory.sample(t)
    refs = np.stack([P @ to_actuators.T, V @ to_actuators.T, A @ to_actuators.T], axis=1)
    dist = np.zeros((n_steps, 3)) if disturbance is None else _sampled(disturbance, t)
    # the noise stream of CapacitiveSensors.read, drawn at once (same generator, same order)
    noise = sensors.rng.normal(0.0, sensors.noise_rms, (n_steps, 3)) if sensors.noise_rms > 0 else np.zeros((n_steps, 3))
    x0 = plant.initial_state(P[0])
    n = len(x0)
    rows = [_linear_rows(f, n) for f in (plant.sensors, plant.sensor_rates, plant.pose,
                                         lambda x: plant.actuator_states(x)[0], lambda x: plant.actuator_states(x)[1])]
    act = plant.actuators
    kalman = velocity == "kalman"
    out = [np.zeros((n_steps, 3)) for _ in range(5)]
    c = np.ascontiguousarray  # one array layout: one compiled specialisation of the kernel
    li_loop(c(Ad), c(Bu), c(Bd), *map(c, rows), c(x0), c(J_c_inv), c(M_c), c(refs), c(dist), c(noise),
            float(sensors.quantum), float(sensors.alpha), float(sensors.gain), METHOD_CODES[velocity], float(est.alpha),
            float(dt), c(est.Ad) if kalman else np.zeros((2, 2)), c(est.Bd[:, 0]) if kalman else np.zeros(2),
            c(est.K[:, 0]) if kalman else np.zeros(2), c(controller.gains), int(delay_samples), float(act.speed_limit),
            float(act.dead_zone), *out)
    pose, meas, rods, speeds, command = out
    return Trace(t=t, reference=P, pose=pose, pose_measured=meas, actuator=rods, actuator_speed=speeds,
                 command=command, info={"servo_period_s": dt, "velocity": velocity, "noise_rms_m": noise_rms,
                                        "seed": seed, "loop": "compiled (numba)"})


def run_tracking(plant, controller, trajectory, duration: float, dt: float, velocity: str = "observer",
                 noise_rms: float = 0.0, quantum: float = 0.0, delay_samples: int = 0, disturbance=None,
                 seed: int = 1, force_noise: float = 1.0, start: str = "rest", sensor_bandwidth_hz: float | None = None,
                 sensor_gain: float = 1.0) -> Trace:
    """The task-space loop of Xiao & Li (section IV): sensors read the platform's x, y, z; an observer
    (or the true state) gives q, q', q''; the controller (``TerminalSlidingMode``, or None for the open
    loop: the nominal inverse model's voltages, ``plant.feedforward``) commands the coils through a ZOH;
    the plant is stepped over each servo period.  ``start``: "rest" at the origin, or "reference" (on
    the trajectory, moving with it: an open-loop test starts there).  Trace: ``actuator`` holds the
    coil currents (A), ``actuator_speed`` their rates (A/s), ``command`` the voltages (V)."""
    from .estimators import DisturbanceObserver

    if velocity not in ("observer", "true"):
        raise ValueError(velocity)
    sensors = CapacitiveSensors(dt, noise_rms, quantum, sensor_bandwidth_hz, sensor_gain, seed)
    plant.discretise(dt)
    n_steps = int(round(duration / dt))
    ref0 = trajectory.at(0.0)
    x = plant.initial_state(*ref0[:3]) if start == "reference" else plant.initial_state(np.zeros(3))
    observer = DisturbanceObserver(plant if controller is None else controller.model, dt, noise_rms, force_noise)
    pending = [np.zeros(3)] * delay_samples
    out = {k: np.zeros((n_steps, 3)) for k in ("reference", "pose", "pose_measured", "actuator", "speed", "command")}
    t = np.arange(n_steps) * dt
    i_prev = plant.currents(x)
    force_per_amp = (controller.model if controller is not None else plant).B * plant.actuators.k_f
    for k in range(n_steps):
        q_meas = sensors.read(plant.sensors(x))
        i = plant.currents(x)
        reference = trajectory.at(t[k])
        if controller is None:
            V = plant.feedforward(*reference)
        else:
            if velocity == "true":
                q_hat, v_hat, a_hat = plant.pose(x), plant.sensor_rates(x), plant.acceleration(x)
            else:
                q_hat, v_hat, a_hat = observer.update(q_meas, force_per_amp @ i)
            V = controller.command(t[k], reference, q_hat, v_hat, a_hat, i)
        pending.append(V)
        V_apply = plant.actuators.saturate(pending.pop(0))
        f = np.zeros(3) if disturbance is None else disturbance(t[k])
        out["reference"][k], out["pose"][k], out["pose_measured"][k] = reference[0], plant.pose(x), q_meas
        out["actuator"][k], out["speed"][k], out["command"][k] = i, (i - i_prev) / dt, V
        i_prev = i
        x = plant.step(x, V_apply, f)
    return Trace(t=t, reference=out["reference"], pose=out["pose"], pose_measured=out["pose_measured"],
                 actuator=out["actuator"], actuator_speed=out["speed"], command=out["command"],
                 info={"servo_period_s": dt, "velocity": velocity if controller is not None else "none (open loop)",
                       "noise_rms_m": noise_rms, "seed": seed, "start": start})
