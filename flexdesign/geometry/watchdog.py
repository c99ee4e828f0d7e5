"""A time limit on building a part (gmsh's OpenCASCADE operations and meshers can run on for ever on a
hostile parameter: an OCC cut of a 1e30 m strut, a mesher filling a 1 nm size).

gmsh cannot be interrupted from Python while it runs, so the limit is a watchdog thread: past the deadline it
reports one line naming what was being built and its parameters, then ends the process (``os._exit``: nothing
of the run is written yet, so nothing is lost).  Inside a study the point's own handler (:data:`ON_EXPIRY`)
records the failed point first.  The deadline is :data:`BASE_SECONDS`, extended by a kind that has estimated
its element count (:func:`allow`: :data:`SECONDS_PER_ELEMENT` each, measured 0.1 ms on the shipped files),
or set outright by ``FLEXDESIGN_MESH_TIME_LIMIT`` (seconds).
"""

from __future__ import annotations

import contextlib
import os
import sys
import threading
import time

BASE_SECONDS = 45.0  # every shipped file meshes in under 10 s (the Li stage: 8 s for 59 k hex20)
SECONDS_PER_ELEMENT = 3e-4  # 3x the measured 0.1 ms per element

ON_EXPIRY: list = []  # callables(message) run before the process ends (a study point records its failure)
_state = threading.local()


@contextlib.contextmanager
def deadline(what: str, params: dict | None = None):
    """Build ``what`` within the time limit (nested calls keep the outer deadline)."""
    if getattr(_state, "active", None) is not None:
        yield
        return
    fixed = os.environ.get("FLEXDESIGN_MESH_TIME_LIMIT")
    limit = float(fixed) if fixed else BASE_SECONDS
    box = {"end": time.monotonic() + limit, "limit": limit, "fixed": bool(fixed)}
    done = threading.Event()

    def watch():
        while not done.wait(timeout=max(0.05, min(1.0, box["end"] - time.monotonic()))):
            if time.monotonic() >= box["end"]:
                _expire(what, params, box["limit"])

    _state.active = box
    thread = threading.Thread(target=watch, name="flexdesign-mesh-watchdog", daemon=True)
    thread.start()
    try:
        yield
    finally:
        done.set()
        _state.active = None


def allow(elements: float):
    """A kind's element estimate: the deadline becomes at least BASE + that many elements' time."""
    box = getattr(_state, "active", None)
    if box is None or box["fixed"]:
        return
    wanted = BASE_SECONDS + SECONDS_PER_ELEMENT * max(0.0, float(elements))
    if wanted > box["limit"]:
        box["end"] += wanted - box["limit"]
        box["limit"] = wanted


def _expire(what: str, params: dict | None, limit: float):
    shown = ", ".join(f"{k} = {v!r}" for k, v in (params or {}).items() if not isinstance(v, dict))[:300]
    message = (f"mesh: building {what} did not finish within {limit:.0f} s (gmsh was still running); check its "
               f"parameters ({shown}) - a size far below the features, or a length far beyond the others - or set "
               "FLEXDESIGN_MESH_TIME_LIMIT (seconds) for a mesh that really takes longer")
    for handler in list(ON_EXPIRY):
        try:
            handler(message)
        except Exception:
            pass
    print(f"flexdesign: error: {message}", file=sys.stderr, flush=True)
    os._exit(2)
