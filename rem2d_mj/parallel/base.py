"""What every evaluation backend shares: the outcome of an item, the backend protocol, failure lines.

A backend runs ``fn`` over a sequence of items and returns one :class:`Outcome` per item, in input
order (see :mod:`rem2d_mj.parallel`). The one-line reasons of failed attempts are written here, so
that every backend words them alike.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from traceback import format_exception
from types import TracebackType
from typing import Generic, Protocol, Self, TypeVar

POLL_INTERVAL_S = 0.1  # a map wakes up this often (or when all is done) to collect results and spot hangs
CRASH_ERROR = "worker crashed"

# One logger for the package, whichever module logs: its records keep the name they always had.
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


def _describe(exc: BaseException) -> str:
    """One line naming an exception: ``"ValueError: bad width"``."""
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def _timeout_error(timeout: float) -> str:
    return f"timeout after {timeout:g} s"


def _raised(exc: BaseException) -> tuple[str, str]:
    """A failed attempt's one-line reason and formatted traceback, for an exception ``fn`` raised."""
    return _describe(exc), "".join(format_exception(exc))
