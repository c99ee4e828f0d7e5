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

Defaults (``geometry/li2021_stage.toml``): sensors at r = 173.75 mm (what the paper's M_S2P
implies), lever outputs at 179.06 mm (0.9704 of it: the rigid-platform J of the paper), 431
stainless steel.  A ``[mesh] size`` scales every part's default mesh by the same factor (size = the
finest element, at the lever's notch necks).
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import InputError
from ..fe.constraints import rigid_motion_rows
from ..spec import FixSpec, MeshSettings, PortSpec, ReferenceSpec, SensorSpec
from ..units import pose_to_si, to_si
from . import bridge_lever, diaphragm, notch_guider
from .compose import merge, place, union
from .params import Params
from ..reference_data import LI2021_COUPLING_RATIO, LI2021_MODES_HZ, LI2021_POSE_RANGE, LI2021_SENSOR_RADIUS, li2021_j, m_s2p
from .rigid import disc_mass_matrix, mass_matrix

LEVER_ANGLES = (90.0, 210.0, 330.0)  # deg: lever i opposite sensor i
SENSOR_ANGLES = (-90.0, 30.0, 150.0)
CLEARANCE = 2e-3  # m between parts that must not touch


def read(raw: dict):
    p = Params("z_tilt_stage", raw)
    guider = p.choice("guider", ("diaphragm", "notch"), "diaphragm")
    table = p.raw_value("diaphragm" if guider == "diaphragm" else "notch_guider", None)
    if not isinstance(table, dict):
        raise InputError(f"z_tilt_stage.{'diaphragm' if guider == 'diaphragm' else 'notch_guider'}: missing "
                         f"table of the guider's parameters (guider = {guider!r})")
    g = diaphragm.read(table) if guider == "diaphragm" else notch_guider.read(table)
    lever_table = p.raw_value("lever", None)
    if not isinstance(lever_table, dict):
        raise InputError("z_tilt_stage.lever: missing [lever] table of bridge_lever parameters")
    if lever_table.get("drive", "one_end") != "one_end":
        raise InputError("z_tilt_stage.lever.drive: a stage lever is driven at one end (one walking piezo actuator "
                         f"against an abutment); must be \"one_end\", got {lever_table['drive']!r}")
    lever = bridge_lever.read({**lever_table, "drive": "one_end"}, kind="z_tilt_stage.lever")
    # per-lever overrides ([lever1] ... [lever3]): manufacturing scatter, one lever at a time
    levers = []
    for i in (1, 2, 3):
        own = p.raw_value(f"lever{i}", {})
        if not isinstance(own, dict):
            raise InputError(f"z_tilt_stage.lever{i}: expected a table of bridge_lever parameters overriding [lever]")
        levers.append(bridge_lever.read({**lever_table, **own, "drive": "one_end"}, kind=f"z_tilt_stage.lever{i}")
                      if own else lever)
    d = dict(
        guider=guider, guider_geometry=g, lever=lever, levers=levers,
        lever_radius=p.length("lever_radius", 179.06e-3),
        sensor_radius=p.length("sensor_radius", 173.75e-3),
        movable_mass=p.quantity("movable_mass", "mass"),
        movable_radius=p.length("movable_radius", 0.19),
        movable_thickness=p.length("movable_thickness", 0.03),
        movable_shape=p.choice("movable_shape", ("disc", "ring"), "disc"),
        spring_stiffness=p.quantity("spring_stiffness", "stiffness", "0 N/m", inclusive=True),
        spring_radius=p.length("spring_radius", 0.1),
    )
    pose_range = p.raw_value("pose_range", None)  # +- z, theta_x, theta_y
    d["pose_range"] = (LI2021_POSE_RANGE if pose_range is None
                       else tuple(pose_to_si(pose_range, "z_tilt_stage.pose_range")))
    inertia = p.raw_value("movable_inertia", None)
    if inertia is not None:
        if not isinstance(inertia, list) or len(inertia) != 3:
            raise InputError("z_tilt_stage.movable_inertia: expected [Ixx, Iyy, Izz] (kg*m^2, about the centre)")
        values = [to_si(v, "moment_of_inertia", f"z_tilt_stage.movable_inertia[{k}]") for k, v in enumerate(inertia)]
        if min(values) <= 0:
            raise InputError(f"z_tilt_stage.movable_inertia: must be > 0, got {inertia!r}")
        d["movable_inertia"] = values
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


def mesh_sizes(d, requested):
    """(lever neck size, guider size, finest) in m; a requested size scales both defaults alike."""
    lever = d["lever"]
    lever_fine = bridge_lever.default_size(lever)
    g = d["guider_geometry"]
    guider_fine = diaphragm.hex_sizes(g, None).plan if d["guider"] == "diaphragm" else g.hinge_thickness / 4
    finest = min(lever_fine, guider_fine)
    scale = 1.0 if requested is None else requested / finest
    return lever_fine * scale, guider_fine * scale, finest * scale


def build(raw: dict, mesh_settings, source_dir):
    d = read(raw)
    if mesh_settings.element == "tet":
        raise InputError("mesh.element: z_tilt_stage is meshed with extruded hex20 only; remove element = \"tet\"")
    lever_size, guider_size, finest = mesh_sizes(d, mesh_settings.size)
    g, lever = d["guider_geometry"], d["lever"]

    # guider, boss top at z = 0
    if d["guider"] == "diaphragm":
        guider = diaphragm.build_hex(g, MeshSettings(size=guider_size))
        top = g.thickness / 2 + g.boss_thickness / 2
        guider = place(guider, [np.eye(3)], [np.array([0.0, 0.0, -top])])
        seat, clamp = "guider.boss_top", "guider.rim_outer"
    else:
        guider = notch_guider.build_guider(g, guider_size, z0=-(g.strut_height / 2 + g.boss_thickness / 2))
        seat, clamp = "guider.strut_inner_ends", "guider.strut_outer_ends"

    # levers: local x tangential, local y up, local z (width) radial outwards; output top at z = 0
    meshed = {}  # identical levers are meshed once
    for lv in d["levers"]:
        if lv not in meshed:
            meshed[lv] = bridge_lever.extruded(lv, lever_size, "")
    parts = [("guider", guider)]
    refs, ports, fixes = [], [], []
    out_face = "output_leaf_top" if lever.output_leaf_length else "output_top_face"
    for i, (phi_deg, lever) in enumerate(zip(LEVER_ANGLES, d["levers"]), start=1):
        phi = math.radians(phi_deg)
        radial = np.array([math.cos(phi), math.sin(phi), 0.0])
        e1 = np.array([-math.sin(phi), math.cos(phi), 0.0])
        up = np.array([0.0, 0.0, 1.0])
        F = np.column_stack([e1, up, radial])
        o = d["lever_radius"] * radial - lever.height * up - lever.width / 2 * radial
        parts.append((f"lever{i}", place(meshed[lever], [F], [o])))
        end = F @ np.array([lever.half_span, 0.0, lever.width / 2]) + o
        name = f"actuator{i}"
        refs.append(ReferenceSpec(name, f"lever{i}.input_right_end", "rigid", tuple(end),
                                  (tuple(-e1), tuple(-up), tuple(radial))))
        ports.append(PortSpec(name, name))
        fixes += [FixSpec(dofs=(0,), reference=name), FixSpec(dofs=(0, 1, 2), region=f"lever{i}.input_left_end")]
    model = merge(parts, description=_describe(d))
    union(model, "platform_seat", [seat] + [f"lever{i}.{out_face}" for i in range(1, 4)])
    refs.insert(0, ReferenceSpec("platform", "platform_seat", "rigid", (0.0, 0.0, 0.0)))
    model.default_references = refs
    model.default_ports = ports
    model.default_fixes = [FixSpec(dofs=(0, 1, 2), region=clamp)] + fixes
    r = d["sensor_radius"]
    model.default_sensors = [
        SensorSpec(f"S{k}", "platform", (r * math.cos(math.radians(a)), r * math.sin(math.radians(a)), 0.0),
                   (0.0, 0.0, 1.0)) for k, a in enumerate(SENSOR_ANGLES, start=1)]
    model.lumped_masses = {"platform": _movable_mass(d)}
    if d["spring_stiffness"] > 0:
        model.lumped_springs = {"platform": spring_matrix(d["spring_stiffness"], d["spring_radius"])}
    if d["guider"] == "notch":
        model.lumped_masses["platform"] = lambda m, base=model.lumped_masses["platform"]: (
            base + notch_guider.boss_mass(g, m.density))
    paper = None
    if d["sensor_radius"] == LI2021_SENSOR_RADIUS:
        paper = {"source": "Li et al. 2021, section 4.1 and 2.1", "J": li2021_j().tolist(),
                 "M_S2P": m_s2p(LI2021_SENSOR_RADIUS).tolist(), "modes_hz": LI2021_MODES_HZ,
                 "coupling_ratio": LI2021_COUPLING_RATIO}
    model.stage = {"platform": "platform", "working": (2, 3, 4), "constraint": (0, 1, 5),
                   "pose_range": d["pose_range"], "paper": paper}
    model.mesh_info = {"size_m": finest, "lever_neck_size_m": lever_size, "guider_size_m": guider_size,
                       "parts": model.mesh_info,
                       "element_choice": "hex20 extruded per part (plan quad8 x layers); movable part rigid"}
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
