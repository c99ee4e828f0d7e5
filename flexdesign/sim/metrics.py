"""What the papers report, from a trace: settling time, steady-state peak error, tracking errors,
command effort.  SI units (m, rad, s).  Keys are those of ``metrics.json``."""

from __future__ import annotations

import numpy as np

AXES = ("z", "rx", "ry")


def settling_time(t, y, target, band, after):
    """Time after ``after`` from which |y - target| <= band for good (None if never)."""
    outside = np.abs(y - target) > band
    outside[t < after] = True
    if outside[-1]:
        return None
    idx = np.flatnonzero(outside)
    last = idx[-1] + 1 if len(idx) else 0
    return float(t[last] - after)


def step_metrics(trace, step_time: float, start, target, stepped, band=None, claims=None, axes=AXES) -> dict:
    t, P, Pm = trace.t, trace.pose, trace.pose_measured
    start, target = np.asarray(start, float), np.asarray(target, float)
    size = np.abs(target - start)
    bands = np.where(stepped, 0.02 * size, np.nan) if band is None else np.asarray(band, float)
    settle = {}
    for i, axis in enumerate(axes):
        if stepped[i] or band is not None:
            settle[axis] = settling_time(t, P[:, i], target[i], bands[i], step_time)
        else:
            settle[axis] = None
    known = [v for v in settle.values() if v is not None]
    settled_at = step_time + (max(known) if known else 0.0)
    window = t >= settled_at + 0.5 * (t[-1] - settled_at)
    if not window.any():
        window = t >= t[-1]
    err, err_m = np.abs(P[window] - target), np.abs(Pm[window] - target)
    du = np.diff(trace.command, axis=0)
    metrics = {
        "settling_time_s": settle,
        "stepped_axes": [a for a, st in zip(axes, stepped) if st],
        "band": {a: (None if np.isnan(b) else float(b)) for a, b in zip(axes, bands)},
        "steady_state_peak_error": {a: float(v) for a, v in zip(axes, err.max(axis=0))},
        "steady_state_peak_error_measured": {a: float(v) for a, v in zip(axes, err_m.max(axis=0))},
        "steady_state_window_s": [float(t[window][0]), float(t[-1])],
        "peak_command": float(np.abs(trace.command).max()),
        "chattering": float(np.sqrt(np.mean(du**2))) if len(du) else 0.0,
        "peak_actuator_speed_m_per_s": float(np.abs(trace.actuator_speed).max()),
    }
    if claims and ("settling_time" in claims or "accuracy" in claims):
        metrics["claim_met"] = _claims(claims, settle, metrics["steady_state_peak_error"], stepped, axes)
        # what an experimenter with only the sensors would conclude: the same claims on the measured pose
        settle_m = {a: settling_time(t, Pm[:, i], target[i], bands[i], step_time) if (stepped[i] or band is not None)
                    else None for i, a in enumerate(axes)}
        metrics["settling_time_measured_s"] = settle_m
        metrics["claim_met_measured"] = _claims(claims, settle_m, metrics["steady_state_peak_error_measured"],
                                                stepped, axes)
    return metrics


def _claims(claims: dict, settle: dict, errors: dict, stepped, axes) -> dict:
    met = {}
    if "settling_time" in claims:
        met["settling_time"] = all(settle[a] is not None and settle[a] <= claims["settling_time"]
                                   for a, s in zip(axes, stepped) if s)
    if "accuracy" in claims:
        met["accuracy"] = all(errors[a] <= acc for a, acc in zip(axes, claims["accuracy"]))
    return met


def tracking_metrics(trace, windows, claims=None, axes=("x", "y", "z")) -> dict:
    """Per window [t0, t1): RMS and peak of the tracking error |pose - reference| (the 3-D distance for
    the 3-PUU stage's x, y, z; the norm of z, theta_x, theta_y mixes units and is only for contours in
    one of them), the commands' peak and chattering, and each claim {name, window, max} met or not."""
    e = np.linalg.norm(trace.pose - trace.reference, axis=1)
    rms, peak = {}, {}
    for lo, hi in windows:
        m = (trace.t >= lo) & (trace.t < hi)
        key = f"{lo:g}-{hi:g} s"
        rms[key] = float(np.sqrt(np.mean(e[m] ** 2))) if m.any() else None
        peak[key] = float(e[m].max()) if m.any() else None
    du = np.diff(trace.command, axis=0)
    out = {"rms_tracking_error": rms, "max_tracking_error": peak, "peak_command": float(np.abs(trace.command).max()),
           "chattering": float(np.sqrt(np.mean(du**2))) if len(du) else 0.0,
           "max_tracking_error_per_axis": {a: float(v) for a, v in zip(
               axes, np.abs(trace.pose - trace.reference).max(axis=0))}}
    if claims is not None:
        e_m = np.linalg.norm(trace.pose_measured - trace.reference, axis=1)
        for suffix, err in (("", e), ("_measured", e_m)):
            met, values = {}, {}
            for c in claims:
                m = (trace.t >= c["window"][0]) & (trace.t < c["window"][1])
                values[c["name"]] = float(err[m].max()) if m.any() else None
                met[c["name"]] = values[c["name"]] is not None and values[c["name"]] <= c["max"]
            out[f"claim_met{suffix}"], out[f"claim_values{suffix}"] = met, values
    return out
