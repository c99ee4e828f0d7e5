"""Part description files (TOML) -> plain dataclasses, validated, SI units.

Keys common to every kind are parsed here; the rest of the top level are the kind's own
parameters (``length``, ``thickness``, ...), validated by the kind's module in
:mod:`flexdesign.geometry`.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path

from .errors import InputError
from .materials import Material, get_material
from .units import positive, to_si, vector_to_si

TRANSLATIONS = ["x", "y", "z"]
ALL_DOFS = ["x", "y", "z", "rx", "ry", "rz"]
COMMON_KEYS = {"kind", "material", "mesh", "fix", "reference", "load", "probe", "spring", "sensor", "port", "description",
               "name", "file", "length_unit", "region"}


@dataclass(frozen=True)
class MeshSettings:
    size: float | None = None  # m; None = the kind's default from its smallest features
    order: int = 2
    element: str | None = None  # "tet" or "hex" (hex where the kind can extrude); None = the kind's default
    optimize_high_order: bool = False
    max_dofs: int | None = None  # refuse a finer mesh before assembling it; None = only the memory check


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
    """An actuator port: the local x DOF of a reference point (the actuator's axis).  The actuator
    holds it (a walking piezo or a stiff stack: a prescribed displacement, zero at rest)."""
    name: str
    reference: str


@dataclass(frozen=True)
class ProbeSpec:
    name: str
    point: tuple[float, float, float]  # m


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

    def with_mesh_size(self, size: float) -> "PartSpec":
        return replace(self, mesh=replace(self.mesh, size=size))

    def with_params(self, **params) -> "PartSpec":
        return replace(self, params={**self.params, **params})


def read_toml(path, what: str = "description file") -> tuple[dict, str]:
    """(data, text) of a TOML file; a missing or corrupt file is a one-line error naming it."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{what} {str(path)!r} does not exist")
    try:
        text = path.read_text()
        return tomllib.loads(text), text
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise InputError(f"{what} {str(path)!r} is not valid TOML: {exc}") from None


def load(path) -> PartSpec:
    """Read and validate a description file."""
    data, _ = read_toml(path)
    path = Path(path)
    return parse(data, source_dir=path.parent.resolve(), name=path.stem)


def _dofs(values, allowed, where) -> tuple[int, ...]:
    if values == "all":
        values = allowed
    if not isinstance(values, list) or not values:
        raise InputError(f"{where}.dofs: expected a list from {allowed} (or \"all\"), got {values!r}")
    out = []
    for v in values:
        if v not in allowed:
            raise InputError(f"{where}.dofs: unknown DOF {v!r}; allowed {allowed}")
        out.append(allowed.index(v))
    if len(set(out)) != len(out):
        raise InputError(f"{where}.dofs: repeated DOF in {values!r}")
    return tuple(out)


def _table_list(data, key):
    value = data.get(key, [])
    if isinstance(value, dict):
        value = [value]
    if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
        raise InputError(f"{key}: expected [[{key}]] tables")
    return value


def _check_keys(table, allowed, where):
    unknown = set(table) - set(allowed)
    if unknown:
        raise InputError(f"{where}: unknown key(s) {sorted(unknown)}; allowed {sorted(allowed)}")


def _point(value, where):
    return tuple(vector_to_si(value, "length", where))


def _unit(value, where):
    if not isinstance(value, list) or len(value) != 3 or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
        raise InputError(f"{where}: expected a direction [x, y, z] (dimensionless), got {value!r}")
    n = float(sum(v * v for v in value)) ** 0.5
    if n == 0:
        raise InputError(f"{where}: a direction must not be zero")
    return tuple(float(v) / n for v in value)


def _axes(value, where):
    """Local axes from [x_axis, y_axis] (z = x cross y) or [x, y, z]: must be orthogonal."""
    if not isinstance(value, list) or len(value) not in (2, 3):
        raise InputError(f"{where}: expected [[x axis], [y axis]] (z follows), got {value!r}")
    x, y = (_unit(v, f"{where}[{k}]") for k, v in enumerate(value[:2]))
    if abs(sum(a * b for a, b in zip(x, y))) > 1e-6:
        raise InputError(f"{where}: the x and y axes must be perpendicular, got {value!r}")
    z = (x[1] * y[2] - x[2] * y[1], x[2] * y[0] - x[0] * y[2], x[0] * y[1] - x[1] * y[0])
    if len(value) == 3 and sum(a * b for a, b in zip(z, _unit(value[2], f"{where}[2]"))) < 1 - 1e-6:
        raise InputError(f"{where}: the z axis must be x cross y (a right-handed frame), got {value!r}")
    return (x, y, z)


def parse(data: dict, source_dir: Path | None = None, name: str = "") -> PartSpec:
    if "kind" not in data:
        raise InputError("kind: missing; every description file starts with kind = \"...\"")
    if "material" not in data:
        raise InputError("material: missing; give a library name (e.g. \"steel_431\") or a [material] table")
    material = get_material(data["material"])

    mesh_table = data.get("mesh", {})
    _check_keys(mesh_table, {"size", "order", "element", "optimize_high_order", "max_dofs"}, "mesh")
    order = mesh_table.get("order", 2)
    if order not in (1, 2):
        raise InputError(f"mesh.order: must be 1 (linear) or 2 (quadratic), got {order!r}")
    element = mesh_table.get("element")
    if element not in (None, "tet", "hex"):
        raise InputError(f"mesh.element: must be \"tet\" or \"hex\", got {element!r}")
    max_dofs = mesh_table.get("max_dofs")
    if max_dofs is not None and (isinstance(max_dofs, bool) or not isinstance(max_dofs, int) or max_dofs < 1):
        raise InputError(f"mesh.max_dofs: must be a whole number >= 1, got {max_dofs!r}")
    mesh = MeshSettings(
        size=positive(mesh_table["size"], "length", "mesh.size") if "size" in mesh_table else None,
        order=order, element=element, optimize_high_order=bool(mesh_table.get("optimize_high_order", False)),
        max_dofs=max_dofs)

    references = []
    for i, r in enumerate(_table_list(data, "reference")):
        where = f"reference[{i}]"
        _check_keys(r, {"name", "region", "coupling", "point", "axes"}, where)
        for key in ("name", "region"):
            if key not in r:
                raise InputError(f"{where}: missing {key!r}")
        coupling = r.get("coupling", "rigid")
        if coupling not in ("rigid", "averaging"):
            raise InputError(f"{where}.coupling: must be \"rigid\" (RBE2) or \"averaging\" (RBE3), got {coupling!r}")
        references.append(ReferenceSpec(r["name"], r["region"], coupling,
                                        _point(r["point"], f"{where}.point") if "point" in r else None,
                                        _axes(r["axes"], f"{where}.axes") if "axes" in r else None))
    ref_names = [r.name for r in references]
    if len(set(ref_names)) != len(ref_names):
        raise InputError(f"reference: names must be unique, got {ref_names}")

    def _target(table, where):
        # reference names are checked when the model is built: kinds add references of their own
        has_region, has_ref = "region" in table, "reference" in table
        if has_region == has_ref:
            raise InputError(f"{where}: give exactly one of region = \"...\" or reference = \"...\"")
        return table.get("region"), table.get("reference")

    fixes = []
    for i, f in enumerate(_table_list(data, "fix")):
        where = f"fix[{i}]"
        _check_keys(f, {"region", "reference", "dofs", "displacement"}, where)
        region, reference = _target(f, where)
        allowed = TRANSLATIONS if region else ALL_DOFS
        dofs = _dofs(f.get("dofs", "all"), allowed, where)
        values = None
        if "displacement" in f:
            disp = f["displacement"]
            if not isinstance(disp, list) or len(disp) != len(dofs):
                raise InputError(f"{where}.displacement: expected one value per DOF ({len(dofs)}), got {disp!r}")
            values = tuple(to_si(v, "length" if d < 3 else "angle", f"{where}.displacement[{k}]")
                           for k, (v, d) in enumerate(zip(disp, dofs)))
        fixes.append(FixSpec(dofs=dofs, region=region, reference=reference, values=values))

    loads = []
    for i, ld in enumerate(_table_list(data, "load")):
        where = f"load[{i}]"
        _check_keys(ld, {"region", "reference", "pressure", "force", "moment"}, where)
        region, reference = _target(ld, where)
        kinds = [k for k in ("pressure", "force", "moment") if k in ld]
        if len(kinds) != 1:
            raise InputError(f"{where}: give exactly one of pressure, force, moment; got {kinds or 'none'}")
        if "pressure" in ld and not region:
            raise InputError(f"{where}.pressure: a pressure acts on a region, not a reference")
        if "moment" in ld and not reference:
            raise InputError(f"{where}.moment: a moment acts on a reference point; add a [[reference]] for the region")
        loads.append(LoadSpec(
            region=region, reference=reference,
            pressure=to_si(ld["pressure"], "pressure", f"{where}.pressure") if "pressure" in ld else None,
            force=tuple(vector_to_si(ld["force"], "force", f"{where}.force")) if "force" in ld else None,
            moment=tuple(vector_to_si(ld["moment"], "moment", f"{where}.moment")) if "moment" in ld else None))

    springs = []
    for i, s in enumerate(_table_list(data, "spring")):
        where = f"spring[{i}]"
        _check_keys(s, {"reference", "stiffness"}, where)
        if not isinstance(s.get("reference"), str):
            raise InputError(f"{where}.reference: missing (the name of a reference point)")
        k = s.get("stiffness")
        if not isinstance(k, list) or len(k) != 6:
            raise InputError(f"{where}.stiffness: expected 6 values (x, y, z in N/m; rx, ry, rz in N*m/rad)")
        vals = tuple(to_si(v, "stiffness" if j < 3 else "rotational_stiffness", f"{where}.stiffness[{j}]")
                     for j, v in enumerate(k))
        if any(v < 0 for v in vals):
            raise InputError(f"{where}.stiffness: must be >= 0, got {k!r}")
        springs.append(SpringSpec(s["reference"], vals))

    probes = []
    for i, p in enumerate(_table_list(data, "probe")):
        where = f"probe[{i}]"
        _check_keys(p, {"name", "point"}, where)
        if "name" not in p or "point" not in p:
            raise InputError(f"{where}: needs name and point")
        probes.append(ProbeSpec(p["name"], _point(p["point"], f"{where}.point")))

    sensors = []
    for i, t in enumerate(_table_list(data, "sensor")):
        where = f"sensor[{i}]"
        _check_keys(t, {"name", "reference", "point", "direction"}, where)
        if not all(k in t for k in ("name", "reference", "point", "direction")):
            raise InputError(f"{where}: needs name, reference, point and direction")
        sensors.append(SensorSpec(t["name"], t["reference"], _point(t["point"], f"{where}.point"),
                                  _unit(t["direction"], f"{where}.direction")))
    ports = []
    for i, t in enumerate(_table_list(data, "port")):
        where = f"port[{i}]"
        _check_keys(t, {"name", "reference"}, where)
        if not all(k in t for k in ("name", "reference")):
            raise InputError(f"{where}: needs name and reference (the actuator's axis is the reference's local x)")
        ports.append(PortSpec(t["name"], t["reference"]))

    params = {k: v for k, v in data.items() if k not in COMMON_KEYS - {"file", "length_unit", "region"}}
    params.pop("kind", None)
    params.pop("material", None)
    return PartSpec(kind=str(data["kind"]), material=material, params=params, mesh=mesh, fixes=tuple(fixes),
                    references=tuple(references), loads=tuple(loads), springs=tuple(springs), probes=tuple(probes),
                    sensors=tuple(sensors), ports=tuple(ports), source_dir=source_dir or Path.cwd(), name=str(data.get("name", name)))
