"""The evolution loop: short runs per encoding, determinism, kill-and-resume, bad input."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from rem2d_mj.cli import main
from rem2d_mj.config import RunConfig
from rem2d_mj.encodings import ENCODING_NAMES
from rem2d_mj.errors import StoreError
from rem2d_mj.evolution import evolve, resolve_rates, resume
from rem2d_mj.store import read_csv, read_elites, read_population, saved_generations


def small(encoding: str = "direct", **ea) -> RunConfig:
    return RunConfig(encoding=encoding, seed=3).replace(
        ea={"population": 8, "generations": 4, **ea}, evaluation={"backend": "serial"}
    )


def outputs(run: Path) -> dict:
    """Everything a run's results consist of (timing excluded: it is not deterministic)."""
    state = json.loads((run / "checkpoint.json").read_text())
    return {
        "log": (run / "log.csv").read_text(),
        "elites": read_elites(run),
        "populations": [read_population(run, g) for g in saved_generations(run)],
        "checkpoint": state,
        "best": json.loads((run / "best.json").read_text()),
    }


@pytest.mark.parametrize("encoding", ENCODING_NAMES)
def test_short_run_per_encoding_with_elitism_never_loses_the_best(tmp_path: Path, encoding: str) -> None:
    summary = evolve(small(encoding, elitism=1, generations=5), tmp_path / "run")
    log = read_csv(tmp_path / "run" / "log.csv")
    assert [r["generation"] for r in log] == [0, 1, 2, 3, 4]
    assert [r["evaluations"] for r in log] == [8, 15, 22, 29, 36]  # elites are not re-evaluated
    best = [r["fitness_max"] for r in log]
    assert all(b >= a for a, b in zip(best, best[1:], strict=False))  # elitism keeps the best
    assert summary.best_fitness == log[-1]["best_so_far"] == max(best)
    assert all(r["ted_mean"] >= 0 for r in log)
    assert len(read_population(tmp_path / "run", 4)) == 8
    assert (tmp_path / "run" / "best.xml").read_text().startswith("<mujoco")


def test_table1_presets() -> None:
    assert (
        resolve_rates(small("direct")).controller, resolve_rates(small("direct")).morphology
    ) == (0.32, 0.16)
    assert resolve_rates(small("ce", controller_rate=0.5)).controller == 0.5


def test_same_seed_same_results_and_other_seed_differs(tmp_path: Path) -> None:
    evolve(small("lsystem"), tmp_path / "a")
    evolve(small("lsystem"), tmp_path / "b")
    assert outputs(tmp_path / "a") == outputs(tmp_path / "b")
    evolve(small("lsystem").replace(seed=4), tmp_path / "c")
    assert outputs(tmp_path / "a")["log"] != outputs(tmp_path / "c")["log"]


def test_plus_selection_keeps_the_best(tmp_path: Path) -> None:
    evolve(small("direct", plus_selection=True), tmp_path / "run")
    best = [r["fitness_max"] for r in read_csv(tmp_path / "run" / "log.csv")]
    assert best == sorted(best)


def test_cache_never_changes_results(tmp_path: Path) -> None:
    # the L-System with low rates makes identical offspring often: the cache must not change a thing
    cfg = small("lsystem", controller_rate=0.05, morphology_rate=0.05, generations=5)
    with_cache = evolve(cfg, tmp_path / "on")
    without = evolve(cfg.replace(ea={"cache": False}), tmp_path / "off")
    assert with_cache.cache_hits > 0 and without.cache_hits == 0
    assert outputs(tmp_path / "on") == outputs(tmp_path / "off")


def test_resume_continues_to_the_same_results(tmp_path: Path) -> None:
    evolve(small("cppn", generations=6), tmp_path / "full")
    evolve(small("cppn", generations=3), tmp_path / "part")
    resume(tmp_path / "part", generations=6)
    assert outputs(tmp_path / "full") == outputs(tmp_path / "part")


def test_kill_9_mid_run_then_resume_equals_uninterrupted(tmp_path: Path) -> None:
    args = ["evolve", "--encoding", "direct", "--population", "10", "--generations", "12", "--seed", "5",
            "--backend", "serial", "--quiet"]
    assert main([*args, "-o", str(tmp_path / "full")]) == 0
    run = tmp_path / "killed"
    proc = subprocess.Popen([sys.executable, "-m", "rem2d_mj.cli", *args, "-o", str(run)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while time.time() < deadline:
        try:
            if json.loads((run / "checkpoint.json").read_text())["generation"] >= 3:
                break
        except (FileNotFoundError, json.JSONDecodeError, KeyError):
            pass
        time.sleep(0.01)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    state = json.loads((run / "checkpoint.json").read_text())
    assert not state["finished"], "the run ended before it could be killed"
    assert main(["resume", str(run), "--quiet"]) == 0
    assert outputs(run) == outputs(tmp_path / "full")


def test_refuses_to_overwrite_and_bad_input_writes_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    evolve(small(generations=1), tmp_path / "run")
    with pytest.raises(StoreError, match="not empty"):
        evolve(small(generations=1), tmp_path / "run")
    assert main(["evolve", "--encoding", "direct", "--generations", "1", "--population", "4",
                 "--backend", "serial", "--quiet", "-o", str(tmp_path / "run")]) == 2
    assert "resume" in capsys.readouterr().err
    bad = tmp_path / "bad.toml"
    bad.write_text('encoding = "direct"\n[ea]\npopulaton = 5\n')
    assert main(["evolve", "--config", str(bad), "-o", str(tmp_path / "new")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "did you mean 'population'" in err
    assert not (tmp_path / "new").exists()
    assert main(["evolve", "--encoding", "direct", "--population", "1", "-o", str(tmp_path / "new")]) == 2
    assert "population" in capsys.readouterr().err
    assert not (tmp_path / "new").exists()
    assert main(["resume", str(tmp_path / "nothing")]) == 2
    assert "not a run directory" in capsys.readouterr().err


def test_hybrid_run_switches_to_direct_and_resumes_identically(tmp_path: Path) -> None:
    cfg = small("lsystem", generations=6, switch_to_direct=3)
    evolve(cfg, tmp_path / "full")
    encodings = [
        read_population(tmp_path / "full", g)[0]["encoding"] for g in saved_generations(tmp_path / "full")
    ]
    assert encodings == ["lsystem"] * 3 + ["direct"] * 3
    # the switch keeps the creatures: generation 3's parents' blueprints are still reachable
    assert read_population(tmp_path / "full", 3)[0]["genome"]["encoding"] == "direct"
    evolve(cfg.replace(ea={"generations": 4}), tmp_path / "part")
    resume(tmp_path / "part", generations=6)
    assert outputs(tmp_path / "full") == outputs(tmp_path / "part")
