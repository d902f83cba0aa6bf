"""Options of the shared Case 1 estimator that real data needs (all off by default).

A ``valid`` mask for cells without ground truth, spatial strength sharing in the sensor model,
reuse of a fitted encoder, and the grouped inner cross-validation that picks sigma and threshold.
"""

from __future__ import annotations

import numpy as np
import pytest

from pasmap.actionlets import ActionletEncoder
from pasmap.imputation import ImputationConfig, PeopleAsSensors
from pasmap.lidar import CellState, InverseSensorModel
from pasmap.selection import tune_by_grouped_cv
from pasmap.sensor_models import EmpiricalCellModel


def _data(seed: int = 0, n: int = 120, shape: tuple[int, int] = (4, 5)):
    rng = np.random.default_rng(seed)
    features = rng.normal(size=(n, 21))
    truth = rng.random((n, *shape)) < 0.2
    truth[features[:, 0] > 0.5, 1, 2] = True
    states = rng.choice([CellState.FREE, CellState.UNKNOWN], size=(n, *shape)).astype(np.int8)
    return features, truth, states


def test_valid_mask_all_true_equals_no_mask_and_excludes_cells() -> None:
    _, truth, _ = _data()
    occ = truth.reshape(truth.shape[0], -1)
    actions = np.arange(occ.shape[0]) % 3
    plain = EmpiricalCellModel().fit(occ, actions, 3)
    masked = EmpiricalCellModel().fit(occ, actions, 3, valid=np.ones_like(occ))
    assert np.allclose(plain.log_lik_, masked.log_lik_)
    assert np.allclose(plain.occupancy_rate_, masked.occupancy_rate_)
    valid = np.ones_like(occ)
    valid[:, 0] = False
    model = EmpiricalCellModel().fit(occ, actions, 3, valid=valid)
    assert model.counts_[:, 0].sum() == 0 and model.occupancy_rate_[0] == 0.0
    assert model.counts_[:, 1:].sum() == pytest.approx(occ.shape[0] * (occ.shape[1] - 1))


def test_spatial_pooling_keeps_distributions_and_needs_shape() -> None:
    _, truth, _ = _data()
    occ = truth.reshape(truth.shape[0], -1)
    actions = np.arange(occ.shape[0]) % 4
    pooled = EmpiricalCellModel(spatial_sigma_cells=1.0, grid_shape=(4, 5)).fit(occ, actions, 4)
    assert np.allclose(np.exp(pooled.log_lik_).sum(axis=2), 1.0)
    plain = EmpiricalCellModel().fit(occ, actions, 4)
    # pooling pulls every cell's likelihood ratio towards its neighbours': less spread
    assert np.std(pooled.log_lik_[1] - pooled.log_lik_[0]) < np.std(plain.log_lik_[1] - plain.log_lik_[0])
    with pytest.raises(ValueError, match="grid_shape"):
        EmpiricalCellModel(spatial_sigma_cells=1.0).fit(occ, actions, 4)


def test_reused_encoder_gives_identical_estimator() -> None:
    features, truth, states = _data()
    config = ImputationConfig(n_actions=4, hidden_prior="base_rate", fuse_cells="hidden", spatial_sigma_cells=1.0)
    encoder = ActionletEncoder(n_actions=4, random_state=0).fit(features)
    a = PeopleAsSensors(config).fit(features, truth)
    b = PeopleAsSensors(config).fit(features, truth, encoder=encoder)
    model = InverseSensorModel()
    assert np.array_equal(a.posterior(features, states, model), b.posterior(features, states, model))
    with pytest.raises(ValueError, match="actionlets"):
        PeopleAsSensors(ImputationConfig(n_actions=5)).fit(features, truth, encoder=encoder)


def test_tuning_is_grouped_deterministic_and_falls_back() -> None:
    episodes = [_data(seed) for seed in range(4)]
    feats = [e[0] for e in episodes]
    truth = [e[1] for e in episodes]
    states = [e[2] for e in episodes]
    valid = [np.ones_like(t) for t in truth]
    config = ImputationConfig(n_actions=3, hidden_prior="base_rate", fuse_cells="hidden")
    model = InverseSensorModel()
    cache: dict = {}
    first = tune_by_grouped_cv(
        feats, truth, states, valid, ["a", "b", "c", "d"], config, model, n_folds=2, encoder_cache=cache
    )
    again = tune_by_grouped_cv(
        feats, truth, states, valid, ["a", "b", "c", "d"], config, model, n_folds=2, encoder_cache=cache
    )
    assert first == again and first.n_folds == 2 and len(cache) == 2
    # The choice is the argmin of what it reports (ties: the smaller sigma / the threshold nearest 0.6).
    assert first.spatial_sigma_cells == min(first.brier_by_sigma, key=lambda k: (first.brier_by_sigma[k], k))
    assert first.threshold == min(first.psi_by_threshold, key=lambda t: (first.psi_by_threshold[t], abs(t - 0.6)))
    assert set(first.brier_by_sigma) == {0.0, 1.0, 2.0}
    fallback = tune_by_grouped_cv(feats, truth, states, valid, ["a"] * 4, config, model)
    assert fallback.n_folds == 0 and fallback.threshold == 0.6


def test_no_hidden_cell_is_frozen_by_the_base_rate_prior():
    """Cells always occupied or always free in training start inside OctoMap's clamp, so evidence moves them."""
    from pasmap.imputation import ImputationConfig, PeopleAsSensors
    from pasmap.lidar import CellState, InverseSensorModel
    from pasmap.logodds import log_odds_from_probability

    rng = np.random.default_rng(0)
    n = 400
    truth = np.zeros((n, 3, 4), dtype=bool)
    truth[:, 0, 0] = True  # a facade: always occupied
    truth[:, 1, 1] = rng.random(n) < 0.2
    features = rng.normal(size=(n, 21))
    states = np.full(truth.shape, CellState.UNKNOWN, dtype=np.int8)
    model = PeopleAsSensors(ImputationConfig(n_actions=3, hidden_prior="base_rate", fuse_cells="hidden")).fit(
        features, truth, cell_states=states
    )
    prior = model.prior_log_odds(states[:1], InverseSensorModel())
    low, high = log_odds_from_probability(np.array([0.12, 0.97]))
    assert np.all(prior >= low - 1e-12) and np.all(prior <= high + 1e-12)
    # Smoothed (n_occ + 1) / (n + 2): the always-occupied cell is below 1, the never-occupied above 0.
    assert model.hidden_rate_.reshape(3, 4)[0, 0] == pytest.approx((n + 1) / (n + 2))
    assert model.hidden_rate_.reshape(3, 4)[2, 3] == pytest.approx(1 / (n + 2))
    # Every cell's posterior responds to evidence: d p / d llr = p (1 - p) >= 0.12 * 0.88 * ... > 0.02.
    p = 1.0 / (1.0 + np.exp(-prior))
    assert np.all(p * (1 - p) > 0.02)


def test_base_rate_counts_only_frames_where_the_cell_was_hidden():
    from pasmap.imputation import ImputationConfig, PeopleAsSensors
    from pasmap.lidar import CellState

    truth = np.zeros((4, 1, 1), dtype=bool)
    truth[:2] = True  # occupied in the first two frames, where the ego saw it
    states = np.array(
        [CellState.OCCUPIED, CellState.OCCUPIED, CellState.UNKNOWN, CellState.UNKNOWN], dtype=np.int8
    ).reshape(4, 1, 1)
    model = PeopleAsSensors(ImputationConfig(n_actions=1, hidden_prior="base_rate")).fit(
        np.zeros((4, 21)), truth, cell_states=states
    )
    assert model.hidden_rate_[0] == pytest.approx((0 + 1) / (2 + 2))


def test_tuning_never_predicts_an_episode_with_a_model_fitted_on_its_group(monkeypatch) -> None:
    """Grouped CV: a held-out episode's group is absent from the fit that predicts it, every
    episode is predicted once per sigma (choosing sigma) and once more by the chosen sigma's fit
    (choosing the threshold), and each fit uses every other fold's episodes.

    Episodes of one group are interleaved (a, b, a, c, b, c), so folds by position or by episode
    would put a group on both sides; the episode id rides in the last feature column.
    """
    from pasmap import refits, selection

    groups = ["a", "b", "a", "c", "b", "c"]
    episodes = [_data(seed, n=40) for seed in range(len(groups))]
    feats = []
    for i, (x, _, _) in enumerate(episodes):
        x = x.copy()
        x[:, -1] = i
        feats.append(x)
    truth = [e[1] for e in episodes]
    states = [e[2] for e in episodes]
    valid = [np.ones_like(t) for t in truth]
    predicted: list[tuple[int, frozenset[int]]] = []

    class Recording(PeopleAsSensors):
        def fit(self, x, *args, **kwargs):
            self.trained_on_ = frozenset(int(i) for i in np.unique(x[:, -1]))
            return super().fit(x, *args, **kwargs)

        def posterior(self, features, *args, **kwargs):
            predicted.append((int(features[0, -1]), self.trained_on_))
            return super().posterior(features, *args, **kwargs)

    monkeypatch.setattr(selection, "PeopleAsSensors", Recording)
    monkeypatch.setattr(refits, "PeopleAsSensors", Recording)  # the fold fits, shared by the sigmas
    sigmas = (0.0, 1.0)
    config = ImputationConfig(n_actions=2, hidden_prior="base_rate", fuse_cells="hidden")
    result = tune_by_grouped_cv(
        feats, truth, states, valid, groups, config, InverseSensorModel(), sigmas=sigmas, n_folds=3
    )
    assert result.n_folds == 3
    assert sorted(i for i, _ in predicted) == sorted(list(range(len(groups))) * (len(sigmas) + 1))
    for episode, trained_on in predicted:
        assert groups[episode] not in {groups[j] for j in trained_on}, (episode, sorted(trained_on))
        assert trained_on == {j for j in range(len(groups)) if groups[j] != groups[episode]}
