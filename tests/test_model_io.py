"""Saved models: round trips are exact, bad files give a PasmapError naming the file."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pasmap.actionlets import ActionletEncoder
from pasmap.errors import PasmapError
from pasmap.imputation import ImputationConfig, PeopleAsSensors
from pasmap.lidar import InverseSensorModel
from pasmap.sensor_models import EmpiricalCellModel


def _fitted(config: ImputationConfig | None = None) -> tuple[PeopleAsSensors, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(3)
    features = rng.normal(size=(80, 21))
    truth = rng.random((80, 4, 5)) < 0.3
    model = PeopleAsSensors(config or ImputationConfig(n_actions=4, hidden_prior="base_rate")).fit(features, truth)
    states = rng.integers(0, 3, size=(80, 4, 5)).astype(np.int8)
    return model, features, states


def test_round_trip_gives_identical_posteriors(tmp_path):
    model, features, states = _fitted()
    model.save(tmp_path / "m", extra={"note": "test"})
    loaded = PeopleAsSensors.load(tmp_path / "m")
    ism = InverseSensorModel()
    np.testing.assert_array_equal(loaded.posterior(features, states, ism), model.posterior(features, states, ism))
    assert loaded.config == model.config
    assert loaded.grid_shape_ == model.grid_shape_
    np.testing.assert_array_equal(loaded.encoder_.centroids(), model.encoder_.centroids())


def test_components_round_trip_through_their_state():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(50, 21))
    enc = ActionletEncoder(n_actions=5, group_weighting="equal").fit(x)
    again = ActionletEncoder.from_state(enc.state_arrays(), enc.state_meta())
    np.testing.assert_array_equal(again.predict(x), enc.predict(x))
    np.testing.assert_allclose(again.transform(x), enc.transform(x), rtol=0, atol=0)
    cells = EmpiricalCellModel(alpha=0.5).fit(rng.random((50, 6)) < 0.5, enc.predict(x), 5)
    back = EmpiricalCellModel.from_state(cells.state_arrays(), cells.state_meta())
    np.testing.assert_array_equal(back.log_likelihood_ratio(np.arange(5)), cells.log_likelihood_ratio(np.arange(5)))


def test_no_pickle_in_the_npz(tmp_path):
    model, _, _ = _fitted()
    model.save(tmp_path)
    with np.load(tmp_path / "arrays.npz", allow_pickle=False) as npz:
        assert all(npz[k].dtype != object for k in npz.files)
    document = json.loads((tmp_path / "model.json").read_text())
    assert document["format_version"] == 1
    assert document["config"]["hidden_prior"] == "base_rate"


@pytest.mark.parametrize(
    "damage", ["truncate_npz", "flip_npz", "truncate_json", "foreign_json", "missing_npz", "not_a_dir"]
)
def test_bad_files_name_the_file(tmp_path, damage):
    model, _, _ = _fitted()
    folder = tmp_path / "m"
    model.save(folder)
    npz, js = folder / "arrays.npz", folder / "model.json"
    if damage == "truncate_npz":
        npz.write_bytes(npz.read_bytes()[:100])
    elif damage == "flip_npz":
        data = bytearray(npz.read_bytes())
        data[len(data) // 2] ^= 0xFF
        npz.write_bytes(bytes(data))
    elif damage == "truncate_json":
        js.write_text(js.read_text()[:50])
    elif damage == "foreign_json":
        js.write_text(json.dumps({"type": "FeatureCollection"}))
    elif damage == "missing_npz":
        npz.unlink()
    elif damage == "not_a_dir":
        folder = tmp_path / "nowhere"
    with pytest.raises(PasmapError) as info:
        PeopleAsSensors.load(folder)
    assert str(folder) in str(info.value)


def test_other_format_version_and_unknown_config_field(tmp_path):
    model, _, _ = _fitted()
    model.save(tmp_path)
    js = tmp_path / "model.json"
    document = json.loads(js.read_text())
    document["format_version"] = 99
    js.write_text(json.dumps(document))
    with pytest.raises(PasmapError, match="format version 99"):
        PeopleAsSensors.load(tmp_path)
    document["format_version"] = 1
    document["config"]["future_option"] = 3
    js.write_text(json.dumps(document))
    with pytest.raises(PasmapError, match="future_option"):
        PeopleAsSensors.load(tmp_path)


def test_unfitted_model_cannot_be_saved(tmp_path):
    with pytest.raises(ValueError, match="fit"):
        PeopleAsSensors().save(tmp_path)


def _sensor_model_classes():
    import pasmap.sensor_models as sm

    return [
        getattr(sm, n) for n in sm.__all__ if isinstance(getattr(sm, n), type) and hasattr(getattr(sm, n), "from_state")
    ]


@pytest.mark.parametrize("cls", _sensor_model_classes(), ids=lambda c: c.__name__)
def test_every_sensor_model_round_trips_through_model_io(tmp_path, cls):
    """Every exported sensor model with the state protocol saves and loads inside an estimator."""
    import inspect

    rng = np.random.default_rng(5)
    occupied = rng.random((60, 8)) < 0.4
    features = rng.normal(size=(60, 21))
    params = list(inspect.signature(cls.fit).parameters)
    if params[1] == "features":  # a behaviour model reads the features
        model = cls().fit(features, occupied)
        probe = features[:7]
    else:  # a table over actionlets
        actions = rng.integers(0, 4, size=60)
        model = cls().fit(occupied, actions, 4)
        probe = np.arange(4)
    from pasmap.model_io import read_estimator, write_estimator

    write_estimator(tmp_path, "Probe", {}, {"sensor_model_": model})
    back = read_estimator(tmp_path, "Probe").attributes["sensor_model_"]
    assert type(back) is cls
    np.testing.assert_array_equal(back.log_likelihood_ratio(probe), model.log_likelihood_ratio(probe))
