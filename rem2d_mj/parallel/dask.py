"""The ``dask`` backend: evaluations on a Dask distributed cluster, yours or a ``LocalCluster``."""

from __future__ import annotations

import os
import queue
import threading
import time
import uuid
from collections.abc import Callable, Sequence
from types import ModuleType
from typing import TYPE_CHECKING

from rem2d_mj.errors import ConfigError
from rem2d_mj.parallel.base import (
    CRASH_ERROR,
    POLL_INTERVAL_S,
    Backend,
    Outcome,
    R,
    T,
    _describe,
    _raised,
    _timeout_error,
)
from rem2d_mj.parallel.chunking import _chunked, _ChunkResults, _evaluate
from rem2d_mj.parallel.ledger import _Ledger

if TYPE_CHECKING:
    import distributed

DASK_SMALLEST_CHUNK = 8  # items: a Dask task costs ~10 ms of round trips on a loaded machine
WORKER_EXIT_WAIT_S = 10.0  # how long the Dask backend waits for the scheduler to drop an ended worker
DASK_EXTRA = "pip install 'rem2d-mj[dask]'"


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
