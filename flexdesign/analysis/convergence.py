"""Mesh convergence: headline quantities at three mesh levels, Richardson extrapolation.

The reported mesh is the finest level; two coarser ones (element size x1.5 and x2.25, grown until each
has at least MIN_NODE_RATIO times fewer nodes than the next finer one) give the
observed order p and the error estimate of the reported value,

    f_ext = f_3 + (f_3 - f_2) / ((h_2/h_3)^p - 1),   error = |f_3 - f_ext| / |f_ext|,

with h the effective element size (DOFs^-1/3, which an unstructured mesh's size field only
approximately follows).  A figure is called converged when its estimate is below 1 %.  Where the
three values do not converge monotonically, p is not defined, and the estimate falls back to the
largest change between levels (reported as ``observed_order: null``).

A stage analysed from superelements is checked part by part (:func:`plan`): each group of its parts (a
z_tilt_stage's guider, its levers) is meshed coarser alone — finer where that part is at its mesher's floor —
the others kept as reported (so their reductions come from the cache), Richardson'd with h from that part's
nodes, and the stage's estimate is the parts' corrections summed.  Coarsening the whole stage instead made the
levels' node ratios depend on how the parts' sizes compare (a guider meshed coarser than the levers left the
levers to supply the coarsening, which they do only at their necks).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import geometry
from ..errors import InputError
from ..inputs import DOF_NAMES

LEVEL_FACTORS = (2.25, 1.5)  # coarser levels, relative to the reported mesh size
CONVERGED_BELOW = 0.01
# a level must have this many times fewer nodes than the next finer one (h ratio >= 1.08 .. 1.12): the
# size field is not the mesh - a kind's mesher may switch strategy with the size (a plan that no longer
# pairs into quads falls back to a subdivided, finer mesh) - so a level's size grows until its mesh is coarser
MIN_NODE_RATIO = (1.4, 1.25)  # medium vs reported, coarse vs medium
PART_COARSEST = 4.0  # a part's coarsest level at most this many times its reported size
# a part's finer levels start nearer: refining the shipped lever by 1.5 and 2.25 (its width layers and its plan
# both) gave 2.4x and 6.4x its DOFs (721 k, 10 GB); by 1.1 it has 1.40x the nodes already
PART_FINER = (1.1, 1.32)


def headline_quantities(results: dict) -> dict[str, tuple[float, str]]:
    """The quantities a report states, flattened: name -> (value, unit)."""
    q = {}
    for m in results.get("modes", []):
        q[f"mode_{m['mode']}_frequency"] = (m["frequency_hz"], "Hz")
    for name, ref in results.get("references", {}).items():
        for i, d in enumerate(DOF_NAMES):
            k = ref["stiffness"][i][i]
            if k is not None:
                q[f"{name}_stiffness_{d}"] = (k, "N/m" if i < 3 else "N*m/rad")
        disp = np.array(ref["displacement"])
        if np.any(disp):
            i = int(np.argmax(np.abs(disp[:3])))
            q[f"{name}_displacement_{DOF_NAMES[i]}"] = (disp[i], "m")
    for name, p in results.get("probes", {}).items():
        q[f"probe_{name}_von_mises"] = (p["von_mises_pa"], "Pa")
    if results.get("stress", {}).get("loaded"):
        q["max_von_mises"] = (results["stress"]["max_von_mises_pa"], "Pa")
    # a stage's figures (analysis.stage)
    for i, row in enumerate(results.get("J") or []):
        for j, v in enumerate(row):
            q[f"J_{i + 1}{j + 1}"] = (v, "m/m")
    for group in ("working_stiffness", "constraint_stiffness"):
        for d, v in (results.get(group) or {}).items():
            q[f"{group}_{d}"] = (v, "N/m" if d in ("x", "y", "z") else "N*m/rad")
    for commanded, c in (results.get("coupling") or {}).items():
        for axis, ratio in c.get("ratio", {}).items():
            if ratio is not None:  # commanded motion per unit parasitic motion, like the paper's 1600:1
                q[f"coupling_{commanded}_to_{axis}_ratio"] = (ratio, "1")
    if results.get("full_stroke"):
        q["full_stroke_max_von_mises"] = (results["full_stroke"]["max_von_mises_pa"], "Pa")
    guidance = results.get("guidance")  # a guider's figures (analysis.guidance)
    if guidance:
        q["guidance_full_stroke_max_von_mises"] = (guidance["full_stroke"]["max_von_mises_pa"], "Pa")
        parasitic = guidance.get("first_parasitic_mode") or {}
        if parasitic.get("frequency_hz") is not None:
            q["guidance_first_parasitic_mode_frequency"] = (parasitic["frequency_hz"], "Hz")
    if (results.get("fatigue") or {}).get("safety_factor") is not None:
        q["fatigue_safety_factor"] = (results["fatigue"]["safety_factor"], "1")
    thermal = results.get("thermal")
    if thermal:  # the drift per kelvin of each reference (its largest translation) and the thermal stress
        for name, ref in thermal["references"].items():
            drift = max(ref["drift_per_kelvin"][:3], key=abs)
            if drift != 0:
                q[f"thermal_{name}_drift_per_kelvin"] = (drift, "m/K")
        q["thermal_max_von_mises"] = (thermal["max_von_mises_pa"], "Pa")
    return q


def richardson(h: list[float], f: list[float]) -> dict:
    """Observed order and extrapolated value from three (h, f) pairs, h decreasing."""
    h1, h2, h3 = h
    f1, f2, f3 = f
    d12, d23 = f1 - f2, f2 - f3
    scale = max(abs(f3), 1e-300)
    result = {"observed_order": None, "extrapolated": None}
    if abs(d23) <= 1e-12 * scale:
        result.update(extrapolated=f3, estimated_relative_error=0.0)
        return result
    if d12 * d23 > 0:
        from scipy.optimize import brentq  # here: scipy.optimize is 0.17 s of every start-up

        ratio = d12 / d23

        def mismatch(p):
            return (h1**p - h2**p) / (h2**p - h3**p) - ratio

        try:
            p = brentq(mismatch, 0.2, 12.0)
            f_ext = f3 - d23 * h3**p / (h2**p - h3**p)
            result.update(observed_order=round(float(p), 3), extrapolated=float(f_ext),
                          estimated_relative_error=float(abs(f3 - f_ext) / max(abs(f_ext), 1e-300)))
            return result
        except ValueError:
            pass
    result["estimated_relative_error"] = float(max(abs(d12), abs(d23)) / scale)
    return result


def convergence_study(spec, finest, n_modes: int, method: str | None = None, cache=None) -> dict:
    """Solve at further meshes and estimate the error of every headline quantity of ``finest`` (a stage solved
    from superelements: each level re-reduces the parts it coarsens, the others come from the cache)."""
    from .analyze import analyze  # local import: analyze is the caller
    from .system import method_of

    full = method_of(spec, method) == "full"
    try:  # a level that cannot be meshed or would not fit loses the estimate, not the analysis: the table says why
        found = plan(spec, method, cache, size=finest.results["mesh"].get("size_m"),
                     nodes=finest.results["mesh"]["nodes"])
        results = [{**analyze(lv.spec, n_modes=n_modes, model=(geometry.build(lv.spec) if lv.model is None else lv.model)
                              if full else None, method=method, cache=cache).results, **lv.facts()} for lv in found]
    except InputError as exc:
        return {"error": str(exc)}
    return table_of_levels(finest.results, results)


@dataclass(frozen=True)
class Level:
    """One further mesh of a convergence check: its description (and model, where it was meshed whole for the
    node count), ``direction`` ``"coarser"`` or ``"finer"`` and, in a per-part check, the group of parts meshed
    alone (``part``), its ``part_scale`` and its nodes against the reported mesh's."""

    spec: object
    model: object = None
    direction: str = "coarser"
    part: str | None = None
    part_scale: float | None = None
    part_nodes: int | None = None
    reported_part_nodes: int | None = None
    note: str | None = None  # what the check cannot see, said with its table

    def facts(self) -> dict:
        """What the level's results carry into :func:`table_of_levels`."""
        out = {"convergence_direction": self.direction} | ({"convergence_note": self.note} if self.note else {})
        if self.part is not None:
            out["convergence_part"] = {"name": self.part, "part_scale": self.part_scale, "nodes": self.part_nodes,
                                       "reported_nodes": self.reported_part_nodes}
        return out


def part_groups(spec, method: str | None = None) -> tuple[str, ...]:
    """The groups of parts a stage's convergence check coarsens one at a time — a stage analysed from superelements
    whose kind has them (geometry.MESH_GROUPS) at a mesh its parts refine with (the default or finer): each level
    then re-reduces one group, the others cached, and the estimate is per part — or () for one check of the whole
    mesh."""
    if not _grouped(spec, method):
        return ()
    groups, _, per_part = geometry.MESH_GROUPS[spec.kind]
    return groups if per_part(spec.params, spec.mesh) else ()


def _grouped(spec, method: str | None) -> bool:
    """A stage of a kind with groups of parts (geometry.MESH_GROUPS), analysed from superelements."""
    from .system import method_of

    return spec.kind in geometry.MESH_GROUPS and method_of(spec, method) != "full"


def level_count(spec, method: str | None = None) -> int:
    """How many further meshes the check of ``spec`` computes (two, or two per group of parts)."""
    return 2 * max(1, len(part_groups(spec, method)))


def plan(spec, method: str | None = None, cache=None, index: int | None = None, size=None, nodes=None) -> list:
    """The further meshes of ``spec``'s convergence check as :class:`Level` s (``index``: only that one): the
    whole mesh's two (:func:`levels`), or, per group of parts, two meshes of that group alone (coarser, or finer
    where the group's mesh is at its floor) - groups in geometry.MESH_GROUPS' order.  ``size``, ``nodes``: the
    reported mesh's, where the caller has them."""
    groups = part_groups(spec, method)
    if not groups:
        if nodes is None:
            nodes, size, _ = mesh_facts(spec, cache)
        found, direction = levels(spec, size, nodes, index if index is None else index % 2)
        note = WHOLE_STAGE_NOTE if _grouped(spec, method) else None  # a grouped stage checked whole: too coarse
        return [Level(s, m, direction, note=note) for s, m in found]
    wanted = groups if index is None else [groups[index // 2]]
    found = [lv for g in wanted for lv in part_levels(spec, g, cache)]
    return found if index is None else [found[index % 2]]


def part_levels(spec, group: str, cache=None) -> list:
    """Two meshes of one group of a stage's parts alone (``part_scale``), the rest as reported: coarser, level 0
    the coarsest, or - the group at its mesher's floor - finer, level 0 the finest; node counts are the group's
    first part's (the levers are meshed alike)."""
    reported = group_nodes(spec, group, cache)

    def count(s):
        return group_nodes(s, group, cache), None

    def variant(factor):
        return spec.with_part_scale(group, factor)

    # a lever's mesh coarsens only at its necks, few of its nodes: its coarser levels took 13x and 69x the neck size
    # to have 1.4x fewer nodes - meshes far outside the asymptotic range - so a part coarsens by PART_COARSEST at
    # most, else it is refined (every size with it: plan, width layers, blocks)
    try:
        found, direction = _levels(variant, count, reported, False, 2, most=PART_COARSEST)[::-1], "coarser"
    except NoCoarserMesh:
        found, direction = _levels(variant, count, reported, True, 2, starts=PART_FINER)[::-1], "finer"
    return [Level(s, None, direction, group, dict(s.mesh.part_scale)[group], n, reported) for s, n, _ in found]


def levels(spec, size: float | None, nodes: int, index: int | None = None) -> tuple[list, str]:
    """A mesh's two convergence levels, ``([(spec, model) of level 0, of level 1], direction)``: two coarser
    meshes, level 0 the coarsest (``"coarser"``), or — a mesh at its mesher's floor (elements across a notch),
    which cannot coarsen twice — two finer ones, level 0 the finest (``"finer"``), the reported value's error then
    estimated against the finer extrapolation.  ``index``: only that level.  The one place that decides between
    the two, and it decides on both levels whichever is asked for: a study computes each level as a point of its
    own, and a mesh that coarsens once but not twice (the robust Li stage at 1.6 mm: its guider coarsens, its
    levers do not) gave level 1 a coarser mesh and level 0 a finer one, a table of three meshes in no order."""
    try:
        found, direction = coarser_levels(spec, size, nodes, depth=2), "coarser"
    except NoCoarserMesh:
        found, direction = finer_levels(spec, size, nodes)[::-1], "finer"
    return (found if index is None else [found[index]]), direction


def table_of_levels(reported: dict, level_results: list[dict], quantities=None) -> dict:
    """The convergence table from the further meshes' results in :func:`plan`'s order, each carrying its
    :meth:`Level.facts`: one table of the whole mesh (:func:`table`), or per part (``parts``: each group's table,
    h from that group's nodes) with the stage's estimate the sum of the parts' (first-order errors add; the sum
    bounds the combined error where the parts' errors have opposite signs), or ``{"error": why}``."""
    groups: dict = {}
    for r in level_results:
        groups.setdefault((r.get("convergence_part") or {}).get("name"), []).append(r)
    tables = {}
    for name, found in groups.items():
        directions = {r.get("convergence_direction", "coarser") for r in found}
        if len(directions) > 1 or len(found) != 2:  # levels from before the direction was decided on both
            return {"error": "the levels were meshed in opposite directions (one coarser, one finer); rerun the "
                             "study without --resume for this point"}
        counts = None
        if name is not None:
            facts = [r["convergence_part"] for r in found]
            counts = [(3 * f["nodes"], f["nodes"], f["part_scale"]) for f in facts] + [
                (3 * facts[0]["reported_nodes"], facts[0]["reported_nodes"], 1.0)]
        tables[name] = table(reported, found, directions.pop(), quantities, counts)
    if None in tables:
        notes = {r["convergence_note"] for r in level_results if r.get("convergence_note")}
        return tables[None] | ({"note": notes.pop()} if notes else {})
    return {"method": PER_PART_METHOD, "criterion": f"estimated relative error < {CONVERGED_BELOW:.0%}",
            "parts": tables, "quantities": _summed(tables)}


WHOLE_STAGE_NOTE = ("the stage was meshed coarser than its parts' defaults and checked whole: its levers' mesh changes "
                    "only at their necks above their default size, so these levels measure mostly the guider's error; "
                    "check the levers at the default mesh (no [mesh] size), where each part is checked on its own")
PER_PART_METHOD = ("per part: each group of parts meshed coarser (finer at its mesher's floor) alone, the others as "
                   "reported; Richardson extrapolation over its three meshes, h = the part's DOFs^(-1/3); the "
                   "stage's estimate is the sum of the parts'")


def _summed(tables: dict) -> dict:
    """Each quantity's estimate from the parts' tables: the parts' corrections added (the extrapolation) and their
    magnitudes summed against it (the error; ``by_part`` each part's), ``values`` and ``observed_order`` the part
    contributing most (``dominant_part``)."""
    out = {}
    first = next(iter(tables.values()))["quantities"]
    for name in first:
        qs = {g: t["quantities"][name] for g, t in tables.items() if name in t["quantities"]}
        if len(qs) < len(tables):
            continue
        value = first[name]["value"]
        # each part's correction to the reported value (its error times the value where it has no extrapolation)
        corrections = {g: (q["extrapolated"] - value if q["extrapolated"] is not None
                           else q["estimated_relative_error"] * abs(value)) for g, q in qs.items()}
        extrapolated = (None if any(q["extrapolated"] is None for q in qs.values())
                        else value + sum(corrections.values()))
        scale = max(abs(extrapolated if extrapolated is not None else value), 1e-300)
        shares = {g: abs(c) / scale for g, c in corrections.items()}
        error = sum(shares.values())
        dominant = max(shares, key=shares.get)
        out[name] = {"value": value, "values": qs[dominant]["values"], "unit": first[name]["unit"],
                     "observed_order": qs[dominant]["observed_order"], "extrapolated": extrapolated,
                     "estimated_relative_error": error, "converged": bool(error < CONVERGED_BELOW),
                     "dominant_part": dominant, "by_part": shares}
    return out


def table(reported: dict, level_results: list[dict], direction: str, quantities=None, counts=None) -> dict:
    """The convergence table of a reported mesh's results from its two levels' (level 0 first) as
    :func:`levels` chose them; ``quantities``: results -> {name: (value, unit)}, default the analysis' headline
    quantities (a study's outputs, evaluated on each level's results, are another); ``counts``: (DOFs, nodes,
    part_scale) of level 0, level 1 and the reported mesh where h is not the whole mesh's (a part's)."""
    if direction == "finer":  # reported, the nearer finer level (1), the finest (0)
        return assemble([reported, level_results[1], level_results[0]], reported=0, quantities=quantities,
                        counts=counts and [counts[2], counts[1], counts[0]])
    return assemble(list(level_results) + [reported], quantities=quantities, counts=counts)


class NoCoarserMesh(InputError):
    """The mesher's floor: a larger size gives no coarser mesh."""


def finer_levels(spec, size: float, reported_nodes: int) -> list:
    """Two finer levels' (spec, model), coarser first: element size /1.5 and /2.25, each shrunk until its
    mesh has MIN_NODE_RATIO times more nodes than the next coarser one."""
    return _whole_levels(spec, size, reported_nodes, finer=True, depth=len(LEVEL_FACTORS))


def coarser_levels(spec, size: float | None, finest_nodes: int, depth: int = len(LEVEL_FACTORS)) -> list:
    """The coarser levels' (spec, model), coarsest first: element size x1.5 and x2.25, each grown until
    its mesh has MIN_NODE_RATIO times fewer nodes than the next finer one; ``depth`` 1 stops at the first
    (x1.5) level, which is all a point computing only that level needs to mesh."""
    if size is None or spec.kind == "mesh":
        raise InputError("analysis.convergence: this part's mesh comes from a file and cannot be remeshed; "
                         "use a kind that meshes itself (box, step, the flexure kinds)")
    return _whole_levels(spec, size, finest_nodes, finer=False, depth=depth)[::-1]


def _whole_levels(spec, size: float, nodes: int, finer: bool, depth: int) -> list:
    """:func:`_levels` of the whole mesh (its [mesh] size scaled), as (spec, model or None), nearest first."""
    def count(s):
        n, _, model = mesh_facts(s)
        return n, model

    return [(s, m) for s, _, m in _levels(lambda f: spec.with_mesh_size(size * f), count, nodes, finer, depth)]


def _levels(variant, count, nodes: int, finer: bool, depth: int, steps: int = 8, most: float = math.inf,
            starts=LEVEL_FACTORS) -> list:
    """Levels away from the reported mesh, nearest first, as (spec, nodes, model or None); ``variant(factor)``: the
    description meshed ``factor`` times coarser (< 1: finer), ``count(spec)``: (nodes, model or None).  Each level's
    factor starts at ``starts``' (and >= 1.2x the previous one's) and grows by 1.2 (``steps`` times, and up to
    ``most``, at most) until its node count differs by MIN_NODE_RATIO."""
    ratios = MIN_NODE_RATIO[::-1] if finer else MIN_NODE_RATIO
    levels, previous, factor = [], nodes, 1.0
    for start, ratio in list(zip(sorted(starts), ratios))[:depth]:
        factor = max(start, factor * 1.2) if levels else start
        found, tried = None, []
        for _ in range(steps):
            if factor > most:
                break
            level_spec = variant(1 / factor if finer else factor)
            n, model = count(level_spec)
            tried.append(n)
            if (n >= ratio * previous) if finer else (n * ratio <= previous):
                found = (level_spec, n, model)
                break
            factor *= 1.2
        if found is None:
            # the counts said as found: a mesher whose node count does not follow the size (a plan that pairs into
            # quads at one size and not at the next) is told apart from one that does not change at all
            seen = f"{', '.join(map(str, tried))} nodes" if tried else "none meshed"
            if finer:
                raise InputError(f"analysis.convergence: no mesh with {ratio:g}x the {previous} nodes of the last one "
                                 f"down to 1/{factor:.3g} of the reported element size (found {seen}): this part's "
                                 "mesh does not refine steadily with the size")
            raise NoCoarserMesh(f"analysis.convergence: no mesh with 1/{ratio:g} of the {previous} nodes of the last "
                                f"one up to {factor:.3g} times the reported element size (found {seen}): this part's "
                                "mesh does not coarsen steadily with the size")
        levels.append(found)
        previous = n
    return levels


def mesh_facts(spec, cache=None) -> tuple[int, float | None, object]:
    """(nodes, the mesh's size_m, the model or None) of ``spec``'s mesh.  The counts are kept in the cache
    (kind ``nodes``, keyed by the whole description but its folder, the files it names and the geometry code),
    so a search for a level's mesh size — a stage meshed whole at up to eight trial sizes a level, 14 s of a
    warm main job's convergence point — meshes nothing the second time; the model is given when it was built."""
    model = []

    def count():
        model.append(geometry.build(spec))
        return {"nodes": int(model[0].mesh.n_nodes), "size_m": model[0].mesh_info.get("size_m")}

    found = _counted(spec, "", count, cache)
    return found["nodes"], found["size_m"], (model[0] if model else None)


def group_nodes(spec, group: str, cache=None) -> int:
    """The nodes of the first part of ``group`` in ``spec``'s stage layout, meshed alone (kept as
    :func:`mesh_facts`' counts are)."""
    def count():
        _, group_of, _ = geometry.MESH_GROUPS[spec.kind]
        part = next(p for p in geometry.layout(spec).parts if group_of(p.name) == group)
        return {"nodes": int(geometry.build_part(spec, part).mesh.n_nodes)}

    return _counted(spec, group, count, cache)["nodes"]


def _counted(spec, what: str, count, cache=None) -> dict:
    """``count()``'s facts of ``spec``'s mesh (``what``: which part of it), from the cache where it has them."""
    import dataclasses
    import hashlib

    from ..io.cache import Cache

    cache = cache or Cache()
    key = hashlib.sha256(repr(dataclasses.replace(spec, source_dir=Path("."), name="")).encode() + what.encode()
                         + _named_files(spec) + _geometry_code()).hexdigest()[:24]
    hit = cache.get(key, "nodes")
    if hit is not None:
        return hit[1]
    found = count()
    cache.put(key, {}, found, "nodes")
    return found


def _named_files(spec) -> bytes:
    """The bytes of the files a description's parameters name (a STEP file, a mesh): their contents count."""
    out = b""
    for value in spec.params.values():
        if isinstance(value, str) and len(value) < 300:
            path = Path(spec.source_dir) / value
            if path.suffix and path.is_file():
                out += path.read_bytes()
    return out


@functools.lru_cache(maxsize=1)
def _geometry_code() -> bytes:
    """The geometry package's sources (a changed mesher is another mesh) and gmsh's version."""
    from importlib.metadata import version

    from ..io.cache import sources_digest

    return version("gmsh").encode() + sources_digest("geometry/*.py")


def _error_of_coarsest(est: dict, values: list[float]) -> dict:
    """Richardson's estimate restated for the coarsest of the three values (the reported one)."""
    est = dict(est)
    if est.get("extrapolated") is not None:
        est["estimated_relative_error"] = float(abs(values[0] - est["extrapolated"])
                                                / max(abs(est["extrapolated"]), 1e-300))
    else:
        scale = max(abs(values[-1]), 1e-300)
        est["estimated_relative_error"] = float(max(abs(values[0] - v) for v in values[1:]) / scale)
    return est


def assemble(levels: list[dict], reported: int = -1, quantities=None, counts=None) -> dict:
    """The convergence table from three levels' results, coarsest first; the reported mesh is the last
    (or, with ``reported=0``, the first: checked against two finer ones); ``quantities``, ``counts`` as
    :func:`table`'s, in this order."""
    counts = counts or [(lv["mesh"]["dofs"], lv["mesh"]["nodes"], None) for lv in levels]
    dofs = [c[0] for c in counts]
    h = [float(d) ** (-1 / 3) for d in dofs]
    per_level = [(quantities or headline_quantities)(lv) for lv in levels]
    out = {}
    for name, (value, unit) in per_level[reported].items():
        if not all(name in q for q in per_level):
            continue
        values = [q[name][0] for q in per_level]
        est = richardson(h, values)
        if reported == 0:
            est = _error_of_coarsest(est, values)
        out[name] = {"value": value, "values": values, "unit": unit, **est,
                     "converged": bool(est["estimated_relative_error"] < CONVERGED_BELOW)}
    return {"reported_level": reported % len(levels),
            "levels": [{"size_m": lv["mesh"].get("size_m"), "dofs": d, "nodes": n}
                       | ({} if scale is None else {"part_scale": scale}) for lv, (d, n, scale) in zip(levels, counts)],
            "criterion": f"estimated relative error < {CONVERGED_BELOW:.0%}",
            "method": "Richardson extrapolation over three meshes, h = DOFs^(-1/3)",
            "quantities": out}
