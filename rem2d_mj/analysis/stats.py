"""Statistics of the paper's results: accumulated best fitness, pairwise tests, bands over runs.

The paper ("Performance analysis") compares the encodings' accumulated best fitness (the best
fitness a run found, its last ``best_so_far``) with six two-sided Mann-Whitney U tests, one per
pair of encodings. :func:`pairwise_mann_whitney` runs them with
:func:`scipy.stats.mannwhitneyu` (``alternative="two-sided"``, scipy's default method: exact for
small samples without ties, else the normal approximation with tie and continuity corrections).
The p-values are reported unadjusted, as in the paper; the CSV also lists Holm's adjustment for
the family of tests.

Curves over generations are summarised across runs by :func:`percentile_band` (median and
25-75 % band, Figure 5) and :func:`confidence_band` (mean and Student-t 95 % confidence interval,
Figure 7). Runs of different lengths (runs in progress) are padded with NaN; each generation is
summarised over the runs that reached it.
"""

from __future__ import annotations

import csv
import itertools
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import stats as scipy_stats

from rem2d_mj.atomic import atomic_path

__all__ = [
    "TEST_FIELDS",
    "PairwiseTest",
    "confidence_band",
    "holm_adjust",
    "pad_series",
    "pairwise_mann_whitney",
    "percentile_band",
    "write_tests_csv",
]

TEST_FIELDS = (
    "encoding_a",
    "encoding_b",
    "n_a",
    "n_b",
    "median_a",
    "median_b",
    "u_statistic",
    "p_value",
    "p_holm",
)


@dataclass(frozen=True, slots=True, kw_only=True)
class PairwiseTest:
    """One two-sided Mann-Whitney U test between the samples of groups ``a`` and ``b``.

    ``u_statistic`` is scipy's U of sample ``a``; ``p_holm`` is the Holm-adjusted p-value within
    the family of tests it was computed with.
    """

    a: str
    b: str
    n_a: int
    n_b: int
    median_a: float
    median_b: float
    u_statistic: float
    p_value: float
    p_holm: float

    def as_row(self) -> dict[str, object]:
        """The test as a CSV row (see :data:`TEST_FIELDS`)."""
        return {
            "encoding_a": self.a,
            "encoding_b": self.b,
            "n_a": self.n_a,
            "n_b": self.n_b,
            "median_a": self.median_a,
            "median_b": self.median_b,
            "u_statistic": self.u_statistic,
            "p_value": self.p_value,
            "p_holm": self.p_holm,
        }


def holm_adjust(p_values: Sequence[float]) -> list[float]:
    """Holm's step-down adjusted p-values (same order as given, capped at 1)."""
    m = len(p_values)
    order = sorted(range(m), key=lambda i: p_values[i])
    adjusted = [0.0] * m
    running = 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (m - rank) * p_values[i]))
        adjusted[i] = running
    return adjusted


def pairwise_mann_whitney(samples: Mapping[str, Sequence[float]]) -> list[PairwiseTest]:
    """A two-sided Mann-Whitney U test for every pair of groups (in the mapping's order).

    Args:
        samples: group name -> sample (for the paper: encoding -> accumulated best fitness of
            each run). Four groups give the paper's six tests.

    Raises:
        ValueError: fewer than two groups, or an empty group.
    """
    if len(samples) < 2:
        raise ValueError(f"pairwise_mann_whitney: needs at least 2 groups, got {len(samples)}")
    for name, values in samples.items():
        if len(values) == 0:
            raise ValueError(f"pairwise_mann_whitney: group {name!r} is empty")
    pairs = list(itertools.combinations(samples, 2))
    raw = []
    for a, b in pairs:
        x = np.asarray(samples[a], dtype=float)
        y = np.asarray(samples[b], dtype=float)
        result = scipy_stats.mannwhitneyu(x, y, alternative="two-sided")
        raw.append((a, b, x, y, float(result.statistic), float(result.pvalue)))
    adjusted = holm_adjust([p for *_, p in raw])
    return [
        PairwiseTest(
            a=a,
            b=b,
            n_a=len(x),
            n_b=len(y),
            median_a=float(np.median(x)),
            median_b=float(np.median(y)),
            u_statistic=u,
            p_value=p,
            p_holm=p_adj,
        )
        for (a, b, x, y, u, p), p_adj in zip(raw, adjusted, strict=True)
    ]


def write_tests_csv(tests: Sequence[PairwiseTest], path: str | os.PathLike[str]) -> None:
    """Write the tests as CSV (columns :data:`TEST_FIELDS`), atomically."""
    with atomic_path(path) as tmp, open(tmp, "w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=TEST_FIELDS)
        writer.writeheader()
        writer.writerows(t.as_row() for t in tests)


def pad_series(series: Sequence[ArrayLike]) -> NDArray[np.float64]:
    """Stack 1-D series of different lengths into an array (runs, longest), padded with NaN."""
    arrays = [np.asarray(s, dtype=float) for s in series]
    length = max((len(a) for a in arrays), default=0)
    out = np.full((len(arrays), length), np.nan)
    for row, a in enumerate(arrays):
        out[row, : len(a)] = a
    return out


def _count(values: NDArray[np.float64]) -> NDArray[np.int64]:
    return np.sum(~np.isnan(values), axis=0)


def percentile_band(
    values: NDArray[np.float64], low: float = 25.0, high: float = 75.0
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Median and the ``low``-``high`` percentile band across runs, per column.

    Args:
        values: shape (runs, generations), NaN where a run has no value.
        low: lower percentile in [0, 100].
        high: upper percentile in [0, 100].

    Returns:
        (median, lower, upper), each of shape (generations,).
    """
    if values.size == 0 or np.any(_count(values) == 0):
        raise ValueError("percentile_band: every column needs at least one value")
    lower, median, upper = np.nanpercentile(values, [low, 50.0, high], axis=0)
    return median, lower, upper


def confidence_band(
    values: NDArray[np.float64], confidence: float = 0.95
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Mean and Student-t confidence interval of the mean across runs, per column.

    A column with a single run has a zero-width interval (no spread can be estimated).

    Args:
        values: shape (runs, generations), NaN where a run has no value.
        confidence: the interval's coverage in (0, 1).

    Returns:
        (mean, lower, upper), each of shape (generations,).
    """
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence_band: confidence {confidence} is outside (0, 1)")
    n = _count(values)
    if values.size == 0 or np.any(n == 0):
        raise ValueError("confidence_band: every column needs at least one value")
    mean = np.nanmean(values, axis=0)
    half = np.zeros_like(mean)
    several = n > 1
    if np.any(several):
        sem = np.nanstd(values[:, several], axis=0, ddof=1) / np.sqrt(n[several])
        half[several] = scipy_stats.t.ppf(0.5 + confidence / 2.0, n[several] - 1) * sem
    return mean, mean - half, mean + half
