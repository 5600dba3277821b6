"""Evolution: the paper's EA (DEAP) and MAP-Elites over any encoding, with durable, resumable run directories.

``evolve(config, run_dir)`` runs an evolution, ``resume(run_dir)`` continues one,
``evolve_or_resume`` does whichever a directory needs, and ``run_sweep`` runs the paper's
mutation-rate sweep. The run skeleton (:mod:`~rem2d_mj.evolution.run`: store, checkpoints, fitness
cache, backend, progress) drives one strategy (:mod:`~rem2d_mj.evolution.strategy`): the EA
(:mod:`~rem2d_mj.evolution.loop`) or MAP-Elites (:mod:`~rem2d_mj.evolution.map_elites`). Presets
(Table 1) live in :mod:`rem2d_mj.evolution.presets`.
"""

from __future__ import annotations

from rem2d_mj.evolution.driver import Done, evolve, evolve_or_resume, resume
from rem2d_mj.evolution.presets import TABLE1, Preset, preset
from rem2d_mj.evolution.run import EvaluationError, RunSummary, resolve_rates
from rem2d_mj.evolution.sweep import run_sweep

__all__ = [
    "TABLE1",
    "Done",
    "EvaluationError",
    "Preset",
    "RunSummary",
    "evolve",
    "evolve_or_resume",
    "preset",
    "resolve_rates",
    "resume",
    "run_sweep",
]
