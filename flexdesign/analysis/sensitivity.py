"""Design sensitivities: the derivative of every headline figure of an analysis with respect to every parameter
of its description, from one factorisation (Nastran SOL 200's and CalculiX's ``*SENSITIVITY`` semi-analytic way).

For each parameter p the model is built at p - h and p + h with the *nominal mesh morphed* onto each geometry
(:mod:`flexdesign.geometry.morph`: same nodes, same elements, only their coordinates move — the design velocity
field), its matrices assembled at the moved coordinates, and solved on the **nominal factorisation** (iterative
refinement: :class:`~flexdesign.fe.solvers.NearbyFactorization`, three or four back-substitutions a solve) with its
modes by Rayleigh-Ritz on the nominal modes (exact to second order: the central difference of those eigenvalues
is phi^T (K' - lambda M') phi).  Every figure of ``results.json`` is then computed by the same code as the
analysis' own, and its derivative is the central difference (f(p + h) - f(p - h)) / 2h, h = 1e-4 p: exact to
~1e-8 of the figure (the truncation error is h^2, no re-meshing noise enters).  A stage solved from superelements
does this per part, to first order: a lever's parameter changes only the lever, whose reduced matrices at p + h
are Rayleigh-Ritz on its nominal basis (K and M assembled at the moved nodes; the constraint modes with their
interior change, solved once on the nominal factor: :class:`~flexdesign.fe.substructure.Linearisation`),
and p - h is the same change reversed: one assembly per part parameter, no factorisation, no second side; a
parameter of the stage itself (the movable mass, the sensors' radius, an actuator's misalignment) changes no part
and costs one small dense solve a side.

Where the morph is impossible (the perturbed geometry has other curves, another number of element layers) the
parameter falls back to a central difference of complete re-analyses (re-meshed, h = 1e-2 p), said per parameter
(``sensitivity.parameters[].method``).  Non-smooth figures: the full-stroke peak von Mises is differentiated at
the peak's node and corner (the morph keeps the node; where the peak moves to another node or corner between
p - h and p + h, a note says so: the peak has a kink there); a perturbed design's corners are recovered only at
the nominal peak's and fatigue's weakest nodes (within 2 % of them: :class:`~.stage.Candidates`), where alone a
step of 1e-4 p can put the peak; modes closer than 0.1 % are a pair whose sorted
frequencies are differentiated (a splitting is not differentiable: a note says which).
"""

from __future__ import annotations

import hashlib
import math
import re
import time
from dataclasses import dataclass, field

import numpy as np

from .. import geometry
from ..errors import InputError
from ..inputs.schema import ListOf, Nested, Number, Quantity, Vector
from ..units import DIMENSIONS
from .analyze import analyze
from ..fe.assembly import reusing_patterns
from ..fe.substructure import MOVED
from .stage import Candidates
from .system import Perturbation, method_of

RELATIVE_STEP = 1e-4  # of the morphed central difference (its truncation error: ~1e-8 of a figure)
REMESHED_STEP = 1e-2  # of a re-meshed central difference (mesh noise / 2h must stay small)
FLOOR = {"length": 1e-8, "angle": 1e-6}  # the step of a parameter whose nominal value is zero (SI); else 1e-4
PAIR = 1e-3  # two modes this close (relative) are a pair
ZERO = 1e-6  # a parasitic motion this far below its group's largest is round-off

# the headline figures (results.json key paths, dotted as study outputs name them)
FIGURES = [re.compile(p + "$") for p in (
    r"mass_kg", r"modes\.\d+\.frequency_hz", r"modes_by_label\.\w+", r"J\.\d+\.\d+", r"M_S2P\.\d+\.\d+",
    r"references\.[^.]+\.stiffness\.(\d)\.\1", r"working_stiffness\.\w+", r"constraint_stiffness\.\w+",
    r"stiffness_ratios\.[\w/]+", r"coupling\.\w+\.parasitic\.\w+",
    r"full_stroke\.(max_von_mises_pa|safety_factor|actuator_stroke_needed_m|actuator_force_needed_n)",
    r"ports\.[^.]+\.force_per_stroke_n_per_m", r"stress\.max_von_mises_pa", r"max_displacement_m",
    r"guidance\.(working_stiffness|constraint_stiffness|stiffness_ratio|parasitic)\.[\w/.]+",
    r"guidance\.full_stroke\.(max_von_mises_pa|safety_factor)", r"probes\.[^.]+\.von_mises_pa",
    r"fatigue\.safety_factor")]


@dataclass
class Parameter:
    """One design parameter: its dotted description key, nominal value (SI), SI unit and how it was differenced."""

    key: str
    value: float
    unit: str
    dimension: str = ""  # units.DIMENSIONS' name ("" for a plain number)
    step: float = 0.0  # half the central difference's span (SI)
    method: str = ""
    seconds: float = 0.0


@dataclass
class Sensitivities:
    """d figure / d parameter (SI per SI) of every headline figure, and the elasticities p/f df/dp."""

    parameters: list
    nominal: dict  # figure -> value
    derivatives: dict  # figure -> {parameter key: derivative}
    notes: list = field(default_factory=list)
    seconds: float = 0.0
    pairs: list = field(default_factory=list)  # each mode pair's 2 x 2 modal matrices and their derivatives

    @property
    def elasticities(self) -> dict:
        values = {p.key: p.value for p in self.parameters}
        return {f: {k: (values[k] * d / self.nominal[f] if self.nominal[f] else None) for k, d in row.items()}
                for f, row in self.derivatives.items()}

    def results(self) -> dict:
        """``results.json``'s ``sensitivities``, ``elasticities`` and ``sensitivity`` (how they were made)."""
        return {"sensitivities": self.derivatives, "elasticities": self.elasticities,
                "sensitivity": {"parameters": [{"key": p.key, "value": p.value, "unit": p.unit, "step": p.step,
                                                "method": p.method, "seconds": p.seconds} for p in self.parameters],
                                "figures": self.nominal, "notes": self.notes, "seconds": self.seconds,
                                "mode_pairs": self.pairs,
                                "units": "derivatives in the figure's SI unit per the parameter's (m, rad, kg, N/m, "
                                         "...); elasticities dimensionless (p/f df/dp)"}}


# -- parameters -------------------------------------------------------------------------------------------
def available(spec) -> dict:
    """Every numeric parameter of ``spec``'s kind (given or with a numeric default), dotted as studies name them,
    and for a Z-tilt stage the scatter parameters ``flexdesign tolerance`` knows (each lever's own notch and
    angle, each actuator's misalignment and guidance): key -> :class:`Parameter`."""
    table = geometry.PARAMETERS[spec.kind]
    out = {}
    _numeric(table, spec.params, "", out)
    if spec.kind == "z_tilt_stage":
        lever = spec.params.get("lever", {})
        sub = table["lever"].type.table
        for i in (1, 2, 3):
            own = {**lever, **spec.params.get(f"lever{i}", {})}
            for key in ("hinge_thickness" if lever.get("hinge", "leaf") == "notch" else "limb_thickness", "limb_angle"):
                if key in own:
                    _one(sub[key], own, f"lever{i}.{key}", out)
            _numeric(table[f"actuator{i}"].type.table, spec.params.get(f"actuator{i}", {}), f"actuator{i}.", out,
                     defaults=True)
    return out


def _numeric(table, raw: dict, prefix: str, out: dict, defaults: bool = True):
    for f in table.fields:
        if isinstance(f.type, Nested) and not f.type.many:
            if isinstance(raw.get(f.key), dict):
                _numeric(f.type.table, raw[f.key], f"{prefix}{f.key}.", out)
        elif isinstance(f.type, (Quantity, Number, Vector, ListOf)) and (f.key in raw or (defaults and _numeric_default(f))):
            _one(f, raw, prefix + f.key, out)


def _numeric_default(f) -> bool:
    d = f.default
    if isinstance(d, (tuple, list)):
        return all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in d)
    return isinstance(d, (int, float)) and not isinstance(d, bool)


def _one(f, raw: dict, key: str, out: dict):
    if isinstance(f.type, ListOf):  # a list of errors (the notch guider's hinges): each entry given
        if isinstance(f.type.items, Quantity) and isinstance(raw.get(f.key), list):
            for k, v in enumerate(f.read(raw[f.key], key)):
                out[f"{key}.{k}"] = Parameter(f"{key}.{k}", float(v), *_unit(f.type.items))
        return
    types = f.type.items if isinstance(f.type, Vector) else f.type
    if isinstance(f.type, Vector):
        items = types if isinstance(types, tuple) else (types,) * f.type.length
        if not all(isinstance(t, (Quantity, Number)) for t in items):
            return
        values = f.read(raw[f.key], key) if f.key in raw else f.read(f.default, key)
        for k, (t, v) in enumerate(zip(items, values)):
            out[f"{key}.{k}"] = Parameter(f"{key}.{k}", float(v), *_unit(t))
        return
    value = f.read(raw[f.key], key) if f.key in raw else f.read(f.default, key)
    if value is not None:
        out[key] = Parameter(key, float(value), *_unit(f.type))


def _unit(t) -> tuple[str, str]:
    """(SI unit, dimension) of a quantity; ("1", "") of a plain number."""
    return (DIMENSIONS[t.dimension][1], t.dimension) if isinstance(t, Quantity) else ("1", "")


def parameters(spec, names: list[str] | None = None) -> list[Parameter]:
    """The parameters asked for (all :func:`available` ones when ``names`` is None), in that order."""
    known = available(spec)
    if not names:
        return list(known.values())
    out = []
    for name in names:
        if name not in known:
            import difflib

            near = difflib.get_close_matches(name, list(known), n=1)
            hint = f" (did you mean {near[0]!r}?)" if near else ""
            raise InputError(f"sensitivity.parameters: {name!r} is not a numeric parameter of this {spec.kind}{hint}; "
                             f"allowed {', '.join(known)}")
        out.append(known[name])
    return out


def parameters_of_paths(paths, spec, where: str = "outputs") -> list[str]:
    """The parameters that ``sensitivities.<figure>.<parameter>`` (or ``elasticities.``) key paths name: each
    path's longest tail that is a parameter of ``spec`` (refused, naming the path, where none is)."""
    known = available(spec)
    out = []
    for path in paths:
        tail = path.split(".", 1)[1] if "." in path else ""
        found = [k for k in known if tail.endswith("." + k)]
        if not found:
            raise InputError(f"{where}: {path!r} names no parameter of this {spec.kind} after its figure (allowed "
                             f"sensitivities.<figure>.<parameter>, the parameter one of {', '.join(known)})")
        key = max(found, key=len)
        if key not in out:
            out.append(key)
    return out


def with_value(spec, p: Parameter, value: float):
    """``spec`` with parameter ``p`` set to ``value`` (SI)."""
    from dataclasses import replace

    from ..inputs.study import with_parameters

    parts = p.key.split(".")
    if not parts[-1].isdigit():
        return replace(spec, params=with_parameters(spec.params, {p.key: _written(value, p.unit)}))
    *path, name, k = parts  # one entry of a vector: the whole vector rewritten in SI
    table = spec.params
    for part in path:
        table = table.get(part, {})
    f = _field(spec.kind, path + [name])
    vector = list(f.read(table[name] if table.get(name) is not None else f.default, p.key))
    vector[int(k)] = value
    return replace(spec, params=with_parameters(spec.params, {".".join(path + [name]): [_written(v, p.unit)
                                                                                       for v in vector]}))


def _field(kind: str, path: list):
    table = geometry.PARAMETERS[kind]
    for part in path[:-1]:
        table = table[part].type.table
    return table[path[-1]]


def _written(value: float, unit: str):
    return float(value) if unit == "1" else f"{value!r} {unit}"


def step_of(p: Parameter, relative: float) -> float:
    if p.value:
        return relative * abs(p.value)
    return FLOOR.get(p.dimension, relative)


# -- figures ------------------------------------------------------------------------------------------------
def figures(results: dict) -> dict:
    """The headline figures of a results dict: dotted key path -> finite float."""
    out = {}
    for key, value in _flatten(results):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            continue
        if any(p.match(key) for p in FIGURES):
            out[key] = float(value)
    return out


def numerically_zero(values: dict) -> set:
    """Parasitic motions below ZERO of the largest of their group (``coupling.z.parasitic.*``): round-off, whose
    derivatives mean nothing."""
    groups = {}
    for f, v in values.items():
        if ".parasitic." in f:
            groups.setdefault(f.rsplit(".", 1)[0], []).append((f, abs(v)))
    return {f for items in groups.values() for f, v in items if v < ZERO * max(a for _, a in items)}


def _flatten(x, prefix=""):
    if isinstance(x, dict):
        for k, v in x.items():
            yield from _flatten(v, f"{prefix}.{k}" if prefix else str(k))
    elif isinstance(x, list):
        for i, v in enumerate(x):
            yield from _flatten(v, f"{prefix}.{i}")
    else:
        yield prefix, x


# -- the computation ----------------------------------------------------------------------------------------
def compute(spec, names: list[str] | None = None, n_modes: int = 6, method: str | None = None, cache=None,
            progress=None, relative_step: float = RELATIVE_STEP, refine: int = 0):
    """(the nominal :class:`~flexdesign.analysis.analyze.Analysis`, :class:`Sensitivities`).  ``cache``: a stage's
    part cache (its perturbed parts are cached too, under their own keys); ``refine``: the nominal analysis'
    (a reduced model follows).  The nominal system keeps its factor (the caller releases it)."""
    from ..io.cache import Cache

    t0 = time.perf_counter()
    params = parameters(spec, names)
    model = Stage(spec, n_modes, cache or Cache()) if method_of(spec, method) == "superelements" \
        else Monolithic(spec, n_modes, refine)
    nominal = model.nominal(progress)
    pairs = _pair_records(nominal)
    model.pair_shapes = [pr.pop("shapes") for pr in pairs]
    base = figures(nominal.results)
    notes = []
    zero = numerically_zero(base)
    if zero:
        notes.append(f"no derivative of {', '.join(sorted(zero))}: below {ZERO:g} of the largest figure of its group "
                     "(a parasitic motion at the solver's round-off: a symmetric design's zero)")
        base = {f: v for f, v in base.items() if f not in zero}
    rows = {f: {} for f in base}
    with reusing_patterns():  # every perturbation of a part meshes the same elements: one sort of them
        for i, p in enumerate(params):
            if progress:
                progress(f"sensitivity {i + 1}/{len(params)}: {p.key}")
            tp = time.perf_counter()
            plus, minus, span = _pair(model, spec, p, relative_step, method, cache, base)
            _pair_derivatives(pairs, p.key, model.blocks, span)
            p.seconds = time.perf_counter() - tp
            moved = _relabelled(nominal.results, model.last)
            for f in base:
                if f in plus and f in minus and f not in moved:
                    rows[f][p.key] = (plus[f] - minus[f]) / span
            if moved:
                notes.append(f"{p.key}: no derivative of {', '.join(sorted(moved))}: the label goes to another mode "
                             "between p - h and p + h (a pair of modes; modes.N.frequency_hz has it)")
            notes += _kinks(p, nominal.results, model.last)
    notes += _pairs(nominal.results)
    unpaired = [p.key for p in params if pairs and any(p.key not in pr["derivatives"] for pr in pairs)]
    if unpaired:
        notes.append(f"no pair splitting from {', '.join(unpaired)} (re-meshed: the nominal modes have no "
                     "counterpart there); a budget's pair band leaves them out")
    model.release()
    s = Sensitivities(params, base, {f: r for f, r in rows.items() if r}, notes, time.perf_counter() - t0, pairs)
    return nominal, s


def _pair_records(nominal) -> list[dict]:
    """Each pair of modes (disjoint, :func:`mode_pairs`) with its nominal shapes and 2 x 2 modal matrices: the
    perturbed models project on the same shapes, and the pair's frequencies under a design change are the
    eigenvalues of that 2 x 2 problem (degenerate perturbation theory) - a split first order in |dp| that the
    sorted frequencies' derivatives cannot carry."""
    if nominal.modes is None:
        return []
    out, taken = [], set()
    for k in mode_pairs(nominal.results):
        if k - 1 in taken:
            continue  # three modes together: the first two only
        taken |= {k - 1, k}
        shapes = nominal.mode_shapes[:, [k - 1, k]]
        K, M = nominal.system.modal_matrices(shapes)
        modes = nominal.results["modes"]
        out.append({"modes": [k - 1, k], "labels": [modes[k - 1]["label"], modes[k]["label"]],
                    "frequencies_hz": [modes[k - 1]["frequency_hz"], modes[k]["frequency_hz"]],
                    "stiffness": K.tolist(), "mass": M.tolist(), "derivatives": {}, "shapes": shapes})
    return out


def _pair_derivatives(pairs: list, key: str, blocks: dict, span: float):
    """d(2 x 2 stiffness, mass)/dp of each pair from the blocks of p + h and p - h (a refused side: the nominal)."""
    if not pairs or not blocks:
        return  # a re-meshed difference: other modes, nothing to project on
    for n, pr in enumerate(pairs):
        nominal = (np.array(pr["stiffness"]), np.array(pr["mass"]))
        up, down = blocks.get(+1, [nominal] * len(pairs))[n], blocks.get(-1, [nominal] * len(pairs))[n]
        pr["derivatives"][key] = {"stiffness": ((up[0] - down[0]) / span).tolist(),
                                  "mass": ((up[1] - down[1]) / span).tolist()}


def _pair(model, spec, p: Parameter, relative: float, method, cache, base: dict) -> tuple[dict, dict, float]:
    """(the figures at the upper and lower point, their distance): p +- h morphed (h / 100 where OpenCASCADE
    builds p +- h with other curves: a notch's circle tangent to an edge); one-sided where p + h or p - h is
    outside the parameter's range (a value on its bound); re-meshed where the morph is impossible."""
    from ..geometry.morph import MorphError

    try:
        return _morphed_pair(model, spec, p, relative, base)
    except MorphError:
        pass
    try:
        return _morphed_pair(model, spec, p, relative / 100, base)
    except (MorphError, InputError) as exc:
        p.step = step_of(p, REMESHED_STEP)
        p.method = f"re-meshed central difference (h = {REMESHED_STEP:g} p: {exc})"
        model.last, model.blocks = [], {}
        plus, minus = (figures(analyze(with_value(spec, p, p.value + sign * p.step), model.n_modes, method=method,
                                       cache=cache).results) for sign in (+1, -1))
        return plus, minus, 2 * p.step


def _morphed_pair(model, spec, p: Parameter, relative: float, base: dict) -> tuple[dict, dict, float]:
    from ..geometry.morph import MorphError

    p.step = step_of(p, relative)
    model.last, model.blocks = [], {}
    name = next(part for part in reversed(p.key.split(".")) if not part.isdigit())
    try:
        sides, refused = {}, {}
        for sign in (+1, -1):
            try:
                sides[sign] = model.perturbed(with_value(spec, p, p.value + sign * p.step), f"{p.key}:{p.step!r}", sign)
            except MorphError as exc:  # the geometry changes its curves on this side (a tangency at p)
                refused[sign] = f"its geometry has other curves there: {exc}"
            except InputError as exc:
                if name not in str(exc):
                    raise
                refused[sign] = f"outside the parameter's range: {exc}"  # (errors name it): that side is p itself
        if not sides:
            raise MorphError(f"neither p + h nor p - h: {refused[+1]}; {refused[-1]}")
        p.method = model.method.replace("h = 1e-4 p", f"h = {relative:g} p")
        if refused:
            (sign, why), = refused.items()
            return _one_sided(model, spec, p, -sign, sides[-sign], base, why)
        return sides[+1], sides[-1], 2 * p.step
    except InputError as exc:
        raise MorphError(str(exc)) from None


def _one_sided(model, spec, p: Parameter, side: int, near: dict, base: dict, why: str) -> tuple[dict, dict, float]:
    """The derivative from one side only (``side`` +1: p + h and p + 2h), second order: (4 f(p + h) - f(p + 2h) -
    3 f(p)) / 2h, returned as the (plus, minus, span) a central pair gives.  A first-order one-sided difference of
    the morphed side against the nominal keeps the perturbed model's own O(h^2) bias / h: its modes are
    Rayleigh-Ritz on the nominal ones, whose error grows as (C h)^2 with C large where the design velocity strains
    elements the mode barely moves (the spiral diaphragm's thickness, p - h refused: tilt modes' p df/dp 1609
    against 1151 Hz of the morphed model's own eigenvalues, 40 % off); the central pair cancels it, so does this.
    Where p + 2h is refused too: first order, said."""
    from ..geometry.morph import MorphError

    p.method += f"; one-sided (not p {'-' if side > 0 else '+'} h, {why})"
    blocks = model.blocks.get(side)
    try:
        far = model.perturbed(with_value(spec, p, p.value + 2 * side * p.step), f"{p.key}:{2 * p.step!r}", side)
    except (MorphError, InputError) as exc:
        p.method += f", first order (p {'+' if side > 0 else '-'} 2h refused too: {exc})"
        return (near, base, p.step) if side > 0 else (base, near, p.step)
    p.method += ", second order (p, p + h, p + 2h)".replace("+", "+" if side > 0 else "-")
    if blocks is not None:  # the pairs' 2 x 2 matrices the same way
        nominal = [model.analysis.system.modal_matrices(S) for S in model.pair_shapes]
        model.blocks[side] = [tuple(4 * a - b - 2 * c for a, b, c in zip(bn, bf, b0))
                              for bn, bf, b0 in zip(blocks, model.blocks[side], nominal)]
    combined = {f: 4 * near[f] - far[f] - 2 * base[f] for f in near if f in far and f in base}
    return (combined, base, 2 * p.step) if side > 0 else (base, combined, 2 * p.step)


def check(spec, s: Sensitivities, keys: list[str] | None = None, steps=(0.01, 0.02, 0.03, 0.04, 0.05),
          n_modes: int = 6, method: str | None = None, cache=None, progress=None) -> list[dict]:
    """The sensitivities against central finite differences of complete re-analyses (each side re-meshed), for
    the parameters ``keys`` (default all): per parameter, f at p +- k h p (``steps``), its slope at p from a
    least-squares cubic through them and the nominal (the re-meshing noise averaged; its standard error kept).
    Each row compares p df/dp (the figure's unit, per relative change): ``ok`` where the two agree within 2 %, or
    within 1e-3 of that figure's largest p df/dp, or within three standard errors of the finite difference (a
    difference re-meshing noise cannot resolve: ``limited_by_noise``)."""
    by_key = {p.key: p for p in s.parameters}
    keys = keys or list(by_key)
    base = s.nominal  # the nominal analysis' own figures (its mesh is the one a re-analysis at p makes)
    largest = {f: max(abs(by_key[k].value * d) for k, d in row.items()) for f, row in s.derivatives.items()}
    rows = []
    for key in keys:
        p = by_key[key]
        h = step_of(p, 1.0) if not p.value else abs(p.value)
        xs = [sign * k * h for k in steps for sign in (+1, -1)]
        if progress:
            progress(f"check {key}: {len(xs)} re-analyses")
        sides = [figures(analyze(with_value(spec, p, p.value + x), n_modes, method=method, cache=cache).results)
                 for x in xs]
        for f, row in s.derivatives.items():
            if key not in row or f not in base or any(f not in side for side in sides):
                continue
            x = np.array([0.0] + xs) / h
            y = np.array([base[f]] + [side[f] for side in sides])
            A = np.vander(x, 4, increasing=True)
            coef, *_ = np.linalg.lstsq(A, y, rcond=None)
            dof = max(len(x) - 4, 1)
            sigma2 = float(np.sum((A @ coef - y) ** 2) / dof)
            cov = sigma2 * np.linalg.inv(A.T @ A)
            scale = p.value if p.value else h  # p df/dp; at p = 0, h df/dp
            fd, fd_error = coef[1] * scale / h, math.sqrt(max(cov[1, 1], 0.0)) * abs(scale) / h
            semi = row[key] * scale
            tol = max(0.02 * abs(fd), 1e-3 * largest[f] * abs(scale / p.value if p.value else 1.0),
                      1e-9 * abs(base[f]))  # (a figure that does not depend on p: round-off either way)
            diff = abs(semi - fd)
            rows.append({"figure": f, "parameter": key, "scaled_semi_analytic": semi, "scaled_finite_difference": fd,
                         "finite_difference_error": fd_error, "tolerance": tol, "ok": bool(diff <= max(tol, 3 * fd_error)),
                         "limited_by_noise": bool(tol < diff <= 3 * fd_error)})
    return rows


def first_of_labels(results: dict) -> dict:
    """label -> the index of its first mode (what ``modes_by_label`` reports)."""
    out = {}
    for k, m in enumerate(results.get("modes", [])):
        out.setdefault(m.get("label"), k)
    return out


def _relabelled(nominal: dict, perturbed: list) -> set:
    """The ``modes_by_label`` figures whose label is another mode at p - h or p + h than at p."""
    here = first_of_labels(nominal)
    return {f"modes_by_label.{label}" for r in perturbed for label, k in first_of_labels(r).items()
            if here.get(label) != k} | {f"modes_by_label.{label}" for label in here
                                        if any(label not in first_of_labels(r) for r in perturbed)}


def _kinks(p: Parameter, nominal: dict, perturbed: list) -> list[str]:
    """Where the full stroke's peak moved between p - h and p + h (a kink of the max: say so)."""
    notes = []
    for path in (("full_stroke", "worst_corner"), ("guidance", "full_stroke", "worst_corner")):
        at = _get(nominal, path)
        if at is None:
            continue
        where = [(_get(r, path) or {}).get("node") for r in perturbed] + [at.get("node")]
        poses = [(_get(r, path) or {}).get("pose") for r in perturbed] + [at.get("pose")]
        if len(set(map(str, where))) > 1 or len(set(map(str, poses))) > 1:
            notes.append(f"{p.key}: the peak von Mises of {'.'.join(path[:-1])} moves to another node or corner "
                         "between p - h and p + h: its derivative there is the mean of the kink's two sides")
    return notes


def mode_pairs(results: dict) -> list[int]:
    """Each k whose modes k - 1 and k (0-based) are within :data:`PAIR` of each other."""
    freqs = [m["frequency_hz"] for m in results.get("modes", [])]
    return [k for k in range(1, len(freqs)) if freqs[k - 1] > 0 and freqs[k] / freqs[k - 1] - 1 < PAIR]


def _pairs(results: dict) -> list[str]:
    freqs = [m["frequency_hz"] for m in results.get("modes", [])]
    return [f"modes {k} and {k + 1} ({freqs[k - 1]:.6g} and {freqs[k]:.6g} Hz) are a pair ({100 * (freqs[k] / freqs[k - 1] - 1):.2g} % "
            "apart): their sorted frequencies are differentiated; a parameter that splits them moves both at "
            "first order in |dp|, which no derivative holds" for k in mode_pairs(results)]


def _get(d: dict, path: tuple):
    for k in path:
        if not isinstance(d, dict) or k not in d:
            return None
        d = d[k]
    return d


class Monolithic:
    """One mesh: the nominal model factorised once, each perturbation morphed and refined on its factor."""

    method = "semi-analytic (nominal mesh morphed, nominal factorisation, central difference h = 1e-4 p)"

    def __init__(self, spec, n_modes: int, refine: int = 0):
        self.spec, self.n_modes, self.refine, self.last = spec, n_modes, refine, []
        self.pair_shapes, self.blocks = [], {}  # mode pairs' nominal shapes; their 2 x 2 matrices per side

    def nominal(self, progress=None):
        from ..geometry import morph

        with morph.recording() as self.records:
            model = geometry.build(self.spec)
        self.candidates = Candidates()
        self.analysis = analyze(self.spec, self.n_modes, model=model, progress=progress, refine=self.refine,
                                perturb=Perturbation(candidates=self.candidates))
        self.candidates.use()
        problem = self.analysis.system
        shapes = self.analysis.modes.shapes if self.analysis.modes is not None else None
        self.perturb = Perturbation(factor=problem.factor,
                                    modal_basis=None if shapes is None else shapes[problem.dofmap.independent],
                                    dofmap=problem.dofmap, candidates=self.candidates)
        return self.analysis

    def perturbed(self, spec, parameter: str = "", sign: int = 1) -> dict:
        from ..geometry import morph
        from .superelements import same_mesh

        with morph.morphing(self.records):
            model = geometry.build(spec)
        same_mesh(self.analysis.system.mesh, model.mesh, spec.kind)
        a = analyze(spec, self.n_modes, model=model, perturb=self.perturb)
        self.blocks[sign] = [a.system.modal_matrices(S) for S in self.pair_shapes]
        self.last = (self.last + [a.results])[-2:]
        return figures(a.results)

    def release(self):
        """The nominal factor stays: it is the analysis' own (the caller may reduce a ROM from it)."""


class Stage:
    """A stage from superelements: each part's nominal reduction kept (its factor and K) where a parameter of it
    is asked for; a perturbed part is the nominal one moved by its first-order change, cached under its own key."""

    def __init__(self, spec, n_modes: int, cache):
        self.spec, self.n_modes, self.cache, self.last = spec, n_modes, cache, []
        self.pair_shapes, self.blocks = [], {}  # mode pairs' nominal shapes; their 2 x 2 matrices per side
        self.changed = set()  # the parts the last perturbation changed
        self.kept = {}  # nominal part key -> superelement with its factor (se.problem)
        self.used = {}  # nominal part key -> the superelement the nominal analysis used
        self.changes, self.changes_of = {}, None  # part name -> (side, first-order change) of one parameter

    def nominal(self, progress=None):
        from . import superelements

        layout = geometry.layout(self.spec)
        self.parts = {p.name: p for p in layout.parts}

        def provide(spec, part, n_modes):
            # a part reduced here keeps its factor for the perturbations; a cached one is factorised again only
            # where a change of it is not cached either (:meth:`_kept`)
            se, hit = superelements.superelement(spec, part, n_modes, self.cache,
                                                 build=lambda: superelements.reduce_part(spec, part, n_modes, keep=True))
            if not hit:
                self.kept[part.key] = se
            self.used[part.key] = se
            return se, hit

        self.candidates = Candidates()
        self.analysis = analyze(self.spec, self.n_modes, method="superelements", cache=self.cache,
                                progress=progress, perturb=Perturbation(provide=provide, candidates=self.candidates))
        self.candidates.use()
        return self.analysis

    @property
    def method(self) -> str:
        if self.changed:
            return (f"semi-analytic: part {', '.join(sorted(self.changed))} morphed, its reduction linearised on its "
                    "nominal basis (K and M at the moved nodes; central difference h = 1e-4 p)")
        return "stage only: no part changes (the parts' superelements as they are, one dense stage solve a side)"

    def _kept(self, part, n_modes: int):
        from . import superelements

        from ..geometry.morph import MorphError

        se = self.kept.get(part.key)
        if se is not None and se.n_modes == n_modes and getattr(se, "problem", None) is not None:
            return se
        used, se = self.used.get(part.key), None
        if used is not None and used.n_modes == n_modes:  # from the cache: factorised again, basis from its fields
            try:
                se = superelements.refactorised(self.spec, part, used)
            except MorphError:  # the cached part's mesh is not today's (another mesh cache)
                pass
        self.kept[part.key] = se or superelements.reduce_part(self.spec, part, n_modes, keep=True)
        return self.kept[part.key]

    def perturbed(self, spec, parameter: str = "", sign: int = 1) -> dict:
        """The figures at ``spec``: the nominal at ``parameter``'s ``sign`` side.  A changed part is the nominal one
        moved by its first-order change (:func:`.superelements.perturbation`, cached); the other side of the same
        parameter is the same change reversed (central differences of a linearised part: no second reduction)."""
        from ..fe import substructure

        if parameter != self.changes_of:
            self.changes, self.changes_of = {}, parameter
        made = {}
        self.changed = set()

        def provide(spec_p, part, n_modes):
            nominal_part = self.parts[part.name]
            used = self.used[nominal_part.key]
            if part.design_key == nominal_part.design_key:  # unchanged, or only its mesh sizes moved
                return used, True
            self.changed.add(part.name)
            if part.key not in made:
                known = self.changes.get(part.name)
                if known is not None and known[0] == -sign:
                    made[part.key] = substructure.moved(used, known[1], -1.0)
                else:
                    change = self._change(spec_p, part, nominal_part, n_modes)
                    self.changes[part.name] = (sign, change)
                    made[part.key] = substructure.moved(used, change, 1.0)
            return made[part.key], True

        a = analyze(spec, self.n_modes, method="superelements", cache=self.cache,
                    perturb=Perturbation(provide=provide, candidates=self.candidates))
        self.blocks[sign] = [a.system.modal_matrices(S) for S in self.pair_shapes]
        self.last = (self.last + [a.results])[-2:]
        return figures(a.results)

    def _change(self, spec_p, part, nominal_part, n_modes: int) -> dict:
        """A part's first-order change at ``spec_p`` (cached as float32: a change's own digits are enough)."""
        from . import superelements

        key = hashlib.sha256((superelements.part_key(spec_p, part, n_modes) + ":first-order change (2) from:"
                              + superelements.part_key(self.spec, nominal_part, n_modes)).encode()).hexdigest()[:20]
        with self.cache.computing(key):
            hit = self.cache.get(key)
            if hit is not None and set(hit[0]) == set(MOVED):
                return {k: np.asarray(v, float) for k, v in hit[0].items()}
            change = superelements.perturbation(spec_p, part, self._kept(nominal_part, n_modes))
            self.cache.put(key, {k: v.astype(np.float32) for k, v in change.items()}, {"part": part.name})
        return change

    def release(self):
        """Each kept part's factor freed and what it holds dropped: a kept superelement and its linearisation
        refer to each other (a cycle the collector would free only at its next full pass: 1.5 GB of the designed
        stage's problems, matrices and superelements after three parameters)."""
        for se in self.kept.values():
            if getattr(se, "problem", None) is not None:
                se.problem.release()
            se.problem = se.records = se.linearisation = None
        self.kept.clear()
        self.used.clear()
        self.changes.clear()


__all__ = ["FIGURES", "Parameter", "Sensitivities", "available", "compute", "figures", "first_of_labels", "parameters",
           "with_value"]
