"""Tuning reads packed maps as it reads arrays, and an all-true ``valid`` mask counts as none.

``tune_by_grouped_cv`` stacks each fold's training maps; given packed per-trial stacks
(:mod:`pasmap.packed`) it keeps them packed and its fits read them a block at a time. Where every
cell has ground truth it fits without a mask, which must be the fit with the all-true mask, bit
for bit, for every sensor model.
"""

from __future__ import annotations

import numpy as np
import pytest

from pasmap.imputation import ImputationConfig, PeopleAsSensors
from pasmap.lidar import CellState, InverseSensorModel
from pasmap.packed import PackedCellStates, PackedMasks
from pasmap.selection import tune_by_grouped_cv


def _trial(rng, n=40, shape=(4, 5)):
    features = rng.normal(size=(n, 11))
    truth = rng.random((n, *shape)) < 0.15
    truth[features[:, 0] > 0.4, 1, 2] = True
    states = rng.choice([CellState.FREE, CellState.OCCUPIED, CellState.UNKNOWN], size=(n, *shape)).astype(np.int8)
    return features, truth, states


@pytest.mark.parametrize(
    "config",
    [
        ImputationConfig(n_actions=3, hidden_prior="base_rate", fuse_cells="hidden", spatial_sigma_cells=1.0),
        ImputationConfig(n_actions=4),
        ImputationConfig(n_actions=3, sensor_model="gmm"),
    ],
)
def test_a_fit_with_an_all_true_mask_is_the_fit_without_one(config):
    features, truth, states = _trial(np.random.default_rng(0), n=300)
    masked = PeopleAsSensors(config).fit(features, truth, np.ones_like(truth), cell_states=states)
    plain = PeopleAsSensors(config).fit(features, truth, None, cell_states=states)
    packed = PeopleAsSensors(config).fit(
        features, PackedMasks.pack(truth), None, cell_states=PackedCellStates.pack(states)
    )
    model = InverseSensorModel()
    want = masked.posterior(features, states, model)
    for other in (plain, packed):
        assert np.array_equal(other.hidden_rate_, masked.hidden_rate_)
        assert np.array_equal(other.posterior(features, states, model), want)


@pytest.mark.parametrize("partly_valid", [False, True])
def test_tuning_on_packed_trials_equals_tuning_on_arrays(partly_valid):
    rng = np.random.default_rng(3)
    trials = [_trial(rng, n=int(rng.integers(20, 50))) for _ in range(6)]
    features = [t[0] for t in trials]
    truth = [t[1] for t in trials]
    states = [t[2] for t in trials]
    if partly_valid:
        valid = [rng.random(t.shape) < 0.9 for t in truth]
    else:
        valid = [np.broadcast_to(np.True_, t.shape) for t in truth]
    groups = [f"g{i % 3}" for i in range(6)]
    config = ImputationConfig(n_actions=3, hidden_prior="base_rate", fuse_cells="hidden")
    model = InverseSensorModel()
    arrays = tune_by_grouped_cv(
        features, truth, states, valid, groups, config, model, n_folds=3, prior_clamps=(1e-3, 0.1)
    )
    # Packed per-trial stacks taken from one packed pool, as the occupancy study passes them.
    pool_truth = PackedMasks.pack(np.concatenate(truth))
    pool_states = PackedCellStates.pack(np.concatenate(states))
    offsets = np.cumsum([0, *(t.shape[0] for t in truth)])
    rows = [slice(int(a), int(b)) for a, b in zip(offsets[:-1], offsets[1:], strict=True)]
    packed = tune_by_grouped_cv(
        features, [pool_truth.take(r) for r in rows], [pool_states.take(r) for r in rows], valid, groups, config,
        model, n_folds=3, prior_clamps=(1e-3, 0.1),
    )  # fmt: skip
    assert packed == arrays
    assert arrays.n_folds == 3
