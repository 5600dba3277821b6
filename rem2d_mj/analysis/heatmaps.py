"""Figure 9: where each encoding explored the morphological space (MAP-Elites-like heat maps).

Every saved individual has a morphological coordinate: the sum of the x and the sum of the y
coordinates of its blueprint's nodes in the tree edit distance layout
(:func:`rem2d_mj.diversity.morphological_coordinates`; stored as ``x_sum``, ``y_sum`` in the
population files). Rasterising them into a grid gives a map of the morphologies a run visited;
each cell is coloured by the best fitness found there (``statistic="max"``) or by the sum of
the fitness of every individual that landed there (``"sum"``, the paper's "cumulative fitness
score"). Empty cells stay grey. The top row accumulates every run of an encoding, the bottom row
shows its best run alone. All panels share one grid, so the encodings can be compared.

As in the paper (individuals "taken at intervals of 20 generations"), a run contributes at most
``max_snapshots`` of its saved generations, evenly spaced and the last always included.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
from matplotlib import colormaps
from matplotlib.colors import Normalize
from numpy.typing import NDArray

from rem2d_mj.analysis._plotting import (
    FORMATS,
    PAGE_WIDTH_IN,
    encoding_label,
    new_figure,
    save_figure,
    sort_encodings,
    styled,
)
from rem2d_mj.analysis.runs import NotEnoughData, Run, Skip, evenly_spaced, read_run_population
from rem2d_mj.blueprint import Blueprint
from rem2d_mj.diversity import morphological_coordinates
from rem2d_mj.errors import Rem2dError
from rem2d_mj.store import saved_generations

__all__ = ["MorphologicalSamples", "morphological_samples", "plot_exploration", "rasterise"]

BINS = 40  # grid cells per axis
MAX_SNAPSHOTS = 50  # saved generations read per run (the paper: every 20th of 1000)
CMAP = "viridis"
EMPTY_COLOUR = "0.9"  # cells no individual reached
Statistic = Literal["max", "sum"]


@dataclass(frozen=True, slots=True, kw_only=True)
class MorphologicalSamples:
    """The morphological coordinates and fitness of a run's saved individuals.

    ``xy`` has shape (n, 2) (x sum, y sum); ``fitness`` has shape (n,) in m.
    """

    xy: NDArray[np.float64]
    fitness: NDArray[np.float64]
    generations: tuple[int, ...]


def _coordinates(record: dict[str, object]) -> tuple[float, float] | None:
    x, y = record.get("x_sum"), record.get("y_sum")
    if isinstance(x, (int, float)) and isinstance(y, (int, float)):
        return float(x), float(y)
    try:
        return morphological_coordinates(Blueprint.from_dict(record.get("blueprint")))
    except Rem2dError:
        return None


def morphological_samples(
    run: Run, max_snapshots: int = MAX_SNAPSHOTS
) -> tuple[MorphologicalSamples, list[str]]:
    """Read a run's saved individuals (at most ``max_snapshots`` generations).

    Returns:
        The samples (possibly empty), and one line per problem met (an unreadable population
        file, no population saved).
    """
    generations = evenly_spaced(saved_generations(run.path), max_snapshots)
    if not generations:
        empty = MorphologicalSamples(xy=np.zeros((0, 2)), fitness=np.zeros(0), generations=())
        return empty, ["no population file saved"]
    records, problems = read_run_population(run, generations, fields=("fitness", "x_sum", "y_sum"))
    xy, fitness = [], []
    for record in records:
        point = _coordinates(record)
        value = record.get("fitness")
        if point is None or not isinstance(value, (int, float)) or not np.isfinite(value):
            continue
        xy.append(point)
        fitness.append(float(value))
    samples = MorphologicalSamples(
        xy=np.array(xy, dtype=float).reshape(-1, 2), fitness=np.array(fitness), generations=tuple(generations)
    )
    return samples, problems


def rasterise(
    samples: MorphologicalSamples,
    x_edges: NDArray[np.float64],
    y_edges: NDArray[np.float64],
    statistic: Statistic = "max",
) -> NDArray[np.float64]:
    """The fitness statistic per grid cell, shape (len(y_edges) - 1, len(x_edges) - 1); NaN = empty.

    Points outside the edges are left out.
    """
    if statistic not in ("max", "sum"):
        raise ValueError(f"rasterise: statistic {statistic!r} is not 'max' or 'sum'")
    grid = np.full((len(y_edges) - 1, len(x_edges) - 1), np.nan)
    if len(samples.fitness) == 0:
        return grid
    col = np.searchsorted(x_edges, samples.xy[:, 0], side="right") - 1
    row = np.searchsorted(y_edges, samples.xy[:, 1], side="right") - 1
    # a point on the last edge belongs to the last cell
    col[samples.xy[:, 0] == x_edges[-1]] = len(x_edges) - 2
    row[samples.xy[:, 1] == y_edges[-1]] = len(y_edges) - 2
    inside = (col >= 0) & (col < grid.shape[1]) & (row >= 0) & (row < grid.shape[0])
    row, col, values = row[inside], col[inside], samples.fitness[inside]
    filled = np.zeros(grid.shape, dtype=bool)
    filled[row, col] = True
    accumulated = np.full(grid.shape, -np.inf) if statistic == "max" else np.zeros(grid.shape)
    (np.maximum if statistic == "max" else np.add).at(accumulated, (row, col), values)
    grid[filled] = accumulated[filled]
    return grid


def _edges(points: NDArray[np.float64], bins: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    low, high = points.min(axis=0), points.max(axis=0)
    span = np.maximum(high - low, 1.0)
    low, high = low - 0.02 * span, high + 0.02 * span
    return np.linspace(low[0], high[0], bins + 1), np.linspace(low[1], high[1], bins + 1)


def _combine(parts: Sequence[MorphologicalSamples]) -> MorphologicalSamples:
    return MorphologicalSamples(
        xy=np.concatenate([p.xy for p in parts]),
        fitness=np.concatenate([p.fitness for p in parts]),
        generations=tuple(sorted({g for p in parts for g in p.generations})),
    )


@styled
def plot_exploration(
    groups: Mapping[str, Sequence[Run]],
    stem: str | os.PathLike[str],
    *,
    statistic: Statistic = "max",
    bins: int = BINS,
    max_snapshots: int = MAX_SNAPSHOTS,
    formats: Sequence[str] = FORMATS,
) -> tuple[list[Path], list[Skip]]:
    """Figure 9: heat maps of the morphological space each encoding explored.

    Args:
        groups: encoding -> its runs.
        stem: output path without extension.
        statistic: ``"max"`` (best fitness per cell) or ``"sum"`` (cumulative fitness per cell).
        bins: grid cells per axis.
        max_snapshots: saved generations read per run.
        formats: image formats to write.

    Returns:
        The written files, and the runs (or population files) left out with the reason.

    Raises:
        NotEnoughData: no run has a readable population file.
    """
    per_encoding: dict[str, tuple[MorphologicalSamples, MorphologicalSamples, Run]] = {}
    skipped: list[Skip] = []
    for name in sort_encodings(groups):
        parts: list[tuple[Run, MorphologicalSamples]] = []
        for run in groups[name]:
            samples, problems = morphological_samples(run, max_snapshots)
            skipped.extend(Skip(what=str(run.path), reason=p) for p in problems)
            if len(samples.fitness):
                parts.append((run, samples))
        if parts:
            best_run, best_samples = max(parts, key=lambda p: p[0].final_best)
            per_encoding[name] = (_combine([s for _, s in parts]), best_samples, best_run)
    if not per_encoding:
        raise NotEnoughData("no run has a readable population file" + (f" ({skipped[0]})" if skipped else ""))
    x_edges, y_edges = _edges(np.concatenate([all_.xy for all_, _, _ in per_encoding.values()]), bins)
    names = list(per_encoding)
    grids = {
        name: (rasterise(all_, x_edges, y_edges, statistic), rasterise(one, x_edges, y_edges, statistic))
        for name, (all_, one, _) in per_encoding.items()
    }
    fig = new_figure(PAGE_WIDTH_IN, 1.75 * 2 + 0.7)
    axes = fig.subplots(2, len(names), squeeze=False, sharex=True, sharey=True)
    cmap = colormaps[CMAP].with_extremes(bad=EMPTY_COLOUR)
    label = "Best fitness (m)" if statistic == "max" else "Cumulative fitness (m)"
    for row in range(2):
        values = np.concatenate([grids[n][row][np.isfinite(grids[n][row])] for n in names])
        norm = Normalize(
            float(values.min()), float(values.max()) if values.max() > values.min() else values.min() + 1.0
        )
        images = []
        for col, name in enumerate(names):
            ax = axes[row, col]
            ax.grid(False)
            # an image, not a mesh: the SVG stays small (one embedded raster, not a path per cell)
            images.append(
                ax.imshow(
                    np.ma.masked_invalid(grids[name][row]),
                    cmap=cmap,
                    norm=norm,
                    origin="lower",
                    extent=(x_edges[0], x_edges[-1], y_edges[0], y_edges[-1]),
                    aspect="auto",
                    interpolation="nearest",
                )
            )
            if row == 0:
                ax.set_title(f"{encoding_label(name)} ({len(groups[name])} runs)")
            else:
                ax.set_title(f"best run (seed {per_encoding[name][2].seed})")
                ax.set_xlabel("x sum (layout units)")
            if col == 0:
                ax.set_ylabel("y sum (layout units)")
        colorbar = fig.colorbar(images[-1], ax=axes[row, :], shrink=0.9, aspect=15)
        colorbar.set_label(label)
    return save_figure(fig, stem, formats), skipped
