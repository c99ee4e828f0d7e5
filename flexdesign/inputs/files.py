"""Reading a TOML file: a missing, unreadable or corrupt file is a one-line error naming it."""

from __future__ import annotations

import tomllib
from pathlib import Path

from ..errors import InputError


def read_toml(path, what: str = "description file") -> tuple[dict, str]:
    """(data, text) of a TOML file."""
    path = Path(path)
    if path.is_dir():
        raise InputError(f"{what} {str(path)!r} is a directory, not a TOML file")
    if not path.is_file():
        raise InputError(f"{what} {str(path)!r} does not exist")
    try:
        text = path.read_text()
        return tomllib.loads(text), text
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise InputError(f"{what} {str(path)!r} is not valid TOML: {str(exc).splitlines()[0]}") from None
    except OSError as exc:
        raise InputError(f"{what} {str(path)!r} cannot be read ({exc.strerror})") from None


MAX_BASES = 16  # a chain of base files deeper than this is a mistake (or a cycle)


def read_description(path, what: str = "description file") -> tuple[dict, str]:
    """(data, text) of a description file, its ``base = "other.toml"`` (relative to the file) read first and
    this file's keys laid over it: tables merged key by key, everything else — values, lists, arrays of tables
    (``[[fix]]``) — replaced as a whole.  A base may have a base of its own.

    >>> import tempfile, pathlib
    >>> d = pathlib.Path(tempfile.mkdtemp())
    >>> _ = (d / "a.toml").write_text('kind = "box"\\nlength = "1 m"\\n[mesh]\\nsize = "1 mm"\\norder = 2\\n')
    >>> _ = (d / "b.toml").write_text('base = "a.toml"\\nlength = "2 m"\\n[mesh]\\nsize = "2 mm"\\n')
    >>> read_description(d / "b.toml")[0]
    {'kind': 'box', 'length': '2 m', 'mesh': {'size': '2 mm', 'order': 2}}
    """
    chain = [Path(path).resolve()]
    data, text = read_toml(path, what)
    while "base" in data:
        base = data.pop("base")
        if not isinstance(base, str) or not base:
            raise InputError(f"base: got {base!r} in {str(chain[-1])!r} (allowed a description file's path, "
                             "relative to the file)")
        base_path = (chain[-1].parent / base).resolve()
        if base_path in chain or len(chain) > MAX_BASES:
            raise InputError(f"base: {str(base_path)!r} is its own base (allowed a chain of base files without a "
                             f"cycle, at most {MAX_BASES} deep)")
        if not base_path.is_file():
            raise InputError(f"base: {str(base_path)!r} (named in {str(chain[-1])!r}) does not exist (allowed a "
                             "description file, relative to the file naming it)")
        below, _ = read_toml(base_path, "base description file")
        data = overlay(below, data)
        chain.append(base_path)
    return data, text


def overlay(below: dict, above: dict) -> dict:
    """``above``'s keys over ``below``'s: tables merged key by key, anything else replaced."""
    out = dict(below)
    for key, value in above.items():
        out[key] = overlay(out[key], value) if isinstance(value, dict) and isinstance(out.get(key), dict) else value
    return out
