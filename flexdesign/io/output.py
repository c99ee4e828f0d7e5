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


@contextlib.contextmanager
def replaced_directory(out_dir):
    """Like :func:`staged_directory`, but ``out_dir`` is replaced as a whole: an earlier run's files (a
    ``mode_04.vtu`` of a six-mode run beside a two-mode ``results.json``) do not survive a new one.  The old
    folder is renamed aside and removed only once the new one is in place."""
    out_dir = Path(out_dir)
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.", dir=out_dir.parent))
    old = None
    try:
        yield tmp
        if out_dir.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.old.", dir=out_dir.parent))
            os.replace(out_dir, old / "previous")
        os.replace(tmp, out_dir)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)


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


def write_vtu(path, mesh, point_data: dict, field_data: dict | None = None):
    """A VTU file; ``field_data`` (name -> numbers: a mode's frequency) as the grid's FieldData, which
    ParaView shows with the data set (meshio writes none for VTU, so it is added to the XML here)."""
    import meshio

    meshio.write(str(path), meshio.Mesh(mesh.points, [(MESHIO_CELL[mesh.element_type], mesh.elements)],
                                        point_data=point_data), binary=True)
    if field_data:
        arrays = "".join(f'<DataArray type="Float64" Name="{name}" NumberOfTuples="{len(np.atleast_1d(v))}" '
                         f'format="ascii">{" ".join(repr(float(x)) for x in np.atleast_1d(v))}</DataArray>'
                         for name, v in field_data.items())
        text = Path(path).read_text()
        Path(path).write_text(text.replace("<Piece", f"<FieldData>{arrays}</FieldData><Piece", 1))


def write_pvd(path, entries: list[tuple[float, str, str]]):
    """A ParaView collection: (value, file, name) per data set, the value as its "timestep" (a mode's
    frequency in Hz, so ParaView's time control steps through the modes)."""
    lines = ['<?xml version="1.0"?>', '<VTKFile type="Collection" version="0.1">', "  <Collection>"]
    lines += [f'    <DataSet timestep="{value:.9g}" part="0" file="{file}" name="{name}"/>' for value, file, name in entries]
    lines += ["  </Collection>", "</VTKFile>", ""]
    Path(path).write_text("\n".join(lines))
