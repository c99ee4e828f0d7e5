"""Writing results: JSON and VTU, staged in a temporary folder and moved into place at the end,
so that a failed run leaves nothing half-written and an earlier run's files intact."""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np

MESHIO_CELL = {"tet10": "tetra10", "tet4": "tetra", "hex20": "hexahedron20"}


# every folder flexdesign writes holds this file (what wrote it, and every file it wrote): a folder is replaced
# only when it holds nothing else, so --out never costs a user a file flexdesign did not write
MARKER = ".flexdesign-output.json"
# what a killed run leaves beside --out: ".NAME.tmp-PID-RANDOM" (a partial result) and ".NAME.old-PID-RANDOM"
# (the previous result, renamed aside while the new one moved in); PID tells a live run's from a dead one's
_TMP, _OLD = "tmp", "old"


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _leftovers(out_dir: Path):
    """(kind, path) of what killed runs left beside ``out_dir`` (their process is gone)."""
    parent = out_dir.parent
    if not parent.is_dir():
        return
    for entry in parent.glob(f".{out_dir.name}.*"):
        rest = entry.name[len(out_dir.name) + 2:]
        kind, _, tail = rest.partition("-")
        pid = tail.split("-", 1)[0]
        if kind in (_TMP, _OLD) and pid.isdigit() and not _pid_alive(int(pid)):
            yield kind, entry


def clean_leftovers(out_dir) -> list[str]:
    """Remove what an earlier killed run left beside ``out_dir``; a previous result renamed aside is put back
    where ``out_dir`` is missing (else removed, a newer result being in place).  Returns lines to tell the user."""
    out_dir = Path(out_dir)
    notes = []
    for kind, entry in sorted(_leftovers(out_dir)):
        previous = entry / "previous"
        if kind == _OLD and previous.is_dir() and not out_dir.exists():
            try:
                os.replace(previous, out_dir)
                notes.append(f"note: an earlier run was killed while replacing {out_dir}; its previous result is "
                             "back in place")
            except OSError:
                notes.append(f"note: an earlier run was killed while replacing {out_dir}; its previous result is "
                             f"in {previous} (could not be put back)")
                continue
        shutil.rmtree(entry, ignore_errors=True)
        if entry.is_file():
            entry.unlink(missing_ok=True)
    return notes


def _written(folder: Path) -> set[str] | None:
    """The files flexdesign wrote into ``folder`` (from its marker), or None when it has no readable marker."""
    try:
        data = json.loads((folder / MARKER).read_text())
        return set(data["files"])
    except (OSError, ValueError, KeyError, TypeError):
        return None


def _files(folder: Path) -> list[str]:
    return sorted(str(f.relative_to(folder)) for f in folder.rglob("*") if not f.is_dir())


def check_output_folder(out_dir, flag: str = "--out", legacy: tuple[str, ...] = (), in_place: bool = False) -> Path:
    """Check before any work that ``out_dir`` may be written: a folder or nothing yet, not the working folder
    or one it is in, writable, and either empty or an earlier flexdesign result holding only what flexdesign
    wrote (``legacy``: a file whose presence marks a result written before the marker existed).  ``in_place``:
    the folder is added to, not replaced (a study's), so an earlier result's own later files are kept.
    Cleans what killed runs left beside it first."""
    from ..errors import InputError

    out_dir = Path(out_dir)
    for parent in [out_dir, *out_dir.parents]:
        if parent.exists() and not parent.is_dir():
            raise InputError(f"{flag}: {str(parent)!r} is a file, not a folder (allowed a folder to write into)")
    here = Path.cwd().resolve()
    resolved = out_dir.resolve()
    if resolved == here or resolved in here.parents:
        raise InputError(f"{flag}: {str(out_dir)!r} is the working folder{'' if resolved == here else ' or holds it'} "
                         "(allowed a folder of its own, e.g. out/)")
    for note in clean_leftovers(out_dir):
        print(note, file=sys.stderr)
    if out_dir.is_dir():
        present = _files(out_dir)
        written = _written(out_dir)
        if written is None and present and any((out_dir / name).exists() for name in legacy):
            written = set(present)  # a result of a flexdesign from before the marker
        foreign = [f for f in present if f != MARKER and (written is None or (f not in written and not in_place))]
        if foreign and not (in_place and written is not None):
            shown = ", ".join(foreign[:4]) + (f" and {len(foreign) - 4} more" if len(foreign) > 4 else "")
            raise InputError(f"{flag}: {str(out_dir)!r} holds files flexdesign did not write ({shown}); allowed a new "
                             "or empty folder, or an earlier flexdesign result (move those files first)")
    probe = out_dir if out_dir.is_dir() else next(p for p in [out_dir, *out_dir.parents] if p.exists())
    if not os.access(probe, os.W_OK | os.X_OK) or (out_dir.is_dir() and not os.access(out_dir.parent, os.W_OK)):
        raise InputError(f"{flag}: {str(probe)!r} is not writable (allowed a folder you may write into)")
    return out_dir


def mark(folder, verb: str, files=None):
    """Write ``folder``'s marker: flexdesign wrote it (``verb``), and these files (default: all it holds)."""
    folder = Path(folder)
    from .. import __version__

    listed = sorted(set(files if files is not None else _files(folder)) - {MARKER})
    write_json(folder / MARKER, {"written_by": f"flexdesign {__version__} {verb}", "files": listed})


@contextlib.contextmanager
def staged_directory(out_dir):
    """Yield a temporary folder beside ``out_dir``; on success move its files into ``out_dir``."""
    out_dir = Path(out_dir)
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.{_TMP}-{os.getpid()}-", dir=out_dir.parent))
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
def replaced_directory(out_dir, verb: str = "output"):
    """Like :func:`staged_directory`, but ``out_dir`` is replaced as a whole: an earlier run's files (a
    ``mode_04.vtu`` of a six-mode run beside a two-mode ``results.json``) do not survive a new one.  The old
    folder is renamed aside and removed only once the new one is in place; the new one gets its marker
    (:data:`MARKER`).  :func:`check_output_folder` must have passed (it refuses a folder of the user's)."""
    out_dir = Path(out_dir)
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.{_TMP}-{os.getpid()}-", dir=out_dir.parent))
    old = None
    try:
        yield tmp
        mark(tmp, verb)
        if out_dir.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.{_OLD}-{os.getpid()}-", dir=out_dir.parent))
            os.replace(out_dir, old / "previous")
        os.replace(tmp, out_dir)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)


def write_json(path, data):
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json_text(data))
    os.replace(tmp, path)


def json_text(data) -> str:
    """``data`` as the JSON the result files hold (numpy numbers and arrays as numbers and lists, no NaN)."""
    return json.dumps(data, indent=1, default=_jsonable, allow_nan=False)


def _jsonable(obj):
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (np.floating, np.integer)):
        return obj.item()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"cannot write {type(obj).__name__} to JSON")


# VTU's binary data uncompressed: zlib (meshio's only fast codec, at its default level) was 85 % of the time of
# writing a 1.1 M-DOF stage's eight files (8.5 of 9.4 s), for files 1.7x smaller; ParaView reads either
VTU_COMPRESSION = None


# the components ParaView names in its array selector (VTK XML's ComponentName attributes): the stresses are
# Voigt-ordered (flexdesign.fe.stress), not VTK's XX YY ZZ XY YZ XZ, so they are named rather than left to guess
COMPONENT_NAMES = {"stress_pa": ("xx", "yy", "zz", "yz", "xz", "xy"), "displacement_m": ("x", "y", "z")}


def write_vtu(path, mesh, point_data: dict, field_data: dict | None = None):
    """A VTU file; ``field_data`` (name -> numbers: a mode's frequency) as the grid's FieldData, which
    ParaView shows with the data set (meshio writes none for VTU), and the components of :data:`COMPONENT_NAMES`'
    arrays named — both added to the XML here."""
    import meshio

    # int32 connectivity where it fits (VTK's own type): half the bytes of int64's
    cells = mesh.elements.astype(np.int32) if mesh.n_nodes < 2**31 else mesh.elements
    meshio.vtu.write(str(path), meshio.Mesh(mesh.points, [(MESHIO_CELL[mesh.element_type], cells)],
                                            point_data=point_data), binary=True, compression=VTU_COMPRESSION)
    named = {k: v for k, v in COMPONENT_NAMES.items() if k in point_data and np.shape(point_data[k])[-1] == len(v)}
    if not field_data and not named:
        return
    text = Path(path).read_text()
    for name, components in named.items():
        attributes = " ".join(f'ComponentName{i}="{c}"' for i, c in enumerate(components))
        text = text.replace(f'Name="{name}"', f'Name="{name}" {attributes}', 1)
    if field_data:
        arrays = "".join(f'<DataArray type="Float64" Name="{name}" NumberOfTuples="{len(np.atleast_1d(v))}" '
                         f'format="ascii">{" ".join(repr(float(x)) for x in np.atleast_1d(v))}</DataArray>'
                         for name, v in field_data.items())
        text = text.replace("<Piece", f"<FieldData>{arrays}</FieldData><Piece", 1)
    Path(path).write_text(text)


def write_pvd(path, entries: list[tuple[float, str, str]]):
    """A ParaView collection: (value, file, name) per data set, the value as its "timestep" (a mode's
    frequency in Hz, so ParaView's time control steps through the modes)."""
    lines = ['<?xml version="1.0"?>', '<VTKFile type="Collection" version="0.1">', "  <Collection>"]
    lines += [f'    <DataSet timestep="{value:.9g}" part="0" file="{file}" name="{name}"/>' for value, file, name in entries]
    lines += ["  </Collection>", "</VTKFile>", ""]
    Path(path).write_text("\n".join(lines))
