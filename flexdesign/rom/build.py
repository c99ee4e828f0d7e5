"""``flexdesign rom``: a description file -> a Guyan or Craig-Bampton reduced model, checked.

``--cutoff-hz F`` keeps the fixed-interface modes below 2 F (see ``MODE_BAND``).

Interface: every reference point's free DOFs (in its own axes; rigid points' DOFs, or averaging
points' least-squares fits) and every actuator port, released (a port is held in ``analyze``; here its DOF is an input).  Inputs: the ports' forces (N),
or with ``inputs = "displacement"`` the actuators' displacements through a stiff spring in series
(``actuator_stiffness``, N/m: a real actuator is not an ideal displacement); with no ports, a force
or moment at every interface DOF.  Outputs: every reference's six DOFs and every sensor (m, rad).

Checks (in ``info["checks"]``): the ROM's static gain against the full FE solve at the interface,
and its frequencies against the full model's modes (with the same interface free).
"""

from __future__ import annotations

import time

import numpy as np
import scipy.linalg as sla

from .. import geometry
from ..errors import InputError
from ..fe.constraints import DOF_NAMES
from ..fe.problem import Problem
from .model import ReducedModel
from .reduction import craig_bampton

FREQUENCY_TOLERANCE = 0.005  # CB frequencies below the cutoff within 0.5 % of the full model's
# --cutoff-hz F keeps the fixed-interface modes below MODE_BAND x F: modes of the assembled model near F
# draw on fixed-interface modes above it (measured: a 200 x 10 x 2 mm strip, cutoff 3 kHz, modes kept
# only below 3 kHz: its 1.49 kHz mode 9.7 % high; kept below 6 kHz: every mode below 3 kHz within 0.5 %)
MODE_BAND = 2.0


def build_rom(spec, method: str = "cb", n_modes: int | None = None, cutoff_hz: float | None = None,
              damping: float = 0.02, inputs: str = "force", actuator_stiffness: float | None = None,
              rayleigh: tuple[float, float] | None = None) -> ReducedModel:
    """``damping``: modal damping ratio of every ROM mode; ``rayleigh`` = (alpha 1/s, beta s) instead:
    D = alpha M + beta K, which the reduction carries over exactly (T^T D T = alpha M_r + beta K_r)."""
    t0 = time.perf_counter()
    if method not in ("cb", "guyan"):
        raise InputError(f"--method: must be cb or guyan, got {method!r}")
    if not 0 <= damping < 1:
        raise InputError(f"--damping: modal damping ratio must be in [0, 1), got {damping:g}")
    if n_modes is not None and cutoff_hz is not None:
        raise InputError("--modes and --cutoff-hz: give one of them")
    if n_modes is not None and n_modes < 0:
        raise InputError(f"--modes: must be >= 0, got {n_modes}")
    if cutoff_hz is not None and cutoff_hz <= 0:
        raise InputError(f"--cutoff-hz: must be > 0 Hz, got {cutoff_hz:g}")
    if method == "guyan":
        n_modes, cutoff_hz = 0, None
    elif n_modes is None and cutoff_hz is None:
        n_modes = 10
    if inputs not in ("force", "displacement"):
        raise InputError(f"--inputs: must be force or displacement, got {inputs!r}")
    if inputs == "displacement" and not (actuator_stiffness and actuator_stiffness > 0):
        raise InputError("--actuator-stiffness: displacement inputs need the actuator's stiffness (N/m, > 0)")

    model = geometry.build(spec)
    problem = Problem.build(model, spec, release_ports=True)
    dm = problem.dofmap
    nd = dm.n_node_dofs
    T = dm.T.tocsr()

    # interface: every reference's free DOFs as rows over q (u_full = T q): a rigid point's DOF is a
    # DOF of q (a unit row), an averaging point's is its least-squares fit of the region's nodes
    rows, names, frames = [], [], []
    for ref in problem.references:
        frames.append(ref)
        for k, full in enumerate(ref.dofs(nd)):
            if dm.prescribed[full]:
                continue
            rows.append(T[full])
            names.append(f"{ref.name}.{DOF_NAMES[k]}")
    if not rows:
        raise InputError("rom: the model has no interface; add a [[reference]] or a [[port]]")
    import scipy.sparse as sp
    C_interface = sp.vstack(rows).toarray()

    def solve(B):
        return problem.factor.solve(B, refine=2)

    cutoff_w2 = None if cutoff_hz is None else (2 * np.pi * MODE_BAND * cutoff_hz) ** 2
    red = craig_bampton(problem.K_red, problem.M_red, C_interface, n_modes=n_modes or 0, cutoff_omega2=cutoff_w2,
                        solve=solve)
    if cutoff_hz is not None and method == "cb" and (
            len(red.mode_omega2) == 0 or red.mode_omega2[0] > (2 * np.pi * cutoff_hz) ** 2):
        first = np.sqrt(craig_bampton(problem.K_red, problem.M_red, C_interface, n_modes=1,
                                      solve=solve).mode_omega2[0]) / (2 * np.pi)
        raise InputError(f"--cutoff-hz: {cutoff_hz:g} Hz is below the first fixed-interface mode ({first:.6g} Hz); "
                         "raise it or use --method guyan")

    # inputs
    nr = red.K.shape[0]
    K_r = red.K.copy()
    port_index = {port.name: names.index(f"{port.reference}.x") for port in problem.ports}
    if port_index:
        input_names = [f"{p}.{'force' if inputs == 'force' else 'displacement'}" for p in port_index]
        B = np.zeros((nr, len(port_index)))
        for j, (p, b) in enumerate(port_index.items()):
            if inputs == "force":
                B[b, j] = 1.0
            else:
                K_r[b, b] += actuator_stiffness
                B[b, j] = actuator_stiffness
    else:
        if inputs == "displacement":
            raise InputError("--inputs displacement: the model has no [[port]] to drive")
        input_names = [f"{n}.{'force' if n.split('.')[-1] in ('x', 'y', 'z') else 'moment'}" for n in names]
        B = np.eye(nr)[:, : len(names)]

    # outputs: reference DOFs and sensors, through both maps (constraints T, reduction red.T)
    output_names = [f"{ref.name}.{d}" for ref in problem.references for d in DOF_NAMES]
    output_names += [s.name for s in problem.sensors]
    C_full = _output_rows_q(problem)
    C = np.asarray(C_full @ red.T)

    if rayleigh is not None:
        alpha, beta = rayleigh
        if alpha < 0 or beta < 0:
            raise InputError(f"--rayleigh: alpha and beta must be >= 0, got {alpha:g}, {beta:g}")
        Dm = alpha * red.M + beta * red.K
    else:  # modal damping on the ROM's own modes
        w2, V = sla.eigh(K_r, red.M)
        MV = red.M @ V
        Dm = MV @ np.diag(2 * damping * np.sqrt(np.clip(w2, 0, None))) @ MV.T

    units = {"inputs": "N (force), N*m (moment), m (displacement)", "outputs": "m (x y z, sensors), rad (rx ry rz)",
             "time": "s", "M": "kg, kg*m^2 (interface), 1 (modal)", "K": "N/m, N*m/rad", "frequency": "Hz"}
    rom = ReducedModel(
        M=red.M, K=K_r, Dm=Dm, B_force=B, C_disp=C, input_names=input_names, output_names=output_names,
        interface_names=names, origins=np.array([r.position for r in frames]),
        axes=np.array([r.to_local[:3, :3] for r in frames]), frame_names=[r.name for r in frames], units=units,
        info={"name": spec.name, "method": method, "modes_kept": int(len(red.mode_omega2)),
              "fixed_interface_frequencies_hz": (np.sqrt(red.mode_omega2) / (2 * np.pi)).tolist(),
              "damping_ratio": None if rayleigh else damping, "rayleigh_alpha_beta": rayleigh, "inputs": inputs, "actuator_stiffness_n_per_m": actuator_stiffness,
              "full_dofs": int(dm.n_free), "cutoff_hz": cutoff_hz})
    rom.info["checks"] = _checks(problem, rom, C_interface, B, K_r, C, inputs, actuator_stiffness, cutoff_hz)
    rom.info["seconds"] = time.perf_counter() - t0
    rom.expansion = (problem, red)
    return rom


def _checks(problem, rom, C_interface, B, K_r, C, inputs, actuator_stiffness, cutoff_hz):
    """Static gain and frequencies of the ROM against the full model (same interface free)."""
    n_q = problem.K_red.shape[0]
    K_full = problem.K_red
    if inputs == "displacement":
        import scipy.sparse as sp
        nb = C_interface.shape[0]
        springs = np.zeros(nb)
        springs[np.nonzero(B[:nb])[0]] = actuator_stiffness  # a spring along each driven port's DOF
        K_full = (K_full + sp.csr_matrix(C_interface.T * springs) @ sp.csr_matrix(C_interface)).tocsr()
    from ..fe.solvers import Factorization, modes

    factor = Factorization(K_full.tocsr()) if inputs == "displacement" else problem.factor
    F = C_interface.T @ B[: C_interface.shape[0]]  # the inputs' loads on the full model
    U = factor.solve(F, refine=2)
    G_full = _output_rows_q(problem) @ U
    G_rom = C @ np.linalg.solve(K_r, B)
    scale = np.abs(G_full).max() or 1.0
    static_error = float(np.abs(G_rom - G_full).max() / scale)
    f_rom = np.sqrt(np.clip(sla.eigh(K_r, rom.M, eigvals_only=True), 0, None)) / (2 * np.pi)
    # below the cutoff (or the highest kept fixed-interface mode / MODE_BAND; Guyan: the first three)
    kept = rom.info["fixed_interface_frequencies_hz"]
    limit = cutoff_hz or (kept[-1] / MODE_BAND if kept else None)
    n_check = int(np.count_nonzero(f_rom <= limit)) if limit else 3
    n_check = max(1, min(n_check, len(f_rom), n_q - 2, 40))
    w2, _ = modes(K_full, problem.M_red, n_check + 1, factor)
    f_full = np.sqrt(np.clip(w2, 0, None)) / (2 * np.pi)
    table = [{"mode": k + 1, "full_hz": float(f_full[k]), "rom_hz": float(f_rom[k]),
              "relative_error": float(f_rom[k] / f_full[k] - 1)} for k in range(n_check)]
    missed = next((row["mode"] for row in table if row["relative_error"] > FREQUENCY_TOLERANCE), None)
    return {"static_gain_relative_error": static_error, "frequencies": table,
            "first_mode_outside_tolerance": missed, "frequency_tolerance": FREQUENCY_TOLERANCE}


def _output_rows_q(problem):
    """Every reference DOF and sensor as rows over the constrained DOFs q (u_full = T q)."""
    import scipy.sparse as sp
    nd = problem.dofmap.n_node_dofs
    T = problem.dofmap.T.tocsr()
    rows = [T[full] for ref in problem.references for full in ref.dofs(nd)]
    S = problem.sensor_rows()
    if len(S):
        rows.append(sp.csr_matrix(S) @ T)
    return sp.vstack(rows).tocsr()
