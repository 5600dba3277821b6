"""Small real runs, made once per test session, for the analysis tests.

Four encodings x two seeds (population 8, 4 generations) and a 2 x 2-rate sweep of the direct
encoding with one seed: a few seconds in all, with the serial backend.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from rem2d_mj.analysis.report import Report, make_report
from rem2d_mj.analysis.runs import RunSet, collect_runs
from rem2d_mj.config import RunConfig
from rem2d_mj.evolution import evolve
from rem2d_mj.evolution.sweep import run_sweep

ENCODINGS = ("direct", "lsystem", "cppn", "ce")
SEEDS = (0, 1)
POPULATION = 8
GENERATIONS = 4
SWEEP_RATES = (0.04, 0.32)


def _config(encoding: str, seed: int) -> RunConfig:
    return RunConfig(encoding=encoding, seed=seed).replace(
        ea={"population": POPULATION, "generations": GENERATIONS}, evaluation={"backend": "serial"}
    )


@pytest.fixture(scope="session")
def results_root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder with ``runs/<encoding>/seed<k>`` run directories and a ``sweep`` directory."""
    root = tmp_path_factory.mktemp("results")
    for encoding in ENCODINGS:
        for seed in SEEDS:
            evolve(_config(encoding, seed), root / "runs" / encoding / f"seed{seed}")
    run_sweep(_config("direct", 0), root / "sweep", rates=SWEEP_RATES, seeds=1)
    return root


@pytest.fixture(scope="session")
def runset(results_root: Path) -> RunSet:
    """Every run of :func:`results_root`, loaded."""
    return collect_runs([results_root / "runs", results_root / "sweep"])


@pytest.fixture(scope="session")
def full_report(results_root: Path, tmp_path_factory: pytest.TempPathFactory) -> Report:
    """The report (no videos) of every run of :func:`results_root`, made once."""
    return make_report(
        [results_root / "runs", results_root / "sweep"], tmp_path_factory.mktemp("report"), videos=False
    )


@pytest.fixture()
def results_copy(results_root: Path, tmp_path: Path) -> Path:
    """A private copy of :func:`results_root` that a test may damage."""
    copy = tmp_path / "results"
    shutil.copytree(results_root, copy)
    return copy
