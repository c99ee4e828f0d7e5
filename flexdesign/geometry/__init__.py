"""Geometry kinds: a description's ``kind`` -> a meshed :class:`~flexdesign.geometry.model.Model`."""

from __future__ import annotations

from ..errors import InputError
from . import box, diaphragm, imported, notch_hinge
from .model import Mesh, Model, Region

KINDS = {
    "box": box.build,
    "diaphragm_guider": diaphragm.build,
    "mesh": imported.build_mesh,
    "notch_hinge": notch_hinge.build,
    "step": imported.build_step,
}


def build(spec) -> Model:
    """Mesh the part a :class:`~flexdesign.spec.PartSpec` describes."""
    if spec.kind not in KINDS:
        raise InputError(f"kind: unknown kind {spec.kind!r}; known kinds are {', '.join(sorted(KINDS))}")
    return KINDS[spec.kind](spec.params, spec.mesh, spec.source_dir)


__all__ = ["KINDS", "build", "Mesh", "Model", "Region"]
