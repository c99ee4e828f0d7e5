"""Writing results: JSON and VTU, staged in a temporary folder and moved into place at the end,
so that a failed run leaves nothing half-written and an earlier run's files intact."""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

MESHIO_CELL = {"tet10": "tetra10", "tet4": "tetra", "hex20": "hexahedron20"}


@contextlib.contextmanager
def staged_directory(out_dir):
    """Yield a temporary folder beside ``out_dir``; on success move its files into ``out_dir``."""
    out_dir = Path(out_dir)
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.", dir=out_dir.parent))
    try:
        yield tmp
        out_dir.mkdir(parents=True, exist_ok=True)
        for f in sorted(tmp.rglob("*")):
            if f.is_file():
                target = out_dir / f.relative_to(tmp)
                target.parent.mkdir(parents=True, exist_ok=True)
                os.replace(f, target)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def write_json(path, data):
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(data, indent=1, default=_jsonable, allow_nan=False))
    os.replace(tmp, path)


def _jsonable(obj):
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (np.floating, np.integer)):
        return obj.item()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"cannot write {type(obj).__name__} to JSON")


def write_vtu(path, mesh, point_data: dict):
    import meshio

    meshio.write(str(path), meshio.Mesh(mesh.points, [(MESHIO_CELL[mesh.element_type], mesh.elements)],
                                        point_data=point_data), binary=True)
