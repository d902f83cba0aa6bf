"""One conformance suite over every behaviour sensor model (STYLE.md: fit returns self, proper
likelihoods, no information -> ratios near one, deterministic refits, plain-array state)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pasmap.imputation import ImputationConfig, PeopleAsSensors
from pasmap.lidar import CellState, InverseSensorModel
from pasmap.sensor_models import GaussianActionletModel, MLPCellModel

GRID = (3, 4)


def _data(n: int = 3000, seed: int = 0, informative: bool = True):
    """Behaviour (2 features) and 12 cells; cell 0 is occupied when the driver brakes (b0 < 0)."""
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(n, 2))
    occ = np.zeros((n, 12), dtype=bool)
    brake = x[:, 0] < 0
    occ[:, 0] = brake & (rng.random(n) < 0.9)
    occ[:, 1] = rng.random(n) < 0.9  # always-ish occupied (a static obstacle)
    occ[:, 2] = rng.random(n) < 0.05
    if not informative:
        x = x[rng.permutation(n)]
    return x, occ


MODELS = {
    "gmm": lambda: GaussianActionletModel(n_components=6, random_state=0),
    "mlp": lambda: MLPCellModel(GRID, hidden_layer_sizes=(16,), max_iter=30, random_state=0),
}


@pytest.mark.parametrize("name", sorted(MODELS))
def test_fit_returns_self_and_shapes(name):
    x, occ = _data()
    model = MODELS[name]()
    assert model.fit(x, occ) is model
    llr = model.log_likelihood_ratio(x[:5])
    assert llr.shape == (5, 12) and np.isfinite(llr).all()
    assert model.occupancy_rate_.shape == (12,)


@pytest.mark.parametrize("name", sorted(MODELS))
def test_informative_behaviour_moves_the_right_cell(name):
    x, occ = _data()
    model = MODELS[name]().fit(x, occ)
    braking = model.log_likelihood_ratio(np.array([[-1.5, 0.0]]))[0]
    cruising = model.log_likelihood_ratio(np.array([[1.5, 0.0]]))[0]
    assert braking[0] > 1.0 and cruising[0] < -1.0


@pytest.mark.parametrize("name", sorted(MODELS))
def test_shuffled_behaviour_gives_ratios_near_one_and_changes_no_cell(name):
    x, occ = _data(informative=False)
    model = MODELS[name]().fit(x, occ)
    rng = np.random.default_rng(5)
    probe = rng.normal(size=(200, 2))
    llr = model.log_likelihood_ratio(probe)
    assert np.median(np.abs(llr)) < 0.15
    assert np.abs(llr[:, :3]).max() < 0.7
    # Fused into the calibrated prior, no cell crosses the 0.5 threshold (cells 1 and 2 have
    # rates 0.9 and 0.05; cell 0's shuffled rate is about 0.45, too close to tell).
    rate = model.occupancy_rate_[1:3]
    prior = np.log(rate / (1 - rate))
    assert np.array_equal((prior + llr[:, 1:3]) > 0, np.broadcast_to(prior > 0, (200, 2)))


@pytest.mark.parametrize("name", sorted(MODELS))
def test_refit_with_seed_is_identical(name):
    x, occ = _data()
    a = MODELS[name]().fit(x, occ).log_likelihood_ratio(x[:50])
    b = MODELS[name]().fit(x, occ).log_likelihood_ratio(x[:50])
    np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("name", sorted(MODELS))
def test_state_round_trip_through_npz_and_json(name, tmp_path):
    x, occ = _data()
    model = MODELS[name]().fit(x, occ)
    np.savez(tmp_path / "state.npz", **model.state_arrays())
    (tmp_path / "meta.json").write_text(json.dumps(model.state_meta()))
    with np.load(tmp_path / "state.npz", allow_pickle=False) as arrays:
        rebuilt = type(model).from_state(dict(arrays), json.loads((tmp_path / "meta.json").read_text()))
    np.testing.assert_array_equal(rebuilt.log_likelihood_ratio(x[:100]), model.log_likelihood_ratio(x[:100]))
    np.testing.assert_array_equal(rebuilt.occupancy_rate_, model.occupancy_rate_)


@pytest.mark.parametrize("name", ["kmeans", "gmm", "mlp"])
def test_people_as_sensors_uses_any_model(name):
    x, occ = _data(n=1500)
    truth = occ.reshape(-1, *GRID)
    config = ImputationConfig(n_actions=4, sensor_model=name, fuse_cells="hidden", hidden_prior="base_rate")
    if name == "mlp":
        config = ImputationConfig(sensor_model="mlp", fuse_cells="hidden", hidden_prior="base_rate")
    estimator = PeopleAsSensors(config).fit(x, truth)
    states = np.full((2, *GRID), CellState.UNKNOWN, dtype=np.int8)
    post = estimator.posterior(np.array([[-1.5, 0.0], [1.5, 0.0]]), states, InverseSensorModel())
    assert post.shape == (2, *GRID)
    assert post[0, 0, 0] > post[1, 0, 0] + 0.3  # braking raises cell 0


@pytest.mark.parametrize("name", ["gmm", "mlp"])
def test_people_as_sensors_save_load_round_trip(name, tmp_path):
    x, occ = _data(n=1500)
    truth = occ.reshape(-1, *GRID)
    config = ImputationConfig(n_actions=4, sensor_model=name, fuse_cells="hidden", hidden_prior="base_rate")
    estimator = PeopleAsSensors(config).fit(x, truth)
    estimator.save(tmp_path / "model")
    loaded = PeopleAsSensors.load(tmp_path / "model")
    states = np.full((5, *GRID), CellState.UNKNOWN, dtype=np.int8)
    isd = InverseSensorModel()
    np.testing.assert_array_equal(loaded.posterior(x[:5], states, isd), estimator.posterior(x[:5], states, isd))
