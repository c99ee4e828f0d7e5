"""Where flexdesign keeps what it caches between runs: ``$FLEXDESIGN_CACHE``, else the user's cache folder
(``$XDG_CACHE_HOME/flexdesign`` or ``~/.cache/flexdesign``).  The superelements and plan meshes live there
(:mod:`flexdesign.io.cache`), and pint's parsed unit definitions (:func:`flexdesign.units.registry`)."""

from __future__ import annotations

import os
from pathlib import Path


def cache_folder() -> Path:
    if os.environ.get("FLEXDESIGN_CACHE"):
        return Path(os.environ["FLEXDESIGN_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "flexdesign"
