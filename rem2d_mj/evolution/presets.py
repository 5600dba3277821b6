"""The paper's per-encoding mutation rates (Table 1), the sweep grid, and a run's resolved configuration.

:func:`resolve_config` replaces every value a :class:`~rem2d_mj.RunConfig` leaves to a default
held elsewhere (Table 1's rates, the budget, the scene's physics step, the MAP-Elites grid) by the
value itself: what a run records in ``run.json``, so that no reader needs today's defaults.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from rem2d_mj.config import RunConfig
from rem2d_mj.errors import ConfigError, suggest

__all__ = ["PAPER_SIGMA", "SWEEP_RATES", "TABLE1", "Preset", "preset", "resolve_config"]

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


def resolve_config(config: RunConfig) -> RunConfig:
    """``config`` with every default spelled out: the configuration a run records.

    The rates left ``None`` take the encoding's Table 1 preset, the budget becomes ``generations``
    (an ``evaluations`` budget is ``evaluations // population`` generations, at least 1; none is
    1000), ``[simulation] timestep`` the scene template's step, and a MAP-Elites run's grid the
    descriptors' defaults. Values the run does not use stay ``None`` (``switch_to_direct`` of a
    run that does not switch, the grid of an EA run). Resolving a resolved config changes nothing,
    and the run is the same: every resolved value is the one the default gave.

    Raises:
        ConfigError: an unknown encoding.
    """
    from rem2d_mj.mjcf import scene_timestep  # physics: only a run's writer resolves

    table1 = preset(config.encoding)
    ea = config.ea
    tables: dict[str, dict[str, Any]] = {
        "ea": {
            "controller_rate": table1.controller_rate if ea.controller_rate is None else ea.controller_rate,
            "morphology_rate": table1.morphology_rate if ea.morphology_rate is None else ea.morphology_rate,
            "generations": ea.n_generations,
            "evaluations": None,
        },
        "simulation": {
            "timestep": scene_timestep() if config.simulation.timestep is None else config.simulation.timestep
        },
    }
    if config.qd.algorithm == "map-elites":
        from rem2d_mj.evolution.map_elites import descriptor_space  # it imports the run loop

        space = descriptor_space(config.qd, config.limits)
        tables["qd"] = {"resolution": space.resolution, "bounds": space.bounds}
    return config.replace(**tables)
