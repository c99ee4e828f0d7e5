"""A meshed part with its material, constraints and loads, reduced and factorised once.

``Problem.build(model, spec)`` does the work in the order of the pipeline: references from
regions -> DOF map (fixes, RBE2, RBE3) -> rigid-body check -> K and M assembly -> reduction
``T^T K T`` -> one factorisation.  Static solves, reference compliances and the modal solve all
reuse that factorisation.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..errors import InputError
from ..memory import release_freed_memory
from . import assembly, constraints, loads, solvers
from .ports import drive_ports
from .symmetric import SymmetricMatrix, congruence_upper

# iterative refinement steps for the solves a reduced model reuses (``Problem.refine``): a thin strip's K
# (condition ~1e9) keeps ~8 digits in one direct solve; one step gave a ROM static gain 5.5e-8 off, two 1e-9
REFINE_FOR_REDUCTION = 2
LONG_WORK_DOFS = 100_000  # a model this large takes seconds per step: progress lines for it


@dataclass
class Problem:
    """One FE model over the mesh's DOFs and its references' (a :class:`~flexdesign.fe.system.LinearSystem`)."""

    monolithic = True  # (a class attribute: not a field)
    model: object
    material: object
    references: list
    dofmap: constraints.DofMap
    K: SymmetricMatrix  # full (node + reference DOFs), upper triangle
    M: SymmetricMatrix
    f: np.ndarray  # full load vector (N, N*m)
    factor: solvers.Factorization  # of the reduced stiffness T^T K T
    timing: dict = field(default_factory=dict)
    sensors: list = field(default_factory=list)  # SensorSpec, the file's and the kind's
    ports: list = field(default_factory=list)  # PortSpec
    lumped_masses: dict = field(default_factory=dict)  # reference name -> 6x6, resolved for the material
    # solves made once and shared by analyze and the reduced model (same factorisation)
    refine: int = 0  # refinement steps of those shared solves (REFINE_FOR_REDUCTION when a ROM follows)
    series: dict = field(default_factory=dict)  # port name -> its drive's series spring (N/m): its push axis free
    drives: dict = field(default_factory=dict)  # port name -> its Drive (None: held on its push axis)
    attached: object = None  # the springs' and lumped springs' share of K (sparse, full DOFs), or None
    # a design perturbation of a nominal model (analysis.sensitivity): its modes by Rayleigh-Ritz on the
    # nominal ones (q, n_free x n_modes) instead of a Lanczos solve
    modal_basis: np.ndarray | None = None
    _unit_load_responses: dict = field(default_factory=dict, repr=False)
    _port_responses: dict = field(default_factory=dict, repr=False)

    @property
    def mesh(self):
        return self.model.mesh

    # The reduced matrices T^T K T and T^T M T are made when a reduced model asks for them, not kept beside
    # the factor: a static or modal job has the factor (with K_red's upper triangle) and the full K and M
    # (at 100 k DOFs, 125 MB of a 1 GB job).
    @cached_property
    def K_red(self) -> sp.csr_matrix:
        T = self.dofmap.T
        return (T.T @ self.K.tocsr() @ T).tocsr()

    @cached_property
    def M_red(self) -> sp.csr_matrix:
        T = self.dofmap.T
        return (T.T @ self.M.tocsr() @ T).tocsr()

    def reduced_mass_operator(self) -> spla.LinearOperator:
        """T^T M T as an operator (x -> T^T (M (T x))), without forming it."""
        T, M = self.dofmap.T, self.M
        n = T.shape[1]

        def product(x):
            return T.T @ (M @ (T @ x))

        return spla.LinearOperator((n, n), matvec=product, matmat=product, dtype=float)

    def reference(self, name):
        for r in self.references:
            if r.name == name:
                return r
        raise InputError(f"reference {name!r} is not defined; defined: {[r.name for r in self.references]}")

    # -- solves ------------------------------------------------------------------------------
    def solve_static(self, f_full: np.ndarray | None = None) -> np.ndarray:
        """Full displacement vector under ``f_full`` (default: the file's loads) and the prescribed values."""
        f_full = self.f if f_full is None else f_full
        rhs = self.dofmap.T.T @ (f_full - self.K @ self.dofmap.g)
        q = self.factor.solve(rhs)
        return self.dofmap.expand(q)

    def unit_load_response(self, reference) -> np.ndarray:
        """q (n_free, 6) under a unit force / moment on each of the reference's DOFs, solved once (refined: a
        reduced model's static gain reuses these to the last digits)."""
        if not self._unit_load_responses:  # every reference at once: one block of right-hand sides
            n = len(self.references)
            E = sp.csr_matrix((np.ones(6 * n), (np.concatenate([r.dofs(self.dofmap.n_node_dofs) for r in self.references]),
                                                np.arange(6 * n))), shape=(self.dofmap.n_full, 6 * n))
            Q = self.factor.solve(np.asarray((self.dofmap.T.T @ E).todense()), refine=self.refine).reshape(-1, 6 * n)
            self._unit_load_responses.update({r.name: Q[:, 6 * i: 6 * i + 6] for i, r in enumerate(self.references)})
        return self._unit_load_responses[reference.name]

    def load_states(self, reference) -> np.ndarray:
        """(n_full, 6): the full displacement under a unit force / moment on each of the reference's DOFs."""
        return self.dofmap.expand_homogeneous(self.unit_load_response(reference))

    def release(self):
        """Free the factor now (MKL keeps it until told)."""
        self.factor.free()

    def unload_factor(self):
        """The factor's memory released, and its matrix T^T K T too where the full K is kept to remake it: both
        come back on the next solve (:meth:`~flexdesign.fe.solvers.Factorization.unload`)."""
        K, T = self.K, self.dofmap.T
        self.factor.unload(None if K is None else (lambda: congruence_upper(K.tocsr(), T)))

    def compliance(self, reference) -> np.ndarray:
        """6x6 compliance at a reference point: displacement per unit load, prescribed values excluded."""
        rd = reference.dofs(self.dofmap.n_node_dofs)
        U = self.dofmap.expand_homogeneous(self.unit_load_response(reference))
        C = U[rd]
        return 0.5 * (C + C.T)

    def port_dof(self, port) -> int:
        """The full DOF index of an actuator port (its reference's local x)."""
        dof = int(self.reference(port.reference).dofs(self.dofmap.n_node_dofs)[0])
        if not self.dofmap.prescribed[dof] and port.name not in self.series:
            raise InputError(f"port {port.name!r}: the x DOF of reference {port.reference!r} is not held; "
                             "an actuator port is a fixed (prescribed) DOF: add a [[fix]] on it")
        return dof

    def port_response(self, port) -> tuple[np.ndarray, np.ndarray]:
        """(full displacement, actuator forces) for a unit stroke of ``port``'s actuator, every other held.

        A port held on its push axis: a unit displacement of it.  A port driven through its drive's series
        spring k: a unit stroke of the rod, a force k on the port (the spring grounds it in K).  Forces (N per
        m of stroke) in every actuator, in ``self.ports`` order: a held port's work-conjugate reaction
        g_k^T K u, a sprung one's k (stroke - u_port)."""
        if port.name in self.series:
            rhs = np.zeros(self.dofmap.n_full)
            rhs[self.port_dof(port)] = self.series[port.name]
            u = self.dofmap.expand_homogeneous(self.factor.solve(self.dofmap.T.T @ rhs, refine=self.refine))
        else:
            u = self.dofmap.T @ self.port_interior_response(port) + self.port_unit_fields[port.name]
        Ku = None
        forces = []
        for p in self.ports:
            if p.name in self.series:
                forces.append(self.series[p.name] * ((p.name == port.name) - u[self.port_dof(p)]))
            else:
                Ku = self.K @ u if Ku is None else Ku
                forces.append(self.port_unit_fields[p.name] @ Ku)
        return u, np.array(forces)

    def port_interior_response(self, port) -> np.ndarray:
        """q of a unit displacement of a held ``port``, every other fix held (all solved at once, refined)."""
        if not self._port_responses:
            held = self.held_ports
            G = np.column_stack([self.port_unit_fields[p.name] for p in held])
            Q = self.factor.solve(-np.asarray(self.dofmap.T.T @ (self.K @ G)), refine=self.refine).reshape(-1, G.shape[1])
            self._port_responses.update({p.name: Q[:, k] for k, p in enumerate(held)})
        return self._port_responses[port.name]

    @cached_property
    def port_unit_fields(self) -> dict:
        """Each held port's unit prescribed field (itself and the nodes that follow it), made once."""
        return {p.name: self.dofmap.unit_prescribed(self.port_dof(p)) for p in self.held_ports}

    @property
    def held_ports(self) -> list:
        """The ports held on their push axis (the ones a reduced model releases as static modes)."""
        return [p for p in self.ports if p.name not in self.series]

    def modes(self, n_modes: int):
        """(frequencies Hz, full mode shapes (n_full, n_modes) M-normalised)."""
        t0 = time.perf_counter()
        T = self.dofmap.T
        if self.modal_basis is not None and n_modes <= self.modal_basis.shape[1]:
            w2, q = solvers.ritz(self.factor.matrix_operator(), self.reduced_mass_operator(), self.modal_basis)
            w2, q = w2[:n_modes], q[:, :n_modes]
        else:
            has_mass = abs(T).T @ self.M.diagonal() > 0  # the reduced mass matrix's diagonal is positive there
            w2, q = solvers.modes(self.factor.matrix_operator(), self.reduced_mass_operator(), n_modes, self.factor,
                                  massive=int(np.count_nonzero(has_mass)))
        self.timing["modal_solve_s"] = time.perf_counter() - t0
        if np.any(w2 < -1e-6 * abs(w2).max()):
            raise InputError("model: negative eigenvalue in the modal solve (an inverted element or a mechanism)")
        freqs = np.sqrt(np.clip(w2, 0, None)) / (2 * np.pi)
        return freqs, self.dofmap.expand_homogeneous(q)

    def node_displacements(self, u_full: np.ndarray) -> np.ndarray:
        return u_full[: self.dofmap.n_node_dofs].reshape(-1, 3)

    @property
    def total_mass(self) -> float:
        """Mesh mass plus lumped rigid bodies, kg."""
        lumped = sum(float(m6[0, 0]) for m6 in self.lumped_masses.values())
        return self.material.density * assembly.volume(self.mesh) + lumped

    def sensor_rows(self) -> np.ndarray:
        """(n_sensors, n_full): each sensor's reading as a linear function of the full DOF vector."""
        S = np.zeros((len(self.sensors), self.dofmap.n_full))
        for i, s in enumerate(self.sensors):
            ref = self.reference(s.reference)
            g = constraints.rigid_motion_rows(np.array([s.point]), ref.position)[0]  # (3, 6) global
            S[i, ref.dofs(self.dofmap.n_node_dofs)] = np.array(s.direction) @ g @ ref.to_local.T
        return S

    # -- what analysis reads of any linear system (this one, or a stage assembled from superelements) -----
    def reference_dofs(self, ref) -> np.ndarray:
        """The six DOFs of reference ``ref`` in the state vector (here: the full DOF vector)."""
        return ref.dofs(self.dofmap.n_node_dofs)

    @property
    def prescribed(self) -> np.ndarray:
        return self.dofmap.prescribed

    @property
    def loaded(self) -> bool:
        return bool(np.any(self.f) or np.any(self.dofmap.g))

    def fields(self, u_full: np.ndarray) -> list:
        """The displacement field of a state vector, per part (one part here)."""
        return [PartField("part", self.mesh, self.node_displacements(u_full))]

    def at_rest(self) -> list:
        """The parts by name and mesh, with a zero field (one part here)."""
        return [PartField("part", self.mesh, np.zeros((self.mesh.n_nodes, 3)))]

    def part_stresses(self, u_full: np.ndarray, global_axes: bool = True) -> list:
        """Nodal stress (Pa) of a state vector, per part (one part here, in global axes either way)."""
        from .stress import nodal_stress

        return [nodal_stress(self.mesh, self.material, self.node_displacements(u_full))]

    @property
    def part_materials(self) -> list:
        """Each part's material, in the order of :meth:`fields` (one part here)."""
        return [self.material]

    def thermal_response(self, temperature) -> np.ndarray:
        """Full displacement under a temperature field (:class:`~.thermal.Temperature`) alone: the file's loads
        and prescribed values zero (superpose them); rigid references' bodies expand (:mod:`.thermal`), springs do
        not.  Their stretch is imposed on the tied nodes as a constraint's inhomogeneous part: u = T q + g."""
        from . import thermal

        mesh, dm = self.mesh, self.dofmap
        held = dm.prescribed[: mesh.n_dofs].reshape(-1, 3).all(axis=1)
        g_nodes = thermal.rigid_stretch(mesh.points, self.references, held, temperature, self.material)
        f = np.zeros(dm.n_full)
        f[: mesh.n_dofs] = (thermal.load(mesh, self.material, temperature.at(mesh.points))
                            - thermal.stiffness_times(mesh, self.material, g_nodes))
        u = dm.expand_homogeneous(self.factor.solve(dm.T.T @ f))
        u[: mesh.n_dofs] += g_nodes.ravel()
        return u

    def thermal_fields(self, u_full: np.ndarray, temperature) -> list:
        return self.fields(u_full)

    def thermal_stresses(self, u_full: np.ndarray, temperature) -> list:
        """Nodal stress (Pa) of a thermal state: the mechanical stress less the free expansion's."""
        from . import thermal

        correction = thermal.stress_correction(self.material, temperature.at(self.mesh.points))
        return [s + correction for s in self.part_stresses(u_full)]

    def stresses(self, states: list, global_axes: bool = True, nodes: dict | None = None) -> list:
        """[state][part] nodal stress of several states: one pass of the shape gradients for all of them (in
        global axes either way: one part); ``nodes``: {"part": the nodes to recover it at}."""
        from .stress import nodal_stresses

        return [[s] for s in nodal_stresses(self.mesh, self.material, [self.node_displacements(u) for u in states],
                                            nodes=(nodes or {}).get("part"))]

    def modal_matrices(self, shapes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(shapes^T K shapes, shapes^T M shapes) over the free DOFs, for full shapes of this model's DOF map (a
        nominal model's modes projected on a perturbed model of the same DOFs: a mode pair's splitting)."""
        q = shapes[self.dofmap.independent]
        return q.T @ (self.factor.matrix_operator() @ q), q.T @ (self.reduced_mass_operator() @ q)

    def effective_mass_fractions(self, shapes: np.ndarray, about: np.ndarray) -> np.ndarray:
        """(n_modes, 6): each mode's effective mass / the moving DOFs' mass (or inertia about ``about``)."""
        R = constraints.rigid_vectors(self.dofmap, self.mesh.points, self.references, about)
        MR = self.M @ R
        gamma = shapes.T @ MR  # participation factors (shapes are M-normalised)
        total = np.einsum("ij,ij->j", R, MR)
        return gamma**2 / np.where(total > 0, total, np.inf)

    def mesh_summary(self) -> dict:
        mesh = self.mesh
        return {"nodes": int(mesh.n_nodes), "elements": int(len(mesh.elements)), "dofs": int(self.dofmap.n_free),
                "element": mesh.element_type}

    # -- construction --------------------------------------------------------------------------
    @classmethod
    def build(cls, model, spec, timing: dict | None = None, refine: int = 0, keep_stiffness: bool = True,
              progress=None, nearby: solvers.Factorization | None = None, nominal_dofmap=None,
              mass: bool = True, stiffness_of: "Problem | None" = None) -> "Problem":
        """``refine``: iterative refinement of the reference and port solves (a reduced model needs them
        exact to the last digits: ``REFINE_FOR_REDUCTION``); ``keep_stiffness = False``: the full K is not
        kept beside the factor (a part reduced to a superelement needs only the factor and M: 0.8 GB of the
        Li stage guider's peak); ``nearby``: the factor of the nominal model this one perturbs (same mesh, nodes
        moved: a design sensitivity), its solves refined on that instead of a factorisation, and
        ``nominal_dofmap`` that model's DOF map, which this one's must equal; ``mass = False``: no M (a statics-only
        model: the nonlinear statics' own, 0.1 GB of the notch guider's peak; M is then None); ``stiffness_of``: a
        model of the same mesh, material and springs held otherwise (a stroke's extra fix) whose full K this one
        shares instead of assembling its own.  The steps: what is attached where
        (:func:`_attachments`), the DOF map and the rigid-body check, K and M, the loads, one factorisation."""
        timing = {} if timing is None else timing
        a, dofmap, K, M, attached, f = _assembled(model, spec, timing, progress, nominal_dofmap, mass, stiffness_of)
        t0 = time.perf_counter()
        # only the upper triangle of T^T K T is kept (the full one is freed before the factorisation);
        # Problem.K_red remakes it for a reduced model
        T = dofmap.T
        upper = congruence_upper(K, T)
        shared = _shares_stiffness(stiffness_of, dofmap.n_full, mass)
        K = (stiffness_of.K if shared else SymmetricMatrix.from_full(K)) if keep_stiffness else None  # one triangle
        M = SymmetricMatrix.from_full(M) if M is not None else None
        timing["reduction_s"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        release_freed_memory()  # the full K, M and T^T K T, freed, off the heap before the factor is allocated
        if nearby is not None:
            factor = solvers.NearbyFactorization(upper, nearby)
        else:
            factor = solvers.Factorization(upper, upper=True,
                                           progress=progress if dofmap.n_full >= LONG_WORK_DOFS else None)
        del upper
        timing["factorization_s"] = time.perf_counter() - t0
        timing.update({f"factorization_{phase}_s": t for phase, t in getattr(factor, "seconds", {}).items()})
        timing["solver"] = factor.backend
        if getattr(factor, "predicted_bytes", None):
            timing["factor_memory_predicted_gb"] = factor.predicted_bytes / 1e9  # PARDISO's analysis phase
        return cls(model, spec.material, a.references, dofmap, K, M, f, factor, timing, a.sensors, a.ports,
                   a.lumped_masses, refine, series=a.series, drives=a.drives, attached=attached)

    @classmethod
    def assembled(cls, model, spec, nominal_dofmap=None) -> "Problem":
        """The model's DOF map, K and M (whole, CSR) and loads, nothing reduced or factorised (``factor`` None): what
        a design perturbation's first-order reduction needs (:class:`.substructure.Linearisation`: products only)."""
        timing = {}
        a, dofmap, K, M, attached, f = _assembled(model, spec, timing, None, nominal_dofmap)
        return cls(model, spec.material, a.references, dofmap, K, M, f, None, timing, a.sensors, a.ports,
                   a.lumped_masses, series=a.series, drives=a.drives, attached=attached)


def _assembled(model, spec, timing: dict, progress, nominal_dofmap, mass: bool = True, stiffness_of=None):
    """(attachments, DOF map, K, M, attached springs, load vector): what is attached where, the DOF map and the
    rigid-body check, K and M over the full DOFs, the loads."""
    _check_size(model, spec)
    t0 = time.perf_counter()
    a = _attachments(model, spec)
    dofmap = constraints.build_dofmap(model.mesh.n_nodes, model.mesh.points, a.references, a.node_fixes,
                                      a.reference_fixes)
    constraints.check_constrained(model.mesh.points, model.mesh.elements, a.references, dofmap, a.grounded())
    if nominal_dofmap is not None and not constraints.same_structure(nominal_dofmap, dofmap):
        raise InputError("sensitivity: the perturbed model holds or ties other DOFs than the nominal one")
    timing["constraints_s"] = time.perf_counter() - t0
    if progress and dofmap.n_full >= LONG_WORK_DOFS:
        progress(f"assembling K and M ({len(model.mesh.elements)} elements, {dofmap.n_full} DOFs)")
    t0 = time.perf_counter()
    if _shares_stiffness(stiffness_of, dofmap.n_full, mass):
        K, attached = stiffness_of.K.tocsr(), stiffness_of.attached  # the full K does not depend on the fixes
        M = stiffness_of.M.tocsr() if mass else None
    else:
        K, M, attached = _matrices(model.mesh, spec, a, dofmap.n_full, mass)
    timing["assembly_s"] = time.perf_counter() - t0
    f = _load_vector(model, spec, a.by_name, dofmap)
    return a, dofmap, K, M, attached, f


@dataclass
class PartField:
    """A displacement field on one part's mesh (m): what stress recovery, probes and VTU files read."""

    name: str
    mesh: object
    displacement: np.ndarray  # (n_nodes, 3)


@dataclass
class _Attachments:
    """What a model's description attaches where: references (placed), fixes, springs, lumped parts."""

    references: list
    by_name: dict
    node_fixes: list
    reference_fixes: list
    sensors: list
    ports: list
    lumped_masses: dict
    lumped_springs: dict
    springs: tuple  # the file's and the drives'
    series: dict = field(default_factory=dict)
    drives: dict = field(default_factory=dict)

    def grounded(self) -> dict:
        """Reference DOFs held by a spring to ground (for the rigid-body check)."""
        out = {}
        for s in self.springs:
            out.setdefault(self.by_name[s.reference].index, []).extend(d for d in range(6) if s.stiffness[d] > 0)
        for name, k6 in self.lumped_springs.items():
            out.setdefault(self.by_name[name].index, []).extend(d for d in range(6) if k6[d, d] > 0)
        return out


def check_attachments(model, spec):
    """What :meth:`Problem.build` checks before any assembly: the mesh's size against ``max_dofs``, every
    reference, fix, load, spring, sensor and port against the model's regions and references (``flexdesign
    mesh`` refuses what ``analyze`` would)."""
    _check_size(model, spec)
    a = _attachments(model, spec)
    for ld in spec.loads:
        if ld.region:
            model.region(ld.region, "load")
    return a


def _check_size(model, spec):
    mesh, limit = model.mesh, spec.mesh.max_dofs
    if limit is not None and mesh.n_dofs > limit:
        size = model.mesh_info.get("size_m")
        raise InputError(f"mesh.max_dofs: the mesh has {mesh.n_dofs} DOFs ({len(mesh.elements)} {mesh.etype.name} "
                         f"elements{f', size {size:.3g} m' if size else ''}), more than max_dofs = {limit}; "
                         "coarsen mesh.size (or thicken the thinnest feature) or raise mesh.max_dofs")


def _attachments(model, spec) -> _Attachments:
    references = resolve_references(model, spec)
    by_name = {r.name: r for r in references}
    sensors = _merged(spec.sensors, model.default_sensors)
    ports = _merged(spec.ports, model.default_ports)
    driven = drive_ports(ports, spec.drive, list(spec.fixes) if spec.fixes else list(model.default_fixes))
    fix_specs, springs = driven.fixes, tuple(spec.springs) + tuple(driven.springs)

    def resolved(matrices, what):  # a kind may give a matrix as a function of the material
        for name in matrices:
            if name not in by_name:
                raise InputError(f"{what}: reference {name!r} is not defined")
        return {name: np.asarray(m6(spec.material) if callable(m6) else m6, float) for name, m6 in matrices.items()}

    for what, items in (("fix", fix_specs), ("load", spec.loads), ("spring", springs),
                        ("sensor", sensors), ("port", ports)):
        for item in items:
            if getattr(item, "reference", None) and item.reference not in by_name:
                raise InputError(f"{what}.reference: unknown reference {item.reference!r} (allowed "
                                 f"{', '.join(by_name) or 'none defined'})")
    node_fixes, ref_fixes = [], []
    for fx in fix_specs:
        if fx.region:
            node_fixes.append((model.region(fx.region, "fix").nodes, fx.dofs, fx.values, fx.region))
        else:
            ref_fixes.append((by_name[fx.reference], fx.dofs, fx.values))
    return _Attachments(references, by_name, node_fixes, ref_fixes, sensors, ports,
                        resolved(model.lumped_masses, "lumped mass"), resolved(model.lumped_springs, "lumped spring"),
                        springs, driven.series, driven.drives)


def _shares_stiffness(other, n_full: int, mass: bool) -> bool:
    """Whether ``other`` (Problem.build's ``stiffness_of``) can give its full K (and M, where ``mass``)."""
    return (other is not None and other.K is not None and other.dofmap.n_full == n_full
            and (not mass or other.M is not None))


def _matrices(mesh, spec, a: _Attachments, n_full: int, mass: bool = True):
    """K and M over the full DOFs (nodes, then six per reference): the mesh's, the springs, the lumped parts (M
    None where not ``mass``)."""
    K, M = (_padded(X, n_full) if X is not None else None for X in assembly.assemble(mesh, spec.material, mass))
    attached = attached_stiffness(a, n_full, mesh.n_dofs)
    if attached is not None:
        K = (K + attached).tocsr()
    if a.lumped_masses and M is not None:
        M = (M + _lumped(a.lumped_masses, a.by_name, n_full, mesh.n_dofs)).tocsr()
    return K, M, attached


def attached_stiffness(a: _Attachments, n_full: int, nd: int):
    """The springs to ground and the lumped springs over the full DOFs (None when there are none): what a
    model adds to its mesh's stiffness, linear in any analysis (the nonlinear one too)."""
    parts = []
    if a.springs:
        diag = np.zeros(n_full)
        for s in a.springs:
            diag[a.by_name[s.reference].dofs(nd)] += s.stiffness
        parts.append(sp.diags(diag, format="csr"))
    if a.lumped_springs:
        parts.append(_lumped(a.lumped_springs, a.by_name, n_full, nd))
    return sum(parts[1:], parts[0]).tocsr() if parts else None


def _lumped(matrices, by_name, n_full, nd):
    """Every 6x6 block in one sparse matrix: one addition to the big one."""
    rows, cols, vals = [], [], []
    for name, m6 in matrices.items():
        rd = by_name[name].dofs(nd)
        r, c = np.meshgrid(rd, rd, indexing="ij")
        rows.append(r.ravel()), cols.append(c.ravel()), vals.append(m6.ravel())
    return sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n_full, n_full))


def _padded(A: sp.csr_matrix, n: int) -> sp.csr_matrix:
    """``A`` as the top-left block of an n x n matrix (the reference DOFs' empty rows), sharing its arrays."""
    if A.shape[0] == n:
        return A
    indptr = np.concatenate([A.indptr, np.full(n - A.shape[0], A.indptr[-1], A.indptr.dtype)])
    return sp.csr_matrix((A.data, A.indices, indptr), shape=(n, n))


def _load_vector(model, spec, by_name: dict, dofmap) -> np.ndarray:
    mesh = model.mesh
    f = np.zeros(dofmap.n_full)
    for ld in spec.loads:
        if ld.reference:
            rd = by_name[ld.reference].dofs(dofmap.n_node_dofs)
            if ld.force is not None:
                f[rd[:3]] += ld.force
            if ld.moment is not None:
                f[rd[3:]] += ld.moment
            continue
        region = model.region(ld.region, "load")
        faces = region.faces(mesh)
        face_type = mesh.etype.face_type
        if len(faces) == 0:
            if ld.pressure is not None:
                raise InputError(f"load: region {ld.region!r} has no boundary faces to carry a pressure")
            f[: mesh.n_dofs] += _nodal_share(mesh.n_dofs, region.nodes, ld.force)
        elif ld.pressure is not None:
            f[: mesh.n_dofs] += loads.pressure_load(mesh.n_dofs, mesh.points, faces, face_type, ld.pressure)
        else:
            f[: mesh.n_dofs] += loads.distributed_force(mesh.n_dofs, mesh.points, faces, face_type, ld.force, ld.region)
    return f


def resolve_references(model, spec) -> list:
    """The file's reference points plus the kind's defaults (a file's own of the same name wins), placed
    and weighted as the solver uses them: at ``point`` or the centroid of the coupled nodes; averaging
    couplings weighted by the consistent area of the region's faces."""
    mesh = model.mesh
    references = []
    for i, r in enumerate(_merged(spec.references, model.default_references)):
        region = model.region(r.region, f"reference {r.name!r}")
        faces = region.faces(mesh)
        if r.coupling == "averaging" and len(faces):
            weights = loads.tributary_weights(mesh.n_nodes, mesh.points, faces, mesh.etype.face_type)[region.nodes]
            keep = weights > 0  # tri6 corners carry no consistent area
            nodes, weights = region.nodes[keep], weights[keep]
        else:
            nodes, weights = region.nodes, np.ones(len(region.nodes))
        position = np.array(r.point) if r.point is not None else mesh.points[nodes].mean(axis=0)
        axes = np.array(r.axes, dtype=float) if r.axes is not None else None
        references.append(constraints.Reference(r.name, position, nodes, r.coupling, weights, i, axes))
    return references


def _merged(own, defaults):
    names = {item.name for item in own}
    return list(own) + [d for d in defaults if d.name not in names]


def _nodal_share(n_dofs, nodes, force):
    """A force on a node set without faces: equal shares per node."""
    f = np.zeros(n_dofs)
    for i in range(3):
        f[3 * nodes + i] += force[i] / len(nodes)
    return f
