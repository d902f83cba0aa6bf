"""The logit driver sensor model: estimator conventions, recovery of a known logit, no-information case."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.base import clone

from pasmap.errors import PasmapError
from pasmap.landmarks import LandmarkGrid, cell_likelihoods, posterior_over_cells
from pasmap.sensor_models.logit import LogitDriverModel


def _positions(rng: np.random.Generator, n: int) -> np.ndarray:
    return np.stack([rng.uniform(-12.5, 12.5, n), rng.uniform(0, 30, n)], axis=1)


def test_estimator_conventions() -> None:
    rng = np.random.default_rng(0)
    x = _positions(rng, 300)
    y = (x[:, 1] > 15).astype(int)
    model = LogitDriverModel(degree=2, C=0.5, random_state=3)
    assert model.fit(x, y) is model
    assert model.get_params()["degree"] == 2 and model.get_params()["C"] == 0.5
    fresh = clone(model)
    assert not hasattr(fresh, "classes_") and fresh.get_params() == model.get_params()
    proba = model.predict_proba(x)
    assert proba.shape == (300, 2)
    np.testing.assert_allclose(proba.sum(axis=1), 1.0)
    assert model.classes_.tolist() == [0, 1]
    # refits with the same seed are identical
    again = LogitDriverModel(degree=2, C=0.5, random_state=3).fit(x, y)
    np.testing.assert_array_equal(again.predict_proba(x), proba)
    assert (model.predict(x) == y).mean() > 0.9


def test_unfitted_and_bad_parameters() -> None:
    with pytest.raises(PasmapError, match="call fit"):
        LogitDriverModel().predict_proba(np.zeros((1, 2)))
    x, y = np.zeros((4, 2)), np.array([0, 1, 0, 1])
    for params, message in [({"degree": 0}, "degree"), ({"C": -1.0}, "C must be positive")]:
        with pytest.raises(PasmapError, match=message):
            LogitDriverModel(**params).fit(x, y)
    with pytest.raises(PasmapError, match="shape"):
        LogitDriverModel().fit(np.zeros(4), y)
    with pytest.raises(PasmapError, match="two different actions"):
        LogitDriverModel().fit(x, np.zeros(4))
    model = LogitDriverModel().fit(x + np.arange(4)[:, None], y)
    with pytest.raises(PasmapError, match="columns"):
        model.predict_proba(np.zeros((2, 3)))


def test_declared_classes_absent_from_training_get_zero() -> None:
    rng = np.random.default_rng(1)
    x = _positions(rng, 200)
    y = rng.choice([0, 2, 4], size=200)
    model = LogitDriverModel(classes=range(5)).fit(x, y)
    proba = model.predict_proba(x)
    assert model.classes_.tolist() == [0, 1, 2, 3, 4] and proba.shape == (200, 5)
    assert (proba[:, [1, 3]] == 0).all()
    np.testing.assert_allclose(proba.sum(axis=1), 1.0)


def test_recovers_a_known_multinomial_logit() -> None:
    # true model: logits (0, 0.2 X, -0.15 Z + 2): computed by hand, not by the code under test
    rng = np.random.default_rng(2)
    x = _positions(rng, 20_000)
    logits = np.stack([np.zeros(len(x)), 0.2 * x[:, 0], -0.15 * x[:, 1] + 2.0], axis=1)
    p = np.exp(logits) / np.exp(logits).sum(axis=1, keepdims=True)
    y = (rng.random(len(x))[:, None] > np.cumsum(p, axis=1)).sum(axis=1)
    model = LogitDriverModel(degree=1, C=100.0).fit(x, y)
    probe = np.array([[0.0, 5.0], [10.0, 25.0], [-10.0, 15.0]])
    lp = np.stack([np.zeros(3), 0.2 * probe[:, 0], -0.15 * probe[:, 1] + 2.0], axis=1)
    truth = np.exp(lp) / np.exp(lp).sum(axis=1, keepdims=True)
    np.testing.assert_allclose(model.predict_proba(probe), truth, atol=0.03)


def test_polynomial_features_capture_a_ring() -> None:
    # action 1 when the pedestrian is close to the lane centre line: linear cannot, degree 2 can
    rng = np.random.default_rng(3)
    x = _positions(rng, 3000)
    y = (np.abs(x[:, 0]) < 5).astype(int)
    linear = LogitDriverModel(degree=1).fit(x, y)
    quadratic = LogitDriverModel(degree=2).fit(x, y)
    assert (quadratic.predict(x) == y).mean() > 0.9 > (linear.predict(x) == y).mean()


def test_context_columns_and_interactions() -> None:
    rng = np.random.default_rng(4)
    x = _positions(rng, 4000)
    crossing = rng.integers(0, 2, len(x))
    # with a crosswalk in view, near pedestrians mean "stopped" (1); without, position says nothing
    y = np.where(crossing == 1, (x[:, 1] < 12).astype(int), rng.integers(0, 2, len(x)))
    design = np.column_stack([x, crossing])
    model = LogitDriverModel(degree=1, context_interactions=True).fit(design, y)
    near_cross = model.predict_proba([[0.0, 3.0, 1.0]])[0, 1]
    near_none = model.predict_proba([[0.0, 3.0, 0.0]])[0, 1]
    assert near_cross > 0.85 and abs(near_none - 0.5) < 0.1
    assert model.n_context_ == 1


def test_no_information_model_gives_the_prior() -> None:
    # actions independent of position: the fitted likelihood is flat and the posterior is the prior
    rng = np.random.default_rng(5)
    x = _positions(rng, 20_000)
    y = rng.choice(5, size=len(x), p=[0.05, 0.05, 0.3, 0.45, 0.15])
    model = LogitDriverModel(degree=1, C=0.01).fit(x, y)
    grid = LandmarkGrid()
    lik = cell_likelihoods(model.predict_proba, grid)
    post = posterior_over_cells(lik.T)
    np.testing.assert_allclose(post, 1 / 15, atol=0.006)


def test_sample_weight_equals_duplicated_rows() -> None:
    # weight 2 on a row is the same likelihood as the row twice (L-BFGS converges to one optimum)
    rng = np.random.default_rng(6)
    x = _positions(rng, 400)
    y = (x[:, 1] + rng.normal(0, 8, 400) > 15).astype(int)
    weights = np.where(np.arange(400) < 100, 2.0, 1.0)
    weighted = LogitDriverModel(C=10.0).fit(x, y, sample_weight=weights)
    duplicated = LogitDriverModel(C=10.0).fit(np.vstack([x, x[:100]]), np.concatenate([y, y[:100]]))
    probe = _positions(rng, 50)
    np.testing.assert_allclose(weighted.predict_proba(probe), duplicated.predict_proba(probe), atol=1e-3)
    with pytest.raises(PasmapError, match="sample_weight"):
        LogitDriverModel().fit(x, y, sample_weight=-weights)
