"""Conformance of the per-cell sensor models and the empirical table against hand counts."""

from __future__ import annotations

import numpy as np
import pytest

from pasmap.sensor_models import EmpiricalCellModel

MODELS = [EmpiricalCellModel(alpha=1.0), EmpiricalCellModel(alpha=0.1)]


def _data(seed=0, n=500, cells=12, k=5):
    rng = np.random.default_rng(seed)
    occupied = rng.random((n, cells)) < 0.2
    actions = rng.integers(0, k, n)
    return occupied, actions, k


@pytest.mark.parametrize("model", MODELS)
def test_fit_returns_self_and_likelihoods_sum_to_one(model):
    occupied, actions, k = _data()
    assert model.fit(occupied, actions, k) is model
    lik = np.exp(model.log_likelihood())
    assert lik.shape == (2, 12, k)
    np.testing.assert_allclose(lik.sum(axis=2), 1.0, atol=1e-12)
    assert (lik > 0).all()


@pytest.mark.parametrize("model", MODELS)
def test_refit_is_identical(model):
    occupied, actions, k = _data(seed=4)
    first = model.fit(occupied, actions, k).log_likelihood().copy()
    second = type(model)(alpha=model.alpha).fit(occupied, actions, k).log_likelihood()
    np.testing.assert_array_equal(first, second)


def test_hand_counts():
    occupied = np.array([[True, False], [True, False], [False, False], [True, True]])
    actions = np.array([0, 1, 1, 0])
    model = EmpiricalCellModel(alpha=1.0).fit(occupied, actions, 2)
    # cell 0 occupied with actions 0, 1, 0 -> p(a=0 | occ) = (2 + 1) / (3 + 2)
    assert np.exp(model.log_lik_[1, 0, 0]) == pytest.approx(3 / 5)
    # cell 0 free only with action 1 -> p(a=0 | free) = (0 + 1) / (1 + 2)
    assert np.exp(model.log_lik_[0, 0, 0]) == pytest.approx(1 / 3)
    llr = model.log_likelihood_ratio(np.array([0]))
    assert llr[0, 0] == pytest.approx(np.log(3 / 5) - np.log(1 / 3))
    np.testing.assert_allclose(model.occupancy_rate_, [0.75, 0.25])


def test_bad_input():
    with pytest.raises(ValueError, match="boolean"):
        EmpiricalCellModel().fit(np.zeros((3, 2)), np.zeros(3, int), 2)
    with pytest.raises(ValueError, match="actions must lie"):
        EmpiricalCellModel().fit(np.zeros((3, 2), bool), np.array([0, 1, 5]), 2)
    with pytest.raises(ValueError, match="alpha"):
        EmpiricalCellModel(alpha=0).fit(np.zeros((3, 2), bool), np.zeros(3, int), 2)
