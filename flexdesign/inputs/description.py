"""Part description files (TOML) -> plain dataclasses, validated, SI units.

The keys every kind shares are declared here (:data:`DESCRIPTION` and its sub-tables); the rest of the
top level are the kind's own parameters, declared by the kind's module in :mod:`flexdesign.geometry`
and checked when the kind reads them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path

from ..drives import DRIVES, Drive
from ..errors import InputError
from ..materials import LIBRARY, Material, get_material
from ..units import article
from .files import read_description
from .schema import (REQUIRED, Anything, Mapping, Boolean, Choice, Direction, Field, Integer, Invalid, ListOf, Nested, Number,
                     Quantity, Table, Text, Vector, refuse)

DOF_NAMES = ("x", "y", "z", "rx", "ry", "rz")  # a reference's six DOFs, in this order everywhere
TRANSLATIONS = DOF_NAMES[:3]


@dataclass(frozen=True)
class MeshSettings:
    size: float | None = None  # m; None = the kind's default from its smallest features
    order: int = 2
    element: str | None = None  # "tet" or "hex" (hex where the kind can extrude); None = the kind's default
    optimize_high_order: bool = False
    max_dofs: int | None = None  # refuse a finer mesh before assembling it; None = only the memory check
    guider_scale: float = 1.0  # a stage's guider meshed this many times coarser than its levers (z_tilt_stage)
    # ((group, factor), ...): one group of a stage's parts meshed factor times coarser, the others as they are -
    # set by a per-part convergence check (analysis.convergence), not by a description file
    part_scale: tuple = ()


@dataclass(frozen=True)
class FixSpec:
    dofs: tuple[int, ...]  # 0..2 for a region, 0..5 for a reference
    region: str | None = None
    reference: str | None = None
    values: tuple[float, ...] | None = None  # prescribed displacement (m / rad) per dof; None = 0


@dataclass(frozen=True)
class ReferenceSpec:
    name: str
    region: str
    coupling: str  # "rigid" (RBE2) or "averaging" (RBE3)
    point: tuple[float, float, float] | None = None  # m; None = centroid of the region's nodes
    # the point's local x, y, z axes (rows, unit vectors in global coordinates); its six DOFs, fixes,
    # springs and compliance are along them.  None = global axes
    axes: tuple[tuple[float, float, float], ...] | None = None


@dataclass(frozen=True)
class LoadSpec:
    region: str | None = None
    reference: str | None = None
    pressure: float | None = None  # Pa, positive into the surface
    force: tuple[float, float, float] | None = None  # N
    moment: tuple[float, float, float] | None = None  # N*m (references only)


@dataclass(frozen=True)
class SpringSpec:
    """Lumped springs from a reference point to ground, per DOF (N/m, N*m/rad)."""
    reference: str
    stiffness: tuple[float, ...]  # six values x, y, z, rx, ry, rz


@dataclass(frozen=True)
class SensorSpec:
    """A displacement sensor reading the motion of a reference's rigid body at ``point`` along
    ``direction`` (a capacitive probe's target on a platform): reading = n . (u + theta x (p - x_ref))."""
    name: str
    reference: str
    point: tuple[float, float, float]  # m
    direction: tuple[float, float, float]  # unit vector


@dataclass(frozen=True)
class PortSpec:
    """An actuator port: the local x DOF of a reference point (the actuator's push axis), driven by
    ``drive`` (:mod:`flexdesign.drives`: a spring in series on the push axis, the drive's guidance on the
    other DOFs); None: the description's ``[actuator]``, else held rigidly on its push axis (a pusher).
    ``guidance_scale``: the drive's guidance springs times this (one drive's scatter)."""
    name: str
    reference: str
    drive: Drive | None = None
    guidance_scale: float = 1.0


@dataclass(frozen=True)
class ProbeSpec:
    name: str
    point: tuple[float, float, float]  # m


@dataclass(frozen=True)
class StrokeSpec:
    """``[analysis] stroke``: one driver swept over ``range`` (m, or rad for a rotation) in ``steps`` points, both
    ends included: a reference's DOF (held and prescribed), an actuator port's stroke, or a stage's pose DOF
    through its ports."""
    range: tuple
    steps: int = 17
    reference: str | None = None
    dof: int | None = None  # 0..5, in the reference's axes
    port: str | None = None
    pose: int | None = None  # 0..5: a stage's platform DOF

    @property
    def values(self):
        import numpy as np

        return np.linspace(self.range[0], self.range[1], self.steps)

    @property
    def label(self) -> str:
        if self.port:
            return f"port {self.port}"
        if self.pose is not None:
            return f"pose {DOF_NAMES[self.pose]}"
        return f"{self.reference}.{DOF_NAMES[self.dof]}"


@dataclass(frozen=True)
class CycleSpec:
    """``[analysis] cycle``: the load cycle the fatigue safety factor is for, as the fractions ``minimum`` and
    ``maximum`` of the load case it scales -- a stage's or guider's every corner of its working range, else
    the file's loads.  ``"full_stroke"`` (``named``): -1 .. 1 over a working range (it is +- about rest), 0 .. 1
    of the file's loads (applied and removed)."""
    minimum: float | None = None
    maximum: float | None = None

    @property
    def named(self) -> bool:
        return self.minimum is None


@dataclass(frozen=True)
class AnalysisSpec:
    """``[analysis]``: how a stage is solved (``superelements``: each part reduced once, the stage
    assembled from them; ``full``: one monolithic model, the verification path), and the nonlinear statics
    (``nonlinear``, its load ``steps``, a ``stroke`` curve)."""
    method: str = "superelements"
    nonlinear: bool = False
    steps: int = 10
    stroke: StrokeSpec | None = None
    imperfection: float | None = None  # m, the first buckling mode's amplitude added to the geometry
    cycle: CycleSpec = CycleSpec()  # the fatigue cycle


@dataclass(frozen=True)
class ThermalSpec:
    """``[thermal]``: a temperature change from the state the part was made in, uniform (``delta_t``, K) plus
    linear (``gradient``, K/m, about ``origin``, m): T(x) = delta_t + gradient . (x - origin); ``expansion``: the
    expansion coefficient (1/K) of the rigid body a rigid reference stands for, by reference name (the others:
    the material's)."""
    delta_t: float = 0.0
    gradient: tuple = (0.0, 0.0, 0.0)
    origin: tuple = (0.0, 0.0, 0.0)
    expansion: tuple = ()  # (reference name, 1/K) pairs

    def __post_init__(self):
        object.__setattr__(self, "gradient", tuple(self.gradient))
        object.__setattr__(self, "origin", tuple(self.origin))
        if isinstance(self.expansion, dict) or self.expansion is None:
            object.__setattr__(self, "expansion", tuple(_expansions(self.expansion or {})))


def _expansions(table: dict):
    """thermal.expansion: reference name -> a coefficient ("23.6e-6 /K") or a library material's."""
    for name, value in table.items():
        where = f"thermal.expansion.{name}"
        if isinstance(value, str) and value in LIBRARY:
            alpha = LIBRARY[value].thermal_expansion
        else:
            try:
                alpha = Quantity("thermal_expansion").convert(value, where)
            except Invalid as exc:
                refuse(where, str(exc), f"an expansion coefficient such as \"23.6e-6 /K\" or a material "
                       f"({', '.join(sorted(LIBRARY))})")
        if not 0 <= alpha < 1e-3:
            refuse(where, f"got {alpha:g} /K", "0 <= alpha < 1e-3 /K")
        yield name, float(alpha)


@dataclass(frozen=True)
class PartSpec:
    kind: str
    material: Material
    params: dict  # the kind's own parameters, raw (units parsed by the kind)
    mesh: MeshSettings = MeshSettings()
    fixes: tuple[FixSpec, ...] = ()
    references: tuple[ReferenceSpec, ...] = ()
    loads: tuple[LoadSpec, ...] = ()
    springs: tuple[SpringSpec, ...] = ()
    probes: tuple[ProbeSpec, ...] = ()
    sensors: tuple[SensorSpec, ...] = ()
    ports: tuple[PortSpec, ...] = ()
    source_dir: Path = field(default_factory=Path.cwd)
    name: str = ""
    analysis: AnalysisSpec = AnalysisSpec()
    drive: Drive | None = None  # [actuator]: the drive at every port without its own
    thermal: ThermalSpec | None = None  # [thermal]: the static thermal response is computed too
    part_materials: tuple = ()  # [part_material]: (stage part name, Material) where not ``material``

    def material_of(self, part: str) -> Material:
        """A stage part's material: its [part_material] entry, else the description's."""
        return dict(self.part_materials).get(part, self.material)

    def with_mesh_size(self, size: float) -> "PartSpec":
        return replace(self, mesh=replace(self.mesh, size=size))

    def with_part_scale(self, group: str, factor: float) -> "PartSpec":
        """The same description with one group of its stage's parts (geometry.MESH_GROUPS) meshed ``factor`` times
        coarser (< 1: finer) and the rest as they are."""
        scale = {**dict(self.mesh.part_scale), group: factor}
        return replace(self, mesh=replace(self.mesh, part_scale=tuple(sorted(scale.items()))))

    def with_params(self, **params) -> "PartSpec":
        return replace(self, params={**self.params, **params})


# -- the tables --------------------------------------------------------------------------------
LENGTH = Quantity("length")
POINT = Vector(LENGTH, 3, ("x", "y", "z"))

MATERIAL = Table("material", "an isotropic linear-elastic material of your own (or a library name as "
                 f"`material = \"...\"`: {', '.join(sorted(LIBRARY))})", [
    Field("name", Text(), "inline", "a name for the reports"),
    Field("E", Quantity("pressure"), REQUIRED, "Young's modulus", minimum=0.0, exclusive=True),
    Field("nu", Quantity("dimensionless"), REQUIRED, "Poisson's ratio", minimum=-1.0, maximum=0.4999,
          exclusive=True),
    Field("density", Quantity("density"), REQUIRED, "density", minimum=0.0, exclusive=True),
    Field("yield_strength", Quantity("pressure"), None, "yield strength (safety factors)", minimum=0.0,
          exclusive=True),
    Field("ultimate_strength", Quantity("pressure"), None, "ultimate tensile strength (the Goodman line's end)",
          minimum=0.0, exclusive=True),
    Field("endurance_limit", Quantity("pressure"), None, "fully reversed stress amplitude survived for "
          "endurance_cycles (your surface, size and reliability factors applied, if any)", minimum=0.0,
          exclusive=True),
    Field("endurance_cycles", Quantity("dimensionless"), None, "the cycles the endurance limit holds for",
          minimum=1.0),
    Field("thermal_expansion", Quantity("thermal_expansion"), None, "mean linear expansion coefficient, e.g. "
          "\"11.7e-6 /K\"", minimum=0.0),
])

THERMAL = Table("thermal", "a temperature change from the as-made state (the static thermal response: drift per "
                "kelvin, sensors, thermal stress; needs the material's thermal_expansion)", [
    Field("delta_t", Quantity("temperature_difference"), 0.0, "uniform temperature change, e.g. \"1 K\" (K or "
          "delta_degC: a difference, not a temperature)", minimum=-500.0, maximum=500.0),
    Field("gradient", Vector(Quantity("temperature_gradient"), 3, ("x", "y", "z")), [0.0, 0.0, 0.0],
          "linear temperature gradient, e.g. [\"0 K/m\", \"0 K/m\", \"1 K/m\"]"),
    Field("origin", POINT, [0.0, 0.0, 0.0], "where the gradient's part is zero"),
    Field("expansion", Mapping(Anything("a coefficient (\"23.6e-6 /K\") or a library material name"),
                               what="reference", identifiers=False), None,
          "per rigid reference: the expansion coefficient of the rigid body it stands for (a stage's movable ring "
          "of another material: {platform = \"al_7075_t6\"}); its tied nodes follow that body's free expansion "
          "about the reference at the temperature there", default_doc="the material's (a rigid region expands "
          "with its part)"),
], build=ThermalSpec)

MESH = Table("mesh", "meshing controls", [
    Field("size", LENGTH, None, "the finest element size; scales the kind's whole default mesh",
          minimum=0.0, exclusive=True, default_doc="the kind's, from its smallest feature"),
    Field("order", Choice((1, 2)), 2, "element order: 1 linear, 2 quadratic (tet10 / hex20)"),
    Field("element", Choice(("tet", "hex")), None, "tet10, or hex20 where the kind extrudes",
          default_doc="the kind's"),
    Field("optimize_high_order", Boolean(), False, "run gmsh's high-order optimiser on curved elements"),
    Field("max_dofs", Integer(), None, "refuse a finer mesh before assembling it", minimum=1,
          default_doc="only the memory check"),
    Field("guider_scale", Number(), 1.0, "a z_tilt_stage's guider meshed this many times coarser than its levers "
          "(its default size times this; size scales both alike; a diaphragm's junction grading and face layers stay "
          "its own): speed for certainty, measured with analyze --convergence", minimum=0.25, maximum=10.0),
], build=MeshSettings)

DOF_LIST = ListOf(Choice(DOF_NAMES), min_items=1)
FIX = Table("fix", "a held (or prescribed) set of DOFs: on a region's nodes (x y z) or a reference's (x .. rz); "
            "a file's own [[fix]] replace the kind's defaults", [
    Field("region", Text("a region name"), None, "the region held (exactly one of region, reference)"),
    Field("reference", Text("a reference name"), None, "the reference point held"),
    Field("dofs", Anything('a list of "x" "y" "z" ("rx" "ry" "rz" on a reference), or "all"'), "all",
          "which DOFs"),
    Field("displacement", ListOf(Anything("a length or an angle")), None,
          "prescribed values, one per DOF (m for x y z, rad for rx ry rz)", default_doc="zero"),
])

REFERENCE = Table("reference", "a 6-DOF point tied to a region (the point loads, springs, ports and "
                  "sensors act on, and whose stiffness is reported)", [
    Field("name", Text(), REQUIRED, "its name"),
    Field("region", Text("a region name"), REQUIRED, "the region it is tied to"),
    Field("coupling", Choice(("rigid", "averaging")), "rigid", "rigid (RBE2) or averaging (RBE3)"),
    Field("point", POINT, None, "where it is", default_doc="the centroid of the region's nodes"),
    Field("axes", ListOf(Direction(), min_items=2), None,
          "its local [x axis, y axis] (z = x cross y): its DOFs, fixes and springs are along them",
          default_doc="global axes"),
])

LOAD = Table("load", "a dead load: a pressure or force on a region, a force or moment on a reference", [
    Field("region", Text("a region name"), None, "the loaded region (exactly one of region, reference)"),
    Field("reference", Text("a reference name"), None, "the loaded reference point"),
    Field("pressure", Quantity("pressure"), None, "normal pressure, positive into the surface"),
    Field("force", Vector(Quantity("force"), 3, ("x", "y", "z")), None, "total force"),
    Field("moment", Vector(Quantity("moment"), 3, ("x", "y", "z")), None, "moment (references only)"),
])

STIFFNESS6 = Vector(tuple([Quantity("stiffness")] * 3 + [Quantity("rotational_stiffness")] * 3), 6, DOF_NAMES)
SPRING = Table("spring", "springs from a reference point to ground, per DOF (in the point's axes)", [
    Field("reference", Text("a reference name"), REQUIRED, "the point"),
    Field("stiffness", STIFFNESS6, REQUIRED, "x y z (N/m), rx ry rz (N*m/rad); each >= 0"),
])

PROBE = Table("probe", "a point where displacement and stress are reported", [
    Field("name", Text(), REQUIRED, "its name"),
    Field("point", POINT, REQUIRED, "where"),
])

SENSOR = Table("sensor", "a displacement sensor reading a reference's rigid-body motion at a point", [
    Field("name", Text(), REQUIRED, "its name"),
    Field("reference", Text("a reference name"), REQUIRED, "the body it reads"),
    Field("point", POINT, REQUIRED, "the target point"),
    Field("direction", Direction(), REQUIRED, "the measuring direction"),
])

ACTUATOR = Table("actuator", "the drive at the actuator ports (flexdesign/drives.py): a spring in series on the "
                 "push axis (the port's local x), the drive's guidance of its rod on the other DOFs", [
    Field("type", Choice(tuple(DRIVES)), REQUIRED, "walking_piezo (PI N-216 class), piezo_stack, pusher "
          "(push axis held, the rest free), rigid (every port DOF held); its numbers are the defaults below"),
    Field("axial_stiffness", Quantity("stiffness"), None, "in series with the rod, along the push axis",
          minimum=0.0, exclusive=True, default_doc="the type's (walking_piezo 100 N/um)"),
    Field("lateral_stiffness", Quantity("stiffness"), None, "to ground along the port's local y and z",
          minimum=0.0, default_doc="the type's (walking_piezo 50 N/um)"),
    Field("tilt_stiffness", Quantity("rotational_stiffness"), None, "to ground about the port's local y and z",
          minimum=0.0, default_doc="the type's (walking_piezo 1500 N*m/rad)"),
    Field("roll_stiffness", Quantity("rotational_stiffness"), None, "to ground about the push axis", minimum=0.0,
          default_doc="the type's (walking_piezo 20 N*m/rad)"),
])

PORT = Table("port", "an actuator port: the local x DOF of a reference, driven by its actuator", [
    Field("name", Text(), REQUIRED, "its name"),
    Field("reference", Text("a reference name"), REQUIRED, "the reference whose local x the actuator drives"),
    Field("actuator", Nested(ACTUATOR), None, "this port's drive", default_doc="the description's [actuator]"),
])

STROKE = Table("stroke", "a stroke curve (geometrically nonlinear): one driver swept over a range by prescribed "
                "displacement, every reference, sensor and the peak stress recorded per point", [
    Field("reference", Text("a reference name"), None, "the reference whose DOF is driven (held, then prescribed)"),
    Field("dof", Choice(DOF_NAMES), None, "that reference's DOF, in its own axes"),
    Field("port", Text("a port name"), None, "or an actuator port: its actuator's stroke (through its drive)"),
    Field("pose", Choice(DOF_NAMES), None, "or a stage's platform DOF, through every port (the linear J^-1 M_S2P^-1 "
          "map of the pose to the strokes)"),
    Field("range", Vector(Anything("a length (or an angle for rx ry rz)"), 2, ("from", "to")), REQUIRED,
          "the driver's range, e.g. [\"-80 um\", \"80 um\"]"),
    Field("steps", Integer(), 17, "points of the curve, both ends included", minimum=2, maximum=1000),
])

ANALYSIS = Table("analysis", "how the part is solved", [
    Field("method", Choice(("superelements", "full")), "superelements",
          "a stage: each part reduced once and the stage assembled from them, or one monolithic model "
          "(`flexdesign analyze --full`; the verification path). Other kinds are always solved whole"),
    Field("nonlinear", Boolean(), False, "geometrically nonlinear statics as well (total Lagrangian, St Venant-"
          "Kirchhoff; `flexdesign analyze --nonlinear`); a stage runs it on its monolithic model"),
    Field("steps", Integer(), 10, "load steps of the nonlinear statics (the file's loads ramped)", minimum=1,
          maximum=1000),
    Field("stroke", Nested(STROKE), None, "a stroke curve (implies nonlinear)"),
    Field("imperfection", Quantity("length"), None, "the geometry perturbed by the first linear buckling mode of the "
          "file's loads, scaled so that its largest displacement is this (e.g. \"0.01 mm\"; ANSYS' UPGEOM, Abaqus' "
          "*IMPERFECTION): the nonlinear path follows the post-buckling branch instead of stopping at the "
          "bifurcation, and says so", default_doc="none (the perfect geometry)"),
    Field("cycle", Anything("\"full_stroke\" or a table {min, max}"), "full_stroke",
          "the fatigue cycle: \"full_stroke\" (a stage's or guider's working range -1 .. 1 about rest, a part's "
          "loads 0 .. 1), or {min = .., max = ..} the fractions of that load case the cycle runs between "
          "(e.g. {min = 0.2, max = 1} of the file's loads; between -10 and 10, min < max)"),
])

DESCRIPTION = Table("description", "a part or stage description: `kind`, `material`, the kind's own "
                    "parameters (see the kind's table below) and these common tables", [
    Field("base", Text("a description file"), None, "the description this one starts from (relative to this "
          "file): its keys, with this file's laid over them (tables merged key by key; values, lists and [[arrays]] "
          "replaced)"),
    Field("kind", Text("a kind name"), REQUIRED, "what the part is (a table per kind below)"),
    Field("material", Anything("a library name or a [material] table"), REQUIRED,
          f"a built-in material ({', '.join(sorted(LIBRARY))}) or an inline [material] table"),
    Field("name", Text(), None, "a name for the reports", default_doc="the file's stem"),
    Field("description", Text(), None, "a line for the reports"),
    Field("mesh", Nested(MESH), None, "meshing controls"),
    Field("analysis", Nested(ANALYSIS), None, "how a stage is solved"),
    Field("actuator", Nested(ACTUATOR), None, "the drive at every actuator port (a kind's or a [[port]]'s)",
          default_doc="ports held on their push axis"),
    Field("fix", Nested(FIX, many=True), None, "held DOFs", default_doc="the kind's"),
    Field("reference", Nested(REFERENCE, many=True), None, "reference points (added to the kind's)"),
    Field("load", Nested(LOAD, many=True), None, "loads"),
    Field("spring", Nested(SPRING, many=True), None, "springs to ground"),
    Field("probe", Nested(PROBE, many=True), None, "stress probes"),
    Field("sensor", Nested(SENSOR, many=True), None, "displacement sensors (added to the kind's)"),
    Field("port", Nested(PORT, many=True), None, "actuator ports (added to the kind's)"),
    Field("thermal", Nested(THERMAL), None, "the static thermal response to a temperature change",
          default_doc="none"),
    Field("part_material", Mapping(Anything("a library name or an inline material table"), what="part",
                                   identifiers=False), None,
          "a stage's parts of other materials, by part name (guider, lever1 ...): e.g. {lever1 = \"al_7075_t6\"}; "
          "such a stage is solved from superelements (each part reduced in its own material)",
          default_doc="every part of `material`"),
], open=True)
COMMON_KEYS = set(DESCRIPTION.keys())


def load(path) -> PartSpec:
    """Read and validate a description file (its ``base`` first, see :func:`~flexdesign.inputs.files.read_description`)."""
    data, _ = read_description(path)
    path = Path(path)
    return parse(data, source_dir=path.parent.resolve(), name=path.stem)


def parse(data: dict, source_dir: Path | None = None, name: str = "") -> PartSpec:
    if not isinstance(data, dict):
        refuse("description", f"expected a table, got {data!r}")
    top = DESCRIPTION.read(data, "")
    kind = top["kind"]
    material = _material(data["material"])
    references = [_reference(r, f"reference[{i}]") for i, r in enumerate(top["reference"] or [])]
    names = [r.name for r in references]
    if len(set(names)) != len(names):
        refuse("reference", f"names must be unique, got {names}")
    fixes = [_fix(f, f"fix[{i}]") for i, f in enumerate(top["fix"] or [])]
    loads = [_load(ld, f"load[{i}]") for i, ld in enumerate(top["load"] or [])]
    springs = [_spring(s, f"spring[{i}]") for i, s in enumerate(top["spring"] or [])]
    probes = [ProbeSpec(p["name"], p["point"]) for p in top["probe"] or []]
    sensors = [SensorSpec(s["name"], s["reference"], s["point"], s["direction"]) for s in top["sensor"] or []]
    ports = [PortSpec(p["name"], p["reference"], drive(p["actuator"])) for p in top["port"] or []]
    params = {k: v for k, v in data.items() if k not in COMMON_KEYS}
    if top["mesh"] and top["mesh"].guider_scale != 1.0 and kind != "z_tilt_stage":
        refuse("mesh.guider_scale", f"sets a z_tilt_stage's guider against its levers; this is a {kind}",
               "1, or remove it")
    return PartSpec(kind=kind, material=material, params=params, mesh=top["mesh"] or MeshSettings(),
                    fixes=tuple(fixes), references=tuple(references), loads=tuple(loads), springs=tuple(springs),
                    probes=tuple(probes), sensors=tuple(sensors), ports=tuple(ports),
                    source_dir=source_dir or Path.cwd(), name=str(top["name"] or name),
                    analysis=_analysis(top["analysis"]), drive=drive(top["actuator"]), thermal=top["thermal"],
                    part_materials=_part_materials(top["part_material"] or {}))


def _analysis(table: dict | None) -> AnalysisSpec:
    if table is None:
        return AnalysisSpec()
    stroke = None
    if table["stroke"] is not None:
        stroke = _stroke(table["stroke"], "analysis.stroke")
    imperfection = table["imperfection"]
    if imperfection is not None and not 0 < imperfection <= 0.01:
        refuse("analysis.imperfection", f"got {imperfection:g} m", "a length > 0 and <= 10 mm (a fraction of a "
               "section: it seeds the post-buckling branch)")
    return AnalysisSpec(table["method"], bool(table["nonlinear"] or stroke is not None or imperfection is not None),
                        table["steps"], stroke, imperfection, _cycle(table["cycle"]))


def _cycle(value) -> CycleSpec:
    allowed = "\"full_stroke\" or {min = a, max = b}: fractions of the load case, -10 <= a < b <= 10"
    if value == "full_stroke" or value is None:
        return CycleSpec()
    if not isinstance(value, dict) or set(value) != {"min", "max"}:
        refuse("analysis.cycle", f"got {value!r}", allowed)
    ends = []
    for key in ("min", "max"):
        v = value[key]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or abs(v) > 10:
            refuse(f"analysis.cycle.{key}", f"got {v!r}", allowed)
        ends.append(float(v))
    if not ends[0] < ends[1]:
        refuse("analysis.cycle", f"min {ends[0]:g} is not below max {ends[1]:g}", allowed)
    return CycleSpec(*ends)


def _stroke(t: dict, where: str) -> StrokeSpec:
    chosen = [k for k in ("reference", "port", "pose") if t[k] is not None]
    if len(chosen) != 1:
        refuse(where, f"got {chosen or 'none'}", "one of reference (with dof), port or pose")
    if (t["reference"] is None) != (t["dof"] is None):
        refuse(f"{where}.dof" if t["dof"] is None else f"{where}.reference", "a reference and its dof go together",
               "reference = \"name\", dof = \"z\"")
    dof = DOF_NAMES.index(t["dof"]) if t["dof"] else None
    pose = DOF_NAMES.index(t["pose"]) if t["pose"] else None
    rotation = (dof if dof is not None else pose if pose is not None else 0) >= 3
    dimension = "angle" if rotation else "length"
    values = []
    for k, v in enumerate(t["range"]):
        if isinstance(v, (int, float)) and not isinstance(v, bool):
            refuse(f"{where}.range[{k}]", f"got {v!r} without a unit", f"{article(dimension)} with its unit, e.g. "
                   + ("\"1 mrad\"" if rotation else "\"80 um\""))
        try:
            values.append(Quantity(dimension).convert(v, f"{where}.range[{k}]"))
        except Invalid as exc:
            refuse(f"{where}.range[{k}]", str(exc), f"{article(dimension)} with its unit")
    if values[0] == values[1]:
        refuse(f"{where}.range", f"got {list(t['range'])}", "two different ends")
    if max(abs(x) for x in values) > (1.0 if rotation else 0.1):
        refuse(f"{where}.range", f"got {list(t['range'])}", "|value| <= 100 mm (1 rad): a flexure's stroke")
    return StrokeSpec(tuple(values), t["steps"], t["reference"], dof, t["port"], pose)


def drive(table: dict | None) -> Drive | None:
    """An [actuator] table (as read) -> the :class:`~flexdesign.drives.Drive`, its type's numbers where it
    gives none."""
    if table is None:
        return None
    base = DRIVES[table["type"]]
    lateral = base.lateral if table["lateral_stiffness"] is None else (table["lateral_stiffness"],) * 2
    roll = base.rotational[0] if table["roll_stiffness"] is None else table["roll_stiffness"]
    tilt = base.rotational[1:] if table["tilt_stiffness"] is None else (table["tilt_stiffness"],) * 2
    axial = base.axial if table["axial_stiffness"] is None else table["axial_stiffness"]
    return Drive(base.name, axial, tuple(lateral), (roll, *tilt), base.source)


def _part_materials(table: dict) -> tuple:
    out = []
    for name, value in table.items():
        try:
            out.append((name, _material(value)))
        except InputError as exc:
            raise InputError(f"part_material.{name}: {str(exc).split(': ', 1)[-1]}") from None
    return tuple(out)


def _material(value) -> Material:
    if isinstance(value, dict):
        m = MATERIAL.read(value)
        return Material(name=m["name"], youngs_modulus=m["E"], poisson_ratio=m["nu"], density=m["density"],
                        yield_strength=m["yield_strength"], source="inline", ultimate_strength=m["ultimate_strength"],
                        endurance_limit=m["endurance_limit"], endurance_cycles=m["endurance_cycles"],
                        thermal_expansion=m["thermal_expansion"],
                        fatigue_source="inline" if m["endurance_limit"] else "")
    return get_material(value)


def _target(table: dict, where: str) -> tuple[str | None, str | None]:
    # reference names are checked when the model is built: kinds add references of their own
    if (table["region"] is None) == (table["reference"] is None):
        refuse(where, "give exactly one of region = \"...\" or reference = \"...\"")
    return table["region"], table["reference"]


def _dofs(values, allowed, where) -> tuple[int, ...]:
    if values == "all":
        values = list(allowed)
    if not isinstance(values, list) or not values or any(v not in allowed for v in values):
        refuse(f"{where}.dofs", f"got {values!r}", f"a list of {', '.join(allowed)}, or \"all\"")
    if len(set(values)) != len(values):
        refuse(f"{where}.dofs", f"repeated DOF in {values!r}")
    return tuple(allowed.index(v) for v in values)


def _fix(f: dict, where: str) -> FixSpec:
    region, reference = _target(f, where)
    dofs = _dofs(f["dofs"], TRANSLATIONS if region else DOF_NAMES, where)
    values = None
    if f["displacement"] is not None:
        disp = f["displacement"]
        if len(disp) != len(dofs):
            refuse(f"{where}.displacement", f"expected one value per DOF ({len(dofs)}), got {disp!r}")
        values = tuple(Field("displacement", Quantity("length" if d < 3 else "angle")).read(v, f"{where}.displacement[{k}]")
                       for k, (v, d) in enumerate(zip(disp, dofs)))
    return FixSpec(dofs=dofs, region=region, reference=reference, values=values)


def _reference(r: dict, where: str) -> ReferenceSpec:
    axes = None
    if r["axes"] is not None:
        axes = _axes(r["axes"], f"{where}.axes")
    return ReferenceSpec(r["name"], r["region"], r["coupling"], r["point"], axes)


def _axes(value: list, where: str):
    """Local axes from [x_axis, y_axis] (z = x cross y) or [x, y, z]: orthogonal and right-handed."""
    if len(value) not in (2, 3):
        refuse(where, f"expected [[x axis], [y axis]] (z follows), got {value!r}")
    x, y = value[:2]
    if abs(sum(a * b for a, b in zip(x, y))) > 1e-6:
        refuse(where, "the x and y axes must be perpendicular", "two perpendicular directions")
    z = (x[1] * y[2] - x[2] * y[1], x[2] * y[0] - x[0] * y[2], x[0] * y[1] - x[1] * y[0])
    if len(value) == 3 and sum(a * b for a, b in zip(z, value[2])) < 1 - 1e-6:
        refuse(where, "the z axis must be x cross y (a right-handed frame)")
    return (x, y, z)


def _load(ld: dict, where: str) -> LoadSpec:
    region, reference = _target(ld, where)
    given = [k for k in ("pressure", "force", "moment") if ld[k] is not None]
    if len(given) != 1:
        refuse(where, f"give exactly one of pressure, force, moment; got {given or 'none'}")
    if ld["pressure"] is not None and not region:
        refuse(f"{where}.pressure", "a pressure acts on a region, not a reference")
    if ld["moment"] is not None and not reference:
        refuse(f"{where}.moment", "a moment acts on a reference point; add a [[reference]] for the region")
    return LoadSpec(region=region, reference=reference, pressure=ld["pressure"], force=ld["force"], moment=ld["moment"])


def _spring(s: dict, where: str) -> SpringSpec:
    if any(v < 0 for v in s["stiffness"]) or not all(math.isfinite(v) for v in s["stiffness"]):
        refuse(f"{where}.stiffness", f"got {list(s['stiffness'])}", "six values >= 0")
    return SpringSpec(s["reference"], s["stiffness"])
