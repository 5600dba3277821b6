"""Choosing a backend by name (``make_backend``) and how many workers it gets."""

from __future__ import annotations

import math
import os
from collections.abc import Callable

from rem2d_mj.errors import ConfigError, suggest
from rem2d_mj.parallel.base import Backend, logger
from rem2d_mj.parallel.dask import DaskBackend
from rem2d_mj.parallel.process import ProcessBackend
from rem2d_mj.parallel.serial import SerialBackend

BACKEND_NAMES = ("serial", "process", "dask")
MAX_WORKERS_PER_CORE = 2  # evaluations are CPU bound: more workers than this only cost memory


def make_backend(
    kind: str = "process",
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    timeout: float | None = 60.0,
    retries: int = 1,
    initializer: Callable[[], None] | None = None,
) -> Backend:
    """Create an evaluation backend.

    Args:
        kind: ``"serial"``, ``"process"`` or ``"dask"``.
        workers: Worker processes for ``process`` (default: one per usable core) and for the
            ``LocalCluster`` that ``dask`` starts when ``scheduler`` is None; more than
            ``MAX_WORKERS_PER_CORE`` per core are lowered to that, with a warning. ``serial``
            ignores it, and so does ``dask`` with a scheduler (the cluster has the workers it has).
        scheduler: Address of a running Dask scheduler, such as ``"tcp://10.0.0.5:8786"``; only
            for ``dask``.
        timeout: Seconds one evaluation may run before it counts as a failed attempt, or None
            for no limit.
        retries: Extra attempts for an item whose attempt failed, >= 0.
        initializer: Called once in each worker process before it evaluates anything (for
            ``serial``, once in this process). It must be picklable for ``process`` and ``dask``.

    Returns:
        The backend. Use it as a context manager, or call ``close()`` when done.

    Raises:
        ConfigError: For an unknown kind, an invalid argument, a scheduler for a backend other
            than ``dask``, a missing Dask installation or an unreachable scheduler.
    """
    if kind not in BACKEND_NAMES:
        hint = suggest(kind, BACKEND_NAMES) or f"; choose from {', '.join(BACKEND_NAMES)}"
        raise ConfigError(f"parallel backend: unknown backend {kind!r}{hint}")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise ConfigError(f"parallel backend workers: expected an int >= 1 or None, got {workers!r}")
    if timeout is not None and not (isinstance(timeout, int | float) and 0 < timeout < math.inf):
        raise ConfigError(f"parallel backend timeout: expected seconds > 0 or None, got {timeout!r}")
    if isinstance(retries, bool) or not isinstance(retries, int) or retries < 0:
        raise ConfigError(f"parallel backend retries: expected an int >= 0, got {retries!r}")
    if scheduler is not None and kind != "dask":
        raise ConfigError(
            f"parallel backend scheduler: only the 'dask' backend takes an address; got backend {kind!r}"
        )
    if kind == "serial":
        return SerialBackend(timeout=timeout, retries=retries, initializer=initializer)
    if kind == "process":
        return ProcessBackend(
            workers=capped_workers(kind, workers), timeout=timeout, retries=retries, initializer=initializer
        )
    return DaskBackend(
        scheduler=scheduler,
        workers=capped_workers(kind, workers),
        timeout=timeout,
        retries=retries,
        initializer=initializer,
    )


def usable_cores() -> int:
    """The cores this process may run on (its CPU affinity where the platform has one)."""
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0)) or 1
    return os.cpu_count() or 1


def capped_workers(kind: str, workers: int | None) -> int:
    """``workers`` (default: one per usable core), at most ``MAX_WORKERS_PER_CORE`` per core."""
    cap = MAX_WORKERS_PER_CORE * usable_cores()
    if workers is None:
        return usable_cores()
    if workers > cap:
        logger.warning(
            "%s backend: %d workers is far more than the %d usable cores; using %d", kind, workers,
            usable_cores(), cap
        )
        return cap
    return workers
