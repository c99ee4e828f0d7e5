"""Where a study's points run: a local process pool (spawned workers, kept for the executor's life) or an
existing dask.distributed cluster; the same :func:`~flexdesign.studies.jobs.run_point` either way.

A plain ``tcp://host:port`` scheduler is what ``--scheduler`` opens.  A TLS-secured cluster is reached with
dask's own configuration (``distributed.comm.tls.*`` in ``~/.config/dask/*.yaml`` or ``DASK_DISTRIBUTED__COMM__TLS__*``
environment variables naming the CA, certificate and key): ``--scheduler tls://host:port`` then uses
``distributed.Security`` from that configuration.
"""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor, as_completed
from multiprocessing import get_context

from ..errors import InputError
from .jobs import Job, point_environment, run_point

CONNECT_TIMEOUT_S = 10


class Executor:
    def __init__(self, workers: int = 1, scheduler: str | None = None, threads: int = 1):
        if workers < 1:
            raise InputError(f"study.workers: got {workers} (allowed a whole number >= 1)")
        self.workers, self.scheduler, self.threads = workers, scheduler, threads

    def __enter__(self):
        if self.scheduler:
            self._client = connect(self.scheduler)
        else:  # spawn: a fresh interpreter per worker (gmsh and MKL do not survive fork safely)
            self._pool = ProcessPoolExecutor(max_workers=self.workers, mp_context=get_context("spawn"),
                                             initializer=point_environment, initargs=(self.threads,))
        return self

    def __exit__(self, *exc):
        if self.scheduler:
            self._client.close()
        else:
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
        else:
            futures = {self._pool.submit(run_point, j): j for j in jobs}
            for future in as_completed(futures):
                yield futures[future], future.result()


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
