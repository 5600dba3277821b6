"""Tests of the statistics (rem2d_mj/analysis/stats.py) against scipy and hand-computed values."""

from __future__ import annotations

import csv
import itertools

import numpy as np
import pytest
from scipy import stats as scipy_stats

from rem2d_mj.analysis.stats import (
    TEST_FIELDS,
    confidence_band,
    holm_adjust,
    pad_series,
    pairwise_mann_whitney,
    percentile_band,
    write_tests_csv,
)

SAMPLES = {
    "direct": [30.1, 35.2, 28.4, 40.0, 33.3, 31.9],
    "lsystem": [29.5, 36.0, 41.2, 27.7, 38.8],
    "cppn": [12.0, 14.5, 11.1, 13.9, 15.0, 12.2, 13.3],
    "ce": [18.2, 9.9, 25.0, 14.4, 16.6, 13.8],
}


def test_known_samples_give_known_u_and_exact_p() -> None:
    # no overlap: U of the lower sample is 0; exact two-sided p = 2 / C(6, 3) = 0.1
    (test,) = pairwise_mann_whitney({"a": [1.0, 2.0, 3.0], "b": [4.0, 5.0, 6.0]})
    assert test.u_statistic == 0.0
    assert test.p_value == pytest.approx(0.1)
    assert (test.n_a, test.n_b, test.median_a, test.median_b) == (3, 3, 2.0, 5.0)


def test_four_groups_give_the_six_tests_scipy_gives() -> None:
    tests = pairwise_mann_whitney(SAMPLES)
    assert [(t.a, t.b) for t in tests] == list(itertools.combinations(SAMPLES, 2))
    for t in tests:
        expected = scipy_stats.mannwhitneyu(SAMPLES[t.a], SAMPLES[t.b], alternative="two-sided")
        assert t.u_statistic == expected.statistic
        assert t.p_value == expected.pvalue
        assert t.median_a == np.median(SAMPLES[t.a])


def test_ties_use_scipy_too() -> None:
    a, b = [5.0, 5.0, 5.0, 6.0, 7.0], [5.0, 6.0, 6.0, 8.0]
    (test,) = pairwise_mann_whitney({"a": a, "b": b})
    expected = scipy_stats.mannwhitneyu(a, b, alternative="two-sided")
    assert (test.u_statistic, test.p_value) == (expected.statistic, expected.pvalue)


def test_holm_adjustment() -> None:
    assert holm_adjust([0.01, 0.04, 0.03]) == pytest.approx([0.03, 0.06, 0.06])
    assert holm_adjust([0.5, 0.9]) == [1.0, 1.0]
    tests = pairwise_mann_whitney(SAMPLES)
    assert [t.p_holm for t in tests] == pytest.approx(holm_adjust([t.p_value for t in tests]))


def test_bad_groups_are_refused() -> None:
    with pytest.raises(ValueError, match="at least 2 groups"):
        pairwise_mann_whitney({"a": [1.0]})
    with pytest.raises(ValueError, match="'b' is empty"):
        pairwise_mann_whitney({"a": [1.0], "b": []})


def test_tests_csv_round_trip(tmp_path) -> None:
    tests = pairwise_mann_whitney(SAMPLES)
    path = tmp_path / "tests.csv"
    write_tests_csv(tests, path)
    with open(path, newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    assert tuple(rows[0]) == TEST_FIELDS
    assert len(rows) == 6
    for row, t in zip(rows, tests, strict=True):
        assert (row["encoding_a"], row["encoding_b"]) == (t.a, t.b)
        assert float(row["p_value"]) == t.p_value
        assert float(row["u_statistic"]) == t.u_statistic


def test_confidence_band_matches_scipy_t_interval() -> None:
    rng = np.random.default_rng(3)
    values = rng.normal(10.0, 2.0, size=(7, 5))
    mean, low, high = confidence_band(values, 0.95)
    for g in range(5):
        column = values[:, g]
        lo, hi = scipy_stats.t.interval(
            0.95, len(column) - 1, loc=column.mean(), scale=scipy_stats.sem(column)
        )
        assert mean[g] == pytest.approx(column.mean())
        assert (low[g], high[g]) == pytest.approx((lo, hi))


def test_bands_use_the_runs_that_reached_each_generation() -> None:
    values = pad_series([[1.0, 2.0, 3.0], [3.0, 4.0], [5.0]])
    assert values.shape == (3, 3)
    assert np.isnan(values[2, 1:]).all()
    mean, low, high = confidence_band(values)
    assert mean == pytest.approx([3.0, 3.0, 3.0])
    assert low[2] == high[2] == 3.0  # one run: no spread to estimate
    median, q25, q75 = percentile_band(values)
    assert median == pytest.approx([3.0, 3.0, 3.0])
    assert (q25[0], q75[0]) == pytest.approx((2.0, 4.0))


def test_bands_refuse_empty_columns() -> None:
    with pytest.raises(ValueError, match="at least one value"):
        percentile_band(np.full((2, 2), np.nan))
    with pytest.raises(ValueError, match="outside"):
        confidence_band(np.ones((2, 2)), 1.5)
