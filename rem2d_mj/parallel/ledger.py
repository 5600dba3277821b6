"""The ledger of one map call: attempts per item, retries, and each item's final outcome."""

from __future__ import annotations

from typing import Generic

from rem2d_mj.parallel.base import Outcome, R, logger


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
