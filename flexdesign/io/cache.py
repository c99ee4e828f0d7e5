"""An on-disk cache of arrays keyed by a hash: each entry one ``.npz`` written atomically (a temporary file
in the same folder, then a rename), so readers never see half an entry and concurrent writers (study
points, dask workers on a shared folder) at worst write the same entry twice.

The folder: ``--cache DIR``, else ``$FLEXDESIGN_CACHE``, else the user's cache folder
(``$XDG_CACHE_HOME/flexdesign`` or ``~/.cache/flexdesign``).  An entry that cannot be read (corrupt,
truncated, another program's, another version's) is ignored; the caller rebuilds it and says so.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import json
import os
import tempfile
from pathlib import Path

import numpy as np

from ..paths import cache_folder

FORMAT = 1  # of an entry's layout; a different one is a foreign entry


@functools.lru_cache(maxsize=None)
def sources_digest(*patterns: str) -> bytes:
    """The digest of this package's source files matching ``patterns`` (globs relative to the package, e.g.
    ``"sim/*.py"``): part of a cache key whose entry a changed algorithm must not serve (read once a process)."""
    package = Path(__file__).resolve().parent.parent
    h = hashlib.sha256()
    for source in sorted({path for pattern in patterns for path in package.glob(pattern)}):
        h.update(source.read_bytes())
    return h.digest()


def default_folder() -> Path:
    return cache_folder()


MAPPED_BYTES = 1 << 20  # an entry's arrays from 1 MB up are mapped, not read


def _member(raw, npz, name: str) -> np.ndarray:
    """One array of an entry (``raw``: the entry's file, opened once for all its members): a large one mapped
    from the file copy-on-write (read where it is used: a rerun of a stage reads its parts' stresses, not their
    modal and thermal fields, 125 of 195 MB), a small one read.  ``np.savez`` stores members uncompressed, so a
    member's data is a byte range of the file."""
    import struct
    import zipfile

    info = npz.zip.getinfo(f"{name}.npy")
    if info.compress_type != zipfile.ZIP_STORED or info.file_size < MAPPED_BYTES:
        return npz[name]
    raw.seek(info.header_offset)
    local = raw.read(30)  # the member's local header: its name and extra field lengths at bytes 26-29
    if local[:4] != b"PK\x03\x04":
        raise ValueError("a member's local header is not one")
    raw.seek(info.header_offset + 30 + sum(struct.unpack("<HH", local[26:30])))
    version = np.lib.format.read_magic(raw)
    read_header = np.lib.format.read_array_header_1_0 if version == (1, 0) else np.lib.format.read_array_header_2_0
    shape, fortran, dtype = read_header(raw)
    if dtype.hasobject:
        return npz[name]
    return np.memmap(raw, dtype=dtype, mode="c", offset=raw.tell(), shape=shape, order="F" if fortran else "C")


class Cache:
    """``get(key)`` -> (arrays, meta) or None; ``put(key, arrays, meta)``; ``folder=None``: off."""

    def __init__(self, folder=None, enabled: bool = True):
        self.folder = Path(folder) if folder is not None else default_folder()
        self.enabled = enabled
        self.notes: list[str] = []  # what the cache did that a user should hear (a rebuilt entry)

    def path(self, key: str, kind: str = "superelement") -> Path:
        return self.folder / f"{kind}-{key}.npz"

    def get(self, key: str, kind: str = "superelement"):
        if not self.enabled:
            return None
        path = self.path(key, kind)
        if not path.is_file():
            return None
        try:
            with np.load(path, allow_pickle=False) as z, open(path, "rb") as raw:
                meta = json.loads(str(z["__meta__"]))
                if meta.get("format") != FORMAT or meta.get("key") != key:
                    raise ValueError("a foreign entry")
                arrays = {k: _member(raw, z, k) for k in z.files if k != "__meta__"}
            return arrays, meta["meta"]
        except Exception as exc:  # corrupt, truncated, foreign: rebuilt by the caller
            self.notes.append(f"cache: ignored unreadable entry {path.name} ({type(exc).__name__}); rebuilt it")
            return None

    def contains(self, key: str, kind: str = "superelement") -> bool:
        return self.enabled and self.path(key, kind).is_file()

    @contextlib.contextmanager
    def computing(self, key: str, kind: str = "superelement"):
        """Hold ``key``'s lock while it is computed and put (another process wanting it waits, then reads it)."""
        if not self.enabled:
            yield
            return
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
            handle = open(self.folder / f".{kind}-{key}.lock", "a")
        except OSError:  # a read-only cache folder: no lock, and put() will say so
            yield
            return
        import fcntl

        with handle:
            fcntl.flock(handle, fcntl.LOCK_EX)
            try:
                yield
            finally:
                fcntl.flock(handle, fcntl.LOCK_UN)

    def _remove_stale(self):
        """Temporary files of writers that were killed (their process is gone)."""
        import time

        from .output import _pid_alive

        for tmp in self.folder.glob(".*.tmp"):
            pid = tmp.name.rsplit(".", 2)[-2].rsplit("-", 1)[-1] if tmp.name.count(".") >= 2 else ""
            try:
                stale = (not _pid_alive(int(pid))) if pid.isdigit() else time.time() - tmp.stat().st_mtime > 86400
                if stale:  # (a name without a process id: an older flexdesign's, a day old)
                    tmp.unlink(missing_ok=True)
            except OSError:
                pass

    def put(self, key: str, arrays: dict, meta: dict, kind: str = "superelement"):
        if not self.enabled:
            return
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
            self._remove_stale()
            fd, tmp = tempfile.mkstemp(prefix=f".{kind}-{key}.", suffix=f"-{os.getpid()}.tmp", dir=self.folder)
            with os.fdopen(fd, "wb") as f:
                np.savez(f, __meta__=json.dumps({"format": FORMAT, "key": key, "meta": meta}), **arrays)
            os.replace(tmp, self.path(key, kind))
        except OSError as exc:  # a read-only or full cache folder costs time, not the run
            self.notes.append(f"cache: could not write to {self.folder} ({exc.strerror}); continuing without it")
            self.enabled = False
            try:
                os.unlink(tmp)
            except (OSError, UnboundLocalError):
                pass
