"""Where a study's points run: a local process pool (spawned workers, kept for the executor's life) or an
existing dask.distributed cluster; the same :func:`~flexdesign.studies.jobs.run_point` either way.

A plain ``tcp://host:port`` scheduler is what ``--scheduler`` opens.  A TLS-secured cluster is reached with
dask's own configuration (``distributed.comm.tls.*`` in ``~/.config/dask/*.yaml`` or ``DASK_DISTRIBUTED__COMM__TLS__*``
environment variables naming the CA, certificate and key): ``--scheduler tls://host:port`` then uses
``distributed.Security`` from that configuration.
"""

from __future__ import annotations

import os
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from multiprocessing import connection, get_context

from ..errors import InputError
from ..memory import available_cores
from .jobs import Job, Outcome, finished, point_environment, record_failure, run_point

CONNECT_TIMEOUT_S = 10


# a spawned worker's own footprint before its point's FE (an interpreter with numpy, scipy, gmsh and
# scikit-fem imported; measured ~0.25 GB): a pool that cannot hold even that is refused before it starts
WORKER_BASE_BYTES = 0.4e9


def local_workers(requested: int, threads: int = 1, note=None) -> int:
    """The local pool's size: at most one worker per core (``threads`` cores each) — more only compete for
    the cores and multiply the memory — said in a line of its own when it is fewer than asked; refused when
    even the workers' own footprint would not fit in the memory available now."""
    cores = available_cores(threads_setting=False)  # the machine's, not the point threads' setting
    usable = max(1, cores // max(threads, 1))
    workers = min(requested, usable)
    if workers < requested and note:
        note(f"--workers {requested}: this machine has {cores} cores ({threads} thread(s) a point); running "
             f"{workers} worker(s)")
    available = _available_memory_bytes()
    if available is not None and workers * WORKER_BASE_BYTES > available:
        fits = int(available // WORKER_BASE_BYTES)
        raise InputError(f"study.workers: {workers} workers need at least {workers * WORKER_BASE_BYTES / 1e9:.1f} GB "
                         f"before any FE and {available / 1e9:.1f} GB is available (allowed at most {max(fits, 0)})")
    return workers


def _available_memory_bytes() -> float | None:
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return float(line.split()[1]) * 1024
    except OSError:
        pass
    return None


class Executor:
    """``point_timeout`` (s): each point in a process of its own, killed past it (a failed point saying so);
    otherwise a pool of long-lived workers.  Either way a worker that dies (killed for memory) fails its points,
    never the study."""

    def __init__(self, workers: int = 1, scheduler: str | None = None, threads: int = 1,
                 point_timeout: float | None = None, note=None):
        if workers < 1:
            raise InputError(f"study.workers: got {workers} (allowed a whole number >= 1)")
        if not scheduler:  # a cluster's workers are the cluster's; the local pool is capped at this machine
            workers = local_workers(workers, threads, note)
        if point_timeout is not None and not point_timeout > 0:
            raise InputError(f"study.point_timeout: got {point_timeout} (allowed a time > 0 s)")
        self.workers, self.scheduler, self.threads, self.point_timeout = workers, scheduler, threads, point_timeout

    def __enter__(self):
        if self.scheduler:
            self._client = connect(self.scheduler)
        elif self.point_timeout is None:  # spawn: a fresh interpreter per worker (gmsh and MKL do not survive fork)
            self._pool = self._new_pool()
        return self

    def _new_pool(self):
        return ProcessPoolExecutor(max_workers=self.workers, mp_context=get_context("spawn"),
                                   initializer=point_environment, initargs=(self.threads, os.getpid()))

    def __exit__(self, *exc):
        if self.scheduler:
            self._client.close()
        elif self.point_timeout is None:
            self._pool.shutdown()

    def map(self, jobs: list[Job]):
        """Run the jobs; yield (job, outcome) as each finishes."""
        if not jobs:
            return
        if self.scheduler:
            from distributed import as_completed as dask_completed
            futures = {self._client.submit(run_point, j, pure=False): j for j in jobs}
            for future in dask_completed(list(futures)):
                yield futures[future], future.result()
        elif self.point_timeout is not None:
            yield from _one_process_each(jobs, self.workers, self.threads, self.point_timeout)
        else:
            futures = {self._pool.submit(run_point, j): j for j in jobs}
            broken = False
            for future in as_completed(futures):
                j = futures[future]
                try:
                    yield j, future.result()
                except BrokenProcessPool:  # a worker died (the kernel's OOM killer, a crash, the mesh watchdog)
                    broken = True
                    state = finished(j.folder)
                    yield j, (Outcome("failed", state[1].get("seconds", 0.0), state[1].get("error", "")) if state and
                              state[0] == "failed" else record_failure(
                                  j, "the worker process died (killed by the system: out of memory?) while this "
                                     "point ran or waited; rerun with --resume --retry-failed"))
            if broken:
                self._pool.shutdown(wait=False, cancel_futures=True)
                self._pool = self._new_pool()


def _child(j: Job, threads: int, conn, parent: int):
    point_environment(threads, parent)
    conn.send(run_point(j))
    conn.close()


def _one_process_each(jobs: list[Job], workers: int, threads: int, timeout: float):
    """Each job in a spawned process of its own, at most ``workers`` at once; one past ``timeout`` s is killed."""
    ctx = get_context("spawn")
    waiting, running = list(jobs), {}  # sentinel -> (job, process, pipe, start)
    while waiting or running:
        while waiting and len(running) < workers:
            j = waiting.pop(0)
            parent, child = ctx.Pipe(duplex=False)
            proc = ctx.Process(target=_child, args=(j, threads, child, os.getpid()), daemon=True)
            proc.start()
            child.close()
            running[proc.sentinel] = (j, proc, parent, time.perf_counter())
        now = time.perf_counter()
        wait = max(0.0, min(start + timeout - now for _, _, _, start in running.values()))
        ready = connection.wait(list(running) + [r[2] for r in running.values()], timeout=wait)
        now = time.perf_counter()
        for key in list(running):
            j, proc, pipe, start = running[key]
            if pipe in ready or key in ready or now - start >= timeout:
                outcome = None
                if pipe.poll():
                    try:
                        outcome = pipe.recv()
                    except EOFError:
                        outcome = None
                if outcome is None and now - start >= timeout:
                    proc.kill()
                    outcome = record_failure(j, f"point-timeout: not finished within {timeout:g} s (--point-timeout)")
                elif outcome is None and not proc.is_alive():
                    outcome = record_failure(j, f"the point's process died (exit code {proc.exitcode}: killed by the "
                                                "system, out of memory?)")
                elif outcome is None:
                    continue
                proc.join(timeout=5)
                pipe.close()
                del running[key]
                yield j, outcome


def connect(address: str):
    """A dask.distributed client of the scheduler at ``address`` (one line if it is not one)."""
    try:
        from distributed import Client
    except ImportError:
        raise InputError("study.scheduler: dask.distributed is not installed (pip install \"flexdesign[cluster]\")") from None
    scheme = address.split("://", 1)[0] if "://" in address else ""
    if scheme not in ("tcp", "tls", "inproc", "ucx", "ws", "wss"):
        raise InputError(f"study.scheduler: got {address!r} (allowed a scheduler address such as tcp://host:8786 "
                         "or tls://host:8786)")
    try:
        if scheme == "tls":
            from distributed.security import Security

            return Client(address, timeout=CONNECT_TIMEOUT_S, security=Security())
        return Client(address, timeout=CONNECT_TIMEOUT_S)
    except (OSError, TimeoutError, ValueError) as exc:
        raise InputError(f"study.scheduler: cannot reach {address!r} within {CONNECT_TIMEOUT_S} s "
                         f"({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else 'no answer'})") from None
