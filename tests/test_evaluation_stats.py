"""One AP/AUROC from histograms and one bootstrap: closed forms, scikit-learn and exact integer sums."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from sklearn.metrics import roc_auc_score

from pasmap.evaluation import HistogramAuroc
from pasmap.evaluation.bootstrap import (
    counts_from_indices,
    mean_interval,
    multinomial_counts,
    paired_difference,
    percentile_interval,
    resample_indices,
    wilson_interval,
)
from pasmap.evaluation.histograms import auroc_from_histograms


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(2, 200), bins=st.integers(2, 50))
def test_auroc_of_integer_and_float_counts_agree_with_sklearn(seed, n, bins):
    rng = np.random.default_rng(seed)
    y = rng.random(n) < 0.4
    if y.all() or not y.any():
        y[0] = not y[0]
    score_bin = rng.integers(0, bins, size=n)
    counts = np.zeros((2, bins), dtype=np.int64)
    np.add.at(counts, (y.astype(int), score_bin), 1)
    expected = roc_auc_score(y, score_bin)
    assert float(auroc_from_histograms(counts)) == pytest.approx(expected, abs=1e-12)
    assert float(auroc_from_histograms(counts.astype(float))) == pytest.approx(expected, abs=1e-12)


def test_auroc_is_nan_without_a_positive_or_a_negative_and_batches_over_leading_axes():
    assert math.isnan(float(auroc_from_histograms([[3, 1], [0, 0]])))
    assert math.isnan(float(auroc_from_histograms([[0, 0], [2, 2]])))
    stacked = np.array([[[1, 0], [0, 1]], [[0, 1], [1, 0]], [[1, 1], [1, 1]]])
    np.testing.assert_allclose(auroc_from_histograms(stacked), [1.0, 0.0, 0.5])


def test_integer_counts_stay_exact_where_float_sums_would_round_or_int64_overflow():
    """Counts so large that float64 products lose digits, and then so large that int64 would overflow."""
    from fractions import Fraction

    for big in (10**8, 3 * 10**9):
        counts = np.array([[big, big + 1, 0], [0, big, big + 7]], dtype=np.int64)
        n_pos, n_neg = 2 * big + 7, 2 * big + 1
        wins = Fraction(big * big + (big + 7) * (2 * big + 1)) + Fraction(big * (big + 1), 2)
        assert float(auroc_from_histograms(counts)) == pytest.approx(float(wins / (n_pos * n_neg)), rel=1e-15)


def test_histogram_auroc_accumulates_cells_like_one_histogram():
    rng = np.random.default_rng(3)
    p, y = rng.random(500), rng.random(500) < 0.3
    acc = HistogramAuroc(n_bins=100)
    acc.update(p[:200], y[:200])
    acc.update(p[200:], y[200:])
    assert acc.auroc == pytest.approx(roc_auc_score(y, np.minimum((p * 100).astype(int), 99)), abs=1e-12)


def test_resample_counts_sum_to_the_number_of_trials():
    idx = resample_indices(7, 50, seed=0, stream=4)
    counts = counts_from_indices(idx, 7)
    assert counts.shape == (50, 7) and (counts.sum(axis=1) == 7).all()
    for row, picks in zip(counts, idx, strict=True):
        np.testing.assert_array_equal(row, np.bincount(picks, minlength=7))
    multi = multinomial_counts(7, 50, seed=0, stream=7001)
    assert multi.shape == (50, 7) and (multi.sum(axis=1) == 7).all()
    assert multinomial_counts(0, 5, seed=0, stream=1).shape == (5, 0)


def test_streams_are_independent_and_seeds_reproduce():
    a = resample_indices(20, 10, seed=1, stream=4)
    np.testing.assert_array_equal(a, resample_indices(20, 10, seed=1, stream=4))
    assert not np.array_equal(a, resample_indices(20, 10, seed=1, stream=17))


def test_percentile_interval_ignores_non_finite_samples():
    assert percentile_interval(np.arange(101.0)) == (2.5, 97.5)
    assert percentile_interval([np.nan, np.inf, 1.0, 1.0]) == (1.0, 1.0)
    assert all(math.isnan(v) for v in percentile_interval([np.nan]))


def test_mean_and_paired_intervals():
    mean, lo, hi = mean_interval([2.0] * 10, 200, seed=0)
    assert (mean, lo, hi) == (2.0, 2.0, 2.0)
    assert all(math.isnan(v) for v in mean_interval([], 10, seed=0))
    diff = paired_difference([1.0, 2.0, 4.0], [0.0, 1.0, 3.0], 100, seed=0)
    assert diff == (1.0, 1.0, 1.0)
    with pytest.raises(ValueError, match="same trials"):
        paired_difference([1.0], [1.0, 2.0], 10, seed=0)


def test_wilson_interval_closed_form():
    lo, hi = wilson_interval(0, 20)
    assert lo == 0.0 and hi == pytest.approx(3.8415 / (20 + 3.8415), rel=1e-4)
    lo, hi = wilson_interval(10, 20)
    assert lo == pytest.approx(1 - hi)
    assert all(math.isnan(v) for v in wilson_interval(0, 0))


@pytest.mark.parametrize(("n", "n_boot"), [(1, 1), (2, 99), (7, 100), (13, 101), (1005, 250), (31, 1000)])
def test_multinomial_counts_are_one_draw_of_every_resample(n, n_boot):
    """Drawn a hundred resamples at a time, the counts are those of one multinomial draw of all."""
    rng = np.random.default_rng(np.random.SeedSequence([5, 7001]))
    whole = rng.multinomial(n, np.full(n, 1.0 / n), size=n_boot).astype(float)
    got = multinomial_counts(n, n_boot, seed=5, stream=7001)
    assert got.dtype == np.float64 and got.tobytes() == whole.tobytes()


def test_multinomial_counts_in_a_narrow_integer_type_are_the_same_counts():
    """uint16 holds every count of up to 65,535 trials exactly (none exceeds n); a type too narrow
    for n is refused rather than wrapped."""
    wide = multinomial_counts(300, 120, seed=2, stream=7001)
    narrow = multinomial_counts(300, 120, seed=2, stream=7001, dtype=np.uint16)
    assert narrow.dtype == np.uint16 and np.array_equal(narrow.astype(np.float64), wide)
    assert multinomial_counts(255, 3, seed=0, stream=1, dtype=np.uint8).dtype == np.uint8
    with pytest.raises(ValueError, match="300 draws may not fit uint8"):
        multinomial_counts(300, 3, seed=0, stream=1, dtype=np.uint8)
