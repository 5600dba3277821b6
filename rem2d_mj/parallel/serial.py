"""The ``serial`` backend: every evaluation in this process, one after the other."""

from __future__ import annotations

import signal
import threading
from collections.abc import Callable, Sequence
from types import FrameType

from rem2d_mj.parallel.base import Backend, Outcome, R, T, _raised, _timeout_error, logger
from rem2d_mj.parallel.ledger import _Ledger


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
