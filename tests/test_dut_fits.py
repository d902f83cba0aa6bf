"""The shared fits of a DUT fold (``FoldFits``) give the very estimators and posteriors of fresh fits."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from threadpoolctl import threadpool_limits

from pasmap.datasets.dut import infer_dut_crosswalk, load_dut
from pasmap.datasets.dut_interactions import interactions_from_dut
from pasmap.experiments.dut import config as dut
from pasmap.experiments.dut import folds
from pasmap.experiments.dut.fits import FoldFits
from pasmap.experiments.dut.prepare import PreparedInteraction, prepare
from pasmap.imputation import ImputationConfig, PeopleAsSensors, with_prior_clamp
from pasmap.selection import StackedFits

FIXTURE = Path(__file__).parent / "fixtures" / "dut"


@pytest.fixture(autouse=True)
def _one_thread():
    with threadpool_limits(limits=1):
        yield


@pytest.fixture(scope="module")
def prepared() -> tuple[dut.DutExperimentConfig, list[PreparedInteraction]]:
    config = dut.DutExperimentConfig(seed=3, n_bootstrap=20, placements=(dut.Placement("behind_10m", 10.0),))
    clips = load_dut(FIXTURE, scene="intersection")
    episodes = interactions_from_dut(
        clips, infer_dut_crosswalk(clips).crosswalk, replace(config.interactions, ego_behind_m=10.0)
    )
    with threadpool_limits(limits=1):
        return config, prepare(episodes, {c.name: c for c in clips}, config, False, "")


def _fresh(data: list[PreparedInteraction], options: ImputationConfig, indices: tuple[int, ...]) -> PeopleAsSensors:
    """``PeopleAsSensors(options).fit`` on the stacked interactions, its own k-means included."""
    stack = [np.concatenate([getattr(data[i], name) for i in indices]) for name in ("features", "truth", "valid")]
    states = np.concatenate([data[i].cell_states for i in indices])
    return PeopleAsSensors(options).fit(*stack, cell_states=states)


def _options(config: dut.DutExperimentConfig) -> dict[str, ImputationConfig]:
    base = replace(config.imputation, random_state=config.seed)
    calibrated = replace(base, **dut.CALIBRATED_OPTIONS)
    return {
        "paper": replace(base, **dut.PAPER_OPTIONS),
        "calibrated": calibrated,
        "distance": replace(calibrated, feature_set="distance_only"),
        "gmm": replace(calibrated, sensor_model="gmm"),
    }


def test_shared_fits_predict_as_fresh_fits(prepared):
    config, data = prepared
    fits = FoldFits(data)
    indices = tuple(range(1, len(data)))
    ism = config.mapping.inverse_sensor_model
    d = data[0]
    for name, options in _options(config).items():
        got = fits(options, indices).posterior(d.features, d.cell_states, ism)
        want = _fresh(data, options, indices).posterior(d.features, d.cell_states, ism)
        assert got.tobytes() == want.tobytes(), name


def test_kmeans_encoders_are_shared_only_between_the_same_k_and_features(prepared):
    config, data = prepared
    fits = FoldFits(data)
    options = _options(config)
    indices = tuple(range(len(data) - 1))
    paper, calibrated, distance = (fits(options[n], indices) for n in ("paper", "calibrated", "distance"))
    assert paper.encoder_ is calibrated.encoder_
    assert distance.encoder_ is not calibrated.encoder_
    assert fits(options["calibrated"], indices) is calibrated and len(fits) == 3
    other = fits(options["calibrated"], indices[1:])
    assert other.encoder_ is not calibrated.encoder_  # other interactions, another k-means


def test_kept_posteriors_are_the_computed_ones_and_read_only(prepared):
    config, data = prepared
    fits = FoldFits(data)
    indices = tuple(range(1, len(data)))
    ism = config.mapping.inverse_sensor_model
    d = data[0]
    model = fits(_options(config)["gmm"], indices)
    first = model.posterior(d.features, d.cell_states, ism)
    assert model.posterior(d.features, d.cell_states, ism) is first
    assert not first.flags.writeable
    fresh = _fresh(data, _options(config)["gmm"], indices)
    assert first.tobytes() == fresh.posterior(d.features, d.cell_states, ism).tobytes()
    other = d.features.copy()  # equal values, another array: computed again, same maps
    assert model.posterior(other, d.cell_states, ism) is not first
    clamped = with_prior_clamp(model, 0.01).posterior(d.features, d.cell_states, ism)
    assert clamped.tobytes() == with_prior_clamp(fresh, 0.01).posterior(d.features, d.cell_states, ism).tobytes()
    assert clamped.tobytes() != first.tobytes()


def test_warning_thresholds_with_shared_fits_equal_those_of_unshared_fits(prepared):
    config, data = prepared
    groups = [d.group("clip") for d in data]
    train = tuple(i for i, g in enumerate(groups) if g != sorted(set(groups))[0])
    options = {name: o for name, o in _options(config).items()}
    unshared = StackedFits(
        [d.features for d in data], [d.truth for d in data], [d.cell_states for d in data], [d.valid for d in data]
    )
    want = folds.fold_warning(data, train, groups, options, config, unshared)
    assert folds.fold_warning(data, train, groups, options, config, FoldFits(data)) == want
