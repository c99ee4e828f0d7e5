"""``kind = "z_tilt_stage"``: the Li et al. (2021) Z-theta_x-theta_y stage as one model.

Parts (one material), all hanging below the movable part's underside, the plane z = 0:

* guider — ``guider = "diaphragm"`` (a ``[diaphragm]`` table of ``diaphragm_guider`` parameters) or
  ``"notch"`` (a ``[notch_guider]`` table); rim clamped (fixed base), boss top at z = 0;
* movable part — a rigid body (mass ``movable_mass`` kg, a disc of ``movable_radius`` and
  ``movable_thickness`` for its inertia unless ``movable_inertia`` [Ixx, Iyy, Izz] kg*m^2 about its
  centre; ``movable_shape = "ring"`` puts the mass on a thin ring of movable_radius, as a lens
  barrel's seat does), sitting on z = 0; reference ``platform`` at (0, 0, 0), rigidly tied to the boss top and to
  the levers' outputs.  Li et al. mesh it at 3 mm against 0.3 mm in the flexures (their table 1):
  it is a block, and rigid here;
* three bridge levers (``[lever]``: ``bridge_lever`` parameters, driven at one end), their planes
  vertical and tangential, output centres at ``lever_radius`` and angles 90, 210, 330 deg; each lever's
  abutment end is clamped and its other end is the actuator port ``actuator1..3`` (reference of the
  same name, local x along the actuator's push); the walking piezo actuator holds position, so the
  port's x DOF is fixed (prescribed) and J is its unit-stroke response;
* ``[lever1]`` .. ``[lever3]``: optional per-lever overrides of ``[lever]`` (the tolerance study's
  manufacturing scatter);
* six gravity-balancing springs between the movable part and the base, ``spring_stiffness`` (N/m,
  along z) each, at ``spring_radius`` every 60 deg (lumped: a 6x6 stiffness at ``platform``);
* ``pose_range`` [80 um, 120 urad, 120 urad] (+-, the paper's) for the full-stroke stress check;
* three capacitive sensors ``S1..S3`` reading z of the movable part at ``sensor_radius``, at -90, 30,
  150 deg: the layout eq. (1) of the paper implies (S1 on -y, S2 and S3 at +-sqrt(3)/2 r), each
  diametrically opposite its lever.

``geometry/li2021_stage.toml`` gives the paper's layout: sensors at r = 173.75 mm (what the paper's
M_S2P implies), lever outputs at 179.06 mm (0.9704 of it: the rigid-platform J of the paper), 431
stainless steel, and ``paper = "li2021"`` to set the paper's figures beside the FE.  A ``[mesh] size`` scales every part's default mesh by the same factor (size = the
finest element, at the lever's notch necks); ``[mesh] guider_scale`` sets the guider's against the levers'.
"""

from __future__ import annotations

import math
from functools import partial

import numpy as np

from ..errors import InputError
from ..fe.constraints import rigid_motion_rows
from ..reference_data import LI2021_POSE_RANGE, papers
from ..inputs import FixSpec, MeshSettings, PortSpec, ReferenceSpec, SensorSpec
from ..inputs.schema import REQUIRED, Choice, Field, Nested, Number, Quantity, Table, Vector
from . import bridge_lever, diaphragm, notch_guider
from .layout import Part, StageLayout, merged
from .model import Model, Stage, Z_TILT
from .params import Params, choice, length, quantity
from .rigid import disc_mass_matrix, mass_matrix

LEVER_ANGLES = (90.0, 210.0, 330.0)  # deg: lever i opposite sensor i
SENSOR_ANGLES = (-90.0, 30.0, 150.0)
CLEARANCE = 2e-3  # m between parts that must not touch

ACTUATOR_SCATTER = Table("actuator_scatter", "one actuator's departure from the drawing (manufacturing and "
                         "assembly scatter)", [
    Field("misalignment", Vector(Quantity("angle"), 2, ("about_vertical", "about_radial")), (0.0, 0.0),
          "the push axis turned about the stage's vertical and about the lever's radial axis", minimum=-0.1,
          maximum=0.1),
    Field("guidance_scale", Number(), 1.0, "its drive's guidance stiffnesses (lateral, roll, tilt) times this",
          minimum=0.0, maximum=100.0),
])

PARAMETERS = Table("z_tilt_stage", "the Li et al. Z-theta_x-theta_y stage: guider, rigid movable part, three "
                   "bridge levers at 120 deg, sensors, gravity springs", [
    choice("guider", ("diaphragm", "notch"), "diaphragm", "the guider under the movable part"),
    Field("diaphragm", Nested(diaphragm.GEOMETRY), None, "guider = diaphragm: its parameters"),
    Field("notch_guider", Nested(notch_guider.GEOMETRY), None, "guider = notch: its parameters"),
    Field("lever", Nested(bridge_lever.STAGE_LEVER), REQUIRED, "the three levers' parameters (drive = one_end)"),
    *[Field(f"lever{i}", Nested(bridge_lever.STAGE_LEVER), None, f"lever {i}'s own values overriding [lever] "
            "(manufacturing scatter)") for i in (1, 2, 3)],
    *[Field(f"actuator{i}", Nested(ACTUATOR_SCATTER), None, f"actuator {i}'s misalignment and guidance scatter")
      for i in (1, 2, 3)],
    length("lever_radius", doc="the lever outputs' centres"),
    length("sensor_radius", doc="the capacitive sensors (<= movable_radius)"),
    quantity("movable_mass", "mass", doc="the rigid movable part (lumped)"),
    length("movable_radius", 0.19, "its radius (inertia)"),
    length("movable_thickness", 0.03, "its thickness (inertia)"),
    choice("movable_shape", ("disc", "ring"), "disc", "its inertia: a solid disc, or a thin ring of movable_radius"),
    Field("movable_inertia", Vector(Quantity("moment_of_inertia"), 3, ("Ixx", "Iyy", "Izz")), None,
          "its inertia about its centre (instead of the shape's)", minimum=0.0, exclusive=True),
    quantity("spring_stiffness", "stiffness", 0.0, "each of six gravity springs, along z", exclusive=False),
    length("spring_radius", 0.1, "the springs' radius"),
    Field("pose_range", Vector((Quantity("length"), Quantity("angle"), Quantity("angle")), 3,
                               ("z", "theta_x", "theta_y")), None, "the full-stroke check's range +-",
          default_doc="the Li et al. stage's +-80 um, 120 urad, 120 urad"),
    Field("paper", Choice(tuple(papers())), None, "a paper whose published figures are set beside the FE"),
])


def read(raw: dict):
    p = Params(PARAMETERS, raw)
    guider = p.get("guider")
    key = "diaphragm" if guider == "diaphragm" else "notch_guider"
    table = raw.get(key)
    if not isinstance(table, dict):
        raise InputError(f"z_tilt_stage.{key}: missing (allowed a [{key}] table of the guider's parameters, "
                         f"needed by guider = {guider!r})")
    p.used.add(key)
    g = (diaphragm.read(table, p=Params(diaphragm.GEOMETRY, table, "z_tilt_stage.diaphragm"))
         if guider == "diaphragm" else
         notch_guider.read(table, p=Params(notch_guider.GEOMETRY, table, "z_tilt_stage.notch_guider")))
    lever_table = raw.get("lever")
    if not isinstance(lever_table, dict):
        raise InputError("z_tilt_stage.lever: missing (allowed a [lever] table of bridge_lever parameters)")
    p.used.add("lever")
    if lever_table.get("drive", "one_end") != "one_end":
        raise InputError(f"z_tilt_stage.lever.drive: got {lever_table['drive']!r} (allowed \"one_end\": a stage "
                         "lever is driven at one end, one walking piezo actuator against an abutment)")
    lever = bridge_lever.read({**lever_table, "drive": "one_end"}, "z_tilt_stage.lever", bridge_lever.STAGE_LEVER)
    # per-lever overrides ([lever1] ... [lever3]): manufacturing scatter, one lever at a time
    levers = []
    for i in (1, 2, 3):
        own = raw.get(f"lever{i}", {})
        p.used.add(f"lever{i}")
        if not isinstance(own, dict):
            raise InputError(f"z_tilt_stage.lever{i}: expected a table of bridge_lever parameters overriding [lever]")
        levers.append(bridge_lever.read({**lever_table, **own, "drive": "one_end"}, f"z_tilt_stage.lever{i}",
                                        bridge_lever.STAGE_LEVER) if own else lever)
    actuators = []
    for i in (1, 2, 3):
        own = raw.get(f"actuator{i}")
        p.used.add(f"actuator{i}")
        actuators.append(ACTUATOR_SCATTER.read(own or {}, f"z_tilt_stage.actuator{i}"))
    d = dict(guider=guider, guider_geometry=g, lever=lever, levers=levers, actuators=actuators,
             **{k: p.get(k) for k in ("lever_radius", "sensor_radius", "movable_mass", "movable_radius",
                                      "movable_thickness", "movable_shape", "spring_stiffness", "spring_radius",
                                      "movable_inertia", "paper")})
    pose_range = p.get("pose_range")
    d["pose_range"] = tuple(LI2021_POSE_RANGE) if pose_range is None else tuple(pose_range)
    if d["movable_inertia"] is None:
        del d["movable_inertia"]
    p.done()
    _check_layout(d)
    return d


def _guider_extent(d) -> float:
    g = d["guider_geometry"]
    return g.outer_radius + (g.rim_width if d["guider"] == "diaphragm" else 0.0)


def _check_layout(d):
    lever, rL = d["lever"], d["lever_radius"]
    inner = rL - lever.width / 2
    if _guider_extent(d) + CLEARANCE > inner:
        raise InputError(f"z_tilt_stage.lever_radius: the levers overlap the guider (its rim reaches "
                         f"{_guider_extent(d):g} m); must be >= {_guider_extent(d) + CLEARANCE + lever.width / 2:.4g} m, "
                         f"got {rL:g} m")
    # neighbouring levers (120 deg apart): a lever's corner must stay clear of the next one's
    corner = math.hypot(inner, lever.half_span)
    if lever.half_span + CLEARANCE > inner * math.tan(math.radians(60)) or corner > d["movable_radius"] * 1.5:
        raise InputError(f"z_tilt_stage.lever: the levers ({2 * lever.half_span:g} m long) collide at lever_radius "
                         f"{rL:g} m; shorten limb_length / block_length or move them out")
    if d["sensor_radius"] > d["movable_radius"]:
        raise InputError(f"z_tilt_stage.sensor_radius: sensors must sit under the movable part (radius "
                         f"{d['movable_radius']:g} m), got {d['sensor_radius']:g} m")


MESH_GROUPS = ("guider", "lever")  # what a per-part convergence check coarsens on its own (the levers together)


def mesh_group(part_name: str) -> str:
    return "lever" if part_name.startswith("lever") else "guider"


def meshed_per_part(raw: dict, mesh_settings) -> bool:
    """Whether each group of parts refines and coarsens with its own size: at the default mesh or finer, yes; at a
    coarser [mesh] size (a design study's 1.6 mm) the levers are above their default, where their mesher changes
    only the necks - a handful of nodes, so their own finer levels lay 10x to 14x below the reported size (660 k
    DOFs at 1.6 mm) or were not found - and the stage is checked whole."""
    if mesh_settings.size is None:
        return True
    d = read(raw)
    return mesh_settings.size <= mesh_sizes(d, None, mesh_settings.guider_scale)[2] * (1 + 1e-9)


def mesh_sizes(d, requested, guider_scale: float = 1.0):
    """(lever neck size, guider size, finest) in m; a requested size scales both defaults alike; ``guider_scale``
    ([mesh] guider_scale) times the guider's against the levers'."""
    lever = d["lever"]
    lever_fine = bridge_lever.default_size(lever)
    g = d["guider_geometry"]
    guider_fine = guider_scale * (diaphragm.hex_sizes(g, None).plan if d["guider"] == "diaphragm"
                                  else g.hinge_thickness / 4)
    finest = min(lever_fine, guider_fine)
    scale = 1.0 if requested is None else requested / finest
    return lever_fine * scale, guider_fine * scale, finest * scale


def layout(raw: dict, mesh_settings, source_dir) -> StageLayout:
    """The stage as parts: the guider, three levers (one reduction where they are equal), their ties to the
    platform and the actuators; the movable part, springs, sensors and ports at the stage's points."""
    d = read(raw)
    if mesh_settings.element == "tet":
        raise InputError("mesh.element: z_tilt_stage is meshed with extruded hex20 only; remove element = \"tet\"")
    lever_size, guider_size, finest = mesh_sizes(d, mesh_settings.size, mesh_settings.guider_scale)
    part_scale = dict(mesh_settings.part_scale)  # a per-part convergence level's (the reported finest stays)
    lever_size, guider_size = lever_size * part_scale.get("lever", 1.0), guider_size * part_scale.get("guider", 1.0)
    parts = [_guider_part(d, guider_size)]
    references = [ReferenceSpec("platform", "", "rigid", (0.0, 0.0, 0.0))]
    fixes, ports = [], []
    for i, (phi_deg, lever, scatter) in enumerate(zip(LEVER_ANGLES, d["levers"], d["actuators"]), start=1):
        # levers: local x tangential, local y up, local z (width) radial outwards; output top at z = 0
        phi = math.radians(phi_deg)
        radial = np.array([math.cos(phi), math.sin(phi), 0.0])
        e1 = np.array([-math.sin(phi), math.cos(phi), 0.0])
        up = np.array([0.0, 0.0, 1.0])
        F = np.column_stack([e1, up, radial])
        o = d["lever_radius"] * radial - lever.height * up - lever.width / 2 * radial
        name = f"actuator{i}"
        part = Part(f"lever{i}", f"bridge_lever {lever!r} at {lever_size!r} m", partial(_lever_part, lever, lever_size),
                    F, o, {"output": "platform", "input_right": name}, design=f"bridge_lever {lever!r}")
        parts.append(part)
        end = part.placed_point(_input_point(lever))
        axes = part.placed_axes(_misaligned(LEVER_AXES, scatter["misalignment"]))
        references.append(ReferenceSpec(name, "", "rigid", tuple(end), tuple(map(tuple, axes))))
        ports.append(PortSpec(name, name, guidance_scale=scatter["guidance_scale"]))
        fixes.append(FixSpec(dofs=(0,), reference=name))
    r = d["sensor_radius"]
    sensors = [SensorSpec(f"S{k}", "platform", (r * math.cos(math.radians(a)), r * math.sin(math.radians(a)), 0.0),
                          (0.0, 0.0, 1.0)) for k, a in enumerate(SENSOR_ANGLES, start=1)]
    masses = {"platform": _movable_mass(d)}
    if d["guider"] == "notch":
        g = d["guider_geometry"]
        masses["platform"] = lambda m, base=masses["platform"]: base + notch_guider.boss_mass(g, m.density)
    springs = ({"platform": spring_matrix(d["spring_stiffness"], d["spring_radius"])}
               if d["spring_stiffness"] > 0 else {})
    stage = Stage(platform="platform", motion=Z_TILT, pose_range=d["pose_range"],
                  paper=papers()[d["paper"]] if d["paper"] else None)
    return StageLayout(parts, references, fixes, masses, springs, sensors, ports, stage, _describe(d),
                       {"size_m": finest, "lever_neck_size_m": lever_size, "guider_size_m": guider_size,
                        "element_choice": "hex20 extruded per part (plan quad8 x layers); movable part rigid"})


def build(raw: dict, mesh_settings, source_dir):
    return merged(layout(raw, mesh_settings, source_dir))


LEVER_AXES = ((-1.0, 0.0, 0.0), (0.0, -1.0, 0.0), (0.0, 0.0, 1.0))  # the driven end's: pushing inwards


def _misaligned(axes, angles) -> tuple:
    """The port's axes (rows, in the lever's frame: x push, y up, z radial) turned by ``angles`` about the
    lever's y (the stage's vertical) and z (radial): an actuator mounted off its drawn axis."""
    about_y, about_z = angles
    if about_y == 0.0 and about_z == 0.0:
        return axes
    cy, sy, cz, sz = math.cos(about_y), math.sin(about_y), math.cos(about_z), math.sin(about_z)
    R = np.array([[cy, 0.0, sy], [0.0, 1.0, 0.0], [-sy, 0.0, cy]]) @ np.array([[cz, -sz, 0.0], [sz, cz, 0.0],
                                                                              [0.0, 0.0, 1.0]])
    return tuple(tuple(R @ np.array(a)) for a in axes)


def _input_point(lever) -> tuple:
    """The driven end's reference point, in the lever's frame: the end face's centre."""
    return (lever.half_span, 0.0, lever.width / 2)


def _lever_part(lever, size) -> Model:
    """A stage lever in its own frame: interfaces ``output`` (its top face) and ``input_right`` (the driven
    end, axes pushing inwards), the abutment end clamped."""
    model = bridge_lever.extruded(lever, size, "")
    out_face = "output_leaf_top" if lever.output_leaf_length else "output_top_face"
    model.default_references = [ReferenceSpec("output", out_face, "rigid", (0.0, lever.height, lever.width / 2)),
                                ReferenceSpec("input_right", "input_right_end", "rigid", _input_point(lever),
                                              LEVER_AXES)]
    model.default_fixes = [FixSpec(dofs=(0, 1, 2), region="input_left_end")]
    return model


def _guider_part(d, size) -> Part:
    """The guider in its own frame, its boss (interface ``boss``) tied to the platform, boss top at z = 0."""
    g = d["guider_geometry"]
    if d["guider"] == "diaphragm":
        top = g.thickness / 2 + g.boss_thickness / 2
        return Part("guider", f"diaphragm {g!r} at {size!r} m", partial(_diaphragm_part, g, size), np.eye(3),
                    np.array([0.0, 0.0, -top]), {"boss": "platform"}, design=f"diaphragm {g!r}")
    top = g.strut_height / 2 + g.boss_thickness / 2
    return Part("guider", f"notch_guider {g!r} at {size!r} m", partial(_notch_guider_part, g, size), np.eye(3),
                np.array([0.0, 0.0, -top]), {"boss": "platform"}, design=f"notch_guider {g!r}")


def _diaphragm_part(g, size) -> Model:
    model = diaphragm.build_hex(g, MeshSettings(size=size))
    model.default_references = [ReferenceSpec("boss", "boss_top", "rigid",
                                              (0.0, 0.0, g.thickness / 2 + g.boss_thickness / 2))]
    model.default_fixes = [FixSpec(dofs=(0, 1, 2), region="rim_outer")]
    return model


def _notch_guider_part(g, size) -> Model:
    model = notch_guider.build_guider(g, size)
    model.default_references = [ReferenceSpec("boss", "strut_inner_ends", "rigid",
                                              (0.0, 0.0, g.strut_height / 2 + g.boss_thickness / 2))]
    model.default_fixes = [FixSpec(dofs=(0, 1, 2), region="strut_outer_ends")]
    return model


def _movable_mass(d) -> np.ndarray:
    """6x6 about the platform point (0, 0, 0); the movable part's centre is movable_thickness / 2 above."""
    m, R, H = d["movable_mass"], d["movable_radius"], d["movable_thickness"]
    if "movable_inertia" in d:
        return mass_matrix(m, np.diag(d["movable_inertia"]), np.array([0.0, 0.0, H / 2]))
    if d["movable_shape"] == "ring":  # the mass on a thin ring of movable_radius (a lens barrel's seat)
        ring = np.diag([m * (R**2 / 2 + H**2 / 12)] * 2 + [m * R**2])
        return mass_matrix(m, ring, np.array([0.0, 0.0, H / 2]))
    density = m / (math.pi * R**2 * H)  # the disc's equivalent density: the given mass, a disc's inertia
    return disc_mass_matrix(density, R, H, about_z=-H / 2)


def spring_matrix(k: float, radius: float) -> np.ndarray:
    """6x6 stiffness at the platform point of six z springs at ``radius``, every 60 deg."""
    K = np.zeros((6, 6))
    for j in range(6):
        a = math.radians(60 * j)
        row = rigid_motion_rows(np.array([[radius * math.cos(a), radius * math.sin(a), 0.0]]), np.zeros(3))[0][2]
        K += k * np.outer(row, row)
    return K


def _describe(d) -> str:
    lever = d["lever"]
    return (f"Z-tilt stage: {d['guider']} guider, three bridge levers (limbs {lever.limb_length * 1e3:g} mm at "
            f"{math.degrees(lever.limb_angle):.4g} deg) at {d['lever_radius'] * 1e3:g} mm, movable part "
            f"{d['movable_mass']:g} kg, sensors at {d['sensor_radius'] * 1e3:g} mm, hex20 extruded")
