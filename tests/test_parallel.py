"""Tests for rem2d_mj.parallel: order, determinism and failure handling of every backend.

Worker processes unpickle the evaluation functions by module name, so they live in
``tests._parallel_helpers``, which imports nothing heavy (a fresh worker does not import pytest).
Workers find the ``tests`` package because pytest puts the project root on ``sys.path`` and
multiprocessing (and Dask's nanny) hand ``sys.path`` on to the processes they start.
"""

from __future__ import annotations

import logging
import pickle
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from rem2d_mj.errors import ConfigError
from rem2d_mj.parallel import Backend, Outcome, make_backend
from rem2d_mj.parallel.process import QUIET_TRACKER
from tests._parallel_helpers import (
    ENV_FLAG,
    crash_first_time,
    exit_on_five,
    fail_first_time,
    fail_on_three,
    failing_initializer,
    hang_on_two,
    read_env_flag,
    score,
    set_env_flag,
)

LOCAL_KINDS = ("serial", "process")


def _expected(items: list[int]) -> list[float]:
    return [score(x) for x in items]


def _assert_clean(outcomes: list[Outcome[float]], items: list[int], skip: tuple[int, ...] = ()) -> None:
    for outcome, x in zip(outcomes, items, strict=True):
        if x not in skip:
            assert outcome == Outcome(value=score(x), error=None, attempts=1, retried=False), x


def _assert_raised_bad_item_3(outcome: Outcome[float], attempts: int) -> None:
    """The outcome of ``fail_on_three(3)``: its one-line error and the traceback from where it ran."""
    assert (outcome.value, outcome.error, outcome.attempts) == (None, "ValueError: bad item 3", attempts)
    assert outcome.retried == (attempts > 1)
    assert outcome.traceback is not None and "in fail_on_three" in outcome.traceback
    assert outcome.traceback.rstrip().endswith("ValueError: bad item 3")


@pytest.fixture(scope="module")
def shared() -> Iterator[dict[str, Backend]]:
    """A serial and a two-process backend with the default timeout and retries."""
    with make_backend("serial") as serial, make_backend("process", workers=2) as process:
        yield {"serial": serial, "process": process}


@pytest.fixture(scope="module")
def dask_backend() -> Iterator[Backend]:
    pytest.importorskip("distributed")
    with make_backend("dask", workers=2, timeout=60, initializer=set_env_flag) as backend:
        yield backend


@pytest.mark.parametrize("kind", LOCAL_KINDS)
def test_map_returns_serial_values_in_input_order(kind: str, shared: dict[str, Backend]) -> None:
    items = list(range(40))[::-1]
    outcomes = shared[kind].map(score, items)
    assert [o.value for o in outcomes] == _expected(items)
    _assert_clean(outcomes, items)
    assert shared[kind].map(score, []) == []


@pytest.mark.parametrize("workers", [1, 3])
def test_process_values_do_not_depend_on_the_worker_count(workers: int, shared: dict[str, Backend]) -> None:
    items = list(range(25))
    with make_backend("process", workers=workers) as backend:
        assert backend.map(score, items) == shared["serial"].map(score, items)


@pytest.mark.parametrize("kind", LOCAL_KINDS)
def test_exception_is_retried_once_then_reported(
    kind: str, shared: dict[str, Backend], caplog: pytest.LogCaptureFixture
) -> None:
    items = list(range(8))
    with caplog.at_level(logging.WARNING, logger="rem2d_mj.parallel"):
        outcomes = shared[kind].map(fail_on_three, items)
    _assert_raised_bad_item_3(outcomes[3], attempts=2)
    _assert_clean(outcomes, items, skip=(3,))
    assert "retrying item 3 after ValueError: bad item 3" in caplog.text


@pytest.mark.parametrize("kind", LOCAL_KINDS)
def test_without_retries_a_failure_is_final(kind: str) -> None:
    with make_backend(kind, workers=2, retries=0) as backend:
        outcomes = backend.map(fail_on_three, [2, 3])
    _assert_raised_bad_item_3(outcomes[1], attempts=1)
    assert outcomes[0].is_ok


@pytest.mark.parametrize("kind", LOCAL_KINDS)
def test_failure_on_first_attempt_succeeds_on_retry(
    kind: str, shared: dict[str, Backend], tmp_path: Path
) -> None:
    outcomes = shared[kind].map(fail_first_time, [(str(tmp_path / "marker"), 7)])
    assert outcomes == [Outcome(value=score(7), error=None, attempts=2, retried=True)]


@pytest.mark.parametrize("kind", LOCAL_KINDS)
def test_initializer_runs_where_evaluations_run(kind: str, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(ENV_FLAG, raising=False)
    with make_backend(kind, workers=2, initializer=set_env_flag) as backend:
        flags = [o.value for o in backend.map(read_env_flag, list(range(4)))]
    assert all(flag is not None and flag.startswith("initialized") for flag in flags)


def test_serial_timeout_interrupts_a_hung_evaluation() -> None:
    items = list(range(4))
    start = time.monotonic()
    with make_backend("serial", timeout=0.5, retries=0) as backend:
        outcomes = backend.map(hang_on_two, items)
    assert time.monotonic() - start < 30  # far below the 100 s the evaluation would sleep
    assert outcomes[2] == Outcome(value=None, error="timeout after 0.5 s", attempts=1, retried=False)
    _assert_clean(outcomes, items, skip=(2,))


def test_process_crash_fails_only_its_item_and_the_pool_recovers(shared: dict[str, Backend]) -> None:
    items = list(range(12))
    outcomes = shared["process"].map(exit_on_five, items)
    assert outcomes[5] == Outcome(value=None, error="worker crashed", attempts=2, retried=True)
    _assert_clean(outcomes, items, skip=(5,))
    again = list(range(6))
    _assert_clean(shared["process"].map(score, again), again)


def test_process_crash_on_first_attempt_succeeds_on_retry(shared: dict[str, Backend], tmp_path: Path) -> None:
    outcomes = shared["process"].map(crash_first_time, [(str(tmp_path / "marker"), 1)])
    assert outcomes == [Outcome(value=score(1), error=None, attempts=2, retried=True)]


def test_process_hang_times_out_and_the_others_finish() -> None:
    items = list(range(6))
    start = time.monotonic()
    with make_backend("process", workers=2, timeout=1) as backend:
        outcomes = backend.map(hang_on_two, items)
        assert time.monotonic() - start < 30  # two 1 s timeouts, not the 100 s sleep
        assert outcomes[2] == Outcome(value=None, error="timeout after 1 s", attempts=2, retried=True)
        _assert_clean(outcomes, items, skip=(2,))
        _assert_clean(backend.map(score, items), items)


def test_process_reports_workers_that_die_before_evaluating() -> None:
    backend = make_backend("process", workers=2, initializer=failing_initializer)
    with backend, pytest.raises(RuntimeError, match="check the initializer"):
        backend.map(score, list(range(4)))


def test_process_rejects_an_unpicklable_function_up_front() -> None:
    with make_backend("process", workers=1) as backend, pytest.raises((pickle.PicklingError, AttributeError)):
        backend.map(lambda x: x, [1])


def test_dask_matches_serial(dask_backend: Backend) -> None:
    items = list(range(30))[::-1]
    outcomes = dask_backend.map(score, items)
    assert [o.value for o in outcomes] == _expected(items)
    _assert_clean(outcomes, items)
    assert dask_backend.workers == 2


def test_dask_exception_is_retried_once(dask_backend: Backend) -> None:
    items = list(range(6))
    outcomes = dask_backend.map(fail_on_three, items)
    _assert_raised_bad_item_3(outcomes[3], attempts=2)
    _assert_clean(outcomes, items, skip=(3,))


def test_dask_failure_on_first_attempt_succeeds_on_retry(dask_backend: Backend, tmp_path: Path) -> None:
    outcomes = dask_backend.map(fail_first_time, [(str(tmp_path / "marker"), 4)])
    assert outcomes == [Outcome(value=score(4), error=None, attempts=2, retried=True)]


def test_dask_initializer_runs_on_every_worker(dask_backend: Backend) -> None:
    flags = [o.value for o in dask_backend.map(read_env_flag, list(range(4)))]
    assert all(flag is not None and flag.startswith("initialized") for flag in flags)


@pytest.mark.slow
def test_dask_crash_fails_only_its_item(dask_backend: Backend) -> None:
    items = list(range(12))
    outcomes = dask_backend.map(exit_on_five, items)
    assert outcomes[5] == Outcome(value=None, error="worker crashed", attempts=2, retried=True)
    _assert_clean(outcomes, items, skip=(5,))


@pytest.mark.slow
@pytest.mark.filterwarnings("ignore:Port 8787 is already in use")  # a second LocalCluster's dashboard
def test_dask_hang_times_out_and_the_others_finish() -> None:
    pytest.importorskip("distributed")
    items = list(range(12))
    with make_backend("dask", workers=2, timeout=1) as backend:
        outcomes = backend.map(hang_on_two, items)
        assert outcomes[2] == Outcome(value=None, error="timeout after 1 s", attempts=2, retried=True)
        _assert_clean(outcomes, items, skip=(2,))
        _assert_clean(backend.map(score, items), items)


def test_unknown_backend_suggests_the_closest_name() -> None:
    with pytest.raises(ConfigError, match="unknown backend 'proces'; did you mean 'process'"):
        make_backend("proces")


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"workers": 0}, "workers: expected an int >= 1"),
        ({"timeout": 0}, "timeout: expected seconds > 0"),
        ({"retries": -1}, "retries: expected an int >= 0"),
        ({"scheduler": "tcp://127.0.0.1:8786"}, "only the 'dask' backend takes an address"),
    ],
)
def test_invalid_arguments_raise_config_error(kwargs: dict[str, object], message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        make_backend("process", **kwargs)  # type: ignore[arg-type]


def test_dask_missing_names_the_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "distributed", None)  # makes `import distributed` fail
    with pytest.raises(ConfigError, match=r"pip install 'rem2d-mj\[dask\]'"):
        make_backend("dask")


def test_outcome_rejects_inconsistent_attempts() -> None:
    with pytest.raises(ValueError, match="inconsistent"):
        Outcome(value=None, error="x", attempts=2, retried=False)


@pytest.mark.parametrize(
    "n, workers, smallest", [(100, 2, 1), (100, 2, 8), (7, 4, 1), (1, 8, 1), (0, 2, 1), (250, 16, 3)]
)
def test_chunks_cover_the_items_in_order_and_shrink(n: int, workers: int, smallest: int) -> None:
    from rem2d_mj.parallel import _chunked

    chunks = _chunked(list(range(n)), workers, smallest)
    assert [i for chunk in chunks for i in chunk] == list(range(n))
    sizes = [len(c) for c in chunks]
    assert sizes == sorted(sizes, reverse=True) or sizes[:-1] == sorted(sizes[:-1], reverse=True)
    assert all(s >= smallest for s in sizes[:-1])
    if n >= 2 * workers * 4:
        assert sizes[0] > sizes[-1]  # big first, small last


@pytest.mark.parametrize(
    "name",
    ["_init_worker", "_run_chunk", "_run_chunk_on_dask_worker", "_end_worker_process", "_initializer_plugin"]
)
def test_worker_side_functions_pickle_by_name_under_their_former_name_too(name: str) -> None:
    import rem2d_mj.parallel

    fn = getattr(rem2d_mj.parallel, name)
    assert pickle.loads(pickle.dumps(fn)) is fn  # by its module in the package
    # as pickled when parallel.py was one module
    assert pickle.loads(f"crem2d_mj.parallel\n{name}\n.".encode()) is fn


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_the_resource_tracker_starts_quiet_about_semaphores_an_interrupt_left() -> None:
    # a SIGTERM between a semaphore's unlink and its unregistering made the tracker warn after
    # "rem2d-mj evolve: terminated"; the process backend starts it with that warning ignored
    code = (
        "from multiprocessing import resource_tracker\n"
        "from rem2d_mj.parallel import make_backend\n"
        "with make_backend('process', workers=1) as backend:\n"
        "    assert [o.value for o in backend.map(abs, [-1])] == [1]\n"
        "    print(open(f'/proc/{resource_tracker._resource_tracker._pid}/cmdline').read())\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert "-W" + QUIET_TRACKER in out.split("\0")
