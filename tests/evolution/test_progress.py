"""A run's progress: a bar on a terminal only, plain lines in logs, nothing before the run starts."""

from __future__ import annotations

import io
from pathlib import Path

import pytest

from rem2d_mj.cli import main
from rem2d_mj.evolution._progress import LINE_EVERY, Progress


class Terminal(io.StringIO):
    """A text stream that says it is a terminal."""

    def isatty(self) -> bool:
        return True


def row(generation: int) -> dict[str, float]:
    return {"generation": generation, "best_so_far": 7.25, "fitness_mean": 5.5, "wall_seconds": 0.5,
            "simulated": 40, "cache_hits": 10}


def test_a_log_gets_a_plain_line_every_few_generations() -> None:
    log = io.StringIO()
    progress = Progress(25, stream=log)
    for g in range(25):
        progress(row(g))
    progress.close()
    lines = log.getvalue().splitlines()
    assert lines == [
        f"generation {k}/25: best 7.25, mean 5.50, evals_s 100" for k in (LINE_EVERY, 2 * LINE_EVERY, 25)
    ]
    assert "\r" not in log.getvalue()


def test_a_terminal_gets_the_bar_once_the_first_generation_is_done() -> None:
    terminal = Terminal()
    progress = Progress(5, stream=terminal)
    assert terminal.getvalue() == ""  # nothing before the run has started
    progress(row(0))
    progress.close()
    assert "\r" in terminal.getvalue() and "1/5" in terminal.getvalue()


def test_input_errors_show_no_progress(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "x").write_text("not a run")
    terminal = Terminal()
    monkeypatch.setattr("sys.stderr", terminal)
    args = [
        "evolve", "--encoding", "direct", "--generations", "2", "--population", "4", "--backend", "serial"
    ]
    assert main([*args, "-o", str(tmp_path / "run")]) == 2
    assert terminal.getvalue().count("\n") == 1 and "not empty" in terminal.getvalue()


def test_cli_run_logs_plain_lines_off_a_terminal_and_q_hides_them(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = [
        "evolve", "--encoding", "direct", "--generations", "3", "--population", "3", "--backend", "serial"
    ]
    assert main([*args, "-o", str(tmp_path / "a")]) == 0
    err = capsys.readouterr().err
    # the last only
    assert err.startswith("generation 3/3: best ") and err.count("\n") == 1 and "\r" not in err
    assert main([*args, "-q", "-o", str(tmp_path / "b")]) == 0
    assert capsys.readouterr().err == ""
