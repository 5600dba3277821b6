"""The ``process`` backend: a pool of local worker processes, kept alive between map calls."""

from __future__ import annotations

import multiprocessing
import pickle
import sys
import time
from collections import deque
from collections.abc import Callable, Sequence
from concurrent.futures import ALL_COMPLETED, Future, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from typing import Generic

from rem2d_mj.parallel.base import (
    CRASH_ERROR,
    POLL_INTERVAL_S,
    Backend,
    Outcome,
    R,
    T,
    _raised,
    _timeout_error,
    logger,
)
from rem2d_mj.parallel.chunking import _chunked, _ChunkResults
from rem2d_mj.parallel.ledger import _Ledger
from rem2d_mj.parallel.pool import POOL_WAIT_S, _WorkerPool

MAX_UNATTRIBUTED_BREAKS = 3  # pool deaths in a row with no evaluation running before giving up
FORKSERVER_PRELOAD = "rem2d_mj.parallel"  # the package the forkserver imports once for every worker
# The resource tracker (a process that multiprocessing starts with this interpreter's -W options)
# warns when it exits about a semaphore it was told of and finds already gone: what an interrupt
# (SIGTERM, Ctrl-C) between a semaphore's unlink and its unregistering leaves. After an orderly
# stop that is no leak, and its warning would follow the command's one-line message.
QUIET_TRACKER = "ignore:resource_tracker:UserWarning"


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
    forkserver's preload list to this package; that takes effect only if this process's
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
        if QUIET_TRACKER not in sys.warnoptions:  # before the tracker starts (with the first pool)
            sys.warnoptions.append(QUIET_TRACKER)
        self._context = multiprocessing.get_context("forkserver")
        self._context.set_forkserver_preload([FORKSERVER_PRELOAD])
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
