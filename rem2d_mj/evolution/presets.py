"""The paper's per-encoding mutation rates (Table 1) and the sweep grid."""

from __future__ import annotations

from dataclasses import dataclass

from rem2d_mj.errors import ConfigError, suggest

__all__ = ["PAPER_SIGMA", "SWEEP_RATES", "TABLE1", "Preset", "preset"]

PAPER_SIGMA = 0.2  # Table 1: mutation sigma, shared by all encodings
PAPER_POPULATION = 100
PAPER_EVALUATIONS = 100_000  # per run (the sweep: 50,000)
PAPER_RUNS = 20  # duplicates per encoding (the sweep: 4 per grid cell)
SWEEP_EVALUATIONS = 50_000
SWEEP_SEEDS = 4
# The paper names 8 values per rate but not which; Table 1's choices (0.02 ... 0.32) are all
# 0.01 x 2^k, so the grid doubles from 0.01 and stops at 1.
SWEEP_RATES = (0.01, 0.02, 0.04, 0.08, 0.16, 0.32, 0.64, 1.0)


@dataclass(frozen=True, slots=True)
class Preset:
    """An encoding's Table 1 settings: controller and morphological mutation rates, sigma."""

    controller_rate: float
    morphology_rate: float
    sigma: float = PAPER_SIGMA


TABLE1: dict[str, Preset] = {
    "direct": Preset(0.32, 0.16),
    "lsystem": Preset(0.16, 0.04),
    "cppn": Preset(0.02, 0.02),
    "ce": Preset(0.08, 0.08),
}


def preset(encoding: str) -> Preset:
    """Table 1's rates for ``encoding``."""
    if encoding not in TABLE1:
        raise ConfigError(f"unknown encoding {encoding!r}{suggest(encoding, TABLE1)}")
    return TABLE1[encoding]

