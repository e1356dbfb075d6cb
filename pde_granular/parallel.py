"""Independent evaluations on Dask: ``parallel_map`` (a local cluster, a running
scheduler, or serial), shared by the parameter-scanning scenes and the sweeps."""

from __future__ import annotations

import os

from .errors import ParameterError

__all__ = ["parallel_map"]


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
    ``LocalCluster`` with up to 2 worker processes (as many as the machine has cores);
    ``workers=1``: serial, in this process; `scheduler`: the address of a running
    dask-distributed scheduler. Results come back in the order of `items`; an exception
    in any point is re-raised here.
    """
    items = list(items)
    n = int(workers) or max(1, min(2, os.cpu_count() or 1))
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
