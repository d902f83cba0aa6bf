"""Block-by-block computations that bound memory give exactly what the one-shot formulas give.

The estimator counts (cell, action) pairs, the hidden-cell base rate and fuses posteriors in blocks
of maps so that large training or validation sets never need a float copy of all maps at once
(issue 7). The blocks are shrunk here so that every path crosses several block boundaries, and
the results are compared with the definitions written out directly.
"""

from __future__ import annotations

import numpy as np
import pytest

import pasmap.imputation as imputation
import pasmap.sensor_models.empirical as empirical
from pasmap.imputation import ImputationConfig, PeopleAsSensors
from pasmap.lidar import CellState, InverseSensorModel
from pasmap.sensor_models import EmpiricalCellModel


def _data(n: int = 203, shape: tuple[int, int] = (3, 4), seed: int = 0):
    rng = np.random.default_rng(seed)
    features = rng.normal(size=(n, 21))
    truth = rng.random((n, *shape)) < 0.3
    states = rng.choice([CellState.FREE, CellState.OCCUPIED, CellState.UNKNOWN], size=(n, *shape)).astype(np.int8)
    valid = rng.random((n, *shape)) < 0.8
    return features, truth, states, valid


@pytest.mark.parametrize("with_valid", [False, True])
def test_counts_per_action_equal_the_definition(monkeypatch, with_valid):
    monkeypatch.setattr(empirical, "_COUNT_BLOCK_ROWS", 16)
    _, truth, _, valid = _data()
    occ = truth.reshape(truth.shape[0], -1)
    mask = valid.reshape(occ.shape) if with_valid else np.ones_like(occ)
    actions = np.arange(occ.shape[0]) * 7 % 5
    model = EmpiricalCellModel().fit(occ, actions, 5, valid=mask if with_valid else None)
    for a in range(5):
        rows = actions == a
        assert np.array_equal(model.counts_[1, :, a], (occ[rows] & mask[rows]).sum(axis=0))
        assert np.array_equal(model.counts_[0, :, a], (~occ[rows] & mask[rows]).sum(axis=0))


def test_base_rate_counts_equal_the_definition(monkeypatch):
    monkeypatch.setattr(imputation, "_POSTERIOR_BLOCK_ROWS", 16)
    _, truth, states, valid = _data()
    n_counted, n_occupied = imputation._hidden_counts(truth, valid, states)
    counted = valid & (states == CellState.UNKNOWN)
    assert np.array_equal(n_counted, counted.sum(axis=0).reshape(-1))
    assert np.array_equal(n_occupied, (truth & counted).sum(axis=0).reshape(-1))
    n_all, _ = imputation._hidden_counts(truth, None, None)
    assert np.all(n_all == truth.shape[0])


@pytest.mark.parametrize("options", [
    {"hidden_prior": "base_rate", "fuse_cells": "hidden"},
    {"feature_set": "distance_only"},
    {"sensor_model": "gmm"},
])  # fmt: skip
def test_blocked_fit_and_posterior_equal_one_block(monkeypatch, options):
    features, truth, states, _ = _data()
    config = ImputationConfig(n_actions=4, random_state=3, **options)
    ism = InverseSensorModel()
    whole = PeopleAsSensors(config).fit(features, truth, cell_states=states)
    expected = whole.posterior(features, states, ism)
    monkeypatch.setattr(imputation, "_POSTERIOR_BLOCK_ROWS", 32)
    monkeypatch.setattr(empirical, "_COUNT_BLOCK_ROWS", 16)
    blocked = PeopleAsSensors(config).fit(features, truth, cell_states=states)
    assert np.array_equal(blocked.hidden_rate_, whole.hidden_rate_)
    got = blocked.posterior(features, states, ism)
    if options.get("sensor_model") == "gmm":  # soft responsibilities: matrix products, last-digit noise
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12)
    else:
        assert np.array_equal(got, expected)
    # Blocks of the posterior are the posteriors of the blocks.
    assert np.array_equal(got[40:72], blocked.posterior(features[40:72], states[40:72], ism))
