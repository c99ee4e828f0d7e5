"""``flexdesign rom``: a description file -> a Guyan or Craig-Bampton reduced model, checked.

``cutoff = F`` (``--cutoff-hz F``) keeps the fixed-interface modes below 2 F (see ``MODE_BAND``).  A stage
solved from superelements is reduced from its assembled parts (:func:`reduce_stage`).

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

from ..errors import InputError
from ..fe.problem import REFINE_FOR_REDUCTION
from ..fe.reduction import craig_bampton
from ..fe.substructure import AssembledStage
from ..inputs import DOF_NAMES
from ..inputs.rom import RomOptions
from ..inputs.rom import options as rom_options
from ..inputs.schema import refuse
from .model import ReducedModel

FREQUENCY_TOLERANCE = 0.005  # CB frequencies below the cutoff within 0.5 % of the full model's
# cutoff F keeps the fixed-interface modes below MODE_BAND x F: modes of the assembled model near F
# draw on fixed-interface modes above it (measured: a 200 x 10 x 2 mm strip, cutoff 3 kHz, modes kept
# only below 3 kHz: its 1.49 kHz mode 9.7 % high; kept below 6 kHz: every mode below 3 kHz within 0.5 %)
MODE_BAND = 2.0


def build_rom(spec, options: RomOptions | dict | None = None, full: bool = False, cache=None,
              **keywords) -> ReducedModel:
    """The ROM of a description: its system (a stage: from superelements unless ``full``; else meshed and
    factorised with the ports held, as ``analyze`` does) reduced by :func:`reduce`.  ``options``:
    :class:`~flexdesign.inputs.rom.RomOptions`, or its keys as a dict or keywords (``cutoff = "600 Hz"``)."""
    from ..analysis.system import build_system

    t0 = time.perf_counter()
    options = _options(options, keywords)
    system, facts = build_system(spec, {}, REFINE_FOR_REDUCTION, "full" if full else None, 6, cache=cache)
    try:
        rom = reduce(system, options, facts.stage, name=spec.name)
    finally:
        system.release()
    rom.info["seconds"] = time.perf_counter() - t0
    return rom


def _options(options, keywords) -> RomOptions:
    if isinstance(options, RomOptions) and not keywords:
        return options
    return rom_options({**(options or {}), **keywords})


def reduce(system, options: RomOptions, stage=None, name: str = "rom") -> ReducedModel:
    """The ROM of an analysed system: a monolithic model (:func:`reduce_problem`) or a stage assembled from
    superelements (:func:`reduce_stage`); ``stage`` (a :class:`~flexdesign.geometry.model.Stage`) adds the
    sensor layout a controller decouples with."""
    if isinstance(system, AssembledStage):
        return reduce_stage(system, options, stage, name)
    return reduce_problem(system, options, stage, name)


def reduce_problem(problem, options: RomOptions | None = None, stage=None, name: str = "rom") -> ReducedModel:
    """The monolithic model's ROM (see the module text); ``problem`` built with REFINE_FOR_REDUCTION."""
    t0 = time.perf_counter()
    o = options or RomOptions(modes=10)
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

    cutoff_w2 = None if o.cutoff is None else (2 * np.pi * MODE_BAND * o.cutoff) ** 2
    red = craig_bampton(problem.K_red, problem.M_red, C_interface, n_modes=o.modes or 0, cutoff_omega2=cutoff_w2,
                        solve=problem.factor.solve, KinvCt=KinvCt)
    if o.cutoff is not None and o.method == "cb" and (
            len(red.mode_omega2) == 0 or red.mode_omega2[0] > (2 * np.pi * MODE_BAND * o.cutoff) ** 2):
        first = np.sqrt(craig_bampton(problem.K_red, problem.M_red, C_interface, n_modes=1,
                                      solve=problem.factor.solve, KinvCt=KinvCt).mode_omega2[0]) / (2 * np.pi)
        _below_first_mode(o.cutoff, first)

    # the held ports' static modes (every reference DOF held): full fields h_p = g_p + T q_p; a port driven
    # through its drive's series spring is already an interface DOF (its reference's x, the spring in K)
    held = problem.held_ports
    if held and problem.series:
        raise InputError(f"rom: ports {', '.join(p.name for p in held)} are held on their push axis and "
                         f"{', '.join(problem.series)} driven through a series spring; give every port a drive "
                         "([actuator] type) or none")
    ports_part = _PortModes(problem, red, C_interface) if held else None
    O_full = _output_rows_full(problem)
    if ports_part:
        K_r, M_r, C = ports_part.blocks(red, O_full)
        names = [f"{p.reference}.x" for p in held] + names
    else:
        K_r, M_r, C = red.K.copy(), red.M.copy(), np.asarray((O_full @ T) @ red.T)
    B, input_names = _inputs(K_r, names, ports, o, problem.series)
    rom = _model(K_r, M_r, B, C, input_names, names, problem, o, stage, name,
                 red_info={"modes_kept": int(len(red.mode_omega2)), "full_dofs": int(dm.n_free + len(held)),
                           "fixed_interface_frequencies_hz": (np.sqrt(red.mode_omega2) / (2 * np.pi)).tolist()},
                 series=problem.series)
    rom.info["checks"] = _checks(problem, rom, KinvCt, ports_part, B, K_r, o, O_full)
    rom.info["seconds"] = time.perf_counter() - t0
    rom.expansion = (problem, red)
    rom.reference = _ProblemReference(problem, ports_part, C_interface, O_full, B, o)
    return rom


def reduce_stage(stage_system, options: RomOptions | None = None, stage=None, name: str = "rom") -> ReducedModel:
    """A stage assembled from superelements is already in Craig-Bampton form over [its points' DOFs, the parts'
    fixed-interface modes] (with every point held, the parts' interiors vibrate on their own: the stage's
    fixed-interface modes are the parts'); its ROM keeps the points' free DOFs and ports and the part modes
    the options ask for, and is checked against the assembled system with every part mode."""
    t0 = time.perf_counter()
    o = options or RomOptions(modes=10)
    s = stage_system
    n_points = 6 * len(s.references)
    ports = s.ports
    # held ports' DOFs in front (released here); a sprung port's x is already a free point DOF
    port_dofs = [s.port_dof(p) for p in s.held_ports]
    interface = port_dofs + [d for d in range(n_points) if not s.prescribed[d]]
    names = [f"{p.reference}.x" for p in s.held_ports] + [f"{s.references[d // 6].name}.{DOF_NAMES[d % 6]}"
                                                           for d in range(n_points) if not s.prescribed[d]]
    modal = np.arange(n_points, s.n)
    w2 = np.diag(s.K)[modal]
    order = modal[np.argsort(w2)]
    if o.method == "guyan":
        keep = order[:0]
    elif o.cutoff is not None:
        keep = order[np.sort(w2)[:len(order)] <= (2 * np.pi * MODE_BAND * o.cutoff) ** 2]
        if len(order) and np.sort(w2)[0] > (2 * np.pi * MODE_BAND * o.cutoff) ** 2:
            _below_first_mode(o.cutoff, float(np.sqrt(np.sort(w2)[0]) / (2 * np.pi)))
    else:
        if o.modes > len(order):
            raise InputError(f"rom.modes: the stage's parts keep {len(order)} fixed-interface modes; ask for at most "
                             f"{len(order)} (or keep more per part)")
        keep = order[:o.modes]
    coords = np.array(interface + sorted(keep.tolist()), int)
    K_r, M_r = s.K[np.ix_(coords, coords)].copy(), s.M[np.ix_(coords, coords)].copy()
    outputs = _stage_outputs(s)
    C = outputs[:, coords]
    B, input_names = _inputs(K_r, names, ports, o, s.series)
    rom = _model(K_r, M_r, B, C, input_names, names, s, o, stage, name,
                 red_info={"modes_kept": int(len(keep)), "full_dofs": int(len(s.free) + len(port_dofs)),
                           "fixed_interface_frequencies_hz": sorted((np.sqrt(np.diag(s.K)[keep]) / (2 * np.pi)).tolist()),
                           "from": "the stage's superelements (every part mode, ports released)"},
                 series=s.series)
    rom.info["checks"] = _stage_checks(s, rom, coords, port_dofs, B, K_r, o, outputs)
    rom.info["seconds"] = time.perf_counter() - t0
    rom.reference = _StageReference(s, port_dofs, coords, B, o, outputs)
    return rom


def _damped(K, M, omega: float, o: RomOptions):
    """The dynamic stiffness of the model a ROM is checked against: with the ROM's Rayleigh damping exactly;
    with modal damping (which the full model has no matrix for) undamped, compared away from resonances."""
    if o.rayleigh is not None:
        alpha, beta = o.rayleigh
        return K * (1 + 1j * omega * beta) + M * (1j * omega * alpha - omega**2)
    return K - omega**2 * M


class _ProblemReference:
    """The full FE model's harmonic response at the ROM's inputs and outputs (ports released, the actuators'
    springs on them), one complex sparse factorisation per frequency."""

    def __init__(self, problem, ports_part, C_interface, O_full, B, o):
        self.problem, self.ports_part, self.C_interface, self.O_full, self.B, self.o = \
            problem, ports_part, C_interface, O_full, B, o
        self.label = "the full FE model (ports released" + ("" if o.rayleigh else ", undamped") + ")"

    def __call__(self, omegas) -> np.ndarray:
        p, o = self.problem, self.o
        T = p.dofmap.T
        if self.ports_part:
            n_p = self.ports_part.G.shape[1]
            springs = np.full(n_p, (o.actuator_stiffness or 0.0) if o.inputs == "displacement" else 0.0)
            K, M, _ = self.ports_part.released(p, springs)
            loads = np.zeros((K.shape[0], n_p))
            loads[p.K_red.shape[0] + np.arange(n_p), np.arange(n_p)] = self.B[:n_p].diagonal() if o.inputs == "force" \
                else springs
            rows = sp.hstack([self.O_full @ T, sp.csr_matrix(self.O_full @ self.ports_part.G)]).tocsr()
        else:  # loads at the interface DOFs (B's rows over the interface; ports driven through their springs)
            K, M = p.K_red, p.M_red
            n_b = self.C_interface.shape[0]
            loads, rows = self.C_interface.T @ self.B[:n_b], (self.O_full @ T).tocsr()
        out = []
        for w in omegas:
            lu = spla.splu(sp.csc_matrix(_damped(K, M, w, o), dtype=complex))
            out.append(rows @ lu.solve(loads.astype(complex)))
        return np.stack(out, axis=-1)


class _StageReference:
    """The assembled superelement stage with every part mode (ports released, springs on), dense."""

    def __init__(self, s, port_dofs, coords, B, o, outputs):
        self.o = o
        self.label = "the stage from superelements, every part mode" + ("" if o.rayleigh else ", undamped")
        n_p = len(port_dofs)
        self.springs = np.full(n_p, (o.actuator_stiffness or 0.0) if o.inputs == "displacement" else 0.0)
        self.free = np.union1d(s.free, port_dofs).astype(int)
        where = [int(np.flatnonzero(self.free == d)[0]) for d in port_dofs]
        self.K = s.K[np.ix_(self.free, self.free)].copy()
        self.K[where, where] += self.springs
        self.M = s.M[np.ix_(self.free, self.free)]
        self.loads = _stage_loads(self.free, coords, B)
        self.rows = outputs[:, self.free]

    def __call__(self, omegas) -> np.ndarray:
        return np.stack([self.rows @ np.linalg.solve(_damped(self.K, self.M, w, self.o), self.loads.astype(complex))
                         for w in omegas], axis=-1)


def _below_first_mode(cutoff, first):
    raise InputError(f"rom.cutoff: {cutoff:g} Hz is below the first fixed-interface mode ({first:.6g} Hz) by more "
                     f"than the band a Craig-Bampton ROM keeps ({MODE_BAND:g}x the cutoff): no mode would be kept; "
                     "raise it or use method guyan")


def _stage_loads(free, coords, B) -> np.ndarray:
    """The ROM's inputs as loads on the assembled stage's free DOFs (``free`` includes the held ports'): B's
    rows are over the ROM's coordinates ``coords`` (stage DOFs), zero on the modal ones."""
    position = {int(d): k for k, d in enumerate(free)}
    loads = np.zeros((len(free), B.shape[1]))
    for i, d in enumerate(coords):
        if int(d) in position:
            loads[position[int(d)]] += B[i]
    return loads


def _stage_outputs(s) -> np.ndarray:
    """Every point's six DOFs and every sensor, as rows over the assembled stage's coordinates."""
    rows = np.zeros((6 * len(s.references), s.n))
    rows[np.arange(6 * len(s.references)), np.arange(6 * len(s.references))] = 1.0
    S = s.sensor_rows()
    return np.vstack([rows, S]) if len(S) else rows


def _inputs(K_r, names, ports, o: RomOptions, series: dict | None = None):
    """(B, input names): the ports' forces, or their actuators' displacements through a spring in series;
    with no ports, a force or moment at every interface DOF.  A held port (the first coordinates, in order)
    takes ``rom.actuator_stiffness`` as its series spring (added to K_r here); a port whose drive gives the
    series spring (``series``: port name -> N/m, already in K) is driven at its reference's x."""
    nr, series = K_r.shape[0], series or {}
    if ports:
        if series and o.actuator_stiffness:
            refuse("rom.actuator_stiffness", "the description's drives give each port its series stiffness "
                   "([actuator] or [[port]].actuator); leave it out", "no value with drives")
        if not series and o.inputs == "displacement" and not o.actuator_stiffness:
            refuse("rom.actuator_stiffness", "missing (displacement inputs drive the ports through the actuator's "
                   "stiffness; or declare the drive: [actuator] type)", "a stiffness > 0 N/m")
        B, held = np.zeros((nr, len(ports))), 0
        for j, p in enumerate(ports):
            if p.name in series:
                B[names.index(f"{p.reference}.x"), j] = 1.0 if o.inputs == "force" else series[p.name]
                continue
            if o.inputs == "force":
                B[held, j] = 1.0
            else:
                K_r[held, held] += o.actuator_stiffness
                B[held, j] = o.actuator_stiffness
            held += 1
        return B, [f"{p.name}.{'force' if o.inputs == 'force' else 'displacement'}" for p in ports]
    if o.inputs == "displacement":
        raise InputError("rom.inputs: displacement inputs drive [[port]]s, and the model has none")
    return np.eye(nr)[:, :len(names)], [f"{n}.{'force' if n.split('.')[-1] in ('x', 'y', 'z') else 'moment'}"
                                         for n in names]


def _model(K_r, M_r, B, C, input_names, names, system, o: RomOptions, stage, name, red_info,
           series=None) -> ReducedModel:
    if o.rayleigh is not None:
        alpha, beta = o.rayleigh
        Dm = alpha * M_r + beta * K_r
    else:  # modal damping on the ROM's own modes
        w2, V = sla.eigh(K_r, M_r)
        MV = M_r @ V
        Dm = MV @ np.diag(2 * o.damping * np.sqrt(np.clip(w2, 0, None))) @ MV.T
    frames = system.references
    output_names = [f"{ref.name}.{d}" for ref in frames for d in DOF_NAMES] + [s.name for s in system.sensors]
    units = {"inputs": "N (force), N*m (moment), m (displacement)", "outputs": "m (x y z, sensors), rad (rx ry rz)",
             "time": "s", "M": "kg, kg*m^2 (interface), 1 (modal)", "K": "N/m, N*m/rad", "frequency": "Hz"}
    info = {"name": name, "method": o.method, **red_info,
            "damping_ratio": None if o.rayleigh else o.damping, "rayleigh_alpha_beta": o.rayleigh, "inputs": o.inputs,
            "actuator_stiffness_n_per_m": _series_stiffness(system, series) or o.actuator_stiffness, "cutoff_hz": o.cutoff}
    if series:
        from ..fe.ports import describe
        info["drives"] = {p: describe(system.drives.get(p)) for p in series}
    if stage is not None and len(system.sensors) >= len(stage.motion.working):
        from ..analysis.stage import sensor_to_pose
        info["M_S2P"] = sensor_to_pose(system, stage).tolist()
        info["pose_outputs"] = [f"{stage.platform}.{DOF_NAMES[d]}" for d in stage.motion.working]
        info["sensor_outputs"] = [s.name for s in system.sensors]
    return ReducedModel(M=M_r, K=K_r, Dm=Dm, B_force=B, C_disp=C, input_names=input_names, output_names=output_names,
                        interface_names=names, origins=np.array([np.asarray(r.position) for r in frames]),
                        axes=np.array([r.to_local[:3, :3] for r in frames]), frame_names=[r.name for r in frames],
                        units=units, info=info)


def _series_stiffness(system, series):
    """The ports' series springs from their drives (N/m): one number when they are equal, else per port."""
    if not series:
        return None
    values = [float(series[p.name]) for p in system.ports if p.name in series]
    return values[0] if len(set(values)) == 1 else values


def _stage_checks(s, rom, coords, port_dofs, B, K_r, o: RomOptions, outputs) -> dict:
    """Static gain and frequencies of the ROM against the assembled stage with every part mode (ports
    released, the actuators' springs on them)."""
    n_p = len(port_dofs)
    springs = np.full(n_p, (o.actuator_stiffness or 0.0) if o.inputs == "displacement" else 0.0)
    free = np.union1d(s.free, port_dofs).astype(int)
    K = s.K[np.ix_(free, free)].copy()
    M = s.M[np.ix_(free, free)]
    where = [int(np.flatnonzero(free == d)[0]) for d in port_dofs]
    K[where, where] += springs
    loads = _stage_loads(free, coords, B)
    G_full = outputs[:, free] @ np.linalg.solve(K, loads)
    G_rom = rom.C_disp @ np.linalg.solve(K_r, B)
    scale = np.abs(G_full).max() or 1.0
    f_rom = np.sqrt(np.clip(sla.eigh(K_r, rom.M, eigvals_only=True), 0, None)) / (2 * np.pi)
    f_full = np.sqrt(np.clip(sla.eigh(K, M, eigvals_only=True), 0, None)) / (2 * np.pi)
    kept = rom.info["fixed_interface_frequencies_hz"]
    limit = o.cutoff or (kept[-1] / MODE_BAND if kept else None)
    n_check = int(np.count_nonzero(f_rom <= limit)) if limit else 3
    n_check = max(1, min(n_check, len(f_rom), len(f_full), 40))
    table = [{"mode": k + 1, "full_hz": float(f_full[k]), "rom_hz": float(f_rom[k]),
              "relative_error": float(f_rom[k] / f_full[k] - 1)} for k in range(n_check)]
    missed = next((row["mode"] for row in table if row["relative_error"] > FREQUENCY_TOLERANCE), None)
    return {"static_gain_relative_error": float(np.abs(G_rom - G_full).max() / scale), "frequencies": table,
            "first_mode_outside_tolerance": missed, "frequency_tolerance": FREQUENCY_TOLERANCE,
            "against": "the stage assembled from superelements with every part mode"}


class _PortModes:
    """The ports' DOFs on top of the held model: unit fields g_p, couplings T^T K g_p, static modes."""

    def __init__(self, problem, red, C_interface):
        dm, K, M = problem.dofmap, problem.K, problem.M
        self.K_red, self.M_red = problem.K_red, problem.M_red
        self.T = dm.T.tocsr()
        fields = problem.port_unit_fields
        self.G = np.column_stack([fields[p.name] for p in problem.held_ports])  # (n_full, n_p)
        self.KG, self.MG = np.asarray(K @ self.G), np.asarray(M @ self.G)
        self.TKG, self.TMG = np.asarray(self.T.T @ self.KG), np.asarray(self.T.T @ self.MG)
        # K_red^-1 T^T K g: minus each port's response with the references free (shared with analyze)
        self.W = -np.column_stack([problem.port_interior_response(p) for p in problem.held_ports])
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


def _checks(problem, rom, KinvCt, ports_part, B, K_r, o: RomOptions, O_full):
    """Static gain and frequencies of the ROM against the full model (ports released, springs on)."""
    from ..fe.solvers import modes
    T = problem.dofmap.T
    n_p = len(problem.held_ports)
    G_rom = rom.C_disp @ np.linalg.solve(K_r, B)
    if ports_part:
        springs = np.full(n_p, (o.actuator_stiffness or 0.0) if o.inputs == "displacement" else 0.0)
        # full static response to port loads: ports free, references free (the analyze model's port stiffness)
        U_ports = ports_part.G - T @ ports_part.W  # unit port displacement, everything else free
        K_ports = ports_part.port_stiffness(springs)
        loads = B[:n_p] if o.inputs == "force" else np.diag(springs)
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
    limit = o.cutoff or (kept[-1] / MODE_BAND if kept else None)
    n_check = int(np.count_nonzero(f_rom <= limit)) if limit else 3
    n_check = max(1, min(n_check, len(f_rom), K_check.shape[0] - 2, 40))
    w2, _ = modes(K_check, M_check, n_check + 1, inverse)
    f_full = np.sqrt(np.clip(w2, 0, None)) / (2 * np.pi)
    table = [{"mode": k + 1, "full_hz": float(f_full[k]), "rom_hz": float(f_rom[k]),
              "relative_error": float(f_rom[k] / f_full[k] - 1)} for k in range(n_check)]
    missed = next((row["mode"] for row in table if row["relative_error"] > FREQUENCY_TOLERANCE), None)
    return {"static_gain_relative_error": static_error, "frequencies": table,
            "first_mode_outside_tolerance": missed, "frequency_tolerance": FREQUENCY_TOLERANCE,
            "against": "the full FE model (ports released)"}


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
