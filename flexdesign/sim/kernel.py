"""The sampled loop of :func:`flexdesign.sim.loop.run`, compiled with numba for linear plants.

A Python loop costs ~35 us a sample (a few dozen small numpy calls), six times faster than real time
at 5 kHz; this kernel runs the same loop - sensors (gain, first-order bandwidth, noise, quantum),
J^-1, velocity estimate, the sliding-mode law, delay, saturation, the plant's exact ZOH step - as
one compiled function, with the references, disturbances and sensor noise computed beforehand as
arrays.  The sliding-mode law itself (:func:`smc_law`) is the one ``SlidingMode.command`` calls, so
there is one law, not two.  :func:`flexdesign.sim.loop.run` uses the kernel whenever it can (a linear
plant and the SMC) and says which ran in ``trace.info["loop"]``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

METHOD_CODES = {"backward_difference": 0, "lowpass": 1, "kalman": 2, "true": 3}


@njit(cache=True)
def smc_law(e, de, a_d, v, gamma, beta, eta, lam, delta, k_a, T_a):
    """Eq. (7)-(11) in the paper's units (um, um/s; k_a in um/s per unit input): the unit input u."""
    S = de + lam * e
    switch = np.tanh(S / eta)
    return (T_a / k_a) * (gamma * S + beta * switch) + (T_a / k_a) * (a_d + v / T_a + lam * de + delta * switch)


@njit(cache=True, fastmath=True)  # fastmath: the dot products vectorise (reassociated sums)
def _matvec(A, x, out):
    for i in range(A.shape[0]):
        s = 0.0
        for j in range(A.shape[1]):
            s += A[i, j] * x[j]
        out[i] = s


@njit(cache=True)
def li_loop(Ad, Bu, Bd, Cs, Cr, Cp, Ca, Cv, x0, J_c_inv, M_c, refs, dist, noise, quantum, sensor_alpha, sensor_gain,
            # long: one compiled loop: every stage of a sample inline, so numba keeps the state in registers
            method, velocity_alpha, dt, kal_Ad, kal_Bd, kal_K, gains, delay, u_limit, dead_zone,
            out_pose, out_meas, out_act, out_speed, out_cmd):
    """One run; ``refs`` (n, 3, 3): the actuator-coordinate references (position, velocity, acceleration);
    ``gains``: gamma, beta, eta, lambda, delta, k_a (m/s per input), T_a.  Fills the out_* arrays."""
    n_steps = refs.shape[0]
    n = x0.shape[0]
    x = x0.copy()
    x_next = np.empty(n)
    S, S_rate, S_meas, filtered = np.empty(3), np.empty(3), np.empty(3), np.empty(3)
    x_meas, x_hat, v_hat, prev, v_est = np.empty(3), np.empty(3), np.empty(3), np.empty(3), np.zeros(3)
    kal = np.zeros((3, 2))
    u_prev = np.zeros(3)
    pending = np.zeros((max(delay, 1), 3))
    um = 1e-6
    gamma, beta, eta, lam, delta, k_a, T_a = gains[0], gains[1], gains[2], gains[3], gains[4], gains[5], gains[6]
    tmp = np.empty(3)
    for k in range(n_steps):
        _matvec(Cs, x, S)
        for i in range(3):  # sensors: gain, bandwidth, noise, quantum
            y = sensor_gain * S[i]
            filtered[i] = y if k == 0 else sensor_alpha * filtered[i] + (1.0 - sensor_alpha) * y
            s = filtered[i] + noise[k, i]
            S_meas[i] = np.round(s / quantum) * quantum if quantum > 0 else s
        _matvec(J_c_inv, S_meas, x_meas)
        if method == 3:  # true: J_c^-1 of the noise-free readings and their rates
            _matvec(J_c_inv, S, x_hat)
            _matvec(Cr, x, S_rate)
            _matvec(J_c_inv, S_rate, v_hat)
        elif method == 2:  # steady-state Kalman filter on each actuator's model
            for i in range(3):
                if k == 0:
                    kal[i, 0], kal[i, 1] = x_meas[i], 0.0
                p0 = kal_Ad[0, 0] * kal[i, 0] + kal_Ad[0, 1] * kal[i, 1] + kal_Bd[0] * u_prev[i]
                p1 = kal_Ad[1, 0] * kal[i, 0] + kal_Ad[1, 1] * kal[i, 1] + kal_Bd[1] * u_prev[i]
                innovation = x_meas[i] - p0
                kal[i, 0], kal[i, 1] = p0 + kal_K[i, 0] * innovation, p1 + kal_K[i, 1] * innovation
                x_hat[i], v_hat[i] = kal[i, 0], kal[i, 1]
        else:  # backward difference, optionally low-pass filtered
            for i in range(3):
                if k == 0:
                    prev[i] = x_meas[i]
                diff = (x_meas[i] - prev[i]) / dt
                prev[i] = x_meas[i]
                v_est[i] = diff if method == 0 else velocity_alpha * v_est[i] + (1.0 - velocity_alpha) * diff
                x_hat[i], v_hat[i] = x_meas[i], v_est[i]
        u = smc_law((refs[k, 0] - x_hat) / um, (refs[k, 1] - v_hat) / um, refs[k, 2] / um, v_hat / um,
                    gamma, beta, eta, lam, delta, k_a / um, T_a)
        if delay > 0:
            u_apply = pending[k % delay].copy()
            pending[k % delay] = u
        else:
            u_apply = u.copy()  # the command is recorded as the controller gave it
        for i in range(3):  # the drive: dead zone, then speed limit
            if dead_zone > 0:
                u_apply[i] = np.sign(u_apply[i]) * max(abs(u_apply[i]) - dead_zone, 0.0)
            u_apply[i] = min(max(u_apply[i], -u_limit), u_limit)
        _matvec(Cp, x, tmp)
        out_pose[k] = tmp
        _matvec(M_c, S_meas, tmp)
        out_meas[k] = tmp
        _matvec(Ca, x, tmp)
        out_act[k] = tmp
        _matvec(Cv, x, tmp)
        out_speed[k] = tmp
        out_cmd[k] = u
        _matvec(Ad, x, x_next)  # x = Ad x + Bu u + Bd d
        for i in range(n):
            x_next[i] += (Bu[i, 0] * u_apply[0] + Bu[i, 1] * u_apply[1] + Bu[i, 2] * u_apply[2]
                          + Bd[i, 0] * dist[k, 0] + Bd[i, 1] * dist[k, 1] + Bd[i, 2] * dist[k, 2])
        x[:] = x_next
        u_prev[:] = u_apply


@njit(cache=True)
def _response(A, BW, rows, DW, z0):
    n, m = BW.shape[0], rows.shape[0]
    out = np.empty((n, m))
    z, nxt, y = z0.copy(), np.empty_like(z0), np.empty(m)
    for k in range(n):
        _matvec(rows, z, y)
        out[k] = y + DW[k]
        _matvec(A, z, nxt)
        z = nxt + BW[k]
    return out


def linear_response(A, B, rows, drows, z0, W):
    """(n, len(rows)): the outputs rows z_k + drows w_k of z_{k+1} = A z_k + B w_k from z_0 under the inputs W
    (n, m) — a linearised loop stepped along a trajectory, compiled."""
    W = np.ascontiguousarray(W, float)
    return _response(np.ascontiguousarray(A), np.ascontiguousarray(W @ B.T), np.ascontiguousarray(rows),
                     np.ascontiguousarray(W @ drows.T), np.asarray(z0, float).copy())


@njit(cache=True)
def _bouc_wen(h, di, A, beta, gamma):
    """One increment ``di`` of :class:`~.actuators.BoucWen` (n = 1) from ``h``: the compiled loops' one copy."""
    return h + A * di - beta * abs(di) * h - gamma * di * abs(h)


@njit(cache=True)
def bouc_wen_path(i, A, beta, gamma):
    """(n, 3): the Bouc-Wen hysteresis h (n = 1, :class:`~.actuators.BoucWen`) along the currents i (n, 3),
    from h = 0, each sample's h the one held over the next period."""
    h = np.zeros_like(i)
    for k in range(1, i.shape[0]):
        for c in range(i.shape[1]):
            h[k, c] = _bouc_wen(h[k - 1, c], i[k, c] - i[k - 1, c], A, beta, gamma)
    return h


@njit(cache=True)
def tsmc_loop(Ad, Bd, substeps, x0, refs, dist, noise, quantum, sensor_alpha, sensor_gain,
              # long: one compiled loop, as li_loop: the task-space loop's every stage of a sample inline
              observer, ob_Ad, ob_Bd, ob_K, model, plant_model, force_inv, coil, law, poly_map, falling, T_poly, dt,
              bouc_wen, hysteresis, delay, v_limit, out_pose, out_meas, out_act, out_speed, out_cmd, out_coeffs):
    """One run of :class:`~.controllers.TaskSpace` with :class:`~.controllers.TerminalSlidingMode` on the
    3-PUU (:class:`~.plants.Xiao3PUUNominal`: [q, q', i] by ``substeps`` exact sub-steps, Bouc-Wen between).
    ``refs`` (n, 4, 3): x_d, v_d, a_d, j_d; ``model``/``plant_model`` (4, 3, 3): M, D, K, B k_f of the
    controller's model / the plant; ``force_inv`` the model's (B k_f)^-1; ``coil``: L, R; ``law``: c1, c2,
    c3, rho, boundary; ``poly_map`` (4, 4): the t^4..t^7 coefficients of p from its t^0..t^3 ones; ``falling``
    (8, 4): j (j-1)..(j-m+1); ``bouc_wen``: A, beta, gamma, stepped where ``hysteresis`` (its ``active``);
    ``out_coeffs`` (8, 3): p's coefficients, as the first sample fixed them."""
    n_steps = refs.shape[0]
    x = x0.copy()
    lin, ins = np.empty(9), np.zeros(9)
    M, D, K, Bk = model[0], model[1], model[2], model[3]
    Mp, Dp, Kp, Bkp = plant_model[0], plant_model[1], plant_model[2], plant_model[3]
    c1, c2, c3, rho, phi = law[0], law[1], law[2], law[3], law[4]
    L, R = coil[0], coil[1]
    Minv = np.linalg.inv(M)
    Mpinv = np.linalg.inv(Mp)
    filtered, y = np.empty(3), np.empty(3)
    ob, u_prev = np.zeros((3, 3)), np.zeros(3)
    coeffs = np.zeros((8, 3))
    pending = np.zeros((max(delay, 1), 3))
    i_previous = x0[6:9].copy()
    t0 = 0.0
    factorial = np.array([1.0, 1.0, 2.0, 6.0])
    for k in range(n_steps):
        t = k * dt
        for c in range(3):
            g = sensor_gain * x[c]
            filtered[c] = g if k == 0 else sensor_alpha * filtered[c] + (1.0 - sensor_alpha) * g
            s_ = filtered[c] + noise[k, c]
            y[c] = np.round(s_ / quantum) * quantum if quantum > 0 else s_
        i_now = x[6:9].copy()
        force = Bk @ i_now
        if observer:
            if k == 0:
                for c in range(3):
                    ob[c, 0], ob[c, 1], ob[c, 2] = y[c], 0.0, 0.0
                u_prev[:] = force
            for c in range(3):
                pred = ob_Ad[c] @ ob[c] + ob_Bd[c] * u_prev[c]
                ob[c] = pred + ob_K[c] * (y[c] - pred[0])
            u_prev[:] = force
            q, v = ob[:, 0].copy(), ob[:, 1].copy()
            a = Minv @ (force - K @ q - D @ v + ob[:, 2])
        else:
            q, v = x[0:3].copy(), x[3:6].copy()
            a = Mpinv @ (Bkp @ (x[6:9] - x[9:12]) - Kp @ q - Dp @ v)
        e, de, dde = q - refs[k, 0], v - refs[k, 1], a - refs[k, 2]
        if k == 0:  # the first sample fixes p(t): sigma starts at zero
            t0 = t
            for c in range(3):
                coeffs[0, c], coeffs[1, c], coeffs[2, c] = e[c], de[c], dde[c] / factorial[2]
                coeffs[3, c] = -refs[k, 3, c] / factorial[3]
            coeffs[4:] = poly_map @ coeffs[:4]
            out_coeffs[:] = coeffs
        tau = t - t0
        p = np.zeros((4, 3))
        if tau <= T_poly:
            for m in range(4):
                for j in range(m, 8):
                    p[m] += falling[j, m] * tau ** (j - m) * coeffs[j]
        sigma = c1 * (e - p[0]) + c2 * (de - p[1]) + c3 * (dde - p[2])
        s = c3 * sigma
        norm = np.sqrt(s[0] ** 2 + s[1] ** 2 + s[2] ** 2)
        jerk = refs[k, 3] + p[3] - (c1 * (de - p[1]) + c2 * (dde - p[2])) / c3 - rho * s / (norm + phi)
        di = force_inv @ (M @ jerk + D @ a + K @ v)
        V = L * di + R * i_now + Bk.T @ v  # the back-EMF k_f B^T q'
        if delay > 0:
            V_apply = pending[k % delay].copy()
            pending[k % delay] = V
        else:
            V_apply = V.copy()
        for c in range(3):
            if v_limit > 0:
                V_apply[c] = min(max(V_apply[c], -v_limit), v_limit)
        out_pose[k] = x[0:3]
        out_meas[k] = y
        out_act[k] = i_now
        out_speed[k] = (i_now - i_previous) / dt
        i_previous[:] = i_now
        out_cmd[k] = V
        lin[:] = x[0:9]
        h = x[9:12].copy()
        for _ in range(substeps):
            i_before = lin[6:9].copy()
            ins[0:3], ins[3:6], ins[6:9] = V_apply, h, dist[k]
            lin = Ad @ lin + Bd @ ins
            if hysteresis:
                for c in range(3):
                    h[c] = _bouc_wen(h[c], lin[6 + c] - i_before[c], bouc_wen[0], bouc_wen[1], bouc_wen[2])
        x[0:9], x[9:12] = lin, h
