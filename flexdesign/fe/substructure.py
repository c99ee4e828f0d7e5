"""Component mode synthesis: parts reduced to superelements, and a stage assembled from them.

A :class:`Superelement` is one part (a :class:`~flexdesign.fe.problem.Problem` whose references are its
interfaces, each a rigid 6-DOF point, all free) reduced by Craig-Bampton: its interface DOFs (the static
constraint modes K^-1 C^T S^-1: exact for any load at the interfaces) and its lowest fixed-interface
modes (block Lanczos on the part's one factorisation).  It keeps what the stage needs later without the
part's matrices: K and M over its coordinates, the displacement fields of every coordinate (stress, VTU,
probes) and its mass against rigid motion (effective masses).

:class:`AssembledStage` joins superelements placed by rotations and offsets through the stage's own
reference points (each interface moves rigidly with one: :func:`tie_matrix`), adds the lumped bodies and
springs, the fixes and loads at those points, and solves the result as one small dense system.  It
answers what ``analyze`` asks of a :class:`~flexdesign.fe.problem.Problem` (compliances, port responses,
sensors, modes, fields), so the stage analysis runs unchanged on either.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla

from ..errors import InputError
from . import constraints, solvers, stress
from .mesh import Mesh
from .problem import PartField

ARRAYS = ("K", "M", "mode_omega2", "interface_points", "interface_axes", "interface_nodes", "constraint_fields",
          "constraint_stress", "mode_fields", "mass_rigid", "rigid_mass", "points", "elements", "poor_nodes",
          "thermal_load", "thermal_fields", "thermal_stress")


@dataclass
class Superelement:
    """A part reduced to its interfaces and fixed-interface modes, in the part's own frame.

    Coordinates: six per interface (in its own axes), then the modal amplitudes (M-normalised modes)."""

    interfaces: list  # names of the interface points
    interface_points: np.ndarray  # (n_i, 3) m
    interface_axes: np.ndarray  # (n_i, 3, 3): rows = each point's local axes
    interface_nodes: np.ndarray  # (n_i,) nodes tied to each
    K: np.ndarray  # (n_r, n_r) N/m ...: diag(S^-1, omega^2)
    M: np.ndarray
    mode_omega2: np.ndarray  # (n_m,) (rad/s)^2
    constraint_fields: np.ndarray  # (6 n_i, n_nodes, 3) m per unit interface DOF
    constraint_stress: np.ndarray  # (6 n_i, n_nodes, 6) Pa per unit interface DOF (float32; a static state's
    # stress is theirs alone: its modal amplitudes are zero)
    mode_fields: np.ndarray  # (n_m, n_nodes, 3) per unit modal amplitude (float32: pictures, probes)
    mass_rigid: np.ndarray  # (n_r, 6): T^T M R, R = rigid motions about the part's origin in its axes
    rigid_mass: np.ndarray  # (6, 6): R^T M R
    points: np.ndarray  # the part's mesh in its own frame
    elements: np.ndarray
    element_type: str
    poor_nodes: np.ndarray  # nodes of elements whose Jacobian ratio is poor (stress flags)
    # the thermal cases (_thermal_basis): the four temperature fields of thermal.basis_fields (1 K, then x, y, z in
    # K/m x m) per unit expansion coefficient, then one unit stretch of each interface's face: the interface loads
    # (n_c, n_r; zero on the modes, which a static state leaves unexcited), and the fixed-interface fields
    # (n_c, n_nodes, 3) and stress (n_c, n_nodes, 6, free expansion taken off) that the interfaces' motion is added
    # to -- the exact static answer
    thermal_load: np.ndarray = None
    thermal_fields: np.ndarray = None
    thermal_stress: np.ndarray = None
    info: dict = field(default_factory=dict)  # dofs, mass, mesh quality, seconds, solver

    @property
    def n_interface(self) -> int:
        return 6 * len(self.interfaces)

    @property
    def n_modes(self) -> int:
        return len(self.mode_omega2)

    def _float64(self, name: str) -> np.ndarray:
        """A stored float32 array as float64, converted once (a rerun recovers nine fields per part: the
        conversion at each was 1.4 s of a 6 s warm rerun of the designed stage)."""
        cache = self.__dict__.setdefault("_as_float64", {})
        if name not in cache:
            cache[name] = getattr(self, name).astype(float)
        return cache[name]

    def fields(self, r: np.ndarray) -> np.ndarray:
        """(n_nodes, 3) node displacements (part frame) of the reduced coordinates r."""
        nb = self.n_interface
        u = np.tensordot(r[:nb], self.constraint_fields, axes=1)
        if self.n_modes:
            u = u + np.tensordot(r[nb:], self._float64("mode_fields"), axes=1)
        return u

    def stress(self, r: np.ndarray, material) -> np.ndarray:
        """(n_nodes, 6) nodal stress (part frame, Pa) of the reduced coordinates r."""
        return self.stresses([r], material)[0]

    def stresses(self, states: list, material, nodes: np.ndarray | None = None) -> list:
        """Each state's nodal stress (part frame, Pa; at ``nodes`` only where given) of reduced coordinates: the
        constraint modes' stored fields, and the modes' recovered from their displacement where a state excites
        them (one pass of the shape gradients for all states)."""
        from .stress import nodal_stresses

        nb = self.n_interface
        stored = self._float64("constraint_stress")
        stored = stored if nodes is None else stored[:, nodes]
        out = [np.tensordot(r[:nb], stored, axes=1) for r in states]
        excited = [k for k, r in enumerate(states) if self.n_modes and np.any(r[nb:])]
        if excited:
            modal = [np.tensordot(states[k][nb:], self._float64("mode_fields"), axes=1) for k in excited]
            mesh = Mesh(self.points, self.elements, self.element_type)
            for k, s in zip(excited, nodal_stresses(mesh, material, modal, nodes=nodes)):
                out[k] = out[k] + s
        return out

    def thermal(self, coefficients: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(interface load, fixed-interface field, its stress) of sum_k c_k case_k (part frame; see _thermal_basis)."""
        c = np.asarray(coefficients, float)
        return (c @ self.thermal_load, np.tensordot(c, self.thermal_fields, axes=1),
                np.tensordot(c, self.thermal_stress.astype(float), axes=1))

    def arrays(self) -> dict:
        return {k: getattr(self, k) for k in ARRAYS}

    @classmethod
    def from_arrays(cls, arrays: dict, meta: dict) -> "Superelement":
        return cls(interfaces=list(meta["interfaces"]), element_type=meta["element_type"], info=dict(meta["info"]),
                   **{k: arrays[k] for k in ARRAYS})

    def meta(self) -> dict:
        return {"interfaces": list(self.interfaces), "element_type": self.element_type, "info": self.info}


# the fixed-interface modes: block Lanczos, 4 vectors a block, each Ritz pair's residual below 1e-6 of its
# eigenvalue (the frequencies are then exact to ~1e-12; 1e-9 took 1.5x longer for the same digits).  Measured
# on the Li stage's guider (524 k DOFs, 20 modes): ARPACK 30.4 s, blocks of 8 24.8 s; blocks of 4 22.4 s against
# 27.0 s for 8 (the lever, 254 k: 6.2 s against 7.6 s): PARDISO's cost per right-hand side falls little beyond
# a few, and smaller blocks need fewer vectors (benchmarks/superelements.py)
MODE_BLOCK, MODE_TOLERANCE = 4, 1e-6


def reduce(problem, n_modes: int, block: int = MODE_BLOCK) -> Superelement:
    """Craig-Bampton reduction of ``problem`` on all its references (each rigid, all six DOFs free): its
    interfaces.  ``problem`` must be built with ``refine=REFINE_FOR_REDUCTION`` (the constraint modes are
    the static answer to the last digits).  The returned superelement carries its basis over q (not saved:
    ``constraint_basis``, ``modal_basis``, ``interface_index``) for :class:`Linearisation`."""
    t0 = time.perf_counter()
    dm = problem.dofmap
    T = dm.T.tocsr()
    nd = dm.n_node_dofs
    refs = problem.references
    idx = interface_index(problem)
    KinvCt = np.column_stack([problem.unit_load_response(r) for r in refs])  # refined, shared with analyze
    t_constraint = time.perf_counter() - t0
    S = KinvCt[idx]
    S = 0.5 * (S + S.T)
    if np.linalg.cond(S) > 1e14:
        raise InputError("superelement: the interfaces' motions are dependent (two interfaces tie the same motion)")
    Psi = KinvCt @ np.linalg.inv(S)
    Psi[idx] = np.eye(len(idx))  # exactly (the solve leaves ~1e-16)
    Mop = problem.reduced_mass_operator()
    t_modes = time.perf_counter()
    omega2, Phi = _interior_modes(problem, Psi, idx, Mop, n_modes, block)
    t_modes = time.perf_counter() - t_modes
    basis = np.hstack([Psi, Phi])
    M_r = basis.T @ np.asarray(Mop @ basis)
    K_r = sla.block_diag(np.linalg.inv(S), np.diag(omega2))
    full = T @ basis  # (n_full, n_r): every coordinate's field
    fields = full[:nd].T.reshape(basis.shape[1], -1, 3)
    from .stress import nodal_stresses

    t_stress = time.perf_counter()
    constraint_stress = np.array(nodal_stresses(problem.mesh, problem.material, list(fields[:len(idx)])), np.float32)
    t_stress = time.perf_counter() - t_stress
    t_thermal = time.perf_counter()
    thermal_load, thermal_fields, thermal_stress = _thermal_basis(problem, Psi, idx, basis.shape[1])
    t_thermal = time.perf_counter() - t_thermal
    R = constraints.rigid_vectors(dm, problem.mesh.points, refs, np.zeros(3))
    MR = problem.M @ R
    mesh = problem.mesh
    info = {"dofs": int(dm.n_free), "nodes": int(mesh.n_nodes), "elements": int(len(mesh.elements)),
            "mass_kg": float(problem.total_mass), "modes_kept": int(len(omega2)),
            "highest_mode_hz": float(np.sqrt(omega2[-1]) / (2 * np.pi)) if len(omega2) else None,
            **problem.timing, "constraint_modes_s": t_constraint, "modal_solve_s": t_modes, "stress_s": t_stress,
            "thermal_basis_s": t_thermal, "craig_bampton_s": time.perf_counter() - t0}
    se = Superelement(
        interfaces=[r.name for r in refs], interface_points=np.array([r.position for r in refs]),
        interface_axes=np.array([r.to_local[:3, :3] for r in refs]),
        interface_nodes=np.array([len(r.nodes) for r in refs]), K=0.5 * (K_r + K_r.T), M=0.5 * (M_r + M_r.T),
        mode_omega2=omega2, constraint_fields=fields[:len(idx)].copy(), constraint_stress=constraint_stress,
        mode_fields=fields[len(idx):].astype(np.float32), mass_rigid=full.T @ MR, rigid_mass=R.T @ MR,
        points=mesh.points.copy(), elements=mesh.elements.copy(), element_type=mesh.element_type,
        poor_nodes=np.zeros(0, np.int64), thermal_load=thermal_load, thermal_fields=thermal_fields,
        thermal_stress=thermal_stress, info=info)
    se.constraint_basis, se.modal_basis, se.interface_index = Psi, Phi, idx  # over q, not saved
    return se


def _thermal_basis(problem, Psi, idx, n_r: int):
    """The part's answer, interfaces held, to each thermal case: thermal.basis_fields at a unit expansion
    coefficient, then each interface's face stretched about its point by a unit strain (the expanding body tied
    there: :mod:`.thermal`).  Per case the loads Psi^T r on its interface coordinates (r the case's right-hand
    side), the fixed-interface field K^-1 r - Psi (K^-1 r)_interfaces (plus the imposed stretch) and its stress:
    one block solve on the part's factor."""
    from dataclasses import replace

    from . import thermal
    from .stress import nodal_stresses

    dm, mesh = problem.dofmap, problem.mesh
    unit = replace(problem.material, thermal_expansion=1.0)
    temperatures = thermal.basis_fields(mesh.points)
    held = dm.prescribed[:mesh.n_dofs].reshape(-1, 3).all(axis=1)
    stretches = []
    for ref in problem.references:
        g = np.zeros((mesh.n_nodes, 3))
        g[ref.nodes] = mesh.points[ref.nodes] - ref.position
        g[held] = 0.0
        stretches.append(g)
    F = np.zeros((dm.n_full, len(temperatures) + len(stretches)))
    F[:mesh.n_dofs] = np.column_stack([thermal.loads(mesh, unit, temperatures)]
                                      + [-thermal.stiffness_times(mesh, unit, g)[:, None] for g in stretches])
    rhs = np.asarray(dm.T.T @ F)
    Q = problem.factor.solve(rhs).reshape(rhs.shape)
    Q = Q - Psi @ Q[idx]
    loads = np.zeros((F.shape[1], n_r))
    loads[:, :Psi.shape[1]] = (Psi.T @ rhs).T
    fields = (dm.T @ Q)[:mesh.n_dofs].T.reshape(F.shape[1], -1, 3)
    fields[len(temperatures):] += np.array(stretches)
    stress = nodal_stresses(mesh, unit, list(fields))
    for k, T in enumerate(temperatures):
        stress[k] = stress[k] + thermal.stress_correction(unit, T)
    return loads, fields, np.array(stress, np.float32)


# the float arrays a design perturbation of a superelement moves (linearised: nominal + step x tangent), and
# its mass (info)
MOVED = ("K", "M", "mode_omega2", "interface_points", "interface_axes", "constraint_fields", "constraint_stress",
         "mode_fields", "mass_rigid", "rigid_mass", "points", "mass_kg")


class Linearisation:
    """A reduced part's design perturbations to first order, on its nominal basis (:data:`MOVED` arrays).

    ``se``: a superelement reduced from ``nominal`` (a problem with its factor and K kept).  The reduced K and M of
    a perturbed part (its mesh morphed, K and M at the moved nodes, the same DOFs) are Rayleigh-Ritz on se's basis
    [constraint modes, fixed-interface modes], the constraint modes with their first-order change -K^-1 dK psi
    (solved on the nominal factor): exact to first order for the interface stiffness, the stresses and every
    stage mode's frequency (a Ritz value).  :meth:`change` is a perturbed part's arrays less the nominal's (both by
    the same arithmetic)."""

    def __init__(self, se, nominal):
        self.se, self.nominal = se, nominal
        self.B = np.hstack([se.constraint_basis, se.modal_basis])
        self.base, self.residual = self._arrays(nominal, None)

    def change(self, problem) -> dict:
        """``problem``'s arrays less the nominal's (``problem``: :meth:`~flexdesign.fe.problem.Problem.assembled`)."""
        arrays, _ = self._arrays(problem, self.residual)
        return {k: arrays[k] - self.base[k] for k in MOVED}

    def _arrays(self, problem, nominal_residual):
        from .stress import nodal_stresses

        Psi, idx = self.se.constraint_basis, self.se.interface_index
        nb = Psi.shape[1]
        T, nd = problem.dofmap.T, problem.dofmap.n_node_dofs
        F = np.asarray(T @ self.B)
        KF, MF = np.asarray(problem.K @ F), np.asarray(problem.M @ F)
        residual = T.T @ KF[:, :nb]  # the nominal psi's interior residual under this K (zero at the nominal)
        if nominal_residual is not None:
            dPsi = -self.nominal.factor.solve(residual - nominal_residual)
            dPsi -= Psi @ dPsi[idx]  # zero at the interfaces (what K^-1 adds there is constraint modes)
            # the basis takes it: the energy of the nominal psi alone is stationary only in the limit (a tied face
            # that moves strains its first ring of elements at second order with a 1 / element-size^2 factor:
            # 19x the boss's tilt stiffness change at h = 1e-4 p, measured)
            dF = np.asarray(T @ dPsi)
            F[:, :nb] += dF
            KF[:, :nb] += np.asarray(problem.K @ dF)
            MF[:, :nb] += np.asarray(problem.M @ dF)
        K_r, M_r = F.T @ KF, F.T @ MF
        # the constraint modes' coupling to the fixed-interface ones is second order once psi has its change: zero,
        # as in any Craig-Bampton reduction (a static state stays in the constraint modes and their stresses)
        K_r[:nb, nb:] = K_r[nb:, :nb] = 0.0
        R = constraints.rigid_vectors(problem.dofmap, problem.mesh.points, problem.references, np.zeros(3))
        fields = F[:nd, :nb].T.reshape(nb, -1, 3)
        refs = problem.references
        return {"K": 0.5 * (K_r + K_r.T), "M": 0.5 * (M_r + M_r.T),
                "mode_omega2": np.diag(K_r)[nb:] / np.diag(M_r)[nb:],
                "interface_points": np.array([r.position for r in refs]),
                "interface_axes": np.array([r.to_local[:3, :3] for r in refs]), "constraint_fields": fields,
                "constraint_stress": np.array(nodal_stresses(problem.mesh, problem.material, list(fields))),
                "mode_fields": F[:nd, nb:].T.reshape(self.B.shape[1] - nb, -1, 3), "mass_rigid": MF.T @ R,
                "rigid_mass": R.T @ np.asarray(problem.M @ R), "points": problem.mesh.points.copy(),
                "mass_kg": np.array(problem.total_mass)}, residual


def moved(se, tangent: dict, step: float) -> "Superelement":
    """``se`` with its :data:`MOVED` arrays at ``se + step x tangent`` (float64), the rest its own."""
    def nominal(k):  # a stored float32 array converted once per superelement (both sides of every parameter)
        x = getattr(se, k)
        return x if x.dtype == np.float64 else se._float64(k)

    arrays = se.arrays() | {k: nominal(k) + step * tangent[k] for k in MOVED if k != "mass_kg"}
    meta = se.meta()
    meta["info"] = dict(meta["info"], mass_kg=float(se.info["mass_kg"] + step * tangent["mass_kg"]))
    return Superelement.from_arrays(arrays, meta)


def interface_index(problem) -> np.ndarray:
    """Where each interface DOF (six per reference, in order) is in q: every reference a rigid interface with its
    six DOFs free, each of them one DOF of q."""
    dm, refs = problem.dofmap, problem.references
    rows = np.concatenate([ref.dofs(dm.n_node_dofs) for ref in refs])
    if np.any(dm.prescribed[rows]) or any(r.coupling != "rigid" for r in refs):
        raise InputError("superelement: every interface must be a rigid reference with its six DOFs free")
    sub = dm.T.tocsr()[rows]
    if not (np.all(np.diff(sub.indptr) == 1) and np.allclose(sub.data, 1.0)):
        raise InputError("superelement: an interface DOF depends on another (two interfaces share nodes)")
    return sub.indices


def restore_basis(se: Superelement, problem):
    """Attach to ``se`` (a superelement from the cache) its basis over ``problem``'s q, as :func:`reduce` leaves it:
    from its stored fields, the interfaces' identity and the modes' zeros there (each reference an interface,
    in order) -- no solve.  The modes come back at their stored float32 precision (a Ritz basis needs no more)."""
    dm = problem.dofmap
    nb, nd = se.n_interface, dm.n_node_dofs
    full = np.zeros((dm.n_full, nb + se.n_modes))
    full[:nd] = np.concatenate([se.constraint_fields, se.mode_fields.astype(float)]).reshape(nb + se.n_modes, -1).T
    full[nd:nd + nb, :nb] = np.eye(nb)
    q = full[dm.independent]
    se.constraint_basis, se.modal_basis, se.interface_index = q[:, :nb], q[:, nb:], interface_index(problem)


def _interior_modes(problem, Psi, idx, Mop, n_modes: int, block: int):
    """The fixed-interface modes (omega^2, Phi over q): block Lanczos."""
    n = problem.dofmap.T.shape[1]
    if not n_modes:
        return np.zeros(0), np.zeros((n, 0))
    free = n - len(idx)
    if n_modes >= free:
        raise InputError(f"analysis.part_modes: the part has {free} interior DOFs; ask for fewer modes")
    omega2, Phi = solvers.block_lanczos(problem.factor.solve, Mop, n, n_modes, block=block,
                                        tol=MODE_TOLERANCE, project=lambda X: X - Psi @ X[idx])
    Phi = Phi - Psi @ Phi[idx]
    k = np.argmax(np.abs(Phi), axis=0)  # sign convention: each mode's largest entry positive
    Phi = Phi * np.sign(Phi[k, np.arange(Phi.shape[1])])
    return omega2, Phi / np.sqrt(np.einsum("ij,ij->j", Phi, np.asarray(Mop @ Phi)))


def tie_matrix(stage_point, stage_axes, point, axes) -> np.ndarray:
    """6 x 6: an interface point's DOFs (in its own axes, rows of ``axes``) from a stage point's (in its
    axes) when the two move as one rigid body: u = A (t + theta x (x - x_s)), theta_local = A theta, with
    t and theta in global axes from the stage point's local ones (A_s^T)."""
    A_s = np.eye(3) if stage_axes is None else np.asarray(stage_axes, float)
    A = np.eye(3) if axes is None else np.asarray(axes, float)
    G = np.eye(6)
    G[:3, 3:] = -constraints.skew(np.asarray(point, float) - np.asarray(stage_point, float))[0]
    return np.kron(np.eye(2), A) @ G @ np.kron(np.eye(2), A_s.T)


@dataclass
class PlacedPart:
    """A superelement where the stage puts it: global = rotation @ local + offset; ``ties`` interface name ->
    stage reference name."""

    name: str
    element: Superelement
    rotation: np.ndarray
    offset: np.ndarray
    ties: dict
    material: object = None  # its own ([part_material]); None: the stage's


@dataclass
class StagePoint:
    """One of the stage's reference points, as :class:`~flexdesign.fe.constraints.Reference` reads for
    analysis: name, position, axes, the nodes tied to it."""

    name: str
    position: np.ndarray
    axes: np.ndarray | None
    index: int
    n_nodes: int = 0
    coupling: str = "rigid"

    @property
    def to_local(self) -> np.ndarray:
        return constraints.frame_matrix(self.axes)

    @property
    def nodes(self) -> np.ndarray:  # only their number is reported
        return np.zeros(self.n_nodes, np.int64)


class AssembledStage:
    """Superelements joined at the stage's points: a dense system over [six DOFs per stage point, every
    part's modal amplitudes], with the lumped bodies, springs, fixes and loads at the points (a
    :class:`~flexdesign.fe.system.LinearSystem`)."""

    monolithic = False

    def __init__(self, points: list[StagePoint], parts: list[PlacedPart], material, lumped_masses: dict,
                 lumped_springs: dict, springs: list, fixes: list, loads: list, sensors: list, ports: list,
                 series: dict | None = None, drives: dict | None = None):
        """``series``: port name -> its drive's series spring (N/m; its push axis then free, in ``springs``)."""
        self.references, self.material = points, material
        self.sensors, self.ports, self.parts = list(sensors), list(ports), parts
        self.series, self.drives = dict(series or {}), dict(drives or {})
        self.timing: dict = {}
        by_name = {p.name: p for p in points}
        n_points = 6 * len(points)
        offsets, n = [], n_points
        for part in parts:
            offsets.append(n)
            n += part.element.n_modes
        self.n = n
        self._maps = [self._coordinate_map(part, off, by_name) for part, off in zip(parts, offsets)]
        K, M = np.zeros((n, n)), np.zeros((n, n))
        for part, E in zip(parts, self._maps):
            K += E.T @ part.element.K @ E
            M += E.T @ part.element.M @ E
        for name, k6 in lumped_springs.items():
            d = self.reference_dofs(by_name[name])
            K[np.ix_(d, d)] += k6
        for s in springs:
            d = self.reference_dofs(by_name[s.reference])
            K[d, d] += s.stiffness
        for name, m6 in lumped_masses.items():
            d = self.reference_dofs(by_name[name])
            M[np.ix_(d, d)] += m6
        self.lumped_masses = lumped_masses
        self.K, self.M = 0.5 * (K + K.T), 0.5 * (M + M.T)
        self.prescribed = np.zeros(n, bool)
        self.g = np.zeros(n)
        for f in fixes:
            d = self.reference_dofs(by_name[f.reference])[list(f.dofs)]
            self.prescribed[d] = True
            self.g[d] = 0.0 if f.values is None else f.values
        self.f = np.zeros(n)
        for ld in loads:
            d = self.reference_dofs(by_name[ld.reference])
            if ld.force is not None:
                self.f[d[:3]] += ld.force
            if ld.moment is not None:
                self.f[d[3:]] += ld.moment
        self.free = np.flatnonzero(~self.prescribed)
        self._check_constrained()
        K_ff = self.K[np.ix_(self.free, self.free)]
        try:
            self._cho = sla.cho_factor(K_ff)
        except np.linalg.LinAlgError:
            raise InputError("model: the assembled stage's stiffness is not positive definite (a mechanism "
                             "is left)") from None

    def _coordinate_map(self, part: PlacedPart, offset: int, by_name: dict) -> np.ndarray:
        """E (n_r, n): the part's coordinates from the stage's (interfaces by their ties, modes as they are)."""
        se = part.element
        E = np.zeros((se.n_interface + se.n_modes, self.n))
        for i, name in enumerate(se.interfaces):
            if name not in part.ties:
                raise InputError(f"superelement {part.name!r}: interface {name!r} is tied to nothing in the stage")
            point = by_name[part.ties[name]]
            here = part.rotation @ se.interface_points[i] + part.offset
            axes = se.interface_axes[i] @ part.rotation.T
            E[6 * i:6 * i + 6, self.reference_dofs(point)] = tie_matrix(point.position, point.axes, here, axes)
        E[se.n_interface:, offset:offset + se.n_modes] = np.eye(se.n_modes)
        return E

    def _check_constrained(self):
        """A stage point whose DOFs nothing holds (no part, spring or fix) is a free rigid body."""
        diag = np.diag(self.K)
        loose = [i for i in self.free if diag[i] <= 0]
        if loose:
            point = self.references[loose[0] // 6]
            raise InputError(f"model is not constrained: DOF {constraints.DOF_NAMES[loose[0] % 6]} of point "
                             f"{point.name!r} is held by nothing; add [[fix]] DOFs or springs")

    # -- what analysis reads ------------------------------------------------------------------------
    def reference(self, name):
        for r in self.references:
            if r.name == name:
                return r
        raise InputError(f"reference {name!r} is not defined (allowed {', '.join(r.name for r in self.references)})")

    def reference_dofs(self, ref) -> np.ndarray:
        return 6 * ref.index + np.arange(6)

    @property
    def loaded(self) -> bool:
        return bool(np.any(self.f) or np.any(self.g))

    def _solve(self, rhs: np.ndarray) -> np.ndarray:
        """K_ff^-1 rhs with one step of iterative refinement (interface stiffnesses span ~1e9)."""
        K_ff = self.K[np.ix_(self.free, self.free)]
        x = sla.cho_solve(self._cho, rhs)
        return x + sla.cho_solve(self._cho, rhs - K_ff @ x)

    def solve_static(self) -> np.ndarray:
        u = self.g.copy()
        u[self.free] = self._solve((self.f - self.K @ self.g)[self.free])
        return u

    def unit_load_response(self, ref) -> np.ndarray:
        """(n, 6): the state under a unit force / moment on each of the point's DOFs (zero where held)."""
        d = self.reference_dofs(ref)
        E = np.zeros((self.n, 6))
        E[d, np.arange(6)] = 1.0
        U = np.zeros((self.n, 6))
        U[self.free] = self._solve(E[self.free])
        return U

    load_states = unit_load_response

    def compliance(self, ref) -> np.ndarray:
        C = self.unit_load_response(ref)[self.reference_dofs(ref)]
        return 0.5 * (C + C.T)

    @property
    def held_ports(self) -> list:
        return [p for p in self.ports if p.name not in self.series]

    def port_dof(self, port) -> int:
        dof = int(self.reference_dofs(self.reference(port.reference))[0])
        if not self.prescribed[dof] and port.name not in self.series:
            raise InputError(f"port {port.name!r}: the x DOF of reference {port.reference!r} is not held; "
                             "an actuator port is a fixed (prescribed) DOF: add a [[fix]] on it")
        return dof

    def port_response(self, port) -> tuple[np.ndarray, np.ndarray]:
        """(state, actuator forces at every port, N per m) for a unit stroke of ``port``'s actuator, the others
        held: a held port displaced by one, a sprung one pushed through its series spring (as the monolithic
        model's :meth:`~flexdesign.fe.problem.Problem.port_response`)."""
        if port.name in self.series:
            rhs = np.zeros(self.n)
            rhs[self.port_dof(port)] = self.series[port.name]
            u = np.zeros(self.n)
            u[self.free] = self._solve(rhs[self.free])
        else:
            g = np.zeros(self.n)
            g[self.port_dof(port)] = 1.0
            u = g.copy()
            u[self.free] = self._solve(-self.K[np.ix_(self.free, np.arange(self.n))] @ g)
        Ku = self.K @ u
        return u, np.array([self.series[p.name] * ((p.name == port.name) - u[self.port_dof(p)]) if p.name in self.series
                            else Ku[self.port_dof(p)] for p in self.ports])

    def sensor_rows(self) -> np.ndarray:
        S = np.zeros((len(self.sensors), self.n))
        for i, s in enumerate(self.sensors):
            ref = self.reference(s.reference)
            g = constraints.rigid_motion_rows(np.array([s.point]), ref.position)[0]
            S[i, self.reference_dofs(ref)] = np.array(s.direction) @ g @ ref.to_local.T
        return S

    def modes(self, n_modes: int, keep=None):
        """(frequencies Hz, M-normalised shapes over the state); ``keep`` (per part, how many of its modes)
        solves the system with fewer of them (the truncation check)."""
        t0 = time.perf_counter()
        free = self.free if keep is None else self._kept(keep)
        Kf, Mf = self.K[np.ix_(free, free)], self.M[np.ix_(free, free)]
        if n_modes >= len(free):
            raise InputError(f"analysis.modes: the assembled stage has {len(free)} free coordinates; ask for "
                             f"fewer than {len(free)} modes")
        try:
            w2, V = sla.eigh(Kf, Mf, subset_by_index=[0, n_modes - 1])
        except np.linalg.LinAlgError:
            raise InputError("model: the assembled stage's mass matrix is not positive definite") from None
        if np.any(w2 < -1e-6 * abs(w2).max()):
            raise InputError("model: negative eigenvalue in the modal solve (a mechanism)")
        shapes = np.zeros((self.n, n_modes))
        shapes[free] = V
        self.timing["modal_solve_s"] = self.timing.get("modal_solve_s", 0.0) + time.perf_counter() - t0
        return np.sqrt(np.clip(w2, 0, None)) / (2 * np.pi), shapes

    def _kept(self, keep: list) -> np.ndarray:
        """The free coordinates with only the first ``keep[k]`` modes of part k."""
        drop = []
        start = 6 * len(self.references)
        for part, k in zip(self.parts, keep):
            drop += list(range(start + k, start + part.element.n_modes))
            start += part.element.n_modes
        return np.setdiff1d(self.free, drop)

    def modal_matrices(self, shapes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(shapes^T K shapes, shapes^T M shapes) for shapes over this stage's state (zero where held): a nominal
        stage's modes projected on a perturbed one of the same coordinates (a mode pair's splitting)."""
        return shapes.T @ self.K @ shapes, shapes.T @ self.M @ shapes

    def effective_mass_fractions(self, shapes: np.ndarray, about: np.ndarray) -> np.ndarray:
        """As the monolithic model's: each part's mass against rigid motion about ``about``, carried by its
        reduction, and the lumped bodies'."""
        gamma = np.zeros((shapes.shape[1], 6))
        total = np.zeros(6)
        for part, E in zip(self.parts, self._maps):
            X = _rigid_transform(part, about)
            gamma += (E @ shapes).T @ part.element.mass_rigid @ X
            total += np.einsum("ij,ij->j", X, part.element.rigid_mass @ X)
        for name, m6 in self.lumped_masses.items():
            ref = self.reference(name)
            G = np.zeros((6, 6))
            G[:3] = constraints.rigid_motion_rows(ref.position[None], about)[0]
            G[3:, 3:] = np.eye(3)
            G = ref.to_local @ G
            G[self.prescribed[self.reference_dofs(ref)]] = 0.0
            m6 = np.asarray(m6, float)
            gamma += shapes[self.reference_dofs(ref)].T @ m6 @ G
            total += np.einsum("ij,ij->j", G, m6 @ G)
        return gamma**2 / np.where(total > 0, total, np.inf)

    def fields(self, u: np.ndarray) -> list[PartField]:
        """Each part's displacement field (global axes) on its placed mesh."""
        out = []
        for part, E in zip(self.parts, self._maps):
            local = part.element.fields(E @ u)
            out.append(PartField(part.name, self.placed_mesh(part), local @ part.rotation.T))
        return out

    def at_rest(self) -> list[PartField]:
        """Each part's placed mesh with a zero field: the parts by name and mesh, nothing recovered."""
        return [PartField(p.name, self.placed_mesh(p), np.zeros((len(p.element.points), 3))) for p in self.parts]

    def part_stresses(self, u: np.ndarray, global_axes: bool = True) -> list:
        """Each part's nodal stress (Pa) in state ``u``, in global axes or (not ``global_axes``: for invariants
        such as von Mises, which need no rotation) each in its part's own."""
        return [per_part[0] for per_part in self._stresses([u], global_axes)]

    def stresses(self, states: list, global_axes: bool = True, nodes: dict | None = None) -> list:
        """[state][part] nodal stress; ``nodes``: part name -> the nodes to recover it at (all where not named)."""
        per_part = self._stresses(states, global_axes, nodes)
        return [[s[k] for s in per_part] for k in range(len(states))]

    def _stresses(self, states: list, global_axes: bool, nodes: dict | None = None) -> list:
        """[part][state] nodal stress: each part's states recovered together."""
        out = []
        for part, E in zip(self.parts, self._maps):
            local = part.element.stresses([E @ u for u in states], self.material_of(part),
                                          (nodes or {}).get(part.name))
            out.append([stress.rotated(s, part.rotation) for s in local] if global_axes else local)
        return out

    def material_of(self, part: PlacedPart):
        return part.material or self.material

    @property
    def part_materials(self) -> list:
        """Each part's material, in the order of :meth:`fields`."""
        return [self.material_of(p) for p in self.parts]

    def _thermal_parts(self, temperature):
        """Per part: (part, E, e0, (load, held field, held stress)) -- e0 the interfaces' offset where the bodies
        they are tied to expand (alpha_s T_s (x_interface - x_s) in the interface's axes), the cases' coefficients
        its expansion coefficient times the temperature's four, then alpha_s T_s per face."""
        from . import thermal

        by_name = {p.name: p for p in self.references}
        for part, E in zip(self.parts, self._maps):
            alpha = thermal.expansion_coefficient(self.material_of(part))
            se = part.element
            e0 = np.zeros(se.n_interface + se.n_modes)
            faces = np.zeros(len(se.interfaces))
            for i, name in enumerate(se.interfaces):
                point = by_name[part.ties[name]]
                strain = temperature.body_expansion(point.name, self.material) * temperature.at(
                    np.asarray([point.position]))[0]
                here = part.rotation @ se.interface_points[i] + part.offset
                axes = se.interface_axes[i] @ part.rotation.T
                e0[6 * i:6 * i + 3] = axes @ (strain * (here - point.position))
                faces[i] = strain
            c = np.concatenate([alpha * temperature.in_frame(part.rotation, part.offset), faces])
            yield part, E, e0, se.thermal(c)

    def thermal_response(self, temperature) -> np.ndarray:
        """The stage's state under a temperature field (:class:`~.thermal.Temperature`) alone: every part's
        interface loads, less its stiffness times the offsets of expanding bodies (its fixed-interface fields
        follow in :meth:`thermal_fields`); springs do not expand."""
        rhs = sum(E.T @ (load - part.element.K @ e0) for part, E, e0, (load, _, _) in self._thermal_parts(temperature))
        u = np.zeros(self.n)
        u[self.free] = self._solve(rhs[self.free])
        return u

    def thermal_fields(self, u: np.ndarray, temperature) -> list[PartField]:
        out = []
        for part, E, e0, (_, held, _) in self._thermal_parts(temperature):
            local = part.element.fields(E @ u + e0) + held
            out.append(PartField(part.name, self.placed_mesh(part), local @ part.rotation.T))
        return out

    def thermal_stresses(self, u: np.ndarray, temperature) -> list:
        return [stress.rotated(part.element.stress(E @ u + e0, self.material_of(part)) + held_stress, part.rotation)
                for part, E, e0, (_, _, held_stress) in self._thermal_parts(temperature)]

    def placed_mesh(self, part: PlacedPart) -> Mesh:
        """The part's mesh where the stage puts it, made once per part (every recovered field reads it)."""
        placed = self.__dict__.setdefault("_placed_meshes", {})
        if part.name not in placed:
            placed[part.name] = Mesh(part.element.points @ part.rotation.T + part.offset, part.element.elements,
                                     part.element.element_type)
        return placed[part.name]

    @property
    def total_mass(self) -> float:
        lumped = sum(float(np.asarray(m6)[0, 0]) for m6 in self.lumped_masses.values())
        return sum(p.element.info["mass_kg"] for p in self.parts) + lumped

    def mesh_summary(self) -> dict:
        """Sizes of the FE model the parts make up (the DOFs a monolithic model would solve)."""
        seen = self.parts
        nodes = sum(p.element.info["nodes"] for p in seen)
        elements = sum(p.element.info["elements"] for p in seen)
        dofs = sum(p.element.info["dofs"] - p.element.n_interface for p in seen) + int(len(self.free) - sum(
            p.element.n_modes for p in seen))
        types = {p.element.element_type for p in seen}
        return {"nodes": int(nodes), "elements": int(elements), "dofs": int(dofs), "element": types.pop(),
                "reduced_coordinates": int(self.n)}

    def release(self):
        """Nothing to free: the parts' factors were released when they were reduced."""


def _rigid_transform(part: PlacedPart, about: np.ndarray) -> np.ndarray:
    """6 x 6: a global rigid motion (t, theta) about ``about`` as the part-frame rigid motion about its origin."""
    Rt = part.rotation.T
    G = np.eye(6)
    G[:3, 3:] = -constraints.skew(part.offset - np.asarray(about, float))[0]
    return np.kron(np.eye(2), Rt) @ G
