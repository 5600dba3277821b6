"""Hybrid runs: how fitness and diversity change when a run switches to the direct encoding."""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

from rem2d_mj.analysis._plotting import (
    FORMATS,
    PAGE_WIDTH_IN,
    encoding_colour,
    encoding_label,
    new_figure,
    save_figure,
    styled,
)
from rem2d_mj.analysis.runs import NotEnoughData, Run

__all__ = ["plot_hybrid"]


@styled
def plot_hybrid(
    runs: Sequence[Run], stem: str | os.PathLike[str], *, formats: Sequence[str] = FORMATS
) -> list[Path]:
    """Best-so-far and mean fitness (left) and mean TED (right) of hybrid runs, the switch marked.

    Raises:
        NotEnoughData: no hybrid runs.
    """
    runs = [r for r in runs if r.switch_to_direct is not None]
    if not runs:
        raise NotEnoughData("no hybrid runs (switch_to_direct)")
    fig = new_figure(PAGE_WIDTH_IN, 2.8)
    ax_fit, ax_ted = fig.subplots(1, 2)
    for run in runs:
        colour = encoding_colour(run.encoding)
        label = f"{encoding_label(run.encoding)} -> direct at {run.switch_to_direct} (seed {run.seed})"
        gens = run.log["generation"]
        ax_fit.plot(gens, run.log["best_so_far"], color=colour, label=label)
        ax_fit.plot(gens, run.log["fitness_mean"], color=colour, linestyle=":", linewidth=1)
        ax_ted.plot(gens, run.log["ted_mean"], color=colour)
        for ax in (ax_fit, ax_ted):
            ax.axvline(run.switch_to_direct, color=colour, linestyle="--", linewidth=0.8)
    ax_fit.set_ylabel("Fitness (m): best so far, mean dotted")
    ax_ted.set_ylabel("Mean TED (node edits)")
    for ax in (ax_fit, ax_ted):
        ax.set_xlabel("Generation")
    fig.legend(*ax_fit.get_legend_handles_labels(), loc="outside lower center", ncols=2)
    return save_figure(fig, stem, formats)
