"""Evaluation functions for tests/test_parallel.py, which worker processes import by name.

They live apart from the test module so that a fresh worker imports only this small module,
not pytest: the crash and hang tests replace the pool several times.
"""

from __future__ import annotations

import math
import os
import time
from pathlib import Path

ENV_FLAG = "REM2D_MJ_PARALLEL_TEST"


def score(x: int) -> float:
    """A deterministic float that pickling must carry over bit for bit."""
    return math.fsum(math.sin(x * k + 0.1) / (k + 1) for k in range(200))


def fail_on_three(x: int) -> float:
    """Raise for item 3."""
    if x == 3:
        raise ValueError(f"bad item {x}")
    return score(x)


def exit_on_five(x: int) -> float:
    """Kill the worker process on item 5."""
    time.sleep(0.02)  # keeps both workers busy, so the crash has company
    if x == 5:
        os._exit(1)
    return score(x)


def hang_on_two(x: int) -> float:
    """Sleep far longer than any test's timeout on item 2."""
    if x == 2:
        time.sleep(100)
    return score(x)


def fail_first_time(task: tuple[str, int]) -> float:
    """Raise on the first call for this marker file, succeed afterwards."""
    marker, x = task
    if not os.path.exists(marker):
        Path(marker).touch()
        raise RuntimeError("first attempt")
    return score(x)


def crash_first_time(task: tuple[str, int]) -> float:
    """Kill the worker process on the first call for this marker file, succeed afterwards."""
    marker, x = task
    if not os.path.exists(marker):
        Path(marker).touch()
        os._exit(1)
    return score(x)


def set_env_flag() -> None:
    """An initializer that marks the process it ran in."""
    os.environ[ENV_FLAG] = f"initialized in {os.getpid()}"


def read_env_flag(x: int) -> str | None:
    """The mark left by :func:`set_env_flag`, or None."""
    return os.environ.get(ENV_FLAG)


def failing_initializer() -> None:
    """An initializer that always raises, so that every worker dies at start."""
    raise RuntimeError("initializer failed")
