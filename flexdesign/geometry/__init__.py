"""Geometry kinds: a description's ``kind`` -> a meshed :class:`~flexdesign.geometry.model.Model`."""

from __future__ import annotations

from ..errors import InputError
from . import box, bridge_lever, diaphragm, imported, notch_guider, notch_hinge, parallelogram, puu, z_tilt_stage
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


def build(spec) -> Model:
    """Mesh the part a :class:`~flexdesign.spec.PartSpec` describes."""
    if spec.kind not in KINDS:
        raise InputError(f"kind: unknown kind {spec.kind!r}; known kinds are {', '.join(sorted(KINDS))}")
    try:
        return KINDS[spec.kind](spec.params, spec.mesh, spec.source_dir)
    except InputError:
        raise
    except Exception as exc:  # gmsh / OpenCASCADE raise bare Exceptions with their log text
        if type(exc) is not Exception:
            raise
        text = str(exc).strip().splitlines()[0] if str(exc).strip() else "no message"
        raise InputError(f"{spec.kind}: gmsh/OpenCASCADE could not build this part ({text}); "
                         "check that its dimensions are consistent") from None


__all__ = ["KINDS", "build", "Mesh", "Model", "Region"]
