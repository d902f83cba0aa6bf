"""The driver-evidence bootstrap against its definition written out densely.

The block stacks the test trials' histograms sparsely and resamples them with a sparse product.
The reference here is the definition: every trial's dense ``(2, LOGIT_BINS)`` histogram
(:func:`score_histograms`), stacked, multiplied by the bootstrap's multinomial weights, and read
off with :func:`average_precision_from_histograms`. Integer counts times integer weights are exact
in any order of summation, so the two must agree bit for bit.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import sparse

from pasmap.evaluation.bootstrap import multinomial_counts, percentile_interval
from pasmap.evaluation.driver_evidence import (
    LOGIT_BINS,
    TrialEvidence,
    average_precision_from_histograms,
    compact_histogram,
    score_histograms,
)
from pasmap.evaluation.evidence_block import (
    _BOOTSTRAP_STREAM,
    _cell_histograms,
    _count_type,
    _frame_histograms,
    _resampled,
    _total,
    _weighted_sums,
    driver_evidence_block,
)


def _trials(seed: int, n: int, dense_cells: bool = False) -> list[TrialEvidence]:
    """Random trials: frame scores spread over the whole probability range (ties within bins
    included), cell histograms with counts in many bins, some trials without a positive frame."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        steps = int(rng.integers(1, 60))
        positive = rng.random(steps) < (0.4 if i % 3 else 0.0)
        hidden = positive.copy()
        seen = np.zeros(steps, bool)
        seen[steps // 2 :] = ~hidden[steps // 2 :]
        scores = {m: rng.random(steps) ** rng.uniform(0.2, 6.0) for m in ("a", "b")}
        scores["b"][::7] = 0.5  # repeated values: several frames in one bin
        cells = {}
        for m in ("a", "b"):
            n_cells = int(rng.integers(0, 400))
            hist = score_histograms(rng.random(n_cells) ** 3, rng.random(n_cells) < 0.2)
            cells[m] = hist if dense_cells else compact_histogram(hist)
        out.append(TrialEvidence(f"t{i}", "g", np.arange(steps) * 0.1, positive, hidden, seen, scores, cells))
    return out


def _dense_frames(trials, method):
    return np.stack([score_histograms(t.frame_score[method], t.frame_positive) for t in trials]).reshape(
        len(trials), -1
    )


def _dense_cells(trials, method):
    return np.stack(
        [np.asarray(sparse.csr_array(t.cell_histograms[method]).toarray(), dtype=np.int64) for t in trials]
    ).reshape(len(trials), -1)


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 80), st.booleans())
def test_sparse_stacks_and_resamples_equal_the_dense_definition_bit_for_bit(seed, n, dense_cells):
    trials = _trials(seed, n, dense_cells)
    weights = multinomial_counts(n, 300, seed, _BOOTSTRAP_STREAM)
    for method in ("a", "b"):
        for stacked, dense in (
            (_frame_histograms(trials, method), _dense_frames(trials, method)),
            (_cell_histograms(trials, method), _dense_cells(trials, method)),
        ):
            assert stacked is not None
            assert stacked.indices.dtype == stacked.indptr.dtype == np.int32  # not copied to int64
            assert np.array_equal(stacked.toarray(), dense)
            total = _total(stacked)
            assert total.dtype == np.int64 and np.array_equal(total, dense.sum(axis=0).reshape(2, LOGIT_BINS))
            resampled = _resampled(weights, stacked)
            reference = (weights @ dense).reshape(-1, 2, LOGIT_BINS)
            assert resampled.flags.c_contiguous and resampled.dtype == np.float64
            assert np.array_equal(resampled, reference)
            assert np.array_equal(
                average_precision_from_histograms(resampled),
                average_precision_from_histograms(reference),
                equal_nan=True,
            )


def test_block_intervals_equal_the_dense_bootstrap_written_out():
    trials = _trials(5, 70)
    n_boot, seed = 250, 3  # resampled 100 at a time: chunks of 100, 100 and 50
    block = driver_evidence_block(trials, ["a", "b"], "a", {"a": 0.5, "b": 0.5}, n_boot=n_boot, seed=seed)
    weights = multinomial_counts(len(trials), n_boot, seed, _BOOTSTRAP_STREAM)
    for key, stack in (("frame_ap", _dense_frames), ("pedestrian_cell_ap", _dense_cells)):
        point = {m: float(average_precision_from_histograms(stack(trials, m).sum(axis=0).reshape(2, -1))) for m in "ab"}
        boot = {
            m: average_precision_from_histograms((weights @ stack(trials, m)).reshape(-1, 2, LOGIT_BINS)) for m in "ab"
        }
        assert block["methods"]["b"][key] == point["b"]
        expected = [point["b"] - point["a"], *percentile_interval(boot["b"] - boot["a"])]
        assert block["paired_vs_reference"]["b"][key] == expected


def test_a_trial_without_cell_histograms_gives_no_cell_scores():
    trials = _trials(1, 4)
    trials[2].cell_histograms.pop("a")
    assert _cell_histograms(trials, "a") is None
    assert _cell_histograms([], "a") is None
    block = driver_evidence_block(trials, ["a", "b"], "b", {"a": 0.5, "b": 0.5}, n_boot=20)
    assert np.isnan(block["methods"]["a"]["pedestrian_cell_ap"])
    assert np.isfinite(block["methods"]["a"]["frame_ap"])


@pytest.mark.parametrize(("n", "n_boot"), [(70, 250), (1005, 1000), (3, 99), (0, 5)])
def test_resampled_means_from_integer_counts_equal_the_float_product(n, n_boot):
    """The lead-time bootstrap's weighted sums from uint16 counts, a hundred resamples at a time,
    are the float64 product of all resamples at once, bit for bit."""
    counts = multinomial_counts(n, n_boot, 4, _BOOTSTRAP_STREAM, _count_type(n))
    weights = multinomial_counts(n, n_boot, 4, _BOOTSTRAP_STREAM)
    assert counts.dtype == np.uint16
    values = np.random.default_rng(n).random(n) * (np.arange(n) % 3 > 0)
    got = _weighted_sums(counts, values)
    assert got.dtype == np.float64 and got.tobytes() == (weights @ values).tobytes()
