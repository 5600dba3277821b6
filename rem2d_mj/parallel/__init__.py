"""Evaluation map backends: where a generation's evaluations run (paper, "Evolutionary Algorithm").

The evolutionary loop evaluates a whole population with one call, ``backend.map(fn, items)``,
which returns one :class:`Outcome` per item, in input order. Evaluations are deterministic, so
the values are the same whatever the backend and the worker count. Three backends exist:

- ``serial``: in this process, one item after the other.
- ``process``: a pool of local worker processes (POSIX ``forkserver`` start method), kept alive
  between calls.
- ``dask``: a Dask distributed cluster, either an existing one (``scheduler`` address) or a
  ``LocalCluster`` started for the backend.

``process`` and ``dask`` send the items in chunks, so that the cost of a task is paid per chunk
rather than per evaluation. An evaluation that raises, kills its worker process or runs longer
than ``timeout`` seconds is retried ``retries`` times; after that its outcome carries a one-line
``error`` (and, when ``fn`` raised, the formatted ``traceback``) and the map goes on with the
other items. The backend stays usable for the next call.

``process`` workers never outlive the process that made the pool: each watches a pipe whose
other end only the parent holds and exits when it closes (on Linux also through
``PR_SET_PDEATHSIG``, if their forkserver dies), so a parent killed by ``SIGKILL`` leaves no
forkserver, worker or resource tracker behind. Every blocking pool operation (starting a worker
through the forkserver, shutting a pool down) has a deadline, ``pool_wait``; past it the pool and
its forkserver are killed and rebuilt and the items sent again, so a stopped (``SIGSTOP``)
forkserver or worker cannot hang a run. ``workers`` is capped at ``MAX_WORKERS_PER_CORE`` times
the usable cores, with a warning.
``fn`` and the items are pickled for ``process`` (use module-level functions, not lambdas) and
``dask``. See ``docs/parallel.md``.

One module per backend (:mod:`~rem2d_mj.parallel.serial`, :mod:`~rem2d_mj.parallel.process` with
its worker side in :mod:`~rem2d_mj.parallel.pool`, :mod:`~rem2d_mj.parallel.dask`), the pieces
they share (:mod:`~rem2d_mj.parallel.base`: the outcome, the protocol and the failure lines;
:mod:`~rem2d_mj.parallel.ledger`; :mod:`~rem2d_mj.parallel.chunking`) and
:mod:`~rem2d_mj.parallel.factory` (``make_backend``). Import from this package: every name the
single ``parallel.py`` module had is here.
"""

from __future__ import annotations

# Beside the public API (``__all__``), every other name of the former single module stays
# importable from here, for code and for pickles that name it here (a worker of an older client
# unpickles ``rem2d_mj.parallel._run_chunk``). A pool worker's report queue
# (``pool._worker_reports``) is state, not a name to copy: it stays in its module.
from rem2d_mj.parallel.base import (  # noqa: F401
    CRASH_ERROR,
    POLL_INTERVAL_S,
    Backend,
    Outcome,
    R,
    T,
    _describe,
    _raised,
    _timeout_error,
    logger,
)
from rem2d_mj.parallel.chunking import CHUNK_SHARE, _chunked, _ChunkResults, _evaluate  # noqa: F401
from rem2d_mj.parallel.dask import (  # noqa: F401
    _QUIET_LOCAL_CLUSTER,
    DASK_EXTRA,
    DASK_SMALLEST_CHUNK,
    WORKER_EXIT_WAIT_S,
    DaskBackend,
    _end_worker_process,
    _initializer_plugin,
    _run_chunk_on_dask_worker,
)
from rem2d_mj.parallel.factory import (  # noqa: F401
    BACKEND_NAMES,
    MAX_WORKERS_PER_CORE,
    capped_workers,
    make_backend,
    usable_cores,
)
from rem2d_mj.parallel.ledger import _Ledger  # noqa: F401
from rem2d_mj.parallel.pool import (  # noqa: F401
    POOL_WAIT_S,
    PR_SET_PDEATHSIG,
    STARTED,
    _die_with_parent,
    _exit_when_closed,
    _forkserver_pid,
    _init_worker,
    _kill,
    _kill_forkserver,
    _run_chunk,
    _WorkerPool,
)
from rem2d_mj.parallel.process import (  # noqa: F401
    MAX_UNATTRIBUTED_BREAKS,
    ProcessBackend,
    _ChunkFuture,
    _ProcessMap,
    _Running,
)
from rem2d_mj.parallel.serial import SerialBackend, _call_with_alarm, _EvaluationTimeout  # noqa: F401

__all__ = [
    "BACKEND_NAMES",
    "Backend",
    "DaskBackend",
    "Outcome",
    "ProcessBackend",
    "SerialBackend",
    "make_backend",
]
