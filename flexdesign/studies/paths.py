"""A study's dotted parameter paths (``lever.limb_angle``, ``mesh.size``) checked against the description's
schema and its kind's parameters when the study loads: a typo is one error naming the key and the nearest
allowed one, not a study whose every point fails.

>>> check({"kind": "bridge_lever"}, "limb_angel", "parameters.limb_angel")
Traceback (most recent call last):
...
flexdesign.errors.InputError: parameters.limb_angel: bridge_lever has no parameter 'limb_angel' (did you mean 'limb_angle'?)
>>> check({"kind": "bridge_lever"}, "mesh.size", "parameters.mesh.size")
"""

from __future__ import annotations

import difflib

from ..errors import InputError
from ..inputs.description import DESCRIPTION
from ..inputs.schema import Nested


def check(base: dict, dotted: str, where: str):
    """Refuse ``dotted`` if no description of ``base``'s kind can hold it (``where``: the key or value that
    named it, for the message).  Tables that take free keys
    (an inline material, an open table) and arrays of tables are not walked into."""
    from .. import geometry

    kind = base.get("kind")
    kind_table = geometry.PARAMETERS.get(kind) if isinstance(kind, str) else None
    if kind_table is None:
        return  # an unknown kind: the description's own check names it
    parts = dotted.split(".")
    fields = {**kind_table.by_key, **DESCRIPTION.by_key}
    owner = kind
    for k, part in enumerate(parts):
        if part not in fields:
            near = difflib.get_close_matches(part, list(fields), n=1)
            hint = f" (did you mean {near[0]!r}?)" if near else f" (allowed {', '.join(sorted(fields))})"
            raise InputError(f"{where}: {owner} has no parameter {part!r}{hint}")
        f = fields[part]
        if k == len(parts) - 1:
            return
        if not isinstance(f.type, Nested):
            if type(f.type).__name__ == "Anything":  # a free value (an inline material table): not walked
                return
            raise InputError(f"{where}: {'.'.join(parts[:k + 1])} is a value of {owner}, not a table")
        if f.type.many or f.type.table.open:
            return
        fields, owner = f.type.table.by_key, f"[{'.'.join(parts[:k + 1])}]"


def check_study(spec):
    """Every parameter path of a study (its parameters and set) or of a comparison (each design's set and
    scatter, the match's and the sweep's parameters)."""
    from ..inputs.study import ComparisonSpec

    if not isinstance(spec, ComparisonSpec):
        if spec.pipeline.sensitivities or spec.pipeline.gradients:  # their parameters named, before any point runs
            from .. import inputs
            from ..analysis.sensitivity import parameters, parameters_of_paths

            base = inputs.parse(spec.base, source_dir=spec.base_path.parent)
            parameters_of_paths(spec.pipeline.sensitivities, base)
            try:
                parameters(base, list(spec.pipeline.gradients))
            except InputError as exc:
                raise InputError(f"optimize.method = {spec.optimize.method!r}: every parameter needs a design "
                                 f"sensitivity ({exc})") from None
        for key in spec.held:
            check(spec.base, key, f"set.{key}")
        for key in spec.parameters:
            for _, base in (spec.bases.values() if spec.bases else [(None, spec.base)]):
                if not (key == "base" and spec.bases):  # the points' own files (bases), not a description key
                    check(base, key, f"parameters.{key}")
        return
    for d in spec.designs:
        for key in d.study.held:
            check(d.study.base, key, f"designs.{d.name}.set.{key}")
        for key in d.tolerance:
            check(d.study.base, key, f"tolerance.{d.name}.{key}")
        if d.match_parameter:
            check(d.study.base, d.match_parameter, f"match.parameter.{d.name} = {d.match_parameter!r}")
    if spec.sweep:
        check(spec.designs[0].study.base, spec.sweep["parameter"], f"sweep.parameter = {spec.sweep['parameter']!r}")
