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


def _fused_reference(estimator, features, states, ism):
    """Bayes' rule written out (paper Eq. 3): prior log-odds, plus the evidence at the cells it is
    fused into, through the logistic, cell by cell."""
    from scipy.special import expit

    n = states.shape[0]
    prior = estimator.prior_log_odds(states, ism)
    llr = estimator.log_likelihood_ratio(features).reshape(n, *states.shape[1:])
    if estimator.config.fuse_cells == "hidden":
        llr = np.where(states == CellState.UNKNOWN, llr, 0.0)
    return expit(prior + llr)


def test_posteriors_equal_bayes_rule_written_out_bit_for_bit():
    """The hidden-cell fusion takes the logistic at unknown cells only and looks the known cells'
    value up by state: it must give the very floats of the rule applied to every cell, including
    an inverse sensor model whose free cells sit at log-odds 0 (where 0.0 + 0.0 meets -0.0)."""
    features, truth, states = _data(seed=2)
    base = ImputationConfig(n_actions=4)
    test_features, _, test_states = _data(seed=3, n=60)
    for ism in (InverseSensorModel(), InverseSensorModel(p_occupied=0.9, p_free=0.5, p_unknown=0.6)):
        for options in (
            base,
            replace(base, fuse_cells="hidden"),
            replace(base, fuse_cells="hidden", hidden_prior="base_rate", prior_clamp=(0.05, 0.9)),
            replace(base, fuse_cells="all", hidden_prior="base_rate"),
        ):
            estimator = PeopleAsSensors(options).fit(features, truth, cell_states=states)
            expected = _fused_reference(estimator, test_features, test_states, ism)
            got = estimator.posterior(test_features, test_states, ism)
            assert got.dtype == np.float64 and got.shape == test_states.shape
            assert np.array_equal(got.view(np.uint64), expected.view(np.uint64))
            shared = posteriors({"m": estimator}, lambda _: test_features, test_states, ism)["m"]
            assert np.array_equal(shared.view(np.uint64), expected.view(np.uint64))


def test_a_posterior_follows_the_estimators_state_not_a_table_made_before():
    """Hard-actionlet posteriors are looked up in a table per estimator (state x action x cell);
    a copy with another prior bound, another inverse sensor model, another pooling and a refit on
    other maps must each get the rule written out, whichever was asked first."""
    from pasmap.imputation import with_prior_clamp
    from pasmap.refits import with_options

    features, truth, states = _data(seed=4)
    test_features, _, test_states = _data(seed=5, n=40)
    estimator = PeopleAsSensors(ImputationConfig(n_actions=4, fuse_cells="hidden", hidden_prior="base_rate")).fit(
        features, truth, cell_states=states
    )
    other_ism = InverseSensorModel(p_occupied=0.8, p_free=0.2, p_unknown=0.4)

    def check(model, ism=None):
        ism = ism or InverseSensorModel()
        got = model.posterior(test_features, test_states, ism)
        assert np.array_equal(
            got.view(np.uint64), _fused_reference(model, test_features, test_states, ism).view(np.uint64)
        )
        return got

    first = check(estimator)
    clamped = with_prior_clamp(estimator, 0.3)
    assert not np.array_equal(check(clamped), first)
    check(estimator, other_ism)
    pooled = with_options(estimator, replace(estimator.config, spatial_sigma_cells=1.0))
    assert not np.array_equal(check(pooled), first)
    np.testing.assert_array_equal(check(estimator), first)
    other_features, other_truth, other_states = _data(seed=6)
    estimator.fit(other_features, other_truth, cell_states=other_states)
    assert not np.array_equal(check(estimator), first)
