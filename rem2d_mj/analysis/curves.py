"""Curves over generations from the runs' logs: the paper's Figures 4, 5 and 7.

* Figure 4 (:func:`plot_rate_sweep`): the mutation-rate sweep of one encoding, a 2 x 2 grid: the
  accumulated best fitness (top) and the population's mean tree edit distance (bottom) over
  generations, grouped by the controller mutation rate (left) and by the morphological mutation
  rate (right). Each curve is the median over every sweep cell with that rate (all values of the
  other rate and all seeds), with a 25-75 % band; colours run along viridis with the rate.
* Figure 5 (:func:`plot_fitness_progression`): per encoding, the median over runs of the best
  fitness so far, a 25-75 % band, and the best run as a dotted line.
* Figure 7 (:func:`plot_diversity`): per encoding, the mean over runs of the population's mean
  tree edit distance (``ted_mean`` of ``log.csv``), with a Student-t 95 % confidence band.

Only ``log.csv`` is read. A generation is summarised over the runs that reached it, so runs in
progress contribute what they have.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib import colormaps
from matplotlib.axes import Axes
from matplotlib.colors import LogNorm, Normalize
from matplotlib.lines import Line2D
from matplotlib.ticker import MaxNLocator
from numpy.typing import NDArray

from rem2d_mj.analysis._plotting import (
    COLUMN_WIDTH_IN,
    FORMATS,
    PAGE_WIDTH_IN,
    encoding_colour,
    encoding_label,
    new_figure,
    save_figure,
    sort_encodings,
    styled,
)
from rem2d_mj.analysis.runs import NotEnoughData, Run
from rem2d_mj.analysis.stats import confidence_band, percentile_band

__all__ = ["generation_matrix", "plot_diversity", "plot_fitness_progression", "plot_rate_sweep"]

FITNESS_LABEL = "Accumulated best fitness (m)"
TED_LABEL = "Mean TED (node edits)"
GENERATION_LABEL = "Generation"
BAND_ALPHA = 0.25  # opacity of one band
SWEEP_BAND_ALPHA = 0.12  # lighter: up to 8 overlapping bands per panel
SWEEP_CMAP_RANGE = (0.0, 0.85)  # the part of viridis used: its last, pale yellow, is unreadable on white


def _generation_axis(ax: Axes) -> None:
    ax.set_xlabel(GENERATION_LABEL)
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))


def generation_matrix(runs: Sequence[Run], column: str) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The ``column`` of each run's log placed by generation.

    Returns:
        (generations, values): the generations that at least one run reached, shape (g,), and the
        values, shape (runs, g), NaN where a run has no row for that generation.
    """
    if not runs:
        raise NotEnoughData("no runs to summarise")
    last = max(int(r.log["generation"].max()) for r in runs)
    values = np.full((len(runs), last + 1), np.nan)
    for row, run in enumerate(runs):
        values[row, run.log["generation"].astype(int)] = run.log[column]
    reached = ~np.all(np.isnan(values), axis=0)
    return np.flatnonzero(reached).astype(float), values[:, reached]


def _check_groups(groups: Mapping[str, Sequence[Run]]) -> list[str]:
    names = sort_encodings(name for name, runs in groups.items() if runs)
    if not names:
        raise NotEnoughData("no runs")
    return names


@styled
def plot_fitness_progression(
    groups: Mapping[str, Sequence[Run]], stem: str | os.PathLike[str], *, formats: Sequence[str] = FORMATS
) -> list[Path]:
    """Figure 5: the best fitness so far over generations per encoding.

    Args:
        groups: encoding -> its runs.
        stem: output path without extension.
        formats: image formats to write.

    Returns:
        The written files.

    Raises:
        NotEnoughData: no runs.
    """
    names = _check_groups(groups)
    fig = new_figure(COLUMN_WIDTH_IN, 3.0)
    ax = fig.add_subplot()
    for name in names:
        runs = groups[name]
        gens, values = generation_matrix(runs, "best_so_far")
        median, low, high = percentile_band(values)
        colour = encoding_colour(name)
        ax.fill_between(gens, low, high, color=colour, alpha=BAND_ALPHA, linewidth=0)
        ax.plot(gens, median, color=colour, label=f"{encoding_label(name)} (n={len(runs)})")
        best = max(runs, key=lambda r: r.final_best)
        ax.plot(best.log["generation"], best.log["best_so_far"], color=colour, linestyle=":", linewidth=1.0)
    _generation_axis(ax)
    ax.set_ylabel(FITNESS_LABEL)
    handles, labels = ax.get_legend_handles_labels()
    handles.append(Line2D([], [], color="0.3", linestyle=":", linewidth=1.0))
    labels.append("best run")
    fig.legend(handles, labels, loc="outside lower center", ncols=3)
    return save_figure(fig, stem, formats)


@styled
def plot_diversity(
    groups: Mapping[str, Sequence[Run]],
    stem: str | os.PathLike[str],
    *,
    confidence: float = 0.95,
    formats: Sequence[str] = FORMATS,
) -> list[Path]:
    """Figure 7: the population's mean tree edit distance over generations per encoding.

    Args:
        groups: encoding -> its runs.
        stem: output path without extension.
        confidence: coverage of the Student-t band around the mean over runs.
        formats: image formats to write.

    Returns:
        The written files.

    Raises:
        NotEnoughData: no runs.
    """
    names = _check_groups(groups)
    fig = new_figure(COLUMN_WIDTH_IN, 3.0)
    ax = fig.add_subplot()
    for name in names:
        runs = groups[name]
        gens, values = generation_matrix(runs, "ted_mean")
        mean, low, high = confidence_band(values, confidence)
        colour = encoding_colour(name)
        ax.fill_between(gens, low, high, color=colour, alpha=BAND_ALPHA, linewidth=0)
        ax.plot(gens, mean, color=colour, label=f"{encoding_label(name)} (n={len(runs)})")
    _generation_axis(ax)
    ax.set_ylabel(TED_LABEL)
    ax.set_ylim(bottom=0)
    fig.legend(loc="outside lower center", ncols=2)
    return save_figure(fig, stem, formats)


def _rate_curves(ax: Axes, runs: Sequence[Run], rate: str, column: str, norm: Normalize) -> None:
    by_rate: dict[float, list[Run]] = {}
    for run in runs:
        by_rate.setdefault(getattr(run.sweep, rate), []).append(run)
    for value in sorted(by_rate):
        gens, values = generation_matrix(by_rate[value], column)
        median, low, high = percentile_band(values)
        start, stop = SWEEP_CMAP_RANGE
        colour = colormaps["viridis"](start + (stop - start) * float(np.clip(norm(value), 0.0, 1.0)))
        ax.fill_between(gens, low, high, color=colour, alpha=SWEEP_BAND_ALPHA, linewidth=0)
        ax.plot(gens, median, color=colour, label=f"{value:g}")


@styled
def plot_rate_sweep(
    runs: Sequence[Run], stem: str | os.PathLike[str], *, formats: Sequence[str] = FORMATS
) -> list[Path]:
    """Figure 4: one encoding's mutation-rate sweep (see the module docstring for the layout).

    Args:
        runs: the encoding's sweep cells (runs whose ``sweep`` is set).
        stem: output path without extension.
        formats: image formats to write.

    Returns:
        The written files.

    Raises:
        NotEnoughData: no sweep cells, or cells of several encodings.
    """
    cells = [r for r in runs if r.sweep is not None]
    if not cells:
        raise NotEnoughData("no sweep runs")
    encodings = {r.encoding for r in cells}
    if len(encodings) > 1:
        raise NotEnoughData(
            f"sweep cells of several encodings ({', '.join(sorted(encodings))}); plot one at a time"
        )
    rates = [c.sweep.controller_rate for c in cells] + [c.sweep.morphology_rate for c in cells]  # type: ignore[union-attr]
    # the paper's rates double from step to step, so a log scale spaces their colours evenly
    if min(rates) > 0 and min(rates) < max(rates):
        norm: Normalize = LogNorm(min(rates), max(rates))
    else:
        norm = Normalize(min(rates), max(rates) if max(rates) > min(rates) else min(rates) + 1.0)
    fig = new_figure(PAGE_WIDTH_IN, 5.0)
    axes = fig.subplots(2, 2, sharex=True, sharey="row")
    panels = (
        ("controller_rate", "best_so_far", "(a) by controller mutation rate"),
        ("morphology_rate", "best_so_far", "(b) by morphological mutation rate"),
        ("controller_rate", "ted_mean", "(c) by controller mutation rate"),
        ("morphology_rate", "ted_mean", "(d) by morphological mutation rate"),
    )
    for ax, (rate, column, title) in zip(axes.flat, panels, strict=True):
        _rate_curves(ax, cells, rate, column, norm)
        ax.set_title(title, loc="left")
    axes[0, 0].set_ylabel(FITNESS_LABEL)
    axes[1, 0].set_ylabel(TED_LABEL)
    for ax in axes[1]:
        _generation_axis(ax)
    axes[1, 0].legend(title="controller rate", loc="upper center", bbox_to_anchor=(0.5, -0.25), ncols=4)
    axes[1, 1].legend(title="morphological rate", loc="upper center", bbox_to_anchor=(0.5, -0.25), ncols=4)
    seeds = max(c.sweep.seed_index for c in cells) + 1  # type: ignore[union-attr]
    fig.suptitle(
        f"{encoding_label(cells[0].encoding)}: mutation-rate sweep ({len(cells)} runs, "
        f"{seeds} seed{'s' if seeds > 1 else ''} per cell)"
    )
    return save_figure(fig, stem, formats)
