"""``flexdesign tolerance``: manufacturing scatter on a stage -> distributions of coupling and modes.

The ideal stage is symmetric and barely couples; real ones couple because their three levers and
their membrane are not the drawing. Each sample perturbs, independently and uniformly within +-
its tolerance: every lever's notch thickness and limb angle (each lever on its own, through the
stage's ``[lever1]`` .. ``[lever3]`` overrides), the membrane thickness and the slot width (or the
notch guider's hinge thickness); and, where asked (zero by default), each actuator's misalignment (its push
axis turned about the vertical and the radial axis, ``actuator_misalignment``) and its drive's guidance
stiffness (times 1 + U(-s, s), ``drive_guidance``: the ``[actuator1]`` .. ``[actuator3]`` overrides).  The
samples run as a study (process pool, hashed points, resumable).  Reproducible for a given seed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..units import to_si

DEFAULT_TOLERANCES = {"hinge_thickness": 10e-6, "limb_angle": math.radians(0.05), "membrane_thickness": 10e-6,
                      "slot_width": 10e-6, "actuator_misalignment": 0.0, "drive_guidance": 0.0}  # m, rad, 1
KINDS = {"limb_angle": "angle", "actuator_misalignment": "angle", "drive_guidance": None}  # the rest: lengths
OUTPUTS = {"f1": "modes.0.frequency_hz", "f2": "modes.1.frequency_hz", "f3": "modes.2.frequency_hz",
           "z_to_x": "coupling.z.ratio.x", "z_to_y": "coupling.z.ratio.y",
           "rz_per_z": "coupling.z.parasitic.rz", "rx_to_x": "coupling.rx.parasitic.x",
           "safety_factor": "full_stroke.safety_factor", "peak_stress_pa": "full_stroke.max_von_mises_pa",
           "x_per_z": "coupling.z.parasitic.x", "y_per_z": "coupling.z.parasitic.y",
           **{f"J{i}{j}": f"J.{i}.{j}" for i in range(3) for j in range(3)}}
UNITS = {"f1": "Hz", "f2": "Hz", "f3": "Hz", "z_to_x": "m/m", "z_to_y": "m/m", "rz_per_z": "rad/m", "rx_to_x": "m/rad",
         "safety_factor": "1", "peak_stress_pa": "Pa", "x_per_z": "m/m", "y_per_z": "m/m",
         **{f"J{i}{j}": "m/m" for i in range(3) for j in range(3)}}
DISTRIBUTIONS = ("uniform", "normal")  # a tolerance "10 um" is uniform +-10 um; "normal 3 um": sigma 3 um
# which way is worse: +1 higher is better (the worst sample is the lowest), -1 lower is better; an output
# without a sense has as its worst sample the one farthest from the median
SENSES = {"safety_factor": +1, "peak_stress_pa": -1, "z_to_x": +1, "z_to_y": +1}


def parse_given(items: list[str]) -> dict:
    """``--tolerance name=value`` items -> {name: value as written}."""
    given = {}
    for item in items or []:
        if "=" not in item:
            raise InputError(f"tolerance.tolerances: got {item!r} (allowed name=value, e.g. hinge_thickness=\"5 um\")")
        name, value = item.split("=", 1)
        given[name] = value.strip().strip('"')
    return given


def parse_tolerances(items: list[str]) -> dict:
    """``--tolerance name=value`` items -> the tolerances (SI), the defaults where not given."""
    return tolerances(parse_given(items))


def distributions(given: dict) -> dict:
    """name -> "uniform" (the default: +- the tolerance) or "normal" (the tolerance is one sigma), as written
    before the value (``hinge_thickness="normal 3 um"``)."""
    out = {name: "uniform" for name in DEFAULT_TOLERANCES}
    for name, value in given.items():
        word = str(value).split()[0] if isinstance(value, str) and value.split() else ""
        if word in DISTRIBUTIONS:
            out[name] = word
    return out


def tolerances(given: dict) -> dict:
    """name -> value (a bare number SI, as in a description file, or a string with a unit, optionally after
    ``uniform`` or ``normal``: :func:`distributions`) -> the tolerances."""
    tol = dict(DEFAULT_TOLERANCES)
    for name, value in given.items():
        if name not in tol:
            raise InputError(f"tolerance.tolerances: unknown name {name!r} (allowed {', '.join(sorted(tol))})")
        if isinstance(value, str) and value.split() and value.split()[0] in DISTRIBUTIONS:
            value = value.split(None, 1)[1] if len(value.split()) > 1 else ""
        kind = KINDS.get(name, "length")
        try:
            v = float(value)
        except ValueError:
            if kind is None:
                raise InputError(f"tolerance.{name}: got {value!r} (allowed a relative scatter, a number in [0, 1))")
            v = to_si(value, kind, f"tolerance.{name}")
        if v < 0 or (kind is None and v >= 1):
            raise InputError(f"tolerance.{name}: got {value!r} (allowed >= 0{', < 1' if kind is None else ''})")
        tol[name] = v
    return tol


def scatter(base: dict, tolerances: dict) -> dict:
    """{dotted description key: (nominal SI, tolerance SI, tolerance name)} of the parts: each lever's notch (or
    leaf) thickness and limb angle, the membrane's thickness and slot width (or the notch guider's hinges), and
    where their tolerances are not zero each actuator's misalignment (two angles) and guidance scale."""
    if base.get("kind") != "z_tilt_stage":
        raise InputError(f"tolerance: supports z_tilt_stage descriptions (got kind {base.get('kind')!r})")
    out = {key: (nominal, tol, name) for key, (nominal, tol, name) in _part_scatter(base, tolerances).items()}
    for i in (1, 2, 3):
        if tolerances.get("actuator_misalignment"):
            for k in (0, 1):
                out[f"actuator{i}.misalignment.{k}"] = (0.0, tolerances["actuator_misalignment"], "actuator_misalignment")
        if tolerances.get("drive_guidance"):
            out[f"actuator{i}.guidance_scale"] = (1.0, tolerances["drive_guidance"], "drive_guidance")
    return out


def _part_scatter(base: dict, tolerances: dict) -> dict:
    lever = base.get("lever", {})
    keys = {}
    for i in (1, 2, 3):
        if lever.get("hinge", "leaf") == "notch":
            keys[f"lever{i}.hinge_thickness"] = (to_si(lever["hinge_thickness"], "length", "lever.hinge_thickness"),
                                                 tolerances["hinge_thickness"], "hinge_thickness")
        else:
            keys[f"lever{i}.limb_thickness"] = (to_si(lever["limb_thickness"], "length", "lever.limb_thickness"),
                                                tolerances["hinge_thickness"], "hinge_thickness")
        angle = lever["limb_angle"]
        angle = f"{angle} deg" if isinstance(angle, (int, float)) else angle
        keys[f"lever{i}.limb_angle"] = (to_si(angle, "angle", "lever.limb_angle"), tolerances["limb_angle"], "limb_angle")
    if base.get("guider", "diaphragm") == "diaphragm":
        table = base.get("diaphragm", {})
        keys["diaphragm.thickness"] = (to_si(table["thickness"], "length", "diaphragm.thickness"),
                                       tolerances["membrane_thickness"], "membrane_thickness")
        if "slot_width" in table:
            keys["diaphragm.slot_width"] = (to_si(table["slot_width"], "length", "diaphragm.slot_width"),
                                            tolerances["slot_width"], "slot_width")
    else:
        table = base.get("notch_guider", {})
        keys["notch_guider.hinge_thickness"] = (to_si(table["hinge_thickness"], "length", "notch_guider.hinge_thickness"),
                                                tolerances["hinge_thickness"], "hinge_thickness")
    return keys


def perturbations(base: dict, tolerances: dict, samples: int, seed: int, shapes: dict | None = None) -> dict:
    """{dotted description key: [value per sample]} (SI numbers), uniform within +- tolerance (or normal with
    it as sigma where ``shapes`` says so: :func:`distributions`)."""
    if base.get("kind") != "z_tilt_stage":
        raise InputError(f"tolerance: supports z_tilt_stage descriptions (got kind {base.get('kind')!r})")
    keys = _part_scatter(base, tolerances)
    if samples < 2:
        raise InputError(f"tolerance.samples: got {samples} (allowed >= 2 samples for a distribution)")
    shapes = shapes or {}
    rng = np.random.default_rng(seed)

    def draw(tol, name, size):
        return rng.normal(0.0, tol, size) if shapes.get(name) == "normal" else rng.uniform(-tol, tol, size)

    out = {}
    for key, (nominal, tol, name) in keys.items():
        values = nominal + draw(tol, name, samples)
        # angles: the description reads bare numbers as degrees
        out[key] = [f"{math.degrees(v):.9g} deg" if key.endswith("limb_angle") else float(v) for v in values]
    # the actuators: drawn from the same generator after the parts, so that a run without them keeps its samples
    for i in (1, 2, 3):
        if tolerances.get("actuator_misalignment"):
            a = tolerances["actuator_misalignment"]
            out[f"actuator{i}.misalignment"] = [[f"{x:.9g} rad", f"{y:.9g} rad"]
                                                for x, y in draw(a, "actuator_misalignment", (samples, 2))]
        if tolerances.get("drive_guidance"):
            g = tolerances["drive_guidance"]
            out[f"actuator{i}.guidance_scale"] = [float(v) for v in 1.0 + draw(g, "drive_guidance", samples)]
    return out


def summarise(rows: list[dict], names=OUTPUTS, senses: dict | None = None) -> dict:
    """Median, 5-95 %, min, max and the worst sample of every named output over the samples that solved.

    The worst sample (``worst``, its row's ``worst_key``) is the lowest where higher is better (``senses``
    +1), the highest where lower is better (-1), else the farthest from the median: a band hides the one
    sample that fails, the worst names it.  Samples without a finite value are counted (``not_finite``).

    >>> rows = [{"status": "ok", "key": k, "sf": v} for k, v in (("a", 2.0), ("b", 0.9), ("c", 1.8))]
    >>> s = summarise(rows, ["sf"], {"sf": +1})["sf"]
    >>> s["median"], s["worst"], s["worst_key"]
    (1.8, 0.9, 'b')
    """
    senses = SENSES if senses is None else senses
    stats = {}
    for name in names:
        solved = [r for r in rows if r["status"] == "ok" and isinstance(r.get(name), (int, float))
                  and not isinstance(r.get(name), bool)]
        finite = [r for r in solved if math.isfinite(r[name])]
        v = np.array([float(r[name]) for r in finite])
        if not len(v):
            continue
        median = float(np.median(v))
        sense = senses.get(name)
        score = -sense * v if sense else np.abs(v - median)
        worst = finite[int(np.argmax(score))]
        stats[name] = {"median": median, "std": float(np.std(v, ddof=1)) if len(v) > 1 else 0.0,
                       "p5": float(np.percentile(v, 5)), "p95": float(np.percentile(v, 95)),
                       "min": float(v.min()), "max": float(v.max()), "worst": float(worst[name]),
                       "worst_key": worst.get("key"), "samples": int(len(v)),
                       "not_finite": len(solved) - len(finite)}
    return stats


def study(path, base: dict, tolerances: dict, samples: int, seed: int, method: str | None = None,
          shapes: dict | None = None, spec=None):
    """The samples as a study of ``list`` points (process pool, hashed points, resumable); ``spec``: a
    :class:`Spec` whose modes every sample computes (its outputs are read from each sample's results)."""
    from pathlib import Path

    from ..inputs.study import AnalysisOptions, Pipeline, StudySpec

    values = perturbations(base, tolerances, samples, seed, shapes)
    path = Path(path).resolve()
    modes = max(3, spec.modes if spec else 0)
    return StudySpec(path=path, base_path=path, base=base, parameters=values, method="list", n=samples, seed=seed,
                     outputs=dict(OUTPUTS), text=f"# flexdesign tolerance {path.name} --samples {samples} --seed {seed}\n",
                     pipeline=Pipeline(analysis=AnalysisOptions(modes=modes, method=method)))


@dataclass
class Spec:
    """A study file's constraints, judged on every scattered sample as built (``tolerance --spec``): its outputs,
    its constraints with their statistics read as the sample's own value (``J_error.p95 <= 0.1`` is
    ``J_error <= 0.1`` of each sample: the fraction that holds is what the 95th percentile promised)."""

    path: str
    outputs: dict
    texts: list
    constraints: list
    modes: int


def read_spec(path) -> Spec:
    """The constraints of the study file ``path`` (one line naming the problem where they cannot judge a sample)."""
    from ..inputs.study import load
    from . import outputs as outs

    study = load(path)
    if not getattr(study, "constraints", None):
        raise InputError(f"tolerance.spec: {path} has no constraints to judge the samples by")
    texts = [outs.per_sample(text, "tolerance.spec") for text in study.constraints]
    return Spec(str(path), dict(study.outputs), texts, [outs.parse_constraint(t, study.outputs) for t in texts],
                study.pipeline.analysis.modes)


def build_yield(spec: Spec, rows: list[dict], results_of) -> dict:
    """The fraction of the samples that meet every constraint (a failed sample meets none), each constraint's own
    fraction, and the worst sample: the one whose largest relative shortfall is largest.  The spec's outputs
    are evaluated on each sample's own results (``results_of(row)``: its results.json, None where it failed),
    under the spec's own names."""
    from . import outputs as outs

    judged = []
    for r in rows:
        results = results_of(r) if r["status"] == "ok" else None
        values = outs.collect(spec.outputs, results) if results is not None else None
        v = outs.relative_violations(spec.constraints, values) if values is not None else [None] * len(spec.texts)
        judged.append((r, [math.inf if x is None else x for x in v]))
    n = len(judged)
    met = [all(x <= 0 for x in v) for _, v in judged]
    worst_row, worst_v = max(judged, key=lambda t: max(t[1])) if judged else (None, [])
    return {"spec": spec.path, "samples": n, "met": int(sum(met)), "fraction": sum(met) / n if n else None,
            "constraints": {t: sum(v[k] <= 0 for _, v in judged) / n for k, t in enumerate(spec.texts)} if n else {},
            "worst": None if worst_row is None else {
                "key": worst_row.get("key"), "shortfall": max(worst_v),
                "missed": {t: x for t, x in zip(spec.texts, worst_v) if x > 0}}}
