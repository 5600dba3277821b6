"""The mutation-rate sweep: one evaluation backend for all its cells, finished cells skipped."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from rem2d_mj.config import RunConfig
from rem2d_mj.evolution import driver, run_sweep
from rem2d_mj.parallel import Backend, make_backend
from rem2d_mj.store import read_checkpoint

RATES = (0.1, 0.5)  # 2 x 2 grid cells
SEEDS = 2  # runs per cell: 8 runs in all


def small() -> RunConfig:
    return RunConfig(encoding="direct", seed=3).replace(
        ea={"population": 4, "generations": 2}, evaluation={"backend": "serial"},
        simulation={"max_steps": 200}
    )


@pytest.fixture
def started(monkeypatch: pytest.MonkeyPatch) -> list[Backend]:
    """Every backend the runs start (through :func:`rem2d_mj.parallel.make_backend`)."""
    backends: list[Backend] = []

    def counting(*args: Any, **kwargs: Any) -> Backend:
        backends.append(make_backend(*args, **kwargs))
        return backends[-1]

    monkeypatch.setattr(driver, "make_backend", counting)
    return backends


def test_a_sweep_starts_one_backend_for_all_its_cells(tmp_path: Path, started: list[Backend]) -> None:
    manifest = run_sweep(small(), tmp_path / "sweep", rates=RATES, seeds=SEEDS)
    assert len(manifest) == len(RATES) ** 2 * SEEDS
    assert len(started) == 1
    for entry in manifest:
        state = read_checkpoint(tmp_path / "sweep" / entry["run_dir"])
        assert state is not None and state["finished"]
    run_sweep(small(), tmp_path / "sweep", rates=RATES, seeds=SEEDS)  # every cell finished: skipped
    assert len(started) == 2


def test_a_sweep_runs_on_the_callers_backend(tmp_path: Path, started: list[Backend]) -> None:
    with make_backend("serial") as backend:
        run_sweep(small(), tmp_path / "sweep", rates=RATES, seeds=1, backend=backend)
    assert started == []
    assert read_checkpoint(tmp_path / "sweep" / "c0.5_m0.5" / "seed0")["finished"]
