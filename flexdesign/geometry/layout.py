"""A stage as parts joined through rigid bodies: what the superelement analysis reduces part by part and
what the monolithic model (``--full``) merges, from one description, so that the two solve the same mesh.

Each :class:`Part` is meshed in its own frame with its *interfaces* (rigid reference points on its faces
where the stage joins it) and its clamps, and placed by a rotation and an offset.  Each interface moves
rigidly with one of the stage's own reference points (:attr:`Part.ties`): the levers' outputs and the
guider's boss with the platform, a lever's driven end with its actuator.  Tying each face rigidly to its
own point and that point rigidly to the stage's is exactly the monolithic model's one rigid coupling of
all those faces to the stage's point (:func:`merged`), so the two paths differ only by the modes a
reduction keeps.  Parts with the same :attr:`Part.key` are the same part (three identical levers): one
reduction serves all of them.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Callable

import numpy as np

from ..inputs import FixSpec, ReferenceSpec
from .compose import merge, place
from .model import Model, Region


@dataclass
class Part:
    """One part of a stage.  ``build()`` meshes it in its own frame; its model's ``default_references`` are
    its interfaces (rigid, in its frame) and its ``default_fixes`` its clamps.  Global = rotation @ local +
    offset."""

    name: str
    key: str  # what the part is (its kind, parameters and mesh sizes): equal keys, equal parts
    build: Callable[[], Model]
    rotation: np.ndarray = field(default_factory=lambda: np.eye(3))
    offset: np.ndarray = field(default_factory=lambda: np.zeros(3))
    ties: dict = field(default_factory=dict)  # interface name -> the stage reference it moves with
    design: str = ""  # what the part is apart from its mesh sizes (default: its key); a design sensitivity
    # reuses the nominal part where only the sizes moved (the nominal mesh is kept: the sizes are not a design)

    @property
    def design_key(self) -> str:
        return self.design or self.key

    def placed_point(self, point) -> np.ndarray:
        return self.rotation @ np.asarray(point, float) + self.offset

    def placed_axes(self, axes) -> np.ndarray:
        """Rows: an interface's local axes in global coordinates (its axes in the part frame, rotated)."""
        A = np.eye(3) if axes is None else np.asarray(axes, float)
        return A @ self.rotation.T


@dataclass
class StageLayout:
    """The parts, the stage's own reference points (global; ``region`` unused here: it is the union of the
    tied interfaces' faces in the merged model), and what the stage attaches to them: fixes (a port's held
    axis), lumped masses and springs (6 x 6 in the point's DOFs), sensors, ports; its characterisation."""

    parts: list[Part]
    references: list[ReferenceSpec]
    fixes: list[FixSpec] = field(default_factory=list)
    lumped_masses: dict = field(default_factory=dict)
    lumped_springs: dict = field(default_factory=dict)
    sensors: list = field(default_factory=list)
    ports: list = field(default_factory=list)
    stage: object = None
    description: str = ""
    mesh_info: dict = field(default_factory=dict)

    def check(self):
        names = {r.name for r in self.references}
        for part in self.parts:
            for interface, target in part.ties.items():
                if target not in names:
                    raise ValueError(f"layout: part {part.name!r} ties {interface!r} to unknown {target!r}")


def merged(layout: StageLayout, models: dict | None = None) -> Model:
    """The monolithic model: every part placed and merged (regions ``part.region``), each stage reference
    rigid on the union of the faces tied to it, the parts' clamps and the stage's fixes."""
    layout.check()
    models = models or {}
    built = {}
    pieces = []
    for part in layout.parts:
        if part.key not in built:
            built[part.key] = models.get(part.key) or part.build()
        model = built[part.key]
        pieces.append((part.name, place(model, [part.rotation], [part.offset])))
    model = merge(pieces, description=layout.description)
    fixes = []
    for part in layout.parts:
        local = built[part.key]
        fixes += [replace(f, region=f"{part.name}.{f.region}") for f in local.default_fixes if f.region]
    references = []
    for ref in layout.references:
        faces = []
        for part in layout.parts:
            local = {r.name: r for r in built[part.key].default_references}
            faces += [f"{part.name}.{local[i].region}" for i, target in part.ties.items() if target == ref.name]
        if len(faces) == 1:
            region = faces[0]
        else:
            region = f"{ref.name}_seat"
            nodes = np.unique(np.concatenate([model.region(f, f"reference {ref.name!r}").nodes for f in faces]))
            model.regions[region] = Region(region, nodes)
        references.append(replace(ref, region=region))
    model.default_references = references
    model.default_fixes = fixes + list(layout.fixes)
    model.default_sensors = list(layout.sensors)
    model.default_ports = list(layout.ports)
    model.lumped_masses = dict(layout.lumped_masses)
    model.lumped_springs = dict(layout.lumped_springs)
    model.stage = layout.stage
    model.mesh_info = {**layout.mesh_info, "parts": model.mesh_info}
    return model
