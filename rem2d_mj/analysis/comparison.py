"""Figure 6: the accumulated best fitness of every run per encoding, and the pairwise tests.

A box plot per encoding (median, quartiles, whiskers at 1.5 IQR, every run as a dot) with the
pairwise two-sided Mann-Whitney U tests (:func:`rem2d_mj.analysis.stats.pairwise_mann_whitney`)
listed beside it; the same tests go to a CSV file.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from rem2d_mj.analysis._plotting import (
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
from rem2d_mj.analysis.stats import PairwiseTest, pairwise_mann_whitney, write_tests_csv

__all__ = ["accumulated_best", "compare_encodings", "format_p", "plot_accumulated_best"]

JITTER_SEED = 0  # the dots' horizontal jitter is drawn from this seed, so figures are reproducible
JITTER_WIDTH = 0.12  # half-width of the jitter, in box positions (boxes are 0.5 wide)


def accumulated_best(groups: Mapping[str, Sequence[Run]]) -> dict[str, list[float]]:
    """Encoding -> the accumulated best fitness (last ``best_so_far``, m) of each of its runs."""
    return {name: [r.final_best for r in groups[name]] for name in sort_encodings(groups) if groups[name]}


def compare_encodings(
    groups: Mapping[str, Sequence[Run]], csv_path: str | os.PathLike[str] | None = None
) -> list[PairwiseTest]:
    """The pairwise Mann-Whitney U tests of the encodings' accumulated best fitness.

    Args:
        groups: encoding -> its runs.
        csv_path: where to write the tests as CSV (optional).

    Raises:
        NotEnoughData: fewer than two encodings with runs.
    """
    samples = accumulated_best(groups)
    if len(samples) < 2:
        raise NotEnoughData(f"needs >= 2 encodings with runs, got {len(samples)}")
    tests = pairwise_mann_whitney(samples)
    if csv_path is not None:
        write_tests_csv(tests, csv_path)
    return tests


def format_p(p: float) -> str:
    """A p-value as the paper writes it: ``p < 0.001`` below 0.001, else three decimals."""
    return "p < 0.001" if p < 0.001 else f"p = {p:.3f}"


@styled
def plot_accumulated_best(
    groups: Mapping[str, Sequence[Run]],
    stem: str | os.PathLike[str],
    *,
    csv_path: str | os.PathLike[str] | None = None,
    formats: Sequence[str] = FORMATS,
) -> list[Path]:
    """Figure 6: box plot of the accumulated best fitness per encoding, with the pairwise tests.

    Args:
        groups: encoding -> its runs.
        stem: output path without extension.
        csv_path: where to write the tests as CSV (optional; not part of the returned paths).
        formats: image formats to write.

    Returns:
        The written image files.

    Raises:
        NotEnoughData: fewer than two encodings with runs.
    """
    tests = compare_encodings(groups, csv_path)
    samples = accumulated_best(groups)
    names = list(samples)
    fig = new_figure(PAGE_WIDTH_IN, 2.8)
    box_ax, text_ax = fig.subplots(1, 2, width_ratios=(1.3, 1.0))
    boxes = box_ax.boxplot(
        [samples[n] for n in names],
        tick_labels=[encoding_label(n) for n in names],
        patch_artist=True,
        showfliers=False,
        widths=0.5,
    )
    rng = np.random.default_rng(JITTER_SEED)
    for i, (name, patch) in enumerate(zip(names, boxes["boxes"], strict=True), start=1):
        colour = encoding_colour(name)
        patch.set(facecolor=colour, alpha=0.35, edgecolor=colour)
        values = samples[name]
        box_ax.scatter(
            i + rng.uniform(-JITTER_WIDTH, JITTER_WIDTH, len(values)),
            values,
            s=9,
            color=colour,
            edgecolor="none",
            zorder=3,
        )
    for median in boxes["medians"]:
        median.set(color="black", linewidth=1.2)
    box_ax.set_ylabel("Accumulated best fitness (m)")
    box_ax.set_xlabel("Encoding (runs: " + ", ".join(str(len(samples[n])) for n in names) + ")")
    text_ax.axis("off")
    lines = ["Two-sided Mann-Whitney U tests", ""]
    for t in tests:
        lines.append(
            f"{encoding_label(t.a)} vs {encoding_label(t.b)}: U = {t.u_statistic:g}, {format_p(t.p_value)}"
        )
    lines += ["", "p unadjusted, as in the paper;", "Holm-adjusted values in the CSV"]
    text_ax.text(
        0.0, 1.0, "\n".join(lines), va="top", ha="left", transform=text_ax.transAxes, linespacing=1.5
    )
    return save_figure(fig, stem, formats)
