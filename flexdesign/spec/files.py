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
