"""Refusing work that would not fit in memory, before starting it (a refused model is a one-line
error naming what to change; a killed process loses the whole run).

The kernel's ``MemAvailable`` is the budget.  :data:`MEMORY_HEADROOM` of it may be spent by one step:
the rest is for what the step's result is used with (the modal solve's vectors, the mesh, Python).
"""

from __future__ import annotations

from .errors import InputError

MEMORY_HEADROOM = 0.85
# peak bytes of the assembly per element node pair (nn^2 per element): the pattern's sort keys and
# positions, the 3x3 blocks of K, its CSR and M's (benchmarks/meshes.py, tracemalloc: 166 tet10 box, 154 hex20 lever)
ASSEMBLY_BYTES_PER_NODE_PAIR = 170


def available_cores(threads_setting: bool = True) -> int:
    """The cores this process may use (its affinity); with ``threads_setting``, OMP_NUM_THREADS where set instead
    (a study's points pin one): how many threads an element loop takes."""
    import os

    value = os.environ.get("OMP_NUM_THREADS", "") if threads_setting else ""
    if value.isdigit() and int(value) > 0:
        return int(value)
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def available_memory_bytes() -> int | None:
    """MemAvailable from /proc/meminfo (Linux), capped by ``FLEXDESIGN_MEMORY_LIMIT_GB`` where set (a share of
    a machine others use too); None where neither is known."""
    import os

    limit = None
    text = os.environ.get("FLEXDESIGN_MEMORY_LIMIT_GB")
    if text:
        try:
            limit = int(float(text) * 1e9)
        except ValueError:
            raise InputError(f"FLEXDESIGN_MEMORY_LIMIT_GB: got {text!r} (allowed a number of GB)") from None
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    free = int(line.split()[1]) * 1024
                    return free if limit is None else min(free, limit)
    except OSError:
        pass
    return limit


def release_freed_memory():
    """Give the heap's freed pages back to the system (glibc's ``malloc_trim``), where a big allocation
    follows many freed ones: glibc keeps freed heap memory resident, so the matrices a reduction has just
    freed would still count beside the factor PARDISO allocates next (measured at 100 k DOFs: 95 MB of
    the peak).  No-op where the C library is not glibc."""
    global _malloc_trim
    if _malloc_trim is None:
        import ctypes
        import ctypes.util

        try:
            _malloc_trim = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6").malloc_trim
        except (OSError, AttributeError):
            _malloc_trim = False
    if _malloc_trim:
        _malloc_trim(0)


_malloc_trim = None


def assembly_bytes(n_elements: int, nodes_per_element: int) -> int:
    """Peak memory of assembling K and M."""
    return n_elements * nodes_per_element**2 * ASSEMBLY_BYTES_PER_NODE_PAIR


def format_bytes(n: float) -> str:
    return f"{n / 1e9:.1f} GB" if n >= 1e9 else f"{n / 1e6:.1f} MB"


def check_memory(needed: int, what: str, source: str, available: int | None = None, key: str = "model",
                 advice: str | None = None):
    """Refuse ``what`` (e.g. "factorising 1200000 DOFs") when its ``needed`` bytes (estimated by
    ``source``) exceed the headroom of the memory free now; the message starts with the input ``key``."""
    available = available_memory_bytes() if available is None else available
    if available is not None and needed > MEMORY_HEADROOM * available:
        advice = advice or ("coarsen [mesh] size (the flexures set the size: refine only them), set [mesh] max_dofs, "
                            "or free memory")
        raise InputError(f"{key}: {what} needs about {format_bytes(needed)} ({source}), more than "
                         f"{MEMORY_HEADROOM:.0%} of the {format_bytes(available)} free; {advice}")
