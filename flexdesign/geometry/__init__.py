"""Geometry kinds: a description's ``kind`` -> a meshed :class:`~flexdesign.geometry.model.Model`.

One line registers a kind (:data:`KINDS`: its builder, and :data:`PARAMETERS`: its declared parameters);
a stage kind also registers its layout (:data:`LAYOUTS`: its parts, for the superelement analysis).
"""

from __future__ import annotations

from ..errors import InputError
from . import box, bridge_lever, diaphragm, imported, notch_guider, notch_hinge, parallelogram, puu, watchdog, z_tilt_stage
from .layout import Part, StageLayout, merged
from .model import Mesh, Model, Region

KINDS = {
    "box": box.build,
    "bridge_lever": bridge_lever.build,
    "diaphragm_guider": diaphragm.build,
    "mesh": imported.build_mesh,
    "notch_guider": notch_guider.build,
    "notch_hinge": notch_hinge.build,
    "parallelogram": parallelogram.build,
    "puu_limb": puu.build_limb,
    "puu3_stage": puu.build_stage,
    "step": imported.build_step,
    "z_tilt_stage": z_tilt_stage.build,
}
PARAMETERS = {
    "box": box.PARAMETERS, "bridge_lever": bridge_lever.PARAMETERS, "diaphragm_guider": diaphragm.PARAMETERS,
    "mesh": imported.MESH_FILE, "notch_guider": notch_guider.PARAMETERS, "notch_hinge": notch_hinge.PARAMETERS,
    "parallelogram": parallelogram.PARAMETERS, "puu_limb": puu.LIMB, "puu3_stage": puu.STAGE,
    "step": imported.STEP_FILE, "z_tilt_stage": z_tilt_stage.PARAMETERS,
}
LAYOUTS = {"puu3_stage": puu.stage_layout, "z_tilt_stage": z_tilt_stage.layout}
# a stage kind whose parts' meshes coarsen group by group ([mesh] part_scale): its groups, a part's group, and
# whether a description's mesh is checked that way (raw parameters, mesh settings -> bool)
MESH_GROUPS = {"z_tilt_stage": (z_tilt_stage.MESH_GROUPS, z_tilt_stage.mesh_group, z_tilt_stage.meshed_per_part)}


def _check_kind(spec):
    if spec.kind not in KINDS:
        raise InputError(f"kind: unknown kind {spec.kind!r} (allowed {', '.join(sorted(KINDS))})")


def _gmsh_errors(spec, run, what: str | None = None):
    """gmsh / OpenCASCADE raise bare Exceptions with their log text: one line naming the kind; the build runs
    under the time limit of :mod:`.watchdog`."""
    try:
        with watchdog.deadline(what or spec.kind, spec.params):
            return run()
    except InputError:
        raise
    except Exception as exc:
        if type(exc) is not Exception:
            raise
        text = str(exc).strip().splitlines()[0] if str(exc).strip() else "no message"
        raise InputError(f"{spec.kind}: gmsh/OpenCASCADE could not build this part ({text}); "
                         "check that its dimensions are consistent") from None


def build(spec) -> Model:
    """Mesh the part a :class:`~flexdesign.inputs.PartSpec` describes (a stage: all its parts, merged)."""
    _check_kind(spec)
    return _gmsh_errors(spec, lambda: KINDS[spec.kind](spec.params, spec.mesh, spec.source_dir))


def layout(spec) -> StageLayout | None:
    """A stage's parts (nothing is meshed yet), or None for a kind that is not a stage."""
    _check_kind(spec)
    if spec.kind not in LAYOUTS:
        return None
    return _gmsh_errors(spec, lambda: LAYOUTS[spec.kind](spec.params, spec.mesh, spec.source_dir))


def build_part(spec, part: Part) -> Model:
    """One part of a stage's layout, meshed in its own frame."""
    return _gmsh_errors(spec, part.build, f"{spec.kind} part {part.name!r}")


__all__ = ["KINDS", "LAYOUTS", "MESH_GROUPS", "PARAMETERS", "Mesh", "Model", "Part", "Region", "StageLayout", "build",
           "build_part", "layout", "merged"]
