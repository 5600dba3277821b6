"""The paper's mutation-rate sweep: a grid of controller x morphological rates x seeds.

Each cell is a normal run directory ``SWEEP_DIR/c{controller}_m{morphology}/seed{k}``; a
``sweep.json`` manifest lists them. Re-running the same sweep skips finished cells and resumes
interrupted ones, so a sweep survives being killed like a single run does. A sweep holds the
lock of its directory (and each cell's run the lock of the cell) while it runs, and all cells
share one evaluation backend: the caller's, or one the sweep starts before anything is written
and closes at the end.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from rem2d_mj.atomic import check_writable, write_json_atomic
from rem2d_mj.config import RunConfig
from rem2d_mj.errors import ConfigError
from rem2d_mj.evolution.driver import evaluation_backend, evolve_or_resume
from rem2d_mj.evolution.presets import SWEEP_EVALUATIONS, SWEEP_RATES, SWEEP_SEEDS
from rem2d_mj.lock import DirectoryLock, check_unlocked
from rem2d_mj.parallel import Backend

__all__ = ["cell_dir", "run_sweep", "sweep_cells"]


def cell_dir(
    sweep_dir: str | os.PathLike[str], controller: float, morphology: float, seed_index: int
) -> Path:
    """The run directory of one sweep cell and seed."""
    return Path(sweep_dir) / f"c{controller:g}_m{morphology:g}" / f"seed{seed_index}"


def sweep_cells(
    config: RunConfig, rates: tuple[float, ...] = SWEEP_RATES, seeds: int = SWEEP_SEEDS
) -> list[tuple[float, float, int, RunConfig]]:
    """Every (controller rate, morphological rate, seed index, run config) of the grid."""
    if not rates:
        raise ConfigError("sweep --rates: give at least one rate")
    if seeds < 1:
        raise ConfigError(f"sweep --seeds: expected an int >= 1, got {seeds}")
    if config.ea.generations is None and config.ea.evaluations is None:
        config = config.replace(ea={"evaluations": SWEEP_EVALUATIONS})
    cells = []
    for c in rates:
        for m in rates:
            for k in range(seeds):
                cells.append(
                    (
                        c, m, k,
                        config.replace(seed=config.seed + k, ea={"controller_rate": c, "morphology_rate": m})
                    )
                )
    return cells


def run_sweep(
    config: RunConfig,
    sweep_dir: str | os.PathLike[str],
    *,
    rates: tuple[float, ...] | None = None,
    seeds: int = SWEEP_SEEDS,
    backend: Backend | None = None,
) -> list[dict[str, Any]]:
    """Run (or continue) every cell of the sweep; returns the manifest entries.

    Args:
        config: every cell's configuration but its rates and seed.
        sweep_dir: the sweep directory.
        rates: the rate values of both axes (default: the paper's eight).
        seeds: runs per grid cell.
        backend: an open evaluation backend for every cell; default: one of ``config``'s,
            started once for the whole sweep.
    """
    cells = sweep_cells(config, rates or SWEEP_RATES, seeds)
    manifest: list[dict[str, Any]] = [
        {"controller_rate": c, "morphology_rate": m, "seed_index": k, "seed": cfg.seed,
         "run_dir": str(cell_dir(sweep_dir, c, m, k).relative_to(sweep_dir))}
        for c, m, k, cfg in cells
    ]
    check_unlocked(sweep_dir)  # before starting a backend
    check_writable(sweep_dir, folder=True)
    with evaluation_backend(config, backend) as shared, DirectoryLock(sweep_dir):
        write_json_atomic(Path(sweep_dir) / "sweep.json", {"format": "rem2d-mj/sweep", "version": 1,
                                                           "encoding": config.encoding, "cells": manifest})
        for (_, _, _, cfg), entry in zip(cells, manifest, strict=True):
            evolve_or_resume(cfg, Path(sweep_dir) / entry["run_dir"], backend=shared)
    return manifest
