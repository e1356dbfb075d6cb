"""Independent evaluations: ``parallel_map`` on Dask (a local cluster, a running
scheduler, or serial), shared by the parameter-scanning scenes and the sweeps; and
``process_pool``, the spawned worker processes ``reproduce --jobs`` runs scenes in."""

from __future__ import annotations

import contextlib
import os

from .errors import ParameterError

__all__ = ["parallel_map", "process_pool", "WORKERS_ENV"]

#: environment variable read by :func:`parallel_map` for ``workers=0``: the scenes run by
#: ``reproduce --jobs N`` (each in a worker of :func:`process_pool`) evaluate their own
#: scans serially, so that N workers use the machine's cores once
WORKERS_ENV = "PDE_GRANULAR_WORKERS"

_THREAD_VARIABLES = (
    "NUMBA_NUM_THREADS",
    "OPENBLAS_NUM_THREADS",
    "OMP_NUM_THREADS",
    "MKL_NUM_THREADS",
)


@contextlib.contextmanager
def process_pool(jobs: int):
    """A ``ProcessPoolExecutor`` of `jobs` spawned workers that share the machine: each
    gets cores // jobs numba, BLAS and OpenMP threads and runs Dask scans serially (the
    variables are set while the pool lives, so the spawned workers inherit them, and
    restored afterwards)."""
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    threads = str(max(1, (os.cpu_count() or 1) // max(1, jobs)))
    env = {name: threads for name in _THREAD_VARIABLES}
    env[WORKERS_ENV] = "1"
    saved = {name: os.environ.get(name) for name in env}
    os.environ.update(env)
    try:
        with ProcessPoolExecutor(max_workers=jobs, mp_context=mp.get_context("spawn")) as pool:
            yield pool
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value


def _client(scheduler, n_workers):
    from dask.distributed import Client, LocalCluster

    if scheduler:
        return Client(scheduler), None
    n = n_workers or max(1, min(2, os.cpu_count() or 1))
    cluster = LocalCluster(
        n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None, silence_logs=40
    )
    return Client(cluster), cluster


def parallel_map(func, items, *, workers: int = 0, scheduler: str | None = None) -> list:
    """``[func(x) for x in items]`` for independent `items`, evaluated on Dask.

    Used by the scenes that scan a parameter (velocity gap, opening angles, transition
    lines). `func` must be a module-level (picklable) function. ``workers=0``: a
    ``LocalCluster`` with up to 2 worker processes (as many as the machine has cores;
    serial inside a :func:`process_pool` worker, see :data:`WORKERS_ENV`);
    ``workers=1``: serial, in this process; `scheduler`: the address of a running
    dask-distributed scheduler. Results come back in the order of `items`; an exception
    in any point is re-raised here.
    """
    items = list(items)
    n = int(workers) or int(os.environ.get(WORKERS_ENV) or 0) or max(1, min(2, os.cpu_count() or 1))
    if n < 0:
        raise ParameterError(f"workers={workers} must be >= 0 (0 = automatic, 1 = serial)")
    if not scheduler and (n == 1 or len(items) <= 1):
        return [func(x) for x in items]
    client, cluster = _client(scheduler or None, min(n, len(items)))
    try:
        return client.gather(client.map(func, items, pure=False))
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
