"""Bit-packed map stacks (``pasmap.packed``): the same values back, and fits that read them by
blocks give the estimator of the unpacked arrays, bit for bit."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pasmap.imputation import ImputationConfig, PeopleAsSensors, _hidden_counts
from pasmap.lidar import CellState, InverseSensorModel
from pasmap.packed import PackedCellStates, PackedMasks, count_true, is_packed
from pasmap.selection import tune_by_grouped_cv
from pasmap.sensor_models import empirical


@settings(max_examples=40, deadline=None)
@given(
    n=st.integers(0, 30),
    rows=st.integers(1, 7),
    cols=st.integers(1, 9),
    seed=st.integers(0, 2**16),
)
def test_masks_and_states_come_back_as_packed(n, rows, cols, seed):
    rng = np.random.default_rng(seed)
    masks = rng.random((n, rows, cols)) < 0.3
    states = rng.integers(0, 3, (n, rows, cols)).astype(np.int8)
    pm, ps = PackedMasks.pack(masks), PackedCellStates.pack(states)
    assert pm.shape == masks.shape and ps.shape == states.shape and len(pm) == n
    back_m, back_s = np.asarray(pm), np.asarray(ps)
    assert back_m.dtype == np.bool_ and back_s.dtype == np.int8
    np.testing.assert_array_equal(back_m, masks)
    np.testing.assert_array_equal(back_s, states)
    pick = rng.random(n) < 0.5
    index = np.flatnonzero(pick)[::-1]
    for key in (slice(1, None, 2), pick, index):
        np.testing.assert_array_equal(pm[key], masks[key])
        np.testing.assert_array_equal(ps[key], states[key])
        np.testing.assert_array_equal(np.asarray(pm.take(key)), masks[key])
        np.testing.assert_array_equal(np.asarray(ps.take(key)), states[key])
    flat = pm.reshape(n, -1)
    assert flat.shape == (n, rows * cols)
    np.testing.assert_array_equal(flat[: n // 2], masks.reshape(n, rows * cols)[: n // 2])
    both = PackedMasks.concatenate([pm, pm.take(slice(0, 2))])
    np.testing.assert_array_equal(np.asarray(both), np.concatenate([masks, masks[:2]]))


@settings(max_examples=40, deadline=None)
@given(n=st.integers(0, 25), seed=st.integers(0, 2**16))
def test_a_selection_reads_the_rows_it_selects_and_copies_no_maps(n, seed):
    rng = np.random.default_rng(seed)
    masks = rng.random((n, 3, 5)) < 0.4
    states = rng.integers(0, 3, (n, 3, 5)).astype(np.int8)
    pm, ps = PackedMasks.pack(masks), PackedCellStates.pack(states)
    first = np.flatnonzero(rng.random(n) < 0.7)[::-1]  # any order, repeats below
    picked_m, picked_s = pm.take(first), ps.take(first)
    assert picked_m.bits is pm.bits and picked_s.occupied.bits is ps.occupied.bits  # no copy
    assert picked_m.shape == (first.size, 3, 5) and len(picked_s) == first.size
    assert picked_m.nbytes == first.size * pm.bits.shape[1]
    want_m, want_s = masks[first], states[first]
    second = rng.random(first.size) < 0.5
    again = rng.integers(0, max(first.size, 1), 4) if first.size else np.zeros(0, dtype=np.int64)
    for key in (slice(None), slice(1, None, 3), second, again, np.flatnonzero(second)):
        np.testing.assert_array_equal(picked_m[key], want_m[key])
        np.testing.assert_array_equal(picked_s[key], want_s[key])
        # A selection of a selection, and a view of one, read the same rows.
        np.testing.assert_array_equal(np.asarray(picked_m.take(key)), want_m[key])
        np.testing.assert_array_equal(np.asarray(picked_s.take(key)), want_s[key])
    flat = picked_m.reshape(first.size, -1)
    np.testing.assert_array_equal(np.asarray(flat), want_m.reshape(first.size, 15))
    both = PackedMasks.concatenate([picked_m, pm])
    np.testing.assert_array_equal(np.asarray(both), np.concatenate([want_m, masks]))
    # Pickled, a selection carries its own rows only.
    import pickle

    back_m, back_s = pickle.loads(pickle.dumps(picked_m)), pickle.loads(pickle.dumps(picked_s))
    assert back_m.bits.shape[0] == first.size and back_s.unknown.bits.shape[0] == first.size
    np.testing.assert_array_equal(np.asarray(back_m), want_m)
    np.testing.assert_array_equal(np.asarray(back_s), want_s)


def test_a_selection_checks_its_rows_as_numpy_does():
    pm = PackedMasks.pack(np.eye(4, dtype=bool).reshape(4, 2, 2))
    np.testing.assert_array_equal(np.asarray(pm.take(np.array([-1, 0]))), np.asarray(pm)[[-1, 0]])
    with pytest.raises(IndexError):
        pm.take(np.array([4]))
    with pytest.raises(IndexError, match="mask"):
        pm.take(np.ones(3, dtype=bool))
    with pytest.raises(ValueError, match="1-D"):
        PackedMasks(pm.bits, (2, 2), np.zeros((1, 1), dtype=np.int64))


def test_packed_stacks_are_an_eighth_and_a_quarter_of_the_arrays():
    masks = np.zeros((100, 20, 30), dtype=bool)
    states = np.zeros((100, 20, 30), dtype=np.int8)
    assert PackedMasks.pack(masks).nbytes * 8 == masks.nbytes
    assert PackedCellStates.pack(states).nbytes * 4 == states.nbytes


def test_bad_input_is_refused_with_what_is_wrong():
    with pytest.raises(ValueError, match="boolean"):
        PackedMasks.pack(np.zeros((3, 2, 2), dtype=np.int8))
    with pytest.raises(ValueError, match="codes 0, 1 or 2"):
        PackedCellStates.pack(np.full((3, 2, 2), 5, dtype=np.int8))
    with pytest.raises(ValueError, match="uint8"):
        PackedMasks(np.zeros((3, 2), dtype=np.uint8), (4, 5))
    assert not is_packed(np.zeros(3)) and is_packed(PackedMasks.pack(np.zeros((1, 2), bool)))


def _data(seed: int, n: int, shape=(6, 7)):
    rng = np.random.default_rng(seed)
    features = rng.normal(size=(n, 21))
    truth = rng.random((n, *shape)) < 0.2
    truth[features[:, 0] > 0.3, 2, 3] = True
    states = rng.choice([CellState.FREE, CellState.OCCUPIED, CellState.UNKNOWN], size=(n, *shape)).astype(np.int8)
    return features, truth, states


@pytest.mark.parametrize(
    "options",
    [
        ImputationConfig(n_actions=4),
        ImputationConfig(n_actions=5, hidden_prior="base_rate", spatial_sigma_cells=1.0),
        ImputationConfig(n_actions=3, feature_set="distance_only", fuse_cells="hidden"),
    ],
)
def test_a_fit_on_packed_maps_is_the_fit_on_the_arrays(monkeypatch, options):
    # Blocks smaller than the data, so that the counts are summed over several blocks.
    monkeypatch.setattr(empirical, "_COUNT_BLOCK_ROWS", 64)
    monkeypatch.setattr("pasmap.imputation._POSTERIOR_BLOCK_ROWS", 96)
    features, truth, states = _data(0, 300)
    plain = PeopleAsSensors(options).fit(features, truth, cell_states=states)
    packed = PeopleAsSensors(options).fit(features, PackedMasks.pack(truth), cell_states=PackedCellStates.pack(states))
    for name in ("counts_", "log_lik_", "occupancy_rate_"):
        np.testing.assert_array_equal(getattr(packed.sensor_model_, name), getattr(plain.sensor_model_, name))
    np.testing.assert_array_equal(packed.hidden_rate_, plain.hidden_rate_)
    test_features, _, test_states = _data(1, 50)
    ism = InverseSensorModel()
    np.testing.assert_array_equal(
        packed.posterior(test_features, test_states, ism), plain.posterior(test_features, test_states, ism)
    )
    keep = np.arange(300) % 3 != 0
    masked_plain = PeopleAsSensors(replace(options, random_state=1)).fit(
        features, truth, cell_states=states, valid_step=keep
    )
    masked_packed = PeopleAsSensors(replace(options, random_state=1)).fit(
        features, PackedMasks.pack(truth), cell_states=PackedCellStates.pack(states), valid_step=keep
    )
    np.testing.assert_array_equal(masked_packed.sensor_model_.log_lik_, masked_plain.sensor_model_.log_lik_)


def test_hidden_counts_of_packed_maps_equal_a_count_by_hand():
    _, truth, states = _data(2, 40, (3, 4))
    n_counted, n_occupied = _hidden_counts(PackedMasks.pack(truth), None, PackedCellStates.pack(states))
    hidden = states == CellState.UNKNOWN
    np.testing.assert_array_equal(n_counted, hidden.sum(axis=0).ravel())
    np.testing.assert_array_equal(n_occupied, (hidden & truth).sum(axis=0).ravel())


def test_a_gmm_fit_reads_packed_maps_whole():
    features, truth, states = _data(3, 120)
    options = ImputationConfig(n_actions=2, sensor_model="gmm")
    plain = PeopleAsSensors(options).fit(features, truth, cell_states=states)
    packed = PeopleAsSensors(options).fit(features, PackedMasks.pack(truth), cell_states=PackedCellStates.pack(states))
    ism = InverseSensorModel()
    np.testing.assert_array_equal(
        packed.posterior(features[:9], states[:9], ism), plain.posterior(features[:9], states[:9], ism)
    )


# --- tuning on packed maps --------------------------------------------------------------------
# ``tune_by_grouped_cv`` stacks each fold's training maps; given packed per-trial stacks it keeps
# them packed. Where every cell has ground truth it fits without a mask, which must be the fit
# with the all-true mask, bit for bit, for every sensor model.


@pytest.mark.parametrize(
    "config",
    [
        ImputationConfig(n_actions=3, hidden_prior="base_rate", fuse_cells="hidden", spatial_sigma_cells=1.0),
        ImputationConfig(n_actions=4),
        ImputationConfig(n_actions=3, sensor_model="gmm"),
    ],
)
def test_a_fit_with_an_all_true_mask_is_the_fit_without_one(config):
    features, truth, states = _data(10, 300, (4, 5))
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
    trials = [_data(20 + i, int(rng.integers(20, 50)), (4, 5)) for i in range(6)]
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
    options = {"n_folds": 3, "prior_clamps": (1e-3, 0.1)}
    arrays = tune_by_grouped_cv(features, truth, states, valid, groups, config, model, **options)
    # Packed per-trial stacks taken from one packed pool, as the occupancy study passes them.
    pool_truth = PackedMasks.pack(np.concatenate(truth))
    pool_states = PackedCellStates.pack(np.concatenate(states))
    offsets = np.cumsum([0, *(t.shape[0] for t in truth)])
    rows = [slice(int(a), int(b)) for a, b in zip(offsets[:-1], offsets[1:], strict=True)]
    truth_packed = [pool_truth.take(r) for r in rows]
    states_packed = [pool_states.take(r) for r in rows]
    packed = tune_by_grouped_cv(features, truth_packed, states_packed, valid, groups, config, model, **options)
    assert packed == arrays
    assert arrays.n_folds == 3


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(0, 300), st.sampled_from([(), (3,), (4, 5)]))
def test_count_true_is_the_sum_down_the_first_axis(seed, n, tail):
    maps = np.random.default_rng(seed).random((n, *tail)) < 0.4
    got = count_true(maps)
    assert got.dtype == np.int64 and got.shape == tail
    np.testing.assert_array_equal(got, maps.sum(axis=0))
    np.testing.assert_array_equal(count_true(maps[::2]), maps[::2].sum(axis=0))  # strided rows too


def test_count_true_does_not_overflow_its_16_bit_blocks():
    """70,000 True rows: more than one 16-bit block can count."""
    maps = np.ones((70_000, 2), dtype=bool)
    maps[:, 1] = False
    np.testing.assert_array_equal(count_true(maps), [70_000, 0])
    with pytest.raises(ValueError, match="boolean"):
        count_true(np.ones((3, 2)))
