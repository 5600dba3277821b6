"""Evolve, resume or skip: the one function a sweep and the experiment scripts call per run."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from rem2d_mj.config import RunConfig
from rem2d_mj.evolution import Done, evolve, evolve_or_resume
from rem2d_mj.store import read_checkpoint
from tests.evolution.test_loop import outputs


def small() -> RunConfig:
    return RunConfig(encoding="lsystem", seed=5).replace(
        ea={"population": 6, "generations": 4}, evaluation={"backend": "serial"},
        simulation={"max_steps": 200}
    )


def _stop_after(generation: int) -> Any:
    def progress(row: dict[str, Any]) -> None:
        if row["generation"] == generation:
            raise KeyboardInterrupt

    return progress


def test_evolve_resume_then_skip(tmp_path: Path) -> None:
    evolve(small(), tmp_path / "reference")
    run = tmp_path / "run"
    with pytest.raises(KeyboardInterrupt):  # stopped after generation 1's checkpoint
        evolve(small(), run, progress=_stop_after(1))
    assert read_checkpoint(run)["generation"] == 1
    done, summary = evolve_or_resume(small(), run)
    assert done is Done.RESUMED and summary is not None and summary.generations == 4
    assert outputs(run) == outputs(tmp_path / "reference")
    assert evolve_or_resume(small(), run) == (Done.FINISHED, None)
    assert outputs(run) == outputs(tmp_path / "reference")
    done, summary = evolve_or_resume(small(), tmp_path / "new")
    assert done is Done.EVOLVED and summary is not None
    assert outputs(tmp_path / "new") == outputs(tmp_path / "reference")
