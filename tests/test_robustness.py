"""Fault injection: one writer per run directory, kill -9 and resume, dying parents, buggy
evaluations, hostile inputs, unwritable outputs and a full disk.

Runs are tiny (the direct encoding, 4 individuals, 4 generations, serial unless the test is about
the process backend). Faults are injected into a forked child (``os.fork``), which patches the
library and kills itself with ``SIGKILL`` at the chosen point, so the parent sees exactly what a
``kill -9`` leaves. Linux-only checks (``/proc``, ``mount``) skip elsewhere.
"""

from __future__ import annotations

import contextlib
import gzip
import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
import traceback
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from rem2d_mj import atomic
from rem2d_mj.blueprint import Blueprint, Node
from rem2d_mj.cli import main
from rem2d_mj.config import RunConfig
from rem2d_mj.errors import StoreError
from rem2d_mj.evolution import EvaluationError, evolve, resume
from rem2d_mj.evolution import run as run_module
from rem2d_mj.modules import Disc, Rectangle, Site
from rem2d_mj.parallel import (
    MAX_WORKERS_PER_CORE,
    ProcessBackend,
    _forkserver_pid,
    capped_workers,
    make_backend,
    usable_cores,
)
from rem2d_mj.store import RunStore, read_checkpoint, saved_generations
from tests._parallel_helpers import exit_on_five, score

ARGS = ["--encoding", "direct", "--population", "4", "--generations", "4", "--seed", "3", "--quiet"]
LINUX = sys.platform.startswith("linux")


def small(**ea: Any) -> RunConfig:
    return RunConfig(encoding="direct", seed=3).replace(
        ea={"population": 4, "generations": 4, **ea}, evaluation={"backend": "serial"}
    )


def run_files(run: Path) -> dict[str, Any]:
    """Every file of a run, as bytes (``run.json`` without its creation time; no ``timing.csv``)."""
    out: dict[str, Any] = {}
    for path in sorted(run.rglob("*")):
        name = str(path.relative_to(run))
        if path.is_dir() or name in ("timing.csv", ".lock"):
            continue
        out[name] = path.read_bytes()
    info = json.loads(out.pop("run.json"))
    info.pop("created")
    out["run.json"] = info
    return out


def temporaries(run: Path) -> list[Path]:
    return [p for p in run.rglob(".*") if atomic.is_temporary(p.name)]


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The uninterrupted run that every interrupted one must equal, byte for byte."""
    run = tmp_path_factory.mktemp("reference") / "run"
    evolve(small(), run)
    return run


def in_child(target: Callable[[], None]) -> int:
    """Run ``target`` in a forked child; return its pid (the child always ends with ``os._exit``)."""
    pid = os.fork()
    if pid == 0:  # pragma: no cover - the child
        code = 1
        try:
            target()
            code = 0
        except BaseException:  # noqa: BLE001
            traceback.print_exc()
        finally:
            os._exit(code)
    return pid


def wait_child(pid: int) -> int:
    """The child's exit status, or minus the signal that killed it."""
    _, status = os.waitpid(pid, 0)
    return os.waitstatus_to_exitcode(status)


def kill_self() -> None:
    os.kill(os.getpid(), signal.SIGKILL)


# -- one writer per run directory ---------------------------------------------------------------
def test_a_live_run_refuses_resume_overwrite_and_a_second_evolve(
    tmp_path: Path, reference: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = tmp_path / "run"
    paused, go_on = os.pipe(), os.pipe()

    def paused_run() -> None:  # stops after generation 1's checkpoint until the parent says so
        real = RunStore.write_checkpoint

        def write_checkpoint(self: RunStore, state: dict[str, Any]) -> None:
            real(self, state)
            if state["generation"] == 1:
                os.write(paused[1], b"x")
                os.read(go_on[0], 1)

        RunStore.write_checkpoint = write_checkpoint  # type: ignore[method-assign]
        evolve(small(), run)

    pid = in_child(paused_run)
    os.close(paused[1])  # so that a child that dies early ends the read below instead of hanging it
    os.close(go_on[0])
    try:
        assert os.read(paused[0], 1) == b"x"
        before = run_files(run)
        assert main(["resume", str(run), "--quiet"]) == 2
        assert main(["evolve", *ARGS, "--backend", "serial", "--overwrite", "-o", str(run)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 2 and all(f"in use by process {pid}" in line for line in err), err
        with pytest.raises(StoreError, match=f"in use by process {pid}"):
            resume(run)
        assert run_files(run) == before  # nothing changed
    finally:
        with contextlib.suppress(BrokenPipeError):
            os.write(go_on[1], b"x")
        os.close(go_on[1])
        os.close(paused[0])
        status = wait_child(pid)
    assert status == 0
    assert run_files(run) == run_files(reference)  # every generation once


def test_two_evolves_started_together_into_one_directory(tmp_path: Path, reference: Path) -> None:
    run = tmp_path / "run"
    barrier = threading.Barrier(2)
    results: list[object] = []

    def start() -> None:
        barrier.wait()
        try:
            results.append(evolve(small(), run))
        except StoreError as exc:
            results.append(exc)

    threads = [threading.Thread(target=start) for _ in range(2)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    errors = [r for r in results if isinstance(r, StoreError)]
    assert len(errors) == 1, results
    assert f"in use by process {os.getpid()} (this one)" in str(errors[0])
    assert run_files(run) == run_files(reference)


def test_a_sweep_holds_its_directory(tmp_path: Path) -> None:
    from rem2d_mj.evolution.sweep import run_sweep
    from rem2d_mj.lock import DirectoryLock

    with DirectoryLock(tmp_path / "sweep"), pytest.raises(StoreError, match="in use by process"):
        run_sweep(small(), tmp_path / "sweep", rates=(0.1,), seeds=1)
    assert [p.name for p in (tmp_path / "sweep").iterdir()] == [".lock"]


# -- kill -9 at several points, then resume ----------------------------------------------------
def _kill_on_replace(name: str, nth: int) -> Callable[[], None]:
    """A fault: SIGKILL just before the ``nth`` atomic replace onto a file called ``name``."""

    def install() -> None:
        real, calls = os.replace, [0]

        def replace(src: Any, dst: Any, *args: Any, **kwargs: Any) -> None:
            if Path(dst).name == name:
                calls[0] += 1
                if calls[0] == nth:
                    kill_self()
            real(src, dst, *args, **kwargs)

        os.replace = replace  # type: ignore[assignment]

    return install


def _kill_mid_append(name: str, nth: int) -> Callable[[], None]:
    """A fault: write half of the ``nth`` line appended to ``name``, then SIGKILL (a torn line)."""

    def install() -> None:
        real, calls = RunStore._append, [0]

        def append(self: RunStore, file: str, text: str) -> None:
            if file == name:
                calls[0] += 1
                if calls[0] == nth:
                    real(self, file, text[: len(text) // 2])
                    kill_self()
            real(self, file, text)

        RunStore._append = append  # type: ignore[method-assign]

    return install


KILL_POINTS = {
    "creation, before run.json": _kill_on_replace("run.json", 1),
    "writing generation 2's population": _kill_on_replace("gen_000002.jsonl.gz", 1),
    "writing generation 2's checkpoint": _kill_on_replace("checkpoint.json", 3),
    "appending generation 2's elite": _kill_mid_append("elites.jsonl", 3),
}


@pytest.mark.parametrize("point", KILL_POINTS)
def test_kill_9_then_resume_gives_the_same_bytes(tmp_path: Path, reference: Path, point: str) -> None:
    run = tmp_path / "run"
    fault = KILL_POINTS[point]

    def killed_run() -> None:
        fault()
        evolve(small(), run)

    assert wait_child(in_child(killed_run)) == -signal.SIGKILL
    left = temporaries(run)
    if "writing" in point:
        assert left, "the kill left no temporary file to clean up"
        assert not [p for p in run.rglob("*.gz") if atomic.is_temporary(p.name)]  # no glob finds one
    if "population" in point:
        assert saved_generations(run) == [0, 1]
    if point.startswith("creation"):
        assert not (run / "run.json").exists() and (run / "config.toml").exists()
        shutil.copytree(run, tmp_path / "again")  # evolve replaces it, as resume completes it
        evolve(small(), tmp_path / "again")
        assert run_files(tmp_path / "again") == run_files(reference)
    assert main(["resume", str(run), "--quiet"]) == 0
    assert run_files(run) == run_files(reference)
    assert temporaries(run) == []


def test_population_files_are_gzipped_reproducibly(reference: Path) -> None:
    data = (reference / "population" / "gen_000000.jsonl.gz").read_bytes()
    assert data[3] & 0x08 == 0  # no file name in the header
    assert data[4:8] == b"\0\0\0\0"  # and no time
    assert gzip.decompress(data).startswith(b'{"generation": 0')


def test_resume_never_cuts_a_run_back(
    tmp_path: Path, reference: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = tmp_path / "run"
    shutil.copytree(reference, run)
    before = run_files(run)
    assert main(["resume", str(run), "--generations", "2", "--quiet"]) == 2
    assert "can only be extended" in capsys.readouterr().err
    assert run_files(run) == before
    assert main(["resume", str(run), "--generations", "4", "--quiet"]) == 0  # as many: nothing to do
    assert run_files(run) == before


# -- no orphans, no hangs ----------------------------------------------------------------------
def _descendants(pid: int) -> set[int]:
    children: dict[int, list[int]] = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                stat = Path(f"/proc/{entry}/stat").read_text()
            except OSError:
                continue
            children.setdefault(int(stat.rsplit(")", 1)[1].split()[1]), []).append(int(entry))
    found, todo = set(), [pid]
    while todo:
        kids = children.get(todo.pop(), [])
        found.update(kids)
        todo.extend(kids)
    return found


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def _start_run(run: Path) -> subprocess.Popen[bytes]:
    command = [sys.executable, "-m", "rem2d_mj.cli", "evolve", *ARGS, "--generations", "1000",
               "--backend", "process", "--workers", "2", "-o", str(run)]
    return subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE)


@pytest.mark.skipif(not LINUX, reason="walks /proc")
def test_a_dying_parent_leaves_no_worker_and_sigterm_keeps_the_run_resumable(tmp_path: Path) -> None:
    runs = {signal.SIGKILL: tmp_path / "killed", signal.SIGTERM: tmp_path / "terminated"}
    procs = {sig: _start_run(run) for sig, run in runs.items()}  # side by side: half the waiting
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and not all(
            (run / "checkpoint.json").exists() or procs[sig].poll() is not None for sig, run in runs.items()
        ):
            time.sleep(0.05)
        families = {sig: _descendants(proc.pid) for sig, proc in procs.items()}
        for sig, proc in procs.items():
            assert len(families[sig]) >= 3, "expected a forkserver, workers and a resource tracker"
            proc.send_signal(sig)
        # nothing holds the pipes
        errors = {sig: proc.communicate(timeout=30)[1] for sig, proc in procs.items()}
    finally:
        for proc in procs.values():
            proc.kill()
    assert procs[signal.SIGKILL].returncode == -signal.SIGKILL
    assert procs[signal.SIGTERM].returncode == 143
    assert errors[signal.SIGTERM].decode().strip().endswith("rem2d-mj evolve: terminated")
    family = families[signal.SIGKILL] | families[signal.SIGTERM]
    deadline = time.monotonic() + 5
    while any(_alive(p) for p in family) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not [p for p in family if _alive(p)]
    run = runs[signal.SIGTERM]  # its checkpoint is intact: it resumes to an uninterrupted run's bytes
    done = read_checkpoint(run)["generation"] + 1
    config = small(generations=done + 1).replace(evaluation={"backend": "process", "workers": 2})
    with make_backend("serial") as serial:  # the same results, whatever the backend
        evolve(config, tmp_path / "reference", backend=serial)
        resume(run, generations=done + 1, backend=serial)
    assert run_files(run) == run_files(tmp_path / "reference")


@pytest.mark.slow
@pytest.mark.skipif(not LINUX, reason="needs waitid and a forkserver")
def test_a_stopped_forkserver_and_a_crash_do_not_hang_the_pool() -> None:
    # the crash goes unnoticed while the forkserver is stopped (a worker's end reaches this process
    # through it) until the 1 s timeout; the shutdown that follows blocks until pool_wait
    backend = ProcessBackend(workers=2, timeout=1, retries=1, initializer=None, pool_wait=5)
    stopped = None
    try:
        assert backend.map(score, [1, 2])[0].value == score(1)
        stopped = _forkserver_pid()
        assert stopped is not None
        os.kill(stopped, signal.SIGSTOP)
        outcomes = backend.map(exit_on_five, list(range(8)))
        assert [o.error for o in outcomes] == [None] * 5 + ["worker crashed"] + [None] * 2
        assert [o.value for i, o in enumerate(outcomes) if i != 5] == [score(i) for i in range(8) if i != 5]
        assert _forkserver_pid() != stopped and not _alive(stopped)
    finally:
        backend.close()
        if stopped is not None and _alive(stopped):
            os.kill(stopped, signal.SIGKILL)


def test_far_too_many_workers_are_capped(caplog: pytest.LogCaptureFixture) -> None:
    cap = MAX_WORKERS_PER_CORE * usable_cores()
    assert capped_workers("process", 1000) == cap
    assert "1000 workers is far more than" in caplog.text
    assert capped_workers("process", 1) == 1 and capped_workers("process", None) == usable_cores()
    with make_backend("process", workers=1000) as backend:  # no process starts before a map
        assert backend.workers == cap


# -- bugs fail loudly --------------------------------------------------------------------------
def _buggy_on(calls: set[int]) -> Callable[[Any], Any]:
    """``evaluate_task`` that raises ``TypeError`` on the given (0-based) calls (a retry is a call)."""
    real, count = run_module.evaluate_task, [0]

    def evaluate_task(task: Any) -> Any:
        count[0] += 1
        if count[0] - 1 in calls:
            raise TypeError(f"a bug on call {count[0] - 1}")
        return real(task)

    return evaluate_task


def test_a_raising_evaluation_stops_the_run_with_its_traceback(
    tmp_path: Path, reference: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    run = tmp_path / "run"
    # call 9 is in generation 2 (4 per generation, fewer with cache hits); 10 is its retry
    monkeypatch.setattr(run_module, "evaluate_task", _buggy_on({9, 10}))
    with pytest.raises(EvaluationError) as raised:
        evolve(small(), run)
    message = str(raised.value)
    assert "TypeError: a bug on call 10" in message and "in evaluate_task" in message
    assert "tolerate_errors = 0" in message
    state = read_checkpoint(run)  # intact: the last committed generation
    assert state is not None and not state["finished"]
    assert f"stopped at generation {state['generation']}," in message
    monkeypatch.undo()
    resume(run)  # the bug fixed
    assert run_files(run) == run_files(reference)


def test_tolerated_errors_score_the_failure_fitness_until_the_limit(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # two evaluations and their retries
    monkeypatch.setattr(run_module, "evaluate_task", _buggy_on({3, 4, 9, 10}))
    evolve(small().replace(evaluation={"tolerate_errors": 2}), tmp_path / "two")
    assert read_checkpoint(tmp_path / "two")["evaluation_errors"] == 2
    monkeypatch.setattr(run_module, "evaluate_task", _buggy_on({3, 4, 9, 10}))
    with pytest.raises(EvaluationError, match=r"2 in this run, \[evaluation\] tolerate_errors = 1"):
        evolve(small().replace(evaluation={"tolerate_errors": 1}), tmp_path / "one")


def test_the_traceback_comes_back_from_a_worker_process(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from tests._fault_helpers import buggy_evaluate_task

    monkeypatch.setattr(run_module, "evaluate_task", buggy_evaluate_task)
    config = small().replace(evaluation={"backend": "process", "workers": 1, "retries": 0})
    with pytest.raises(EvaluationError, match=r"KeyError: 'fitness of \d+ modules'") as raised:
        evolve(config, tmp_path / "run")
    assert 'tests/_fault_helpers.py", line' in str(raised.value)  # a frame from the worker
    assert read_checkpoint(tmp_path / "run") is None


# -- bounded, hostile input --------------------------------------------------------------------
def _blueprint() -> dict[str, Any]:
    return Blueprint((Node(Rectangle(), template=0), Node(Disc(), parent=0, site=Site.LEFT))).to_dict()


def _chain(n: int) -> dict[str, Any]:
    data = _blueprint()
    node = data["nodes"][1]
    data["nodes"] = data["nodes"][:1] + [{**node, "parent": i, "site": "top"} for i in range(n - 1)]
    return data


def _with(**changes: Any) -> Callable[[], dict[str, Any]]:
    return lambda: {**_blueprint(), **changes}


CREATURE_FILES: dict[str, tuple[Callable[[Path], Path], str]] = {
    "/dev/zero": (lambda tmp: Path("/dev/zero"), "is a device"),
    "a directory": (lambda tmp: tmp, "is a directory"),
    "a FIFO": (lambda tmp: (os.mkfifo(tmp / "fifo"), tmp / "fifo")[1], "is a pipe"),
    "UTF-16": (lambda tmp: _write(tmp, json.dumps(_blueprint()).encode("utf-16")), "is UTF-16 text"),
    "Latin-1": (lambda tmp: _write(tmp, '{"format": "caf\xe9"}'.encode("latin-1")), "not UTF-8 text"),
    "nested 100,000 deep": (lambda tmp: _write(tmp, b"[" * 100_000), "nested too deeply"),
    "a 5,000-digit integer": (lambda tmp: _write(tmp, b'{"version": ' + b"9" * 5000 + b"}"), "5000 digits"),
    "over 1 MiB": (lambda tmp: _write(tmp, json.dumps(_blueprint()).encode() + b" " * (1 << 20)), "larger "
    "than"),
    "version true": (lambda tmp: _json(tmp, _with(version=True)()), "unsupported version True"),
    "version 1.0": (lambda tmp: _json(tmp, _with(version=1.0)()), "unsupported version 1.0"),
    "template true": (lambda tmp: _json(tmp, _template_true()), "nodes[0].template"),
    "limits past the caps": (
        lambda tmp: _json(tmp, {**_chain(5000), "limits": {"max_depth": 5000, "max_modules": 5000}}),
        "limits.max_depth: 5000 is above the hard cap of 32",
    ),
    "a 5,000-module chain": (
        lambda tmp: _json(tmp, {**_chain(5000), "limits": {"max_depth": 32, "max_modules": 64}}),
        "5000 modules exceed the limit of 64",
    ),
    "a huge number": (lambda tmp: _json(tmp, _huge_width()), "width: 1e+39 is outside [0.5, 1]"),
    "a genome past the caps": (
        lambda tmp: _json(tmp, {"format": "rem2d-mj/genome", "version": 1, "encoding": "direct",
                                "limits": {"max_depth": 8, "max_modules": 65}, "genome": {}}),
        "max_modules: 65 is above the hard cap of 64",
    ),
    "a genome of version true": (
        lambda tmp: _json(tmp, {"format": "rem2d-mj/genome", "version": 1, "encoding": "direct",
                                "genome": {"encoding": "direct", "version": True}}),
        "direct.version: unsupported version True; this reads 1",
    ),
}


def _write(tmp: Path, data: bytes) -> Path:
    (tmp / "creature.json").write_bytes(data)
    return tmp / "creature.json"


def _json(tmp: Path, data: dict[str, Any]) -> Path:
    return _write(tmp, json.dumps(data).encode())


def _template_true() -> dict[str, Any]:
    data = _blueprint()
    data["nodes"][0]["template"] = True
    return data


def _huge_width() -> dict[str, Any]:
    data = _blueprint()
    data["nodes"][0]["module"]["width"] = 10**39
    return data


def one_line_error(capsys: pytest.CaptureFixture[str]) -> str:
    captured = capsys.readouterr()
    err = captured.err.strip()
    assert err and "\n" not in err and "Traceback" not in err, captured.err
    return err


@pytest.mark.parametrize("case", CREATURE_FILES)
def test_hostile_creature_files_are_one_line_errors(
    tmp_path: Path, case: str, capsys: pytest.CaptureFixture[str]
) -> None:
    make, message = CREATURE_FILES[case]
    assert main(["evaluate", str(make(tmp_path))]) == 2
    assert message in one_line_error(capsys)


CONFIG_FILES = {
    "/dev/zero": (None, "is a device"),
    "UTF-16": ('encoding = "direct"\n'.encode("utf-16"), "is UTF-16 text"),
    "nested arrays": (b"a = " + b"[" * 100_000 + b"]" * 100_000, "nested too deeply"),
    "a 5,000-digit seed": (b"seed = " + b"9" * 5000, "5000 digits"),
    "a seed past 64 bits": (
        b'encoding = "direct"\nseed = 18446744073709551616', "seed: expected an int <= 2**64 - 1"
    ),
    "a negative seed": (b'encoding = "direct"\nseed = -1', "seed: expected an int >= 0"),
    "limits past the caps": (
        b'encoding = "direct"\n[limits]\nmax_modules = 100', "[limits] max_modules: 100 is above"
    ),
}


@pytest.mark.parametrize("case", CONFIG_FILES)
def test_hostile_run_files_are_one_line_errors_and_create_nothing(
    tmp_path: Path, case: str, capsys: pytest.CaptureFixture[str]
) -> None:
    text, message = CONFIG_FILES[case]
    path = Path("/dev/zero") if text is None else tmp_path / "run.toml"
    if text is not None:
        path.write_bytes(text)
    assert main(["evolve", "--config", str(path), "-o", str(tmp_path / "run")]) == 2
    assert message in one_line_error(capsys)
    assert not (tmp_path / "run").exists()


@pytest.fixture
def creature(tmp_path: Path) -> Path:
    path = tmp_path / "creature.json"
    path.write_text(json.dumps(_blueprint()))
    return path


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--video", "{tmp}/v.mp4", "--width", "0"], "video width: expected an even number of pixels >= 2"),
        (
            ["--video", "{tmp}/v.mp4", "--height", "-5"],
            "video height: expected an even number of pixels >= 2"
        ),
        (["--video", "{tmp}/v.mp4", "--width", "641"], "video width: expected an even number of pixels >= 2"),
        (["--terrain-seed", "-1"], "[terrain] seed: expected an int in [0, 2**64 - 1], got -1"),
        (["--mjcf", "{tmp}"], "is a directory"),
        (["--video", "/proc/rem2d-mj-test/v.mp4"], "cannot write"),
        (["--mesh", "{tmp}/creature.obj"], "unknown mesh format '.obj'"),
        (["--mjcf", "{tmp}/creature.json/x.xml"], "is not a directory"),
    ],
)
def test_bad_evaluate_options_fail_before_simulating(
    tmp_path: Path, creature: Path, args: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    if "/proc/" in " ".join(args) and not LINUX:
        pytest.skip("needs /proc")
    assert main(["evaluate", str(creature), *[a.format(tmp=tmp_path) for a in args]]) == 2
    assert message in one_line_error(capsys)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["creature.json"]


def test_other_bad_values_are_one_line_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["random", "--encoding", "direct", "--seed", "-1", "-o", str(tmp_path / "g.json")]) == 2
    assert "--seed: expected an int in [0, 2**64 - 1], got -1" in one_line_error(capsys)
    assert main(
        ["random", "--encoding", "direct", "--max-modules", "100", "-o", str(tmp_path / "g.json")]
    ) == 2
    assert "max_modules: 100 is above the hard cap of 64" in one_line_error(capsys)
    assert main(["evolve", *ARGS, "--seed", "-1", "--backend", "serial", "-o", str(tmp_path / "run")]) == 2
    assert "seed: expected an int >= 0" in one_line_error(capsys)
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda info: info.pop("config"), "run.json.config: missing or not an object"),
        (lambda info: info.update(version=True), "run.json.version: unsupported version True"),
        (lambda info: info.update(format="something else"), "run.json.format: expected 'rem2d-mj/run'"),
    ],
)
def test_a_damaged_run_json_is_a_one_line_error(
    tmp_path: Path, reference: Path, change: Callable[[dict[str, Any]], Any], message: str,
    capsys: pytest.CaptureFixture[str],
) -> None:
    run = tmp_path / "run"
    shutil.copytree(reference, run)
    info = json.loads((run / "run.json").read_text())
    change(info)
    (run / "run.json").write_text(json.dumps(info))
    assert main(["resume", str(run), "--quiet"]) == 2
    assert message in one_line_error(capsys)


# -- unwritable outputs ------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("output", "video", "message"),
    [
        ("/proc/rem2d-mj-test/run", None, "/proc/rem2d-mj-test/run: cannot write in /proc"),
        ("{tmp}/run", "/proc/rem2d-mj-test/best.mp4", "best.mp4: cannot write in /proc"),
        ("{tmp}/file/run", None, "is not a directory"),
        ("{tmp}/run", "{tmp}", "is a directory"),
    ],
)
def test_unwritable_outputs_are_refused_before_the_run(
    tmp_path: Path, output: str, video: str | None, message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    if not LINUX and "/proc/" in f"{output} {video}":
        pytest.skip("needs /proc")
    (tmp_path / "file").write_text("")
    args = ["evolve", *ARGS, "--backend", "serial", "-o", output.format(tmp=tmp_path)]
    if video is not None:
        args += ["--video", video.format(tmp=tmp_path)]
    assert main(args) == 2
    assert message in one_line_error(capsys)
    assert not (tmp_path / "run").exists()


def test_an_unreachable_scheduler_creates_nothing(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    dask = pytest.importorskip("dask")
    pytest.importorskip("distributed")
    with dask.config.set({"distributed.comm.timeouts.connect": "1s"}):
        assert main(["evolve", *ARGS, "--scheduler", "tcp://127.0.0.1:9", "-o", str(tmp_path / "run")]) == 2
    assert "cannot reach 'tcp://127.0.0.1:9'" in one_line_error(capsys)
    assert not (tmp_path / "run").exists()


@pytest.fixture
def small_disk(tmp_path: Path) -> Iterator[Path]:
    """A 96 KiB tmpfs (root on Linux only): a run of ``ARGS`` fills it in its first generation."""
    if not LINUX or os.geteuid() != 0:
        pytest.skip("mounting a tmpfs needs root on Linux")
    disk = tmp_path / "disk"
    disk.mkdir()
    mounted = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=96k", "tmpfs", str(disk)], capture_output=True
    )
    if mounted.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here ({mounted.stderr.decode().strip()})")
    try:
        yield disk
    finally:
        subprocess.run(["umount", "-l", str(disk)], check=False)


def _remount(disk: Path, options: str) -> None:
    subprocess.run(["mount", "-o", f"remount,{options}", str(disk)], check=True)


def test_a_full_disk_is_a_one_line_error_and_the_run_resumes(
    small_disk: Path, reference: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = small_disk / "run"
    assert main(["evolve", *ARGS, "--backend", "serial", "-o", str(run)]) == 2
    assert "No space left on device" in one_line_error(capsys)
    _remount(small_disk, "size=16m")
    assert main(["resume", str(run), "--quiet"]) == 0
    assert run_files(run) == run_files(reference)
    _remount(small_disk, "ro")
    assert main(["evolve", *ARGS, "--backend", "serial", "-o", str(small_disk / "other")]) == 2
    assert "Read-only file system" in one_line_error(capsys)
    assert main(["resume", str(run), "--quiet"]) == 2
    assert "Read-only file system" in one_line_error(capsys)
