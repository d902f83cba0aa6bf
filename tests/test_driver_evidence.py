"""Driver-evidence scores against scikit-learn and brute-force references written from the definitions."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from sklearn.metrics import average_precision_score, roc_auc_score

from pasmap.evaluation.driver_evidence import (
    LOGIT_BINS,
    TrialEvidence,
    auroc_from_histograms,
    average_precision_from_histograms,
    bin_scores,
    calibrate_thresholds,
    eligible_for_lead_time,
    frame_labels,
    frame_scores,
    lead_time_s,
    pedestrian_cells,
    score_histograms,
    warning_threshold,
)
from pasmap.evaluation.evidence_block import driver_evidence_block


def _centres(bins):
    """Probabilities at the centres of log-odds bins (distinct bins -> no ties within a bin)."""
    logit = (np.asarray(bins) + 0.5) * (20.0 / LOGIT_BINS) - 10.0
    return 1.0 / (1.0 + np.exp(-logit))


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(5, 300))
def test_ap_and_auroc_equal_sklearn_when_scores_sit_in_bins(seed, n):
    rng = np.random.default_rng(seed)
    p = _centres(rng.integers(0, LOGIT_BINS, n))
    y = rng.random(n) < 0.3
    if y.all() or not y.any():
        y[0] = ~y[0]
    h = score_histograms(p, y)
    assert float(average_precision_from_histograms(h)) == pytest.approx(average_precision_score(y, p), abs=1e-12)
    assert float(auroc_from_histograms(h)) == pytest.approx(roc_auc_score(y, p), abs=1e-12)


def test_ap_of_continuous_scores_is_close_to_sklearn():
    rng = np.random.default_rng(0)
    y = rng.random(50_000) < 0.1
    p = 1.0 / (1.0 + np.exp(-(rng.normal(size=y.size) + 1.5 * y - 1.0)))
    h = score_histograms(p, y)
    assert float(average_precision_from_histograms(h)) == pytest.approx(average_precision_score(y, p), abs=5e-3)
    assert float(auroc_from_histograms(h)) == pytest.approx(roc_auc_score(y, p), abs=2e-3)


def test_constant_score_has_ap_equal_to_the_positive_rate():
    y = np.array([1, 0, 0, 0, 1, 0, 0, 0], bool)
    h = score_histograms(np.full(8, 0.5), y)
    assert float(average_precision_from_histograms(h)) == pytest.approx(0.25)
    assert float(auroc_from_histograms(h)) == pytest.approx(0.5)


def test_bins_are_monotone_in_probability():
    p = np.sort(np.random.default_rng(1).random(1000))
    assert np.all(np.diff(bin_scores(p)) >= 0)
    assert bin_scores([0.0, 1.0]).tolist() == [0, LOGIT_BINS - 1]


def test_pedestrian_cells_frame_scores_and_labels_on_a_hand_made_grid():
    hidden = np.zeros((2, 3, 3), bool)
    hidden[:, :, 2] = True
    covered = np.zeros_like(hidden)
    covered[:, 0, 2] = True  # the shelter
    cells = pedestrian_cells(hidden, covered)
    assert cells[0].sum() == 2 and not cells[0, 0, 2]
    prob = np.full((2, 3, 3), 0.1)
    prob[:, 0, 2] = 0.99  # high on the shelter: not a pedestrian cell, must not count
    prob[1, 2, 2] = 0.7
    assert frame_scores(prob, cells).tolist() == [0.1, 0.7]
    truth = np.zeros_like(hidden)
    truth[:, 0, 2] = True
    truth[1, 1, 2] = True
    assert frame_labels(truth, cells).tolist() == [False, True]


def _brute_threshold(maxima, share):
    """Lowest candidate threshold (from a fine grid and the values themselves) meeting the share."""
    candidates = np.unique(np.concatenate([maxima, np.nextafter(maxima, np.inf), [0.0]]))
    for c in candidates:
        if np.mean(maxima >= c) <= share + 1e-12:
            return c
    return np.inf


@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(0, 1), min_size=1, max_size=40), st.sampled_from([0.0, 0.1, 0.25]))
def test_warning_threshold_is_the_lowest_meeting_the_share(values, share):
    maxima = np.array(values)
    th = warning_threshold(maxima, share)
    assert np.mean(maxima >= th) <= share + 1e-12
    assert th == _brute_threshold(maxima, share)


def test_lead_time_on_a_hand_made_trial():
    t = np.arange(10) * 0.1
    hidden = np.array([0, 1, 1, 1, 1, 1, 0, 0, 0, 0], bool)
    seen = np.array([1, 0, 0, 0, 0, 0, 1, 1, 0, 0], bool)
    assert eligible_for_lead_time(hidden, seen) == 6  # the first sight *after* being hidden
    score = np.array([0.9, 0.1, 0.2, 0.6, 0.7, 0.1, 0.9, 0.9, 0.9, 0.9])
    assert lead_time_s(t, score, hidden, 6, 0.5) == pytest.approx(0.3)  # warned at step 3
    assert lead_time_s(t, score, hidden, 6, 0.95) == 0.0  # never warned before the lidar
    # A warning before the pedestrian is hidden (step 0) does not count.
    assert lead_time_s(t, score, hidden, 6, 0.85) == 0.0
    assert eligible_for_lead_time(hidden, np.zeros(10, bool)) is None


def _trial(rng, positive, n=30):
    t = np.arange(n) / 30.0
    hidden = np.zeros(n, bool)
    seen = np.zeros(n, bool)
    frame_positive = np.zeros(n, bool)
    if positive:
        hidden[:20] = True
        seen[20:] = True
        frame_positive[:20] = True
    good = np.where(frame_positive, 0.6, 0.2) + 0.1 * rng.random(n)
    flat = 0.3 + 0.1 * rng.random(n)
    cells = {m: score_histograms(s, frame_positive) for m, s in (("good", good), ("flat", flat))}
    return TrialEvidence(
        f"t{rng.integers(1e9)}", "g", t, frame_positive, hidden, seen, {"good": good, "flat": flat}, cells
    )


def test_block_prefers_the_informative_method_and_identical_methods_tie():
    rng = np.random.default_rng(0)
    val = [_trial(rng, i % 2 == 0) for i in range(40)]
    test = [_trial(rng, i % 2 == 0) for i in range(60)]
    thresholds = calibrate_thresholds(val, ["good", "flat"])
    block = driver_evidence_block(test, ["good", "flat"], "flat", thresholds, n_boot=200)
    good = block["methods"]["good"]
    assert good["frame_ap"] == pytest.approx(1.0)
    assert good["lead_time_s_mean"] == pytest.approx(20 / 30.0)
    assert good["warned_before_lidar_share"] == 1.0
    # On the trials the threshold was fixed on, at most 10% of the negatives warn.
    on_val = driver_evidence_block(val, ["good", "flat"], "flat", thresholds, n_boot=10)
    assert on_val["methods"]["good"]["false_warning_trial_share"] <= 0.1
    assert on_val["methods"]["flat"]["false_warning_trial_share"] <= 0.1
    diff, lo, hi = block["paired_vs_reference"]["good"]["frame_ap"]
    assert lo > 0 and lo <= diff <= hi
    same = driver_evidence_block(test, ["good", "flat"], "good", {"good": 0.5, "flat": 0.5}, n_boot=50)
    assert same["n_test_trials"] == 60 and same["n_trials_without"] == 30
    # A method compared with itself: zero difference and a zero-width interval.
    twin = [
        TrialEvidence(
            t.episode_id,
            t.group,
            t.time_s,
            t.frame_positive,
            t.pedestrian_hidden,
            t.pedestrian_seen,
            {"a": t.frame_score["good"], "b": t.frame_score["good"]},
            {"a": t.cell_histograms["good"], "b": t.cell_histograms["good"]},
        )
        for t in test
    ]
    block = driver_evidence_block(twin, ["a", "b"], "a", {"a": 0.5, "b": 0.5}, n_boot=50)
    assert block["paired_vs_reference"]["b"]["frame_ap"] == [0.0, 0.0, 0.0]


def test_trial_evidence_follows_the_pedestrian_the_lidar_sees_first_after_hiding():
    from pasmap.evaluation.driver_evidence import threshold_rule, trial_evidence

    n = 6
    truth = np.zeros((n, 1, 2), bool)
    truth[:, 0, 1] = True
    hidden = np.ones_like(truth)
    covered = np.zeros_like(truth)
    hidden_each = np.array([[1, 1], [1, 1], [1, 1], [0, 1], [0, 1], [0, 0]], bool)
    seen_each = np.array([[0, 0], [0, 0], [0, 0], [0, 0], [1, 0], [0, 1]], bool)
    ev = trial_evidence(
        "e", "g", np.arange(n) * 0.5, truth, hidden, covered, hidden_each, seen_each, {"m": np.full(truth.shape, 0.7)}
    )
    assert ev.pedestrian_hidden.tolist() == hidden_each[:, 0].tolist()  # seen at step 4, before the other
    assert eligible_for_lead_time(ev.pedestrian_hidden, ev.pedestrian_seen) == 4
    assert lead_time_s(ev.time_s, ev.frame_score["m"], ev.pedestrian_hidden, 4, 0.5) == pytest.approx(2.0)
    assert threshold_rule([ev]) == "frames"  # every trial has a hidden pedestrian


def test_block_without_trials_reports_undefined_scores():
    block = driver_evidence_block([], ["a", "b"], "a", {"a": 0.5, "b": 0.5}, n_boot=10)
    assert block["n_test_trials"] == 0
    assert np.isnan(block["methods"]["b"]["frame_ap"])
