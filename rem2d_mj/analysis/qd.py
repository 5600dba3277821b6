"""MAP-Elites runs: the archive as a heat map, and coverage, QD-score and best fitness over generations.

Reads, through the store's readers, the two files a MAP-Elites run adds to its run directory
(:mod:`rem2d_mj.evolution.map_elites`, docs/map-elites.md):

* ``archive.json``: the archive after the last committed generation; every filled cell with its
  grid cell, descriptor, elite fitness, genome and blueprint, plus the grid (descriptor names,
  resolution, bounds);
* ``qd_log.csv``: one row per generation (coverage, QD-score, best and mean elite fitness).

:func:`plot_archive` draws one run's archive, each cell coloured by its elite's fitness (viridis,
empty cells grey). :func:`plot_qd_progress` draws the per-generation curves of several runs, one
colour per encoding.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib import colormaps
from matplotlib.ticker import MaxNLocator, PercentFormatter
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
from rem2d_mj.analysis.runs import NotEnoughData
from rem2d_mj.errors import StoreError
from rem2d_mj.store import ARCHIVE_FILE, QD_LOG_FILE, read_qd_log, read_run_info
from rem2d_mj.store import read_archive as read_archive_file

__all__ = ["archive_grid", "plot_archive", "plot_qd_progress", "read_archive"]

AXIS_LABELS = {
    "x_sum": "x sum (layout units)",
    "y_sum": "y sum (layout units)",
    "modules": "Modules",
    "leaves": "Leaves",
}
CMAP = "viridis"  # perceptually uniform and colour-blind safe
EMPTY_COLOUR = "0.9"  # cells no elite holds
FITNESS_LABEL = "Elite fitness (m)"
LINE_STYLES = {"morphology": "-", "size": "--"}  # per descriptor choice
PROGRESS_PANELS = (
    ("coverage", "Coverage"),
    ("qd_score", "QD-score (m)"),
    ("best_fitness", "Best fitness (m)"),
)


def read_archive(run_dir: str | os.PathLike[str]) -> dict[str, Any]:
    """The contents of a MAP-Elites run's ``archive.json``.

    Raises:
        NotEnoughData: the run has no archive (not a MAP-Elites run, or no generation yet).
        StoreError: the file is unreadable or not an archive.
    """
    doc = read_archive_file(run_dir)
    if doc is None:
        raise NotEnoughData(
            f"{run_dir}: no {ARCHIVE_FILE} (not a MAP-Elites run, or no generation committed)"
        )
    return doc


def archive_grid(archive: dict[str, Any]) -> NDArray[np.float64]:
    """The elite fitness per cell, shape (cells along axis 1, cells along axis 0); NaN = empty.

    Row ``j``, column ``i`` is grid cell ``(i, j)``, so the array draws with ``origin="lower"``.
    """
    nx, ny = archive["resolution"]
    grid = np.full((ny, nx), np.nan)
    for cell in archive["cells"]:
        i, j = cell["cell"]
        grid[j, i] = cell["fitness"]
    return grid


def _settings(run_dir: Path) -> tuple[str, str]:
    """A run's encoding and MAP-Elites descriptors, from its ``run.json``."""
    try:
        info = read_run_info(run_dir)
    except StoreError:
        return "unknown", "unknown"
    qd = info.get("config", {}).get("qd", {})
    return str(info.get("encoding", "unknown")), str(qd.get("descriptors", "morphology"))


@styled
def plot_archive(
    run_dir: str | os.PathLike[str],
    out_dir: str | os.PathLike[str],
    *,
    name: str | None = None,
    formats: Sequence[str] = FORMATS,
) -> list[Path]:
    """Heat map of a MAP-Elites run's archive: each cell coloured by its elite's fitness.

    Args:
        run_dir: the run directory.
        out_dir: where the figure goes.
        name: file name without extension; default ``qd_archive_<run directory name>``.
        formats: image formats to write.

    Returns:
        The written files.

    Raises:
        NotEnoughData: the run has no archive.
        StoreError: the archive file is unreadable.
    """
    run_dir = Path(run_dir)
    archive = read_archive(run_dir)
    grid = archive_grid(archive)
    (x_low, x_high), (y_low, y_high) = archive["bounds"]
    x_name, y_name = archive["names"]
    fig = new_figure(COLUMN_WIDTH_IN, COLUMN_WIDTH_IN * 0.85)
    ax = fig.subplots()
    ax.grid(False)
    values = grid[np.isfinite(grid)]
    low = float(values.min()) if len(values) else 0.0
    high = float(values.max()) if len(values) and values.max() > low else low + 1.0
    # an image, not a mesh: the SVG stays small (one embedded raster, not a path per cell)
    image = ax.imshow(
        np.ma.masked_invalid(grid),
        cmap=colormaps[CMAP].with_extremes(bad=EMPTY_COLOUR),
        vmin=low,
        vmax=high,
        origin="lower",
        extent=(x_low, x_high, y_low, y_high),
        aspect="auto",
        interpolation="nearest",
    )
    ax.set_xlabel(AXIS_LABELS.get(x_name, x_name))
    ax.set_ylabel(AXIS_LABELS.get(y_name, y_name))
    if archive["descriptors"] == "size":
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.yaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_title(
        f"{encoding_label(archive['encoding'])}, generation {archive['generation']}\n"
        f"coverage {archive['coverage']:.1%}, QD-score {archive['qd_score']:.0f} m"
    )
    fig.colorbar(image, ax=ax, shrink=0.9, aspect=15).set_label(FITNESS_LABEL)
    stem = Path(out_dir) / (name or f"qd_archive_{run_dir.resolve().name}")
    return save_figure(fig, stem, formats)


@styled
def plot_qd_progress(
    run_dirs: Iterable[str | os.PathLike[str]],
    out_dir: str | os.PathLike[str],
    *,
    name: str = "qd_progress",
    formats: Sequence[str] = FORMATS,
) -> list[Path]:
    """Coverage, QD-score and best elite fitness per generation of MAP-Elites runs (one line each).

    One colour per encoding, one line style per descriptor choice (coverage and QD-score of
    different grids do not compare). Runs without a ``qd_log.csv`` row (EA runs, runs that have not
    committed generation 0) are left out.

    Args:
        run_dirs: the run directories.
        out_dir: where the figure goes.
        name: file name without extension.
        formats: image formats to write.

    Returns:
        The written files.

    Raises:
        NotEnoughData: none of the runs has a ``qd_log.csv`` row.
    """
    logs: dict[str, dict[str, list[list[dict[str, Any]]]]] = {}
    for run_dir in map(Path, run_dirs):
        rows = read_qd_log(run_dir)
        if rows:
            encoding, descriptors = _settings(run_dir)
            logs.setdefault(encoding, {}).setdefault(descriptors, []).append(rows)
    if not logs:
        raise NotEnoughData(f"no run has a {QD_LOG_FILE} row (MAP-Elites runs write one per generation)")
    fig = new_figure(PAGE_WIDTH_IN, 2.6)
    axes = fig.subplots(1, len(PROGRESS_PANELS), squeeze=False)[0]
    for encoding in sort_encodings(logs):
        for descriptors, runs in sorted(logs[encoding].items()):
            label = (
                f"{encoding_label(encoding)}, {descriptors} ({len(runs)} run{'s' if len(runs) > 1 else ''})"
            )
            style = LINE_STYLES.get(descriptors, ":")
            for k, rows in enumerate(runs):
                generations = [r["generation"] for r in rows]
                for ax, (column, _) in zip(axes, PROGRESS_PANELS, strict=True):
                    ax.plot(
                        generations,
                        [r[column] for r in rows],
                        color=encoding_colour(encoding),
                        linestyle=style,
                        label=label if k == 0 else None,
                    )
    for ax, (column, title) in zip(axes, PROGRESS_PANELS, strict=True):
        ax.set_xlabel("Generation")
        ax.set_ylabel(title)
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        if column == "coverage":
            ax.yaxis.set_major_formatter(PercentFormatter(1.0))
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncols=min(4, len(labels)))
    return save_figure(fig, Path(out_dir) / name, formats)
