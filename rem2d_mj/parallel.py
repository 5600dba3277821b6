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
"""

from __future__ import annotations

import contextlib
import ctypes
import logging
import math
import multiprocessing
import os
import pickle
import queue
import signal
import sys
import threading
import time
import uuid
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ALL_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from multiprocessing.connection import Connection
from multiprocessing.queues import SimpleQueue
from traceback import format_exception
from types import FrameType, ModuleType, TracebackType
from typing import TYPE_CHECKING, Generic, Protocol, Self, TypeVar

from rem2d_mj.errors import ConfigError, suggest

if TYPE_CHECKING:
    import distributed

__all__ = [
    "BACKEND_NAMES",
    "Backend",
    "DaskBackend",
    "Outcome",
    "ProcessBackend",
    "SerialBackend",
    "make_backend",
]

BACKEND_NAMES = ("serial", "process", "dask")
POLL_INTERVAL_S = 0.1  # a map wakes up this often (or when all is done) to collect results and spot hangs
CHUNK_SHARE = 2  # each chunk takes 1 / (CHUNK_SHARE * workers) of the items still to send (at
# least one): big chunks first keep the per-item overhead well under a 5 ms evaluation, small
# ones last let the workers finish together however uneven the evaluation times
DASK_SMALLEST_CHUNK = 8  # items: a Dask task costs ~10 ms of round trips on a loaded machine
WORKER_EXIT_WAIT_S = 10.0  # how long the Dask backend waits for the scheduler to drop an ended worker
MAX_UNATTRIBUTED_BREAKS = 3  # pool deaths in a row with no evaluation running before giving up
MAX_WORKERS_PER_CORE = 2  # evaluations are CPU bound: more workers than this only cost memory
POOL_WAIT_S = 60.0  # s a pool operation (starting a worker, a shutdown) may block before the pool is killed
PR_SET_PDEATHSIG = 1  # Linux prctl option: a signal for this process when its parent dies
STARTED = -1  # the "item" of a worker's first report: it has started (with its pid)
CRASH_ERROR = "worker crashed"
DASK_EXTRA = "pip install 'rem2d-mj[dask]'"

logger = logging.getLogger("rem2d_mj.parallel")

T = TypeVar("T")
R = TypeVar("R")


@dataclass(frozen=True, slots=True, kw_only=True)
class Outcome(Generic[R]):
    """The result of one item of a :meth:`Backend.map` call.

    Args:
        value: ``fn(item)`` when an attempt succeeded, else None.
        error: None on success; otherwise a one-line reason from the last failed attempt, such as
            ``"timeout after 30 s"``, ``"worker crashed"`` or ``"ValueError: bad width"``.
        attempts: Attempts made, >= 1 (at most ``retries + 1``). A run cut short because a
            *different* item crashed or hung the worker pool is not counted.
        retried: Whether the item was retried, even if the retry succeeded
            (``attempts > 1``).
        traceback: The formatted traceback when the last failed attempt was an exception raised
            by ``fn`` (a bug, usually); None on success and for a crash or a timeout.

    Raises:
        ValueError: If ``attempts < 1`` or ``retried`` disagrees with ``attempts``.
    """

    value: R | None
    error: str | None
    attempts: int
    retried: bool
    traceback: str | None = None

    def __post_init__(self) -> None:
        """Check that ``attempts`` and ``retried`` agree."""
        if self.attempts < 1 or self.retried != (self.attempts > 1):
            raise ValueError(f"Outcome: attempts={self.attempts} retried={self.retried} is inconsistent")

    @property
    def is_ok(self) -> bool:
        """Whether an attempt succeeded."""
        return self.error is None


class Backend(Protocol):
    """Runs a function over a sequence of items and returns the outcomes in input order.

    A backend is a context manager; leaving the ``with`` block calls :meth:`close`.

    Attributes:
        name: The backend's kind, as passed to :func:`make_backend`.
        workers: Evaluations that can run at once (for ``dask`` with a scheduler, the cluster's
            thread count when the backend connected).
    """

    name: str
    workers: int

    def map(self, fn: Callable[[T], R], items: Sequence[T]) -> list[Outcome[R]]:
        """Return ``[Outcome(fn(item)) for item in items]``, failures included, in input order."""
        ...

    def close(self) -> None:
        """Release the workers; the backend cannot be used afterwards."""
        ...

    def __enter__(self) -> Self:
        """Return the backend itself."""
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        """Close the backend, also when the block raised."""
        self.close()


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


def _describe(exc: BaseException) -> str:
    """One line naming an exception: ``"ValueError: bad width"``."""
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def _timeout_error(timeout: float) -> str:
    return f"timeout after {timeout:g} s"


def _raised(exc: BaseException) -> tuple[str, str]:
    """A failed attempt's one-line reason and formatted traceback, for an exception ``fn`` raised."""
    return _describe(exc), "".join(format_exception(exc))


class _Ledger(Generic[R]):
    """Attempt counts and final outcomes of the items of one map call."""

    def __init__(self, backend: str, n_items: int, retries: int) -> None:
        self._backend = backend
        self._retries = retries
        self._failures = [0] * n_items
        self._outcomes: list[Outcome[R] | None] = [None] * n_items

    def is_settled(self, index: int) -> bool:
        """Whether the item has its final outcome."""
        return self._outcomes[index] is not None

    def succeed(self, index: int, value: R) -> None:
        attempts = self._failures[index] + 1
        self._outcomes[index] = Outcome(value=value, error=None, attempts=attempts, retried=attempts > 1)

    def fail(self, index: int, reason: str, traceback: str | None = None) -> bool:
        """Count a failed attempt; return True if the item gets another one.

        Args:
            index: the item.
            reason: one line.
            traceback: the formatted traceback, when ``fn`` raised.
        """
        self._failures[index] += 1
        attempts = self._failures[index]
        if attempts <= self._retries:
            logger.warning("%s backend: retrying item %d after %s", self._backend, index, reason)
            return True
        logger.warning(
            "%s backend: item %d failed after %d attempt(s): %s", self._backend, index, attempts, reason
        )
        self._outcomes[index] = Outcome(
            value=None, error=reason, attempts=attempts, retried=attempts > 1, traceback=traceback
        )
        return False

    def outcomes(self) -> list[Outcome[R]]:
        missing = [i for i, outcome in enumerate(self._outcomes) if outcome is None]
        if missing:
            raise RuntimeError(f"{self._backend} backend: items {missing} were never resolved")
        return [outcome for outcome in self._outcomes if outcome is not None]


class _EvaluationTimeout(BaseException):
    """Raised by SIGALRM inside a serial evaluation.

    It derives from BaseException so that an ``except Exception`` inside the evaluation cannot
    swallow it.
    """


def _call_with_alarm(fn: Callable[[T], R], item: T, timeout: float) -> R:
    def on_alarm(signum: int, frame: FrameType | None) -> None:
        raise _EvaluationTimeout(_timeout_error(timeout))

    previous = signal.signal(signal.SIGALRM, on_alarm)
    signal.setitimer(signal.ITIMER_REAL, timeout)
    try:
        return fn(item)
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


class SerialBackend(Backend):
    """Evaluates the items one after the other in this process.

    The timeout uses ``SIGALRM``, so it works only on POSIX and only when ``map`` is called from
    the main thread (elsewhere a warning is logged and evaluations run unbounded). A signal
    interrupts Python code only: an evaluation stuck inside one C call (one ``mj_step``, say)
    cannot be stopped, and a crash takes this process down. Use ``process`` where that matters.

    Args:
        timeout: Seconds per evaluation, or None.
        retries: Extra attempts per failed item.
        initializer: Called once, here, before the first evaluation.
    """

    name = "serial"
    workers = 1

    def __init__(
        self, *, timeout: float | None, retries: int, initializer: Callable[[], None] | None
    ) -> None:
        self._timeout = timeout
        self._retries = retries
        if initializer is not None:
            initializer()

    def map(self, fn: Callable[[T], R], items: Sequence[T]) -> list[Outcome[R]]:
        """Evaluate ``items`` in order; see :meth:`Backend.map`."""
        timeout = self._timeout
        if timeout is not None and not (
            hasattr(signal, "setitimer") and threading.current_thread() is threading.main_thread()
        ):
            logger.warning(
                "serial backend: timeouts need SIGALRM in the main thread; evaluations run unbounded"
            )
            timeout = None
        ledger: _Ledger[R] = _Ledger(self.name, len(items), self._retries)
        for index, item in enumerate(items):
            while not ledger.is_settled(index):
                try:
                    value = fn(item) if timeout is None else _call_with_alarm(fn, item, timeout)
                except _EvaluationTimeout as exc:
                    ledger.fail(index, str(exc))
                except Exception as exc:  # noqa: BLE001  # reported with its traceback; the map goes on
                    ledger.fail(index, *_raised(exc))
                else:
                    ledger.succeed(index, value)
        return ledger.outcomes()

    def close(self) -> None:
        """Nothing to release."""


# Set in each worker process of a ProcessBackend pool by _init_worker (ProcessPoolExecutor hands
# per-process state only through an initializer); the parent process never sets it.
_worker_reports: SimpleQueue[tuple[int, int]] | None = None


def _exit_when_closed(parent_alive: Connection) -> None:
    """Block until the parent's end of the pipe closes (it never writes), then end this worker."""
    with contextlib.suppress(EOFError, OSError):
        while True:
            parent_alive.recv_bytes()
    os._exit(1)


def _die_with_parent(parent_alive: Connection) -> None:
    """Make this worker exit soon after the process that made its pool ends, however it ends."""
    if sys.platform.startswith("linux"):  # the forkserver is the parent: killing it ends its workers too
        with contextlib.suppress(OSError, AttributeError):
            ctypes.CDLL(None).prctl(PR_SET_PDEATHSIG, signal.SIGKILL)
    threading.Thread(
        target=_exit_when_closed, args=(parent_alive,), name="rem2d-mj-parent-watch", daemon=True
    ).start()


def _init_worker(
    reports: SimpleQueue[tuple[int, int]], parent_alive: Connection, initializer: Callable[[], None] | None
) -> None:
    global _worker_reports
    _die_with_parent(parent_alive)
    _worker_reports = reports
    reports.put((STARTED, os.getpid()))
    if initializer is not None:
        initializer()


# What a chunk sends back per item: (index, True, value) or (index, False, (reason, traceback)).
_ChunkResults = list[tuple[int, bool, R | tuple[str, str]]]


def _evaluate(fn: Callable[[T], R], index: int, item: T) -> tuple[int, bool, R | tuple[str, str]]:
    """``(index, True, fn(item))``, or ``(index, False, (reason, traceback))`` if it raised."""
    try:
        return index, True, fn(item)
    except Exception as exc:  # noqa: BLE001  # reported per item: one failure must not sink its chunk
        return index, False, _raised(exc)


def _chunked(indices: list[int], workers: int, smallest: int = 1) -> list[list[int]]:
    """Split ``indices`` into chunks of decreasing size, in order (guided self-scheduling).

    Each chunk takes ``1 / (CHUNK_SHARE * workers)`` of the items left: 100 items on 2 workers
    go in 14 chunks, 25, 19, 14, 11, 8, 6, 5, 3, 3, 2, 1, 1, 1, 1.
    """
    share = CHUNK_SHARE * max(1, workers)
    chunks = []
    start = 0
    while start < len(indices):
        size = max(smallest, math.ceil((len(indices) - start) / share))
        chunks.append(indices[start : start + size])
        start += size
    return chunks


def _run_chunk(fn: Callable[[T], R], chunk: list[tuple[int, T]]) -> _ChunkResults[R]:
    """Evaluate a chunk in a pool worker; return ``(index, ok, value or error)`` per item.

    Before each item, the worker reports ``(index, pid)`` to the parent, which uses it to time
    the item and, if the pool breaks, to tell which items were running.
    """
    if _worker_reports is None:
        raise RuntimeError("process backend: _run_chunk runs only in a pool worker")
    results: _ChunkResults[R] = []
    for index, item in chunk:
        _worker_reports.put((index, os.getpid()))
        results.append(_evaluate(fn, index, item))
    return results


@dataclass(frozen=True, slots=True)
class _Running:
    """The item a chunk is evaluating now: which one, in which process, since when."""

    index: int
    pid: int
    since: float  # time.monotonic() when the parent heard of it


class ProcessBackend(Backend):
    """Evaluates items in a pool of local worker processes.

    Workers come from the ``forkserver`` start method (POSIX only): a clean server process forks
    them, so threads in the parent do no harm as they would with ``fork``, and the server
    imports this package once, so a new worker is ready in milliseconds rather than the seconds
    that importing MuJoCo and NumPy takes with ``spawn``. Creating a process backend sets the
    forkserver's preload list to this module; that takes effect only if this process's
    forkserver has not started yet. The pool lives until :meth:`close`.

    A map call sends the items in chunks of decreasing size (see ``_chunked``), so that the
    workers finish together at the end of a map. Before each item, the worker
    reports which item it starts, which makes timeouts per evaluation and crash attribution
    exact:

    - an exception in ``fn`` fails that item's attempt only;
    - a worker that dies (``os._exit``, a segfault, the OOM killer) breaks the pool: the pool is
      replaced, the item that was running in the dead worker is charged an attempt, and every
      other unfinished item is sent again without charge. When several items were running at
      that moment, each is re-run alone until the culprit is known, so an innocent item never
      gets a failure;
    - an item that runs longer than ``timeout`` has its worker killed (``SIGKILL``), which
      breaks the pool in the same way; only that item is charged;
    - a pool operation that blocks longer than ``pool_wait`` (a stopped forkserver cannot start
      a worker; a stopped worker cannot be shut down) gets the pool's workers and its forkserver
      killed; the pool is rebuilt (with a fresh forkserver) and every unfinished item is sent
      again without charge.

    Workers exit within a second of the death of the process that made the pool: each watches a
    pipe whose write end only that process holds (and, on Linux, gets ``SIGKILL`` when its
    forkserver dies). Then the forkserver and the resource tracker, which live as long as some
    worker does, exit too.

    Args:
        workers: Worker processes, >= 1.
        timeout: Seconds per evaluation, or None.
        retries: Extra attempts per failed item.
        initializer: Called once in each worker process when it starts (again after a pool is
            replaced). If it raises, the workers die and ``map`` raises ``RuntimeError``.
        pool_wait: Seconds a pool operation may block before the pool is killed and rebuilt.
    """

    name = "process"

    def __init__(
        self,
        *,
        workers: int,
        timeout: float | None,
        retries: int,
        initializer: Callable[[], None] | None,
        pool_wait: float = POOL_WAIT_S,
    ) -> None:
        self.workers = workers
        self._timeout = timeout
        self._retries = retries
        self._initializer = initializer
        self._pool_wait = pool_wait
        self._context = multiprocessing.get_context("forkserver")
        self._context.set_forkserver_preload([__name__])
        self._pool: _WorkerPool | None = None
        self._closed = False

    def map(self, fn: Callable[[T], R], items: Sequence[T]) -> list[Outcome[R]]:
        """Evaluate ``items`` in the pool; see :meth:`Backend.map`.

        Raises:
            RuntimeError: If the backend is closed, or the workers keep dying before they run
                anything (a failing initializer).
            pickle.PicklingError: If ``fn`` cannot be pickled (a lambda or a local function).
        """
        if self._closed:
            raise RuntimeError("process backend: map() called after close()")
        pickle.dumps(fn)  # fail here, not once per item, on a lambda or a local function
        return _ProcessMap(self, fn, items, self._timeout, self._retries).run()

    def close(self) -> None:
        """Shut the worker processes down."""
        self._closed = True
        self._discard_pool([], cancel=True)

    def _get_pool(self) -> _WorkerPool:
        if self._pool is None:
            self._pool = _WorkerPool(self._context, self.workers, self._initializer, self._pool_wait)
        return self._pool

    def _pool_expired(self) -> bool:
        """Whether the current pool was killed because an operation on it passed its deadline."""
        return self._pool is not None and self._pool.expired

    def _discard_pool(self, kill: list[int], *, cancel: bool = False) -> list[tuple[int, int]]:
        """Kill the given worker pids and shut the pool down; return its last reports."""
        pool, self._pool = self._pool, None
        return [] if pool is None else pool.shut_down(kill=kill, cancel=cancel)


def _kill(pids: list[int]) -> None:
    for pid in pids:
        with contextlib.suppress(ProcessLookupError):  # it died by itself meanwhile
            os.kill(pid, signal.SIGKILL)


def _forkserver_pid() -> int | None:
    """The PID of this process's forkserver, if it started one (multiprocessing keeps it private)."""
    from multiprocessing import forkserver

    return getattr(getattr(forkserver, "_forkserver", None), "_forkserver_pid", None)


def _kill_forkserver() -> None:
    """Kill the forkserver and wait until it is dead; multiprocessing starts a new one when asked."""
    pid = _forkserver_pid()
    if pid is None:
        return
    _kill([pid])
    with contextlib.suppress(ChildProcessError, OSError):
        # WNOWAIT: leave the zombie for multiprocessing to reap, so that it sees it died
        os.waitid(os.P_PID, pid, os.WEXITED | os.WNOWAIT)


class _WorkerPool:
    """A process pool, the queue on which its workers report each item they start, and deadlines.

    A fresh queue comes with every pool: a worker killed while writing to the old one could
    leave its lock held. So does a fresh pipe whose write end only this process holds; the
    workers exit when it closes (:func:`_die_with_parent`).
    """

    def __init__(
        self,
        context: multiprocessing.context.BaseContext,
        workers: int,
        initializer: Callable[[], None] | None,
        wait_s: float,
    ) -> None:
        self._wait_s = wait_s
        self._pids: set[int] = set()  # workers that reported they started
        self.expired = False  # an operation passed its deadline and the pool was killed
        self._reports: SimpleQueue[tuple[int, int]] = context.SimpleQueue()
        self._alive_r, self._alive_w = context.Pipe(duplex=False)
        self._executor = ProcessPoolExecutor(
            workers,
            mp_context=context,
            initializer=_init_worker,
            initargs=(self._reports, self._alive_r, initializer),
        )

    @contextlib.contextmanager
    def _deadline(self, operation: str) -> Iterator[None]:
        """Kill the pool's workers and the forkserver if the block overruns.

        The forkserver goes too: a worker's exit status reaches this process through it, so a
        stopped forkserver blocks a shutdown as well as the start of a worker.
        """

        def expire() -> None:
            self.expired = True
            logger.warning(
                "process backend: %s blocked for %g s; killing the pool and its forkserver and starting "
                "afresh",
                operation, self._wait_s,
            )
            _kill(list(self._pids))
            _kill_forkserver()

        timer = threading.Timer(self._wait_s, expire)
        timer.daemon = True
        timer.start()
        try:
            yield
        finally:
            timer.cancel()

    def submit(self, fn: Callable[[T], R], chunk: list[tuple[int, T]]) -> Future[_ChunkResults[R]] | None:
        """Send a chunk to the workers; None if the pool is broken (a worker died, or it expired)."""
        try:
            # submit starts a worker through the forkserver when the pool has fewer than it may
            with self._deadline("starting a worker"):
                return self._executor.submit(_run_chunk, fn, chunk)
        except (BrokenProcessPool, EOFError, OSError):  # the last two: the forkserver was killed
            return None

    def drain(self) -> list[tuple[int, int]]:
        """The ``(index, pid)`` reports that arrived since the last call."""
        drained: list[tuple[int, int]] = []
        while not self._reports.empty():
            index, pid = self._reports.get()
            if index == STARTED:
                self._pids.add(pid)
            else:
                drained.append((index, pid))
        return drained

    def shut_down(self, *, kill: list[int], cancel: bool) -> list[tuple[int, int]]:
        """Kill the given worker pids, stop the pool and return the reports left in the queue.

        Once the workers are gone every future of the pool is settled, and every report they
        wrote is in the queue (a report is written in one atomic pipe write).
        """
        _kill(kill)
        with self._deadline("shutting the pool down"):
            self._executor.shutdown(wait=True, cancel_futures=cancel)
        late = self.drain()
        self._reports.close()
        self._alive_w.close()
        self._alive_r.close()
        return late


_ChunkFuture = Future[_ChunkResults[R]]


class _ProcessMap(Generic[T, R]):
    """The state of one :meth:`ProcessBackend.map` call.

    Work waits in two queues: chunks (``_todo``), sent as soon as nothing runs alone, and items
    that must run alone in the pool (``_alone``): crash suspects and the retries of crashed
    items, so that a broken pool points at one item.
    """

    def __init__(
        self,
        backend: ProcessBackend,
        fn: Callable[[T], R],
        items: Sequence[T],
        timeout: float | None,
        retries: int,
    ) -> None:
        self._backend = backend
        self._fn = fn
        self._items = items
        self._timeout = timeout
        self._timeout_error = "" if timeout is None else _timeout_error(timeout)
        self._ledger: _Ledger[R] = _Ledger(backend.name, len(items), retries)
        self._todo: deque[list[int]] = deque()
        self._alone: deque[int] = deque()
        self._chunks: dict[_ChunkFuture[R], list[int]] = {}  # in flight
        self._running: dict[_ChunkFuture[R], _Running] = {}  # the item each chunk in flight is at
        self._owner: dict[int, _ChunkFuture[R]] = {}  # item -> the chunk it was last sent in
        self._unattributed_breaks = 0
        self._queue_chunks(list(range(len(items))))

    def run(self) -> list[Outcome[R]]:
        try:
            while self._todo or self._alone or self._chunks:
                self._step()
        except BaseException:
            # Interrupted (Ctrl-C, say): drop the pool, so that no chunk of this call keeps
            # running and no stale report reaches the next call.
            self._backend._discard_pool([running.pid for running in self._running.values()], cancel=True)
            raise
        return self._ledger.outcomes()

    def _step(self) -> None:
        if not self._submit_ready():
            self._recover(timed_out=set())
            return
        done, _ = wait(self._chunks, timeout=POLL_INTERVAL_S, return_when=ALL_COMPLETED)
        self._read_reports(self._backend._get_pool().drain())
        if any(isinstance(future.exception(), BrokenProcessPool) for future in done):
            self._recover(timed_out=set())
            return
        for future in done:
            self._settle(future)
        hung = self._hung()
        if hung:
            self._recover(timed_out=hung)

    def _queue_chunks(self, indices: list[int]) -> None:
        self._todo.extend(_chunked(indices, self._backend.workers))

    def _submit_ready(self) -> bool:
        """Send what may run now; return False if the pool turned out to be broken."""
        if self._alone:
            if self._chunks:
                return True  # it waits until the pool is idle
            if not self._submit([self._alone[0]]):
                return False
            self._alone.popleft()
            return True
        while self._todo:
            if not self._submit(self._todo[0]):
                return False
            self._todo.popleft()
        return True

    def _submit(self, indices: list[int]) -> bool:
        future = self._backend._get_pool().submit(
            self._fn, [(index, self._items[index]) for index in indices]
        )
        if future is None:
            return False
        self._chunks[future] = indices
        for index in indices:
            self._owner[index] = future
        return True

    def _read_reports(self, reports: list[tuple[int, int]]) -> None:
        now = time.monotonic()
        for index, pid in reports:
            future = self._owner.get(index)
            if future is not None and future in self._chunks:
                self._running[future] = _Running(index, pid, now)

    def _settle(self, future: _ChunkFuture[R]) -> None:
        """Record a chunk that finished without breaking the pool."""
        indices = self._chunks.pop(future)
        self._running.pop(future, None)
        self._unattributed_breaks = 0
        exc = future.exception()
        if exc is not None:  # the chunk as a whole failed, e.g. a result that cannot be pickled
            if len(indices) > 1:
                self._todo.extend([index] for index in indices)  # find out which item it was
            elif self._ledger.fail(indices[0], *_raised(exc)):
                self._todo.append(indices)
            return
        for index, is_ok, value in future.result():
            if is_ok:
                self._ledger.succeed(index, value)  # type: ignore[arg-type]  # is_ok means an R
            elif self._ledger.fail(index, *value):  # type: ignore[misc]  # (reason, traceback)
                self._todo.append([index])

    def _hung(self) -> set[int]:
        if self._timeout is None:
            return set()
        now = time.monotonic()
        return {
            running.index
            for future, running in self._running.items()
            if not future.done() and now - running.since > self._timeout
        }

    def _recover(self, timed_out: set[int]) -> None:
        """Replace a broken pool, or one with hung items, and requeue what it was running.

        Args:
            timed_out: Items past the timeout. All busy workers are killed with them (the pool
                would stop them anyway), but only these items are charged. Empty when the pool
                broke by itself, or was killed because an operation on it passed its deadline
                (then nothing is charged).
        """
        kill = [running.pid for running in self._running.values()] if timed_out else []
        expired = self._backend._pool_expired()
        self._read_reports(self._backend._discard_pool(kill))
        suspects: list[int] = []
        lost: list[int] = []
        for future in list(self._chunks):
            if not isinstance(future.exception(), BrokenProcessPool):
                self._settle(future)
                continue
            indices = self._chunks.pop(future)
            running = self._running.pop(future, None)
            if running is None:
                lost.extend(indices)
            else:  # earlier items of the chunk finished, but their results went down with it
                suspects.append(running.index)
                lost.extend(index for index in indices if index != running.index)
        self._owner.clear()
        if expired:  # the items were killed with the pool: not their fault
            lost.extend(suspects)
            suspects = []
        if timed_out:
            for index in suspects:
                if index not in timed_out:
                    lost.append(index)
                elif self._ledger.fail(index, self._timeout_error):
                    self._todo.append([index])
        elif len(suspects) == 1:
            self._unattributed_breaks = 0
            if self._ledger.fail(suspects[0], CRASH_ERROR):
                self._alone.append(suspects[0])
        elif suspects:
            self._unattributed_breaks = 0
            logger.info("process backend: a worker died while items %s ran; re-running each alone", suspects)
            self._alone.extend(suspects)
        else:
            self._unattributed_breaks += 1
            if self._unattributed_breaks >= MAX_UNATTRIBUTED_BREAKS:
                raise RuntimeError(
                    "process backend: worker processes keep dying or cannot be started before they "
                    "evaluate anything; check the initializer and the forkserver"
                )
        self._queue_chunks(sorted(lost))


def _run_chunk_on_dask_worker(
    chunk: list[tuple[int, T]], *, fn: Callable[[T], R], topic: str, timeout: float | None
) -> _ChunkResults[R]:
    """Evaluate a chunk on a Dask worker; return ``(index, ok, value or error)`` per item.

    A watchdog timer per item tells the client, through a Dask event, when an item has run for
    ``timeout`` seconds, so that nothing is sent for items that finish in time.
    """
    import distributed

    worker = distributed.get_worker()
    hung = {"key": worker.get_current_task(), "worker": worker.address}
    results: _ChunkResults[R] = []
    for index, item in chunk:
        watchdog = None
        if timeout is not None:
            watchdog = threading.Timer(timeout, worker.log_event, args=(topic, {**hung, "index": index}))
            watchdog.daemon = True
            watchdog.start()
        results.append(_evaluate(fn, index, item))
        if watchdog is not None:
            watchdog.cancel()
    return results


async def _end_worker_process() -> None:
    """Run by ``client.run`` on a worker's event loop: end the process so its nanny replaces it."""
    os._exit(1)


def _initializer_plugin(
    distributed_module: ModuleType, initializer: Callable[[], None]
) -> distributed.WorkerPlugin:
    """A worker plugin that calls ``initializer`` on every worker, including ones that join later."""

    class _Initializer(distributed_module.WorkerPlugin):  # type: ignore[name-defined]
        name = "rem2d-mj-initializer"

        def setup(self, worker: distributed.Worker) -> None:
            initializer()

    return _Initializer()


# The background work of a LocalCluster's scheduler, nannies and workers competes with the
# evaluations for the same few cores, so its periodic callbacks wake less often. Measured on 2
# cores: an evaluation task then spends 5 % of its time waiting for a core, against 23 % before.
_QUIET_LOCAL_CLUSTER = {
    "distributed.admin.tick.interval": "1s",
    "distributed.admin.system-monitor.interval": "5s",
    "distributed.admin.system-monitor.gil.enabled": False,
    "distributed.worker.memory.monitor-interval": "1s",
    "distributed.scheduler.work-stealing": False,
}


class DaskBackend(Backend):
    """Evaluates items on a Dask distributed cluster.

    A map call sends the items in chunks of decreasing size, at least ``DASK_SMALLEST_CHUNK``
    items, as tasks of ``client.map(..., pure=False)``: a task costs the scheduler, the client
    and the worker a few milliseconds, as much as an evaluation, so one task per item would
    waste half the cluster. An exception in ``fn`` fails that item's attempt only, and the item is retried as
    a chunk of its own, under a new key.

    A chunk task that fails as a whole (``KilledWorker`` after its worker died, a result that
    cannot be unpickled) does not say which item was to blame, so its items are sent again one
    per task, without charge; a one-item task that fails that way is charged (``KilledWorker``
    counts as ``"worker crashed"``). A chunk whose result was lost with its worker after it
    finished is sent again without charge.

    Timeouts are per evaluation: a watchdog timer on the worker tells the client, through a Dask
    event, when an item has run for ``timeout`` seconds. Dask cannot interrupt the thread that
    runs a task: a hung task keeps its worker thread busy for good, and Dask would run it again
    elsewhere if its worker died. So the backend cancels the task, then ends that worker process
    (``os._exit`` sent with ``client.run``, which the worker's event loop still answers) and
    waits until the scheduler has dropped it; the worker's nanny starts a fresh one, as after a
    crash. The hung item is charged; the rest of its chunk is sent again without charge. A
    worker started with ``--no-nanny`` is gone for good.

    The ``LocalCluster`` that this backend starts when ``scheduler`` is None has ``workers``
    worker processes with one thread each, no profiling thread, and a scheduler that sends a
    worker one queued task at a time and gives up on a task after the first worker death
    (``allowed-failures`` 0), so a crash costs one attempt, as with ``process``; no work
    stealing, and slower housekeeping ticks (``_QUIET_LOCAL_CLUSTER``). A one-item task
    that was waiting on a worker when that worker died is charged an attempt as well; with
    ``retries`` >= 1 it normally succeeds on its retry. An external cluster keeps its own
    settings: with Dask's defaults, a task may see three more workers die under it before it
    becomes a ``KilledWorker``.

    Args:
        scheduler: Address of a running scheduler (``"tcp://host:8786"``), or None to start a
            ``LocalCluster``.
        workers: Worker processes of the ``LocalCluster``; ignored with a scheduler.
        timeout: Seconds per evaluation, or None.
        retries: Extra attempts per failed item.
        initializer: Called once in each worker process, through a Dask worker plugin.

    Raises:
        ConfigError: If ``distributed`` is not installed or the scheduler cannot be reached.
    """

    name = "dask"

    def __init__(
        self,
        *,
        scheduler: str | None,
        workers: int,
        timeout: float | None,
        retries: int,
        initializer: Callable[[], None] | None,
    ) -> None:
        try:
            import dask
            import distributed
        except ImportError as exc:
            raise ConfigError(
                f"parallel backend 'dask': Dask distributed is not installed; {DASK_EXTRA}"
            ) from exc
        self._distributed = distributed
        self._timeout = timeout
        self._timeout_error = "" if timeout is None else _timeout_error(timeout)
        self._retries = retries
        self._cluster: distributed.LocalCluster | None = None
        if scheduler is None:
            local = {
                "distributed.scheduler.allowed-failures": 0,
                "distributed.scheduler.worker-saturation": 1.0,
                "distributed.worker.profile.enabled": False,
                **_QUIET_LOCAL_CLUSTER,
            }
            with dask.config.set(local):
                self._cluster = distributed.LocalCluster(
                    n_workers=workers, threads_per_worker=1, processes=True
                )
            self._client = distributed.Client(self._cluster)
        else:
            try:
                self._client = distributed.Client(scheduler)
            except (OSError, ValueError) as exc:
                raise ConfigError(
                    f"parallel backend scheduler: cannot reach {scheduler!r} ({_describe(exc)}); "
                    "start one with `dask scheduler` and pass the address it prints"
                ) from exc
        if initializer is not None:
            self._client.register_plugin(_initializer_plugin(distributed, initializer))
        self.workers = self._threads()
        self._topic = f"rem2d-mj-hung-{uuid.uuid4().hex}"
        self._hung: queue.SimpleQueue[tuple[str, int, str]] = queue.SimpleQueue()
        self._client.subscribe_topic(self._topic, self._on_hung)

    def _threads(self) -> int:
        return sum(self._client.nthreads().values())

    def _on_hung(self, event: tuple[float, dict[str, str | int]]) -> None:
        # Runs in the client's event-loop thread; a thread-safe queue hands the event over.
        msg = event[1]
        self._hung.put((str(msg["key"]), int(msg["index"]), str(msg["worker"])))

    def map(self, fn: Callable[[T], R], items: Sequence[T]) -> list[Outcome[R]]:
        """Evaluate ``items`` on the cluster; see :meth:`Backend.map`."""
        ledger: _Ledger[R] = _Ledger(self.name, len(items), self._retries)
        pending: dict[distributed.Future[_ChunkResults[R]], list[int]] = {}

        def submit(chunks: list[list[int]]) -> None:
            futures = self._client.map(
                _run_chunk_on_dask_worker,
                [[(index, items[index]) for index in chunk] for chunk in chunks],
                fn=fn,
                topic=self._topic,
                timeout=self._timeout,
                pure=False,
            )
            pending.update(zip(futures, chunks, strict=True))

        spared: set[str] = set()  # keys of tasks on workers ended because of another, hung task
        while not self._hung.empty():  # reports of earlier calls
            self._hung.get()
        submit(_chunked(list(range(len(items))), self._threads(), DASK_SMALLEST_CHUNK))
        while pending:
            try:
                self._distributed.wait(list(pending), timeout=POLL_INTERVAL_S, return_when="ALL_COMPLETED")
            except TimeoutError:
                pass
            again: list[list[int]] = []
            status = {future: future.status for future in pending}  # one snapshot: tasks finish meanwhile
            results, failures = self._fetch(
                [future for future, state in status.items() if state == "finished"]
            )
            failures.update(
                (future, self._failure(future, state))
                for future, state in status.items()
                if state in ("error", "cancelled")
            )
            for future, chunk_results in results.items():
                del pending[future]
                for index, is_ok, value in chunk_results:
                    if is_ok:
                        ledger.succeed(index, value)  # type: ignore[arg-type]  # is_ok means an R
                    elif ledger.fail(index, *value):  # type: ignore[misc]  # (reason, traceback)
                        again.append([index])
            for future, reason in failures.items():
                chunk = pending.pop(future)
                if future.key in spared:
                    again.append(chunk)
                elif len(chunk) > 1:
                    again.extend([index] for index in chunk)  # find out which item it was
                elif ledger.fail(chunk[0], *reason):
                    again.append(chunk)
            # A "lost" task finished, but its worker died before the result was fetched: no charge.
            again.extend(pending.pop(future) for future, state in status.items() if state == "lost")
            again.extend(self._end_hung(pending, ledger, spared))
            if again:
                submit(again)
        return ledger.outcomes()

    def _failure(self, future: distributed.Future[_ChunkResults[R]], state: str) -> tuple[str, str | None]:
        """The one-line reason a task ended in ``state`` "error" or "cancelled", and its traceback."""
        if state != "error":
            return f"task {state}", None
        exc = future.exception()
        return (CRASH_ERROR, None) if isinstance(exc, self._distributed.KilledWorker) else _raised(exc)

    def _fetch(
        self, finished: list[distributed.Future[_ChunkResults[R]]]
    ) -> tuple[
        dict[distributed.Future[_ChunkResults[R]], _ChunkResults[R]],
        dict[distributed.Future[_ChunkResults[R]], tuple[str, str | None]],
    ]:
        """Fetch the results of finished tasks, in one round trip when nothing goes wrong.

        Returns:
            The results fetched, and the tasks whose result cannot be fetched although they
            still count as finished (it fails to unpickle here), with the reason. A result lost
            with its worker is recomputed during the fetch; if that fails, the task's status
            changes and the next round deals with it.
        """
        try:
            return dict(zip(finished, self._client.gather(finished), strict=True)), {}
        except Exception:  # noqa: BLE001  # sorted out task by task below
            results = {}
            broken: dict[distributed.Future[_ChunkResults[R]], tuple[str, str | None]] = {}
            for future in finished:
                try:
                    results[future] = future.result()
                except Exception as exc:  # noqa: BLE001
                    if future.status == "finished":
                        broken[future] = _raised(exc)
            return results, broken

    def _end_hung(
        self,
        pending: dict[distributed.Future[_ChunkResults[R]], list[int]],
        ledger: _Ledger[R],
        spared: set[str],
    ) -> list[list[int]]:
        """Cancel the tasks whose watchdog fired and end their workers; return the chunks to send.

        The keys of the other tasks those workers held go into ``spared``: their failure is not
        their fault.
        """
        by_key = {future.key: future for future in pending}
        hung: dict[distributed.Future[_ChunkResults[R]], tuple[int, str]] = {}
        while not self._hung.empty():
            key, index, address = self._hung.get()
            if key in by_key:
                hung[by_key[key]] = (index, address)
        if not hung:
            return []
        # Cancel first: a task still alive when its worker dies would be run again elsewhere.
        self._client.cancel(list(hung))
        addresses = {address for _, address in hung.values()}
        spared.update(
            key for keys in self._client.processing(workers=sorted(addresses)).values() for key in keys
        )
        self._end_workers(addresses)
        again: list[list[int]] = []
        for future, (index, _) in hung.items():
            chunk = pending.pop(future)
            if ledger.fail(index, self._timeout_error):
                again.append([index])
            rest = [other for other in chunk if other != index]
            if rest:
                again.append(rest)
        return again

    def _end_workers(self, addresses: set[str]) -> None:
        """End the given worker processes and wait until the scheduler has dropped them.

        Waiting keeps the scheduler from handing a retry to a worker that is about to die.
        """
        self._client.run(_end_worker_process, workers=sorted(addresses), wait=False)
        deadline = time.monotonic() + WORKER_EXIT_WAIT_S
        while addresses & set(self._client.nthreads()) and time.monotonic() < deadline:
            time.sleep(POLL_INTERVAL_S)

    def close(self) -> None:
        """Disconnect from the scheduler and stop the ``LocalCluster`` this backend started."""
        self._client.unsubscribe_topic(self._topic)
        self._client.close()
        if self._cluster is not None:
            self._cluster.close()
