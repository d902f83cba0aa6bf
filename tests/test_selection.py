"""pasmap.selection: the threshold rule against a brute force, folds by group, and the shared fits."""

from __future__ import annotations

import numpy as np
import pytest

from pasmap.imputation import ImputationConfig
from pasmap.lidar import CellState, InverseSensorModel
from pasmap.metrics import image_similarity, image_similarity_batch
from pasmap.selection import StackedFits, lowest_psi_threshold, psi_by_threshold, select_sensor_model_by_grouped_cv


def test_psi_by_threshold_is_the_frame_mean_over_every_held_out_episode():
    rng = np.random.default_rng(0)
    episodes = []
    for n in (3, 5):
        post = rng.random((n, 6, 6))
        truth = rng.random((n, 6, 6)) < 0.4
        episodes.append((post, truth, None))
    thresholds = (0.3, 0.5, 0.7)
    got = psi_by_threshold(iter(episodes), thresholds)
    for t in thresholds:
        frames = [image_similarity(p[i] >= t, y[i]) for p, y, _ in episodes for i in range(p.shape[0])]
        assert got[t] == pytest.approx(np.mean(frames), rel=1e-12)


def test_psi_by_threshold_with_scored_cells_equals_frame_by_frame_psi():
    # Skewed probabilities: many frames are classed alike at neighbouring thresholds.
    rng = np.random.default_rng(1)
    episodes = []
    for n, shared_mask in ((4, False), (6, True), (0, False)):
        post = rng.beta(0.3, 3.0, size=(n, 5, 7))
        truth = rng.random((n, 5, 7)) < 0.3
        valid = rng.random((5, 7) if shared_mask else (n, 5, 7)) < 0.7
        episodes.append((post, truth, valid))
    thresholds = (0.15, 0.2, 0.25, 0.5, 0.55, 0.85)
    got = psi_by_threshold(iter(episodes), thresholds)
    for t in thresholds:
        frames = [
            float(image_similarity_batch(p[i : i + 1] >= t, y[i : i + 1], np.broadcast_to(v, p.shape)[i : i + 1])[0])
            for p, y, v in episodes
            for i in range(p.shape[0])
        ]
        assert got[t] == pytest.approx(np.mean(frames), rel=1e-12)


def test_lowest_psi_threshold_breaks_ties_towards_0_6():
    assert lowest_psi_threshold({0.3: 1.0, 0.5: 0.2, 0.7: 0.2}) == 0.5
    assert lowest_psi_threshold({0.55: 0.2, 0.65: 0.2, 0.7: 0.2}) in (0.55, 0.65)
    assert lowest_psi_threshold({0.2: 0.5, 0.6: 0.5, 0.9: 0.5}) == 0.6


def _episodes(n_episodes: int, seed: int):
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n_episodes):
        n = 30
        x = rng.normal(size=(n, 3))
        truth = np.zeros((n, 2, 2), dtype=bool)
        truth[:, 0, 0] = x[:, 0] > 0  # the first feature tells the hidden cell
        states = np.full((n, 2, 2), CellState.FREE, dtype=np.int8)
        states[:, 0, 0] = CellState.UNKNOWN
        out.append((x, truth, states, np.ones_like(truth)))
    return [list(a) for a in zip(*out, strict=True)]


def test_selection_prefers_the_candidate_that_sees_the_signal_and_shares_fits():
    features, truth, states, valid = _episodes(6, 1)
    groups = ["a", "b", "c", "a", "b", "c"]
    base = {"fuse_cells": "hidden", "hidden_prior": "base_rate", "random_state": 0}
    candidates = {
        "informed": ImputationConfig(n_actions=4, **base),
        "blind": ImputationConfig(n_actions=1, **base),
    }
    fits = StackedFits(features, truth, states, valid)
    choice = select_sensor_model_by_grouped_cv(
        features, truth, states, valid, groups, candidates, InverseSensorModel(), n_folds=3, fit=fits
    )
    assert choice.best == "informed"
    assert choice.log_loss["informed"] < choice.log_loss["blind"]
    assert choice.n_folds == 3
    assert len(fits) == 2 * 3  # each candidate fitted once per inner fold
    again = fits(candidates["informed"], (1, 2, 4, 5))
    assert again is fits(candidates["informed"], (1, 2, 4, 5))  # cached, not refitted
    assert len(fits) == 2 * 3
