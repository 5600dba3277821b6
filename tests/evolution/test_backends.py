"""Same seed, same results, whatever the evaluation backend and the number of workers."""

from __future__ import annotations

from pathlib import Path

import pytest

from rem2d_mj.config import RunConfig
from rem2d_mj.evolution import evolve
from tests.evolution.test_loop import outputs


def config(backend: str, workers: int) -> RunConfig:
    return RunConfig(encoding="cppn", seed=11).replace(
        ea={"population": 8, "generations": 3}, evaluation={"backend": backend, "workers": workers}
    )


def test_serial_process_and_dask_give_identical_runs(tmp_path: Path) -> None:
    pytest.importorskip("distributed")
    evolve(config("serial", 1), tmp_path / "serial")
    evolve(config("process", 1), tmp_path / "process1")
    evolve(config("process", 2), tmp_path / "process2")
    evolve(config("dask", 2), tmp_path / "dask2")
    reference = outputs(tmp_path / "serial")
    for name in ("process1", "process2", "dask2"):
        assert outputs(tmp_path / name) == reference, name
