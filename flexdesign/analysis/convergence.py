"""Mesh convergence: headline quantities at three mesh levels, Richardson extrapolation.

The reported mesh is the finest level; two coarser ones (element size x1.5 and x2.25, grown until each
has at least MIN_NODE_RATIO times fewer nodes than the next finer one) give the
observed order p and the error estimate of the reported value,

    f_ext = f_3 + (f_3 - f_2) / ((h_2/h_3)^p - 1),   error = |f_3 - f_ext| / |f_ext|,

with h the effective element size (DOFs^-1/3, which an unstructured mesh's size field only
approximately follows).  A figure is called converged when its estimate is below 1 %.  Where the
three values do not converge monotonically, p is not defined, and the estimate falls back to the
largest change between levels (reported as ``observed_order: null``).
"""

from __future__ import annotations

import functools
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
    """Solve at two further meshes and estimate the error of every headline quantity of ``finest`` (a stage
    solved from superelements: each level's parts reduced on their own, the stage assembled at each level)."""
    from .analyze import analyze  # local import: analyze is the caller
    from .system import method_of

    full = method_of(spec, method) == "full"
    found, direction = levels(spec, finest.results["mesh"].get("size_m"), finest.results["mesh"]["nodes"])
    return table(finest.results, [analyze(s, n_modes=n_modes, model=(geometry.build(s) if m is None else m) if full else None,
                                          method=method, cache=cache).results for s, m in found], direction)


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


def table(reported: dict, level_results: list[dict], direction: str, quantities=None) -> dict:
    """The convergence table of a reported mesh's results from its two levels' (level 0 first) as
    :func:`levels` chose them; ``quantities``: results -> {name: (value, unit)}, default the analysis' headline
    quantities (a study's outputs, evaluated on each level's results, are another)."""
    if direction == "finer":  # reported, the nearer finer level (1), the finest (0)
        return assemble([reported, level_results[1], level_results[0]], reported=0, quantities=quantities)
    return assemble(list(level_results) + [reported], quantities=quantities)


class NoCoarserMesh(InputError):
    """The mesher's floor: a larger size gives no coarser mesh."""


def finer_levels(spec, size: float, reported_nodes: int) -> list:
    """Two finer levels' (spec, model), coarser first: element size /1.5 and /2.25, each shrunk until its
    mesh has MIN_NODE_RATIO times more nodes than the next coarser one."""
    return _levels(spec, size, reported_nodes, finer=True, depth=len(LEVEL_FACTORS))


def coarser_levels(spec, size: float | None, finest_nodes: int, depth: int = len(LEVEL_FACTORS)) -> list:
    """The coarser levels' (spec, model), coarsest first: element size x1.5 and x2.25, each grown until
    its mesh has MIN_NODE_RATIO times fewer nodes than the next finer one; ``depth`` 1 stops at the first
    (x1.5) level, which is all a point computing only that level needs to mesh."""
    if size is None or spec.kind == "mesh":
        raise InputError("analysis.convergence: this part's mesh comes from a file and cannot be remeshed; "
                         "use a kind that meshes itself (box, step, the flexure kinds)")
    return _levels(spec, size, finest_nodes, finer=False, depth=depth)[::-1]


def _levels(spec, size: float, nodes: int, finer: bool, depth: int) -> list:
    """Levels away from the reported mesh, nearest first; each level's size factor starts at LEVEL_FACTORS'
    (and >= 1.2x the previous one's) and grows by 1.2 until its node count differs by MIN_NODE_RATIO."""
    ratios = MIN_NODE_RATIO[::-1] if finer else MIN_NODE_RATIO
    levels, previous, factor = [], nodes, 1.0
    for start, ratio in list(zip(sorted(LEVEL_FACTORS), ratios))[:depth]:
        factor = max(start, factor * 1.2) if levels else start
        for _ in range(8):
            level_spec = spec.with_mesh_size(size / factor if finer else size * factor)
            n, _, model = mesh_facts(level_spec)
            if (n >= ratio * previous) if finer else (n * ratio <= previous):
                break
            factor *= 1.2
        else:
            if finer:
                raise InputError(f"analysis.convergence: no mesh finer than {previous} nodes down to mesh size "
                                 f"{size / factor:.3g} m; this part's mesh does not change with the size")
            raise NoCoarserMesh(f"analysis.convergence: no mesh coarser than {previous} nodes up to mesh size "
                                f"{size * factor:.3g} m; this part's mesh does not coarsen with the size")
        levels.append((level_spec, model))
        previous = n
    return levels


def mesh_facts(spec, cache=None) -> tuple[int, float | None, object]:
    """(nodes, the mesh's size_m, the model or None) of ``spec``'s mesh.  The counts are kept in the cache
    (kind ``nodes``, keyed by the whole description but its folder, the files it names and the geometry code),
    so a search for a level's mesh size — a stage meshed whole at up to eight trial sizes a level, 14 s of a
    warm main job's convergence point — meshes nothing the second time; the model is given when it was built."""
    import dataclasses
    import hashlib

    from ..io.cache import Cache

    cache = cache or Cache()
    key = hashlib.sha256(repr(dataclasses.replace(spec, source_dir=Path("."), name="")).encode()
                         + _named_files(spec) + _geometry_code()).hexdigest()[:24]
    hit = cache.get(key, "nodes")
    if hit is not None:
        return int(hit[1]["nodes"]), hit[1]["size_m"], None
    model = geometry.build(spec)
    size = model.mesh_info.get("size_m")
    cache.put(key, {}, {"nodes": int(model.mesh.n_nodes), "size_m": size}, "nodes")
    return model.mesh.n_nodes, size, model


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


def assemble(levels: list[dict], reported: int = -1, quantities=None) -> dict:
    """The convergence table from three levels' results, coarsest first; the reported mesh is the last
    (or, with ``reported=0``, the first: checked against two finer ones); ``quantities`` as :func:`table`'s."""
    dofs = [lv["mesh"]["dofs"] for lv in levels]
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
        out[name] = {"values": values, "unit": unit, **est,
                     "converged": bool(est["estimated_relative_error"] < CONVERGED_BELOW)}
    return {"reported_level": reported % len(levels),
            "levels": [{"size_m": lv["mesh"].get("size_m"), "dofs": d, "nodes": lv["mesh"]["nodes"]}
                       for lv, d in zip(levels, dofs)],
            "criterion": f"estimated relative error < {CONVERGED_BELOW:.0%}",
            "method": "Richardson extrapolation over three meshes, h = DOFs^(-1/3)",
            "quantities": out}
