"""Figure 8: the blueprints of each run's elites drawn across generations.

Every generation's best individual (``elites.jsonl``) is drawn in the tree edit distance layout of
:func:`rem2d_mj.diversity.layout` (the root at the origin, each child one unit from its parent,
turned by its site): nodes as dots, parent-child edges as lines. All of a run's elites are drawn
on top of each other, coloured from the first generation (light yellow) to the last (dark blue),
later generations on top, so a lineage that keeps its shape shows as one dark tree and one that
wanders leaves a trail of pale ones. One row per encoding, one panel per run.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib import colormaps
from matplotlib.cm import ScalarMappable
from matplotlib.collections import LineCollection
from matplotlib.colors import ListedColormap, Normalize
from matplotlib.ticker import MaxNLocator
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
from rem2d_mj.analysis.runs import NotEnoughData, Run, Skip, read_run_elites
from rem2d_mj.blueprint import Blueprint
from rem2d_mj.diversity import layout
from rem2d_mj.errors import Rem2dError

__all__ = ["elite_layouts", "plot_elite_blueprints"]

CMAP = "YlGnBu"  # light yellow (first generation) to dark blue (last), as the paper's Figure 8
CMAP_START = 0.15  # skip YlGnBu's palest end, which vanishes on white paper
PANEL_SIZE_IN = 1.6
MAX_RUNS = 4  # panels per encoding
MAX_GENERATIONS = 200  # elites drawn per run (evenly spaced, the last always included)


def elite_layouts(
    run: Run, max_generations: int = MAX_GENERATIONS
) -> tuple[list[tuple[int, NDArray[np.float64], NDArray[np.int64]]], str | None]:
    """The layouts of a run's elites, oldest first.

    Returns:
        A list of (generation, node coordinates of shape (n, 2), parent index of each node of
        shape (n,), -1 for the root), and a reason if the run has no usable elite.
    """
    elites, reason = read_run_elites(run, max_records=max_generations)
    if reason is not None:
        return [], reason
    elites.sort(key=lambda e: e["generation"])
    out = []
    for elite in elites:
        try:
            blueprint = Blueprint.from_dict(elite["blueprint"])
        except Rem2dError:
            continue  # a record of another format version: leave it out
        parents = np.array([-1 if n.parent is None else n.parent for n in blueprint.nodes], dtype=np.int64)
        out.append((int(elite["generation"]), layout(blueprint), parents))
    return out, None if out else "no elite blueprint could be read"


@styled
def plot_elite_blueprints(
    groups: Mapping[str, Sequence[Run]],
    stem: str | os.PathLike[str],
    *,
    max_runs: int = MAX_RUNS,
    max_generations: int = MAX_GENERATIONS,
    formats: Sequence[str] = FORMATS,
) -> tuple[list[Path], list[Skip]]:
    """Figure 8: the elites' blueprints across generations, one panel per run.

    Args:
        groups: encoding -> its runs (the first ``max_runs`` by seed are drawn).
        stem: output path without extension.
        max_runs: panels per encoding.
        max_generations: elites drawn per run, evenly spaced over the run.
        formats: image formats to write.

    Returns:
        The written files, and the runs left out (no ``elites.jsonl`` ...) with the reason.

    Raises:
        NotEnoughData: no run has a usable elite.
    """
    rows: list[tuple[str, list[tuple[Run, list[tuple[int, NDArray[np.float64], NDArray[np.int64]]]]]]] = []
    skipped: list[Skip] = []
    for name in sort_encodings(groups):
        drawn: list[tuple[Run, list[tuple[int, NDArray[np.float64], NDArray[np.int64]]]]] = []
        for run in groups[name]:
            if len(drawn) == max_runs:
                break
            layouts, reason = elite_layouts(run, max_generations)
            if reason is not None:
                skipped.append(Skip(what=str(run.path), reason=reason))
            else:
                drawn.append((run, layouts))
        if drawn:
            rows.append((name, drawn))
    if not rows:
        raise NotEnoughData("no run has a readable elites.jsonl" + (f" ({skipped[0]})" if skipped else ""))
    n_cols = max(len(drawn) for _, drawn in rows)
    width = min(PAGE_WIDTH_IN, PANEL_SIZE_IN * n_cols + 0.9)
    fig = new_figure(width, (width - 0.9) / n_cols * len(rows) + 0.3)
    axes = fig.subplots(len(rows), n_cols, squeeze=False)
    last = max(layouts[-1][0] for _, drawn in rows for _, layouts in drawn)
    norm = Normalize(0, max(last, 1))
    cmap = ListedColormap(colormaps[CMAP](np.linspace(CMAP_START, 1.0, 256)))
    for r, (name, drawn) in enumerate(rows):
        for c in range(n_cols):
            ax = axes[r, c]
            ax.set_aspect("equal", adjustable="datalim")
            ax.grid(False)
            ax.tick_params(labelbottom=False, labelleft=False, length=0)
            if c >= len(drawn):
                ax.axis("off")
                continue
            run, layouts = drawn[c]
            # one collection of edges and one of nodes per panel, oldest generation first (so later
            # ones lie on top), rasterised: a long run has tens of thousands of them
            segments: list[NDArray[np.float64]] = []
            points: list[NDArray[np.float64]] = []
            edge_colours: list[tuple[float, float, float, float]] = []
            node_colours: list[tuple[float, float, float, float]] = []
            for generation, xy, parents in layouts:
                colour = cmap(norm(generation))
                child = np.flatnonzero(parents >= 0)
                segments.extend(np.stack([xy[parents[child]], xy[child]], axis=1))
                edge_colours.extend([colour] * len(child))
                points.append(xy)
                node_colours.extend([colour] * len(xy))
            ax.add_collection(LineCollection(segments, colors=edge_colours, linewidths=0.8, rasterized=True))
            nodes = np.concatenate(points)
            ax.scatter(
                nodes[:, 0], nodes[:, 1], s=6, c=node_colours, edgecolor="none", zorder=2, rasterized=True
            )
            ax.autoscale_view()
            ax.set_title(f"seed {run.seed}, {run.generations} gen.", fontsize=8)
            if c == 0:
                ax.set_ylabel(encoding_label(name))
    colorbar = fig.colorbar(ScalarMappable(norm=norm, cmap=cmap), ax=axes, shrink=0.8, aspect=30)
    colorbar.set_label("Generation")
    colorbar.ax.yaxis.set_major_locator(MaxNLocator(integer=True))
    return save_figure(fig, stem, formats), skipped
