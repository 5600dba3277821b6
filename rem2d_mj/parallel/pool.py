"""The worker processes of the ``process`` backend and the pool that holds them.

The functions a worker runs (its initializer and :func:`_run_chunk`) live here, and so does
:class:`_WorkerPool`: a process pool, the queue on which its workers report each item they start,
the pipe that ends them with their parent, and deadlines on every blocking pool operation.
"""

from __future__ import annotations

import contextlib
import ctypes
import multiprocessing
import os
import signal
import sys
import threading
from collections.abc import Callable, Iterator
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from multiprocessing.connection import Connection
from multiprocessing.queues import SimpleQueue

from rem2d_mj.parallel.base import R, T, logger
from rem2d_mj.parallel.chunking import _ChunkResults, _evaluate

POOL_WAIT_S = 60.0  # s a pool operation (starting a worker, a shutdown) may block before the pool is killed
PR_SET_PDEATHSIG = 1  # Linux prctl option: a signal for this process when its parent dies
STARTED = -1  # the "item" of a worker's first report: it has started (with its pid)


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
