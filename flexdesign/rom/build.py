"""``flexdesign rom``: a description file -> a Guyan or Craig-Bampton reduced model, checked.

``--cutoff-hz F`` keeps the fixed-interface modes below 2 F (see ``MODE_BAND``).

The reduction runs on the model exactly as ``analyze`` solves it - actuator ports held - so one
factorisation serves both (:func:`reduce_problem` takes ``analyze``'s problem).  Coordinates:

* each actuator port's displacement (its reference's local x): the port's static mode, the least-
  energy field with the port at 1 and every other interface DOF at 0;
* every reference point's free DOFs (in its own axes; rigid points' DOFs, or averaging points'
  least-squares fits): the Craig-Bampton constraint modes with the ports held;
* the fixed-interface modes (ports and references held).

This is the Craig-Bampton basis of the model with its ports released, built without factorising
that model.  Inputs: the ports' forces (N), or with ``inputs = "displacement"`` the actuators'
displacements through a stiff spring in series (``actuator_stiffness``, N/m: a real actuator is
not an ideal displacement); with no ports, a force or moment at every interface DOF.  Outputs:
every reference's six DOFs and every sensor (m, rad); a stage also carries its ``M_S2P``.

Checks (in ``info["checks"]``): the ROM's static gain against the full FE solve, and its
frequencies against the full model's modes (ports released, actuator springs on): that model's
inverse is the held model's factorisation plus a Schur complement on the port DOFs.
"""

from __future__ import annotations

import time

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .. import geometry
from ..errors import InputError
from ..fe.constraints import DOF_NAMES
from ..fe.problem import REFINE_FOR_REDUCTION, Problem
from .model import ReducedModel
from .reduction import craig_bampton

FREQUENCY_TOLERANCE = 0.005  # CB frequencies below the cutoff within 0.5 % of the full model's
# --cutoff-hz F keeps the fixed-interface modes below MODE_BAND x F: modes of the assembled model near F
# draw on fixed-interface modes above it (measured: a 200 x 10 x 2 mm strip, cutoff 3 kHz, modes kept
# only below 3 kHz: its 1.49 kHz mode 9.7 % high; kept below 6 kHz: every mode below 3 kHz within 0.5 %)
MODE_BAND = 2.0


def build_rom(spec, **options) -> ReducedModel:
    """Mesh and factorise ``spec`` (ports held, as ``analyze`` does) and reduce it: :func:`reduce_problem`."""
    t0 = time.perf_counter()
    model = geometry.build(spec)
    problem = Problem.build(model, spec, refine=REFINE_FOR_REDUCTION)
    rom = reduce_problem(problem, name=spec.name, **options)
    rom.info["seconds"] = time.perf_counter() - t0
    return rom


def reduce_problem(problem, method: str = "cb", n_modes: int | None = None, cutoff_hz: float | None = None,
                   damping: float = 0.02, inputs: str = "force", actuator_stiffness: float | None = None,
                   rayleigh: tuple[float, float] | None = None, name: str = "rom") -> ReducedModel:
    """``damping``: modal damping ratio of every ROM mode; ``rayleigh`` = (alpha 1/s, beta s) instead:
    D = alpha M + beta K, which the reduction carries over exactly (T^T D T = alpha M_r + beta K_r)."""
    t0 = time.perf_counter()
    n_modes, cutoff_hz = _checked_options(method, n_modes, cutoff_hz, damping, inputs, actuator_stiffness)
    if problem.refine < REFINE_FOR_REDUCTION:
        raise InputError("rom: the problem was solved without the refinement a reduced model needs; build it "
                         "with Problem.build(..., refine=REFINE_FOR_REDUCTION) (analyze(..., refine=...))")
    dm = problem.dofmap
    nd = dm.n_node_dofs
    T = dm.T.tocsr()

    # interface: every reference's free DOFs as rows over q (u_full = T q): a rigid point's DOF is a
    # DOF of q (a unit row), an averaging point's is its least-squares fit of the region's nodes
    rows, names, responses = [], [], []
    for ref in problem.references:
        for k, full in enumerate(ref.dofs(nd)):
            if not dm.prescribed[full]:
                rows.append(T[full])
                names.append(f"{ref.name}.{DOF_NAMES[k]}")
                responses.append(problem.unit_load_response(ref)[:, k])  # K^-1 C^T, shared with analyze
    ports = problem.ports
    if not rows:
        raise InputError("rom: the model has no interface; add a [[reference]] (a model with ports needs one "
                         "besides them: an output to watch)")
    C_interface = sp.vstack(rows).toarray()
    KinvCt = np.column_stack(responses)

    cutoff_w2 = None if cutoff_hz is None else (2 * np.pi * MODE_BAND * cutoff_hz) ** 2
    red = craig_bampton(problem.K_red, problem.M_red, C_interface, n_modes=n_modes or 0, cutoff_omega2=cutoff_w2,
                        solve=problem.factor.solve, KinvCt=KinvCt)
    if cutoff_hz is not None and method == "cb" and (
            len(red.mode_omega2) == 0 or red.mode_omega2[0] > (2 * np.pi * cutoff_hz) ** 2):
        first = np.sqrt(craig_bampton(problem.K_red, problem.M_red, C_interface, n_modes=1,
                                      solve=problem.factor.solve, KinvCt=KinvCt).mode_omega2[0]) / (2 * np.pi)
        raise InputError(f"--cutoff-hz: {cutoff_hz:g} Hz is below the first fixed-interface mode ({first:.6g} Hz); "
                         "raise it or use --method guyan")

    # the ports' static modes (every reference DOF held): full fields h_p = g_p + T q_p
    ports_part = _PortModes(problem, red, C_interface) if ports else None
    O_full = _output_rows_full(problem)
    if ports_part:
        K_r, M_r, C = ports_part.blocks(red, O_full)
        names = [f"{p.reference}.x" for p in ports] + names
    else:
        K_r, M_r, C = red.K.copy(), red.M.copy(), np.asarray((O_full @ T) @ red.T)
    nr = K_r.shape[0]

    # inputs
    if ports:
        input_names = [f"{p.name}.{'force' if inputs == 'force' else 'displacement'}" for p in ports]
        B = np.zeros((nr, len(ports)))
        for j in range(len(ports)):
            if inputs == "force":
                B[j, j] = 1.0
            else:
                K_r[j, j] += actuator_stiffness
                B[j, j] = actuator_stiffness
    else:
        if inputs == "displacement":
            raise InputError("--inputs displacement: the model has no [[port]] to drive")
        input_names = [f"{n}.{'force' if n.split('.')[-1] in ('x', 'y', 'z') else 'moment'}" for n in names]
        B = np.eye(nr)[:, : len(names)]
    output_names = [f"{ref.name}.{d}" for ref in problem.references for d in DOF_NAMES]
    output_names += [s.name for s in problem.sensors]

    if rayleigh is not None:
        alpha, beta = rayleigh
        if alpha < 0 or beta < 0:
            raise InputError(f"--rayleigh: alpha and beta must be >= 0, got {alpha:g}, {beta:g}")
        Dm = alpha * M_r + beta * K_r
    else:  # modal damping on the ROM's own modes
        w2, V = sla.eigh(K_r, M_r)
        MV = M_r @ V
        Dm = MV @ np.diag(2 * damping * np.sqrt(np.clip(w2, 0, None))) @ MV.T

    frames = problem.references
    units = {"inputs": "N (force), N*m (moment), m (displacement)", "outputs": "m (x y z, sensors), rad (rx ry rz)",
             "time": "s", "M": "kg, kg*m^2 (interface), 1 (modal)", "K": "N/m, N*m/rad", "frequency": "Hz"}
    info = {"name": name, "method": method,
            "modes_kept": int(len(red.mode_omega2)),
            "fixed_interface_frequencies_hz": (np.sqrt(red.mode_omega2) / (2 * np.pi)).tolist(),
            "damping_ratio": None if rayleigh else damping, "rayleigh_alpha_beta": rayleigh, "inputs": inputs,
            "actuator_stiffness_n_per_m": actuator_stiffness, "full_dofs": int(dm.n_free + len(ports)),
            "cutoff_hz": cutoff_hz}
    stage_info = getattr(problem.model, "stage", None)
    if stage_info and len(problem.sensors) >= len(stage_info["working"]):
        from ..analysis.stage import sensor_to_pose
        info["M_S2P"] = sensor_to_pose(problem, stage_info).tolist()
        info["pose_outputs"] = [f"{stage_info['platform']}.{DOF_NAMES[d]}" for d in stage_info["working"]]
        info["sensor_outputs"] = [s.name for s in problem.sensors]
    rom = ReducedModel(
        M=M_r, K=K_r, Dm=Dm, B_force=B, C_disp=C, input_names=input_names, output_names=output_names,
        interface_names=names, origins=np.array([r.position for r in frames]),
        axes=np.array([r.to_local[:3, :3] for r in frames]), frame_names=[r.name for r in frames], units=units,
        info=info)
    rom.info["checks"] = _checks(problem, rom, KinvCt, ports_part, B, K_r, inputs, actuator_stiffness, cutoff_hz,
                                 O_full)
    rom.info["seconds"] = time.perf_counter() - t0
    rom.expansion = (problem, red)
    return rom


def _checked_options(method, n_modes, cutoff_hz, damping, inputs, actuator_stiffness):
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
    return n_modes, cutoff_hz


class _PortModes:
    """The ports' DOFs on top of the held model: unit fields g_p, couplings T^T K g_p, static modes."""

    def __init__(self, problem, red, C_interface):
        dm, K, M = problem.dofmap, problem.K, problem.M
        self.K_red, self.M_red = problem.K_red, problem.M_red
        self.T = dm.T.tocsr()
        fields = problem.port_unit_fields
        self.G = np.column_stack([fields[p.name] for p in problem.ports])  # (n_full, n_p)
        self.KG, self.MG = np.asarray(K @ self.G), np.asarray(M @ self.G)
        self.TKG, self.TMG = np.asarray(self.T.T @ self.KG), np.asarray(self.T.T @ self.MG)
        # K_red^-1 T^T K g: minus each port's response with the references free (shared with analyze)
        self.W = -np.column_stack([problem.port_interior_response(p) for p in problem.ports])
        self.GKG, self.GMG = self.G.T @ self.KG, self.G.T @ self.MG
        # with every reference DOF held too: q_p = -W + Psi (C W)
        self.Q = -self.W + red.T[:, : red.n_boundary] @ (C_interface @ self.W)

    def blocks(self, red, O_full):
        """K, M, C of the coordinates [ports, red's] (the full fields h_p = G + T Q, then red.T over q)."""
        Q, R = self.Q, red.T
        # h^T K h = G^T K G + 2 sym(G^T K T Q) + Q^T K_red Q, with K_red Q = -T^T K G + C^T lambda
        KQ, MQ = np.asarray(self.K_red @ Q), np.asarray(self.M_red @ Q)
        K_pp = self.GKG + self.TKG.T @ Q + Q.T @ self.TKG + Q.T @ KQ
        K_pr = (self.TKG + KQ).T @ R
        M_pp = self.GMG + self.TMG.T @ Q + Q.T @ self.TMG + Q.T @ MQ
        M_pr = (self.TMG + MQ).T @ R
        K_r = np.block([[K_pp, K_pr], [K_pr.T, red.K]])
        M_r = np.block([[M_pp, M_pr], [M_pr.T, red.M]])
        OT = O_full @ self.T
        C = np.hstack([np.asarray(O_full @ self.G + OT @ Q), np.asarray(OT @ R)])
        return 0.5 * (K_r + K_r.T), 0.5 * (M_r + M_r.T), C

    def port_stiffness(self, springs):
        """Force per unit displacement at the ports, every other DOF free (springs on the ports, N/m)."""
        K = self.GKG - self.TKG.T @ self.W + np.diag(springs)
        K = 0.5 * (K + K.T)
        if np.any(np.linalg.eigvalsh(K) <= 0):
            raise InputError("rom: a released port leaves a mechanism (nothing but the actuator holds it); "
                             "use --inputs displacement with the actuator's stiffness")
        return K

    def released(self, problem, springs):
        """(K, M, inverse operator) of the model with its ports free and ``springs`` (N/m) on them."""
        n_q, n_p = problem.K_red.shape[0], self.G.shape[1]
        K_pp = self.GKG + np.diag(springs)
        schur = np.linalg.inv(self.port_stiffness(springs))
        K = sp.bmat([[problem.K_red, sp.csr_matrix(self.TKG)], [sp.csr_matrix(self.TKG.T), sp.csr_matrix(K_pp)]],
                    format="csr")
        M = sp.bmat([[problem.M_red, sp.csr_matrix(self.TMG)], [sp.csr_matrix(self.TMG.T), sp.csr_matrix(self.GMG)]],
                    format="csr")

        def inverse(x):  # [K_red, b; b^T, K_pp]^-1 by the held factor and a Schur complement on the ports
            x = np.asarray(x).ravel()
            y = schur @ (x[n_q:] - self.W.T @ x[:n_q])
            q = problem.factor.solve(x[:n_q]) - self.W @ y
            return np.concatenate([q, y])

        return K, M, spla.LinearOperator((n_q + n_p,) * 2, matvec=inverse, dtype=float)


def _checks(problem, rom, KinvCt, ports_part, B, K_r, inputs, actuator_stiffness, cutoff_hz, O_full):
    """Static gain and frequencies of the ROM against the full model (ports released, springs on)."""
    from ..fe.solvers import modes
    T = problem.dofmap.T
    n_p = len(problem.ports)
    G_rom = rom.C_disp @ np.linalg.solve(K_r, B)
    if ports_part:
        springs = np.full(n_p, actuator_stiffness if inputs == "displacement" else 0.0)
        # full static response to port loads: ports free, references free (the analyze model's port stiffness)
        U_ports = ports_part.G - T @ ports_part.W  # unit port displacement, everything else free
        K_ports = ports_part.port_stiffness(springs)
        loads = B[:n_p] if inputs == "force" else np.diag(springs)
        G_full = O_full @ (U_ports @ np.linalg.solve(K_ports, loads))
        K_check, M_check, inverse = ports_part.released(problem, springs)
    else:  # a load on each interface DOF: the interface's own unit-load responses K^-1 C^T
        G_full = O_full @ (T @ (KinvCt @ B[: KinvCt.shape[1]]))
        K_check, M_check, inverse = problem.K_red, problem.M_red, problem.factor.operator()
    scale = np.abs(G_full).max() or 1.0
    static_error = float(np.abs(G_rom - G_full).max() / scale)
    f_rom = np.sqrt(np.clip(sla.eigh(K_r, rom.M, eigvals_only=True), 0, None)) / (2 * np.pi)
    # below the cutoff (or the highest kept fixed-interface mode / MODE_BAND; Guyan: the first three)
    kept = rom.info["fixed_interface_frequencies_hz"]
    limit = cutoff_hz or (kept[-1] / MODE_BAND if kept else None)
    n_check = int(np.count_nonzero(f_rom <= limit)) if limit else 3
    n_check = max(1, min(n_check, len(f_rom), K_check.shape[0] - 2, 40))
    w2, _ = modes(K_check, M_check, n_check + 1, inverse)
    f_full = np.sqrt(np.clip(w2, 0, None)) / (2 * np.pi)
    table = [{"mode": k + 1, "full_hz": float(f_full[k]), "rom_hz": float(f_rom[k]),
              "relative_error": float(f_rom[k] / f_full[k] - 1)} for k in range(n_check)]
    missed = next((row["mode"] for row in table if row["relative_error"] > FREQUENCY_TOLERANCE), None)
    return {"static_gain_relative_error": static_error, "frequencies": table,
            "first_mode_outside_tolerance": missed, "frequency_tolerance": FREQUENCY_TOLERANCE}


def _output_rows_full(problem):
    """Every reference DOF and sensor as rows over the full DOF vector."""
    n_full = problem.dofmap.n_full
    nd = problem.dofmap.n_node_dofs
    idx = np.concatenate([ref.dofs(nd) for ref in problem.references])
    rows = sp.csr_matrix((np.ones(len(idx)), (np.arange(len(idx)), idx)), shape=(len(idx), n_full))
    S = problem.sensor_rows()
    if len(S):
        rows = sp.vstack([rows, sp.csr_matrix(S)])
    return rows.tocsr()
