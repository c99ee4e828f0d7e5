"""``flexdesign analyze --nonlinear``: large-deflection statics of a description, beside its linear answer.

Two phases on one monolithic model (:mod:`flexdesign.fe.nonlinear`; superelements are linear, so a stage runs
its merged model here): the file's loads and prescribed values ramped over ``[analysis] steps``, then, with a
``[analysis] stroke``, its driver swept over the range from the loaded state (both sides of zero from there).
The driver is a reference's DOF (held, then prescribed), an actuator port (held: prescribed; through its drive's
series spring: the rod's stroke, a force k s on the port) or a stage's pose DOF through every port at the linear
J^-1 M_S2P^-1 ratios.  Every recorded step keeps every reference's six DOFs and reactions, the sensors, the probes
and the peak von Mises stress (Cauchy, on the deformed configuration); the linear model's answer at the same
driver values sits beside it.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np

from .. import geometry
from ..errors import InputError
from ..fe import nonlinear as nl
from ..fe.problem import Problem, PartField
from ..fe.stress import nodal_stresses, von_mises
from ..inputs import DOF_NAMES, FixSpec
from .analyze import Static, probe_figures

IMPERFECTION_REACH = 10.0  # an imperfection's mode must buckle the part within this multiple of the loads
EXIT_NOT_CONVERGED = 4  # the CLI's exit code when the path stops short (a failed step or a buckling load)


@dataclass
class NonlinearAnalysis:
    problem: Problem
    path: nl.Path
    linear: list  # the linear model's full state at each recorded step
    stroke: object | None  # StrokeSpec
    driver: dict  # what the stroke drives: {"kind", "dof" or "ports", "unit"}
    drive: object = None  # its unit Drive (fe.nonlinear)
    stresses: list = field(default_factory=list)  # (n_nodes, 6) Cauchy per recorded step
    model: object = None  # the fe.nonlinear model (its reactions at prescribed DOFs follow the finite rotations)
    results: dict = field(default_factory=dict)


def run(spec, steps: int | None = None, stroke=None, progress=None, problem: Problem | None = None) -> NonlinearAnalysis:
    """The nonlinear path of ``spec`` (``steps``/``stroke`` override its [analysis]); ``problem``: the linear
    analysis' own monolithic model, reused when the stroke needs no extra fix."""
    t0 = time.perf_counter()
    steps = steps or spec.analysis.steps
    stroke = stroke if stroke is not None else spec.analysis.stroke
    if not spec.loads and stroke is None and not any(f.values and any(f.values) for f in spec.fixes):
        # loads and prescribed values come from the file alone (a kind adds fixes and references, never loads)
        raise InputError("analysis.nonlinear: nothing to follow - the file has no [[load]], no prescribed [[fix]] value "
                         "and no [analysis.stroke] (add one: [analysis.stroke] reference = \"<a reference>\", dof = \"z\" - a stage: "
                         "pose = \"z\" - and range = [\"0 um\", \"80 um\"])")
    problem = _problem(spec, stroke, problem)
    imperfection = None
    if spec.analysis.imperfection is not None:
        problem, imperfection = _imperfect(spec, stroke, problem)
    drive, driver = _drive(problem, spec, stroke)
    model = nl.NonlinearModel(problem, drive)
    linear_load = problem.solve_static() if problem.loaded else np.zeros(problem.dofmap.n_full)
    linear_drive = _linear_response(problem, drive)
    limits = {"lambda": model.buckling_factors(linear_load) if problem.loaded else (),
              "stroke": model.buckling_factors(linear_drive) if stroke is not None else ()}
    n_points = (steps if problem.loaded else 0) + (stroke.steps if stroke is not None else 0)
    if progress:
        progress.start(n_points, 0, unit="steps")
    path = nl.Path()
    if problem.loaded:
        path = nl.follow(model, [((k + 1) / steps, 0.0) for k in range(steps)], limits=limits, progress=progress)
    if stroke is not None and path.converged:
        path = _stroke_path(model, path, stroke, limits, progress)
    model.release()
    path.seconds = time.perf_counter() - t0
    linear = [s.load_factor * linear_load + s.stroke * linear_drive for s in path.steps]
    result = NonlinearAnalysis(problem, path, linear, stroke, driver, drive, model=model)
    result.stresses = nodal_stresses(problem.mesh, problem.material,
                                     [problem.node_displacements(s.u) for s in path.steps], large=True)
    result.results = _results(result, spec, limits, model)
    result.results["nonlinear"]["imperfection"] = imperfection
    return result


def _imperfect(spec, stroke, problem) -> tuple[Problem, dict]:
    """The model with its geometry perturbed by the first linear buckling mode of the file's loads, scaled to
    ``[analysis] imperfection`` at its largest nodal displacement."""
    amplitude = spec.analysis.imperfection
    if not problem.loaded:
        raise InputError("analysis.imperfection: takes the buckling mode of the file's loads, and the file has none "
                         "(add a [[load]])")
    found = nl.NonlinearModel(problem).buckling_mode(problem.solve_static())
    if found is None:
        raise InputError("analysis.imperfection: the file's loads have no positive linear buckling load to take a "
                         "mode from (they stiffen the part); leave imperfection out")
    factor, mode = found
    if factor > IMPERFECTION_REACH:
        raise InputError(f"analysis.imperfection: the file's loads reach only 1/{factor:.4g} of their first linear "
                         f"buckling load; an imperfection seeds a branch past a bifurcation the loads come near "
                         f"(buckling load factor <= {IMPERFECTION_REACH:g}); leave it out")
    shape = mode[: problem.dofmap.n_node_dofs].reshape(-1, 3)
    shape = shape * (amplitude / np.linalg.norm(shape, axis=1).max())
    model = problem.model
    model = replace(model, mesh=replace(model.mesh, points=model.mesh.points + shape))
    return _problem(spec, stroke, None, model), {
        "amplitude_m": amplitude, "mode_load_factor": factor,
        "note": f"the geometry is perturbed by the first linear buckling mode of the loads (load factor {factor:.4g}) "
                f"scaled to {amplitude:.3g} m: the path is the imperfect part's (past a bifurcation, its post-buckling "
                "branch), not the perfect one's"}


def _problem(spec, stroke, problem, model=None):
    """The monolithic model (``model``, or ``problem``'s, or built), with the stroke's reference DOF held (its
    prescribed value is the stroke)."""
    from .system import refuse_mixed_monolithic

    refuse_mixed_monolithic(spec, "full")
    model = model if model is not None else problem.model if problem is not None else geometry.build(spec)
    fix = None
    if stroke is not None and stroke.reference is not None:
        fixes = tuple(spec.fixes) or tuple(model.default_fixes)
        held = any(f.reference == stroke.reference and stroke.dof in f.dofs for f in fixes)
        if not held:
            fix = FixSpec(dofs=(stroke.dof,), reference=stroke.reference)
            spec = replace(spec, fixes=fixes + (fix,))
    if problem is None or fix is not None or model is not problem.model:
        shared = problem if problem is not None and model is problem.model else None  # its K: the same matrix
        if problem is not None:
            problem.unload_factor()  # the linear analysis' factor, refactorised if anything asks for it again
        problem = Problem.build(model, spec, {}, mass=False, stiffness_of=shared)  # statics: no M
    return problem


def _drive(problem, spec, stroke) -> tuple[nl.Drive | None, dict]:
    """The stroke's unit driver (prescribed values and loads per m or rad) and what it drives."""
    if stroke is None:
        return None, {}
    dm, n = problem.dofmap, problem.dofmap.n_full
    prescribed, force = np.zeros(n), np.zeros(n)
    if stroke.reference is not None:
        ref = problem.reference(stroke.reference)
        dof = int(ref.dofs(dm.n_node_dofs)[stroke.dof])
        return nl.Drive(dm.unit_prescribed(dof), force), {"kind": "reference", "dof": dof, "ports": {},
                                                          "unit": "rad" if stroke.dof >= 3 else "m"}
    if stroke.port is not None:
        ports = {p.name: p for p in problem.ports}
        if stroke.port not in ports:
            raise InputError(f"analysis.stroke.port: unknown port {stroke.port!r} (allowed {', '.join(ports) or 'none'})")
        ratios = {stroke.port: 1.0}
    else:
        ratios = _pose_ratios(problem, spec, stroke)
    for name, c in ratios.items():
        port = next(p for p in problem.ports if p.name == name)
        dof = problem.port_dof(port)
        if name in problem.series:
            force[dof] += c * problem.series[name]
        else:
            prescribed += c * dm.unit_prescribed(dof)
    unit = "rad" if stroke.pose is not None and stroke.pose >= 3 else "m"
    return nl.Drive(prescribed, force), {"kind": "port" if stroke.port else "pose", "ports": ratios, "unit": unit}


def _pose_ratios(problem, spec, stroke) -> dict:
    """Strokes per unit pose DOF: the linear J^-1 M_S2P^-1 of the stage (what its controller commands)."""
    from .analyze import port_figures, transmission
    from .stage import sensor_to_pose

    stage = problem.model.stage
    if stage is None or not problem.ports or not problem.sensors:
        raise InputError("analysis.stroke.pose: drives a stage's pose through its ports and sensors; this model has "
                         "none (use reference and dof)")
    if stroke.pose not in stage.motion.working:
        raise InputError(f"analysis.stroke.pose: got {DOF_NAMES[stroke.pose]!r} (allowed the stage's working DOFs "
                         f"{[DOF_NAMES[d] for d in stage.motion.working]})")
    J = transmission(problem, port_figures(problem))
    to_strokes = np.linalg.solve(J, np.linalg.inv(sensor_to_pose(problem, stage)))
    column = to_strokes[:, list(stage.motion.working).index(stroke.pose)]
    return {p.name: float(c) for p, c in zip(problem.ports, column)}


def _linear_response(problem, drive) -> np.ndarray:
    """The linear model's full state for one unit of the driver."""
    if drive is None:
        return np.zeros(problem.dofmap.n_full)
    T = problem.dofmap.T
    rhs = T.T @ (drive.force - problem.K @ drive.prescribed)
    return drive.prescribed + T @ problem.factor.solve(rhs, refine=problem.refine)


def _stroke_path(model, path, stroke, limits, progress) -> nl.Path:
    """The stroke's points from the loaded state: each side of zero walked outwards from it."""
    start = path.steps[-1] if path.steps else None
    lam = start.load_factor if start else 0.0
    values = stroke.values
    up = [v for v in values if v > 0]
    down = [v for v in values[::-1] if v < 0]
    branches = []
    for side in (down, up):
        if side:
            branches.append(nl.follow(model, [(lam, v) for v in side], start=start, limits=limits, progress=progress))
            model.release()
    zero = []
    if 0 in values:  # the loaded (or unloaded) state is the sweep's zero point
        zero = [start or nl.rest(model)]
        if progress:
            progress.advance(note="stroke 0")
    down_steps = branches[0].steps[::-1] if down else []
    up_steps = branches[-1].steps if up else []
    out = nl.Path(path.steps + down_steps + zero + up_steps, first_stroke=len(path.steps))
    failed = [b for b in branches if not b.converged]
    if failed:
        out.converged, out.message = False, "; ".join(b.message for b in failed)
        out.buckling = next((b.buckling for b in failed if b.buckling), None)
    return out


def _results(a: NonlinearAnalysis, spec, limits, model) -> dict:
    # long: one pass over the recorded steps writes the nonlinear and stroke tables side by side
    p, path = a.problem, a.path
    nd = p.dofmap.n_node_dofs
    prescribed_refs = {ref.name: [int(d) for d in ref.dofs(nd) if p.dofmap.prescribed[d]] for ref in p.references}
    prescribed = {d for dofs in prescribed_refs.values() for d in dofs}
    S = p.sensor_rows()
    vm = [float(von_mises(s).max()) for s in a.stresses]
    references = {}
    for ref in p.references:
        dofs = ref.dofs(nd)
        reactions = [[a.model.reaction(s, int(d)) if int(d) in prescribed else 0.0 for d in dofs]
                     for s in path.steps]
        references[ref.name] = {"displacement": [s.u[dofs].tolist() for s in path.steps], "reaction": reactions,
                                "linear_displacement": [u[dofs].tolist() for u in a.linear]}
    probes = {}
    for k, s in enumerate(path.steps):
        static = Static(s.u, [PartField("part", p.mesh, p.node_displacements(s.u))], [a.stresses[k]], True)
        for name, v in probe_figures(spec, static).items():
            entry = probes.setdefault(name, {"point_m": v["point_m"], "displacement": [], "von_mises_pa": []})
            entry["displacement"].append(v["displacement"]), entry["von_mises_pa"].append(v["von_mises_pa"])
    out = {"nonlinear": {
        "formulation": "total Lagrangian, St Venant-Kirchhoff (tet10/hex20), dead loads; rigid references with finite "
                       "rotations (rotation vector), averaging references reporting their region's finite rigid fit; "
                       "Newton-Raphson (modified while it contracts), failed steps cut back",
        "load_factors": [s.load_factor for s in path.steps], "strokes": [s.stroke for s in path.steps],
        "references": references, "probes": probes, "max_von_mises_pa": vm,
        "iterations": [s.iterations for s in path.steps], "tangents": model.tangents,
        "force_evaluations": model.force_evaluations, "converged": path.converged, "message": path.message,
        "buckling": path.buckling, "limitation": path.limitation,
        "linear_buckling_estimate": {k: [None if v is None else float(v) for v in vals] for k, vals in limits.items()},
        "sensors": {s.name: [float(row @ st.u) for st in path.steps] for s, row in zip(p.sensors, S)},
        "seconds": path.seconds, "dofs": int(p.dofmap.n_free)}}
    if a.stroke is not None:
        out["stroke"] = _stroke_curves(a, S)
    return out


def _stroke_curves(a: NonlinearAnalysis, S) -> dict:
    """The stroke's curves over its recorded points (the load phase left out): the driver's value, its force
    and tangent stiffness, every reference DOF, every sensor, the peak stress, the linear answers beside."""
    p, d = a.problem, a.driver
    nd = p.dofmap.n_node_dofs
    points = list(enumerate(a.path.steps))[a.path.first_stroke:] if a.path.first_stroke is not None else []
    values = [s.stroke for _, s in points]
    curves = {"driver": a.stroke.label, "unit": d["unit"], "values": values,
              "max_von_mises_pa": [float(von_mises(a.stresses[k]).max()) for k, _ in points]}
    forces, linear_forces = _driver_forces(a, points)
    curves.update(forces)
    if "force" in forces and len(values) > 1:
        curves["tangent_stiffness"] = np.gradient(np.array(forces["force"]), np.array(values)).tolist()
    curves["linear"] = {**linear_forces}
    for ref in p.references:
        dofs = ref.dofs(nd)
        curves[ref.name] = {DOF_NAMES[j]: [float(s.u[dofs[j]]) for _, s in points] for j in range(6)}
        curves["linear"][ref.name] = {DOF_NAMES[j]: [float(a.linear[k][dofs[j]]) for k, _ in points] for j in range(6)}
    for sensor, row in zip(p.sensors, S):
        curves[sensor.name] = [float(row @ s.u) for _, s in points]
        curves["linear"][sensor.name] = [float(row @ a.linear[k]) for k, _ in points]
    return curves


def _driver_forces(a: NonlinearAnalysis, points) -> tuple[dict, dict]:
    """The driving force per point (N, or N*m for a rotation): a reference DOF's reaction; each actuator's force
    (held port: its reaction; through a series spring k: k (stroke - port displacement))."""
    p, d = a.problem, a.driver
    if d["kind"] == "reference":
        linear = _linear_reactions(a, points, p.dofmap.unit_prescribed(d["dof"]))
        return {"force": [a.model.reaction(s, d["dof"]) for _, s in points]}, {"force": linear}
    per_port, linear = {}, {}
    for port in p.ports:
        dof = p.port_dof(port)
        c = d["ports"].get(port.name, 0.0)
        if port.name in p.series:
            k = p.series[port.name]
            per_port[port.name] = [float(k * (c * s.stroke - s.u[dof])) for _, s in points]
            linear[port.name] = [float(k * (c * s.stroke - a.linear[i][dof])) for i, s in points]
        else:
            per_port[port.name] = [a.model.reaction(s, dof) for _, s in points]
            linear[port.name] = _linear_reactions(a, points, p.dofmap.unit_prescribed(dof))
    out = {"actuator_forces": per_port}
    lin = {"actuator_forces": linear}
    if d["kind"] == "port":
        out["force"], lin["force"] = per_port[a.stroke.port], linear[a.stroke.port]
    return out, lin


def _linear_reactions(a, points, g) -> list:
    """g^T (K u - f) of the linear states: the linear model's reaction at a prescribed DOF."""
    p = a.problem
    out = []
    for i, s in points:
        u = a.linear[i]
        f = s.load_factor * p.f + (s.stroke * a.drive.force if a.drive is not None else 0.0)
        out.append(float(g @ (p.K @ u - f)))
    return out
