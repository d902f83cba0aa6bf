"""``with_options``: a fitted estimator under other prediction options or another pooling of its
counts, without fitting again, must be the estimator a fit with those options gives, bit for bit."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pasmap.imputation import ImputationConfig, PeopleAsSensors
from pasmap.lidar import CellState, InverseSensorModel
from pasmap.packed import PackedCellStates, PackedMasks
from pasmap.refits import with_options


def _maps(seed: int, n: int = 160, shape: tuple[int, int] = (5, 6)):
    rng = np.random.default_rng(seed)
    features = rng.normal(size=(n, 21))
    truth = rng.random((n, *shape)) < 0.15
    truth[features[:, 0] > 0.4, 2, 3] = True  # one cell the driver's behaviour tells about
    states = rng.choice([CellState.FREE, CellState.OCCUPIED, CellState.UNKNOWN], size=(n, *shape)).astype(np.int8)
    return features, truth, states


def _fitted_state(estimator: PeopleAsSensors) -> dict[str, bytes]:
    """Every fitted array of the estimator and of its sensor model, as bytes."""
    state = {"hidden_rate": estimator.hidden_rate_.tobytes(), "grid": repr(estimator.grid_shape_).encode()}
    for name, value in estimator.sensor_model_.state_arrays().items():
        state[f"sensor.{name}"] = np.asarray(value).tobytes()
    for name, value in estimator.encoder_.state_arrays().items():
        state[f"encoder.{name}"] = np.asarray(value).tobytes()
    return state


_VARIANT_OPTIONS = [
    {},
    {"fuse_cells": "hidden"},
    {"fuse_cells": "hidden", "hidden_prior": "base_rate"},
    {"fuse_cells": "hidden", "hidden_prior": "base_rate", "prior_clamp": (0.05, 0.9)},
    {"spatial_sigma_cells": 1.0},
    {"spatial_sigma_cells": 2.0, "fuse_cells": "hidden", "hidden_prior": "base_rate"},
]


@pytest.mark.parametrize("base_sigma", [0.0, 1.5])
@pytest.mark.parametrize("change", _VARIANT_OPTIONS)
def test_with_options_is_the_fit_with_those_options(base_sigma, change):
    features, truth, states = _maps(0)
    base = PeopleAsSensors(ImputationConfig(n_actions=4, spatial_sigma_cells=base_sigma)).fit(
        features, truth, cell_states=states
    )
    config = replace(base.config, **change)
    derived = with_options(base, config)
    fitted = PeopleAsSensors(config).fit(features, truth, encoder=base.encoder_, cell_states=states)
    assert derived.config == config and base.config.spatial_sigma_cells == base_sigma  # the base is unchanged
    assert _fitted_state(derived) == _fitted_state(fitted)
    test_features, _, test_states = _maps(1, n=40)
    ism = InverseSensorModel()
    assert derived.posterior(test_features, test_states, ism).tobytes() == (
        fitted.posterior(test_features, test_states, ism).tobytes()
    )


def test_with_options_on_packed_maps_equals_the_fit():
    features, truth, states = _maps(2)
    packed_truth, packed_states = PackedMasks.pack(truth), PackedCellStates.pack(states)
    base = PeopleAsSensors(ImputationConfig(n_actions=3)).fit(features, packed_truth, cell_states=packed_states)
    config = replace(base.config, spatial_sigma_cells=1.0, fuse_cells="hidden", hidden_prior="base_rate")
    fitted = PeopleAsSensors(config).fit(features, truth, encoder=base.encoder_, cell_states=states)
    assert _fitted_state(with_options(base, config)) == _fitted_state(fitted)


@settings(max_examples=25, deadline=None)
@given(st.floats(0.0, 3.0), st.floats(0.0, 3.0))
def test_pooling_anew_matches_pooling_at_fit(first_sigma, second_sigma):
    features, truth, states = _maps(3, n=80, shape=(4, 4))
    base = PeopleAsSensors(ImputationConfig(n_actions=3, spatial_sigma_cells=first_sigma)).fit(
        features, truth, cell_states=states
    )
    config = replace(base.config, spatial_sigma_cells=second_sigma)
    fitted = PeopleAsSensors(config).fit(features, truth, encoder=base.encoder_, cell_states=states)
    assert _fitted_state(with_options(base, config)) == _fitted_state(fitted)


@pytest.mark.parametrize(
    "change, named",
    [
        ({"n_actions": 5}, "n_actions"),
        ({"alpha": 2.0}, "alpha"),
        ({"base_rate_alpha": 3.0}, "base_rate_alpha"),
        ({"feature_set": "distance_only"}, "feature_set"),
        ({"random_state": 7, "group_weighting": "equal"}, "group_weighting, random_state"),
    ],
)
def test_options_the_fit_learns_from_cannot_change(change, named):
    features, truth, states = _maps(4)
    base = PeopleAsSensors(ImputationConfig(n_actions=4)).fit(features, truth, cell_states=states)
    with pytest.raises(ValueError, match=f"{named} differ"):
        with_options(base, replace(base.config, **change))


def test_a_gmm_keeps_its_pooling_and_an_unfitted_estimator_is_refused():
    features, truth, states = _maps(5)
    gmm = PeopleAsSensors(ImputationConfig(n_actions=3, sensor_model="gmm")).fit(features, truth, cell_states=states)
    assert with_options(gmm, replace(gmm.config, fuse_cells="hidden")).config.fuse_cells == "hidden"
    with pytest.raises(ValueError, match="spatial_sigma_cells differ"):
        with_options(gmm, replace(gmm.config, spatial_sigma_cells=1.0))
    with pytest.raises(Exception, match="not fitted"):
        with_options(PeopleAsSensors(ImputationConfig()), ImputationConfig(fuse_cells="hidden"))


def test_shared_fits_fit_each_distinct_estimator_once(monkeypatch):
    from pasmap.refits import SharedFits

    features, truth, states = _maps(6)
    pedestrians = truth & (np.arange(truth.shape[2]) < 3)
    configs = {
        "paper": ImputationConfig(n_actions=4),
        "hidden": ImputationConfig(n_actions=4, fuse_cells="hidden"),
        "calibrated": ImputationConfig(n_actions=4, fuse_cells="hidden", hidden_prior="base_rate"),
        "pooled": ImputationConfig(n_actions=4, spatial_sigma_cells=1.0),
        "other_alpha": ImputationConfig(n_actions=4, alpha=0.5),
    }
    calls = []
    real_fit = PeopleAsSensors.fit
    monkeypatch.setattr(
        PeopleAsSensors, "fit", lambda self, *a, **kw: calls.append(self.config) or real_fit(self, *a, **kw)
    )
    shared = SharedFits()
    encoder = PeopleAsSensors(ImputationConfig(n_actions=4)).fit(features, truth, cell_states=states).encoder_
    calls.clear()
    got = {}
    for target, maps in (("occupancy", truth), ("pedestrians", pedestrians)):
        for name, config in configs.items():
            got[(target, name)] = shared.fit(target, config, features, maps, encoder=encoder, cell_states=states)
    # one fit per target for the options learned alike, one more each for the other alpha
    assert len(calls) == 4
    monkeypatch.setattr(PeopleAsSensors, "fit", real_fit)
    for (target, name), model in got.items():
        maps = truth if target == "occupancy" else pedestrians
        alone = PeopleAsSensors(configs[name]).fit(features, maps, encoder=encoder, cell_states=states)
        assert model.config == configs[name]
        assert _fitted_state(model) == _fitted_state(alone)


def test_shared_fits_fit_again_for_another_encoder():
    from pasmap.refits import SharedFits

    features, truth, states = _maps(7)
    config = ImputationConfig(n_actions=3)
    first = PeopleAsSensors(config).fit(features, truth, cell_states=states).encoder_
    other = PeopleAsSensors(replace(config, random_state=5)).fit(features, truth, cell_states=states).encoder_
    shared = SharedFits()
    a = shared.fit("maps", config, features, truth, encoder=first, cell_states=states)
    b = shared.fit("maps", replace(config, fuse_cells="hidden"), features, truth, encoder=other, cell_states=states)
    assert a.encoder_ is first and b.encoder_ is other
