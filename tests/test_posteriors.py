"""``pasmap.posteriors``: every estimator's posterior of the same maps, bit for bit, with the
shared work (standard grid, unknown cells, a shared encoder's actionlets) done once."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from pasmap import imputation
from pasmap.imputation import ImputationConfig, PeopleAsSensors, select_features
from pasmap.lidar import CellState, InverseSensorModel
from pasmap.posteriors import posteriors


def _data(seed: int = 0, n: int = 150, shape: tuple[int, int] = (4, 5)):
    rng = np.random.default_rng(seed)
    features = rng.normal(size=(n, 21))
    truth = rng.random((n, *shape)) < 0.2
    truth[features[:, 0] > 0.5, 1, 2] = True
    states = rng.choice([CellState.FREE, CellState.OCCUPIED, CellState.UNKNOWN], size=(n, *shape)).astype(np.int8)
    return features, truth, states


class _Shifted(PeopleAsSensors):
    """A subclass with its own posterior: ``posteriors`` must call it, not the base class's path."""

    def posterior(self, features, cell_states, model):
        return super().posterior(features, cell_states, model) * 0.5


def _estimators(features, truth, states):
    base = ImputationConfig(n_actions=4)
    shared = PeopleAsSensors(base).fit(features, truth, cell_states=states)
    encoder = shared.encoder_
    out = {
        "paper": shared,
        "hidden_only": PeopleAsSensors(replace(base, fuse_cells="hidden")).fit(
            features, truth, encoder=encoder, cell_states=states
        ),
        "base_rate": PeopleAsSensors(replace(base, hidden_prior="base_rate", spatial_sigma_cells=1.0)).fit(
            features, truth, encoder=encoder, cell_states=states
        ),
        "distance_only": PeopleAsSensors(replace(base, feature_set="distance_only", hidden_prior="base_rate")).fit(
            features, truth, cell_states=states
        ),
        "own_encoder": PeopleAsSensors(replace(base, random_state=3)).fit(features, truth, cell_states=states),
        "gmm": PeopleAsSensors(replace(base, sensor_model="gmm", n_actions=3)).fit(features, truth, cell_states=states),
        "subclass": _Shifted(base).fit(features, truth, encoder=encoder, cell_states=states),
    }
    return out


def test_posteriors_equal_each_estimators_own_posterior_bit_for_bit():
    features, truth, states = _data()
    estimators = _estimators(features, truth, states)
    ism = InverseSensorModel()
    test_features, _, test_states = _data(seed=1, n=40)
    together = posteriors(estimators, lambda _: test_features, test_states, ism)
    assert list(together) == list(estimators)
    for name, estimator in estimators.items():
        alone = estimator.posterior(test_features, test_states, ism)
        assert together[name].dtype == alone.dtype and together[name].shape == alone.shape
        np.testing.assert_array_equal(together[name], alone, err_msg=name)
    np.testing.assert_array_equal(
        together["subclass"], 0.5 * estimators["paper"].posterior(test_features, test_states, ism)
    )


def test_a_shared_encoder_labels_the_maps_once(monkeypatch):
    features, truth, states = _data()
    estimators = _estimators(features, truth, states)
    del estimators["subclass"]  # its own posterior labels the maps itself
    calls = []
    original = PeopleAsSensors.actions

    def counting(self, rows):
        calls.append((id(self.encoder_), self.config.feature_set))
        return original(self, rows)

    monkeypatch.setattr(PeopleAsSensors, "actions", counting)
    posteriors(estimators, lambda _: features[:30], states[:30], InverseSensorModel())
    # paper, hidden_only and base_rate share one encoder; distance_only and own_encoder have their own
    assert len(calls) == 3 and len(set(calls)) == 3


def test_many_maps_fall_back_to_each_posterior_in_blocks():
    features, truth, states = _data()
    estimators = _estimators(features, truth, states)
    n = imputation._POSTERIOR_BLOCK_ROWS + 5
    rng = np.random.default_rng(2)
    many = rng.normal(size=(n, 21))
    many_states = rng.choice([CellState.FREE, CellState.UNKNOWN], size=(n, 4, 5)).astype(np.int8)
    ism = InverseSensorModel()
    together = posteriors(estimators, lambda s: select_features(many, "all"), many_states, ism)
    for name, estimator in estimators.items():
        np.testing.assert_array_equal(together[name], estimator.posterior(many, many_states, ism), err_msg=name)
