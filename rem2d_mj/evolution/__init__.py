"""Evolution: the paper's EA (DEAP) over any encoding, with durable, resumable run directories.

``evolve(config, run_dir)`` runs an evolution, ``resume(run_dir)`` continues one, and
``run_sweep`` runs the paper's mutation-rate sweep. Presets (Table 1) live in
:mod:`rem2d_mj.evolution.presets`.
"""

from __future__ import annotations

from rem2d_mj.evolution.loop import RunSummary, evolve, resolve_rates, resume
from rem2d_mj.evolution.presets import TABLE1, Preset, preset
from rem2d_mj.evolution.sweep import run_sweep

__all__ = ["TABLE1", "Preset", "RunSummary", "evolve", "preset", "resolve_rates", "resume", "run_sweep"]
