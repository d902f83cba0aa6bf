"""The occupancy fits as tasks (k search per fit and k, then the parts of each fit) are the fit
run in one piece: the same k, models, pooling, thresholds and clamps, in the same order."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from pasmap.experiments.occupancy import fitting
from pasmap.experiments.occupancy.config import LOSO_VARIANTS, quick_config
from pasmap.experiments.occupancy.tasks import map_trials
from pasmap.experiments.occupancy.training import stack_pool
from pasmap.row_file import RowFile
from pasmap.sim import StudyConfig, simulate_study
from pasmap.splits import split_by_trial
from pasmap.variants import VARIANTS


@pytest.fixture(scope="module")
def pools():
    config = replace(quick_config(5), n_trials=40, k_candidates=(2, 3, 5))
    episodes = simulate_study(StudyConfig(n_trials=config.n_trials), seed=config.seed)
    split = split_by_trial([e.group for e in episodes], config.train_fraction, config.validation_fraction, config.seed)
    engine = {"scheduler": "synchronous", "workers": 1, "progress": False}
    frames = list(map_trials([episodes[i] for i in split["train"] + split["validation"]], config.mapping, engine))
    pool, in_files = stack_pool(frames), stack_pool(frames, maps_in_files=True)
    is_train = np.arange(len(pool.groups)) < len(split["train"])
    return config, pool.subset(is_train), pool.subset(~is_train), in_files.subset(is_train), in_files.subset(~is_train)


def _in_one_piece(config, training, validation, variants, record_calibrated):
    """The fit as one sequence: search k, fit every variant (sharing k-means), tune, clamp."""
    k, k_search, encoders = fitting.search_k(config, training, validation, False, record_calibrated)
    models = {name: fitting.fit_variant(config, k, training, VARIANTS[name], encoders) for name in variants}
    thresholds, tuning = fitting.tune(config, models, training, False)
    clamps = fitting.tune_clamps(config, models, validation)
    return fitting.Chosen(k, k_search, models, thresholds, tuning, clamps)


def _same(a: fitting.Chosen, b: fitting.Chosen) -> None:
    assert (a.k, a.k_search) == (b.k, b.k_search)
    assert list(a.models) == list(b.models)
    for name in a.models:
        assert a.models[name].config == b.models[name].config, name
        np.testing.assert_array_equal(a.models[name].sensor_model_.log_lik_, b.models[name].sensor_model_.log_lik_)
        np.testing.assert_array_equal(a.models[name].hidden_rate_, b.models[name].hidden_rate_)
    assert list(a.psi_thresholds.items()) == list(b.psi_thresholds.items())
    assert list(a.tuning) == list(b.tuning) and a.tuning == b.tuning
    assert list(a.clamps) == list(b.clamps) and a.clamps == b.clamps


@pytest.mark.parametrize("scheduler, workers", [("synchronous", 1), (None, 2)])
def test_the_fits_as_tasks_are_the_fits_in_one_piece(pools, scheduler, workers):
    config, training, validation = pools[:3]
    config = replace(config, scheduler=scheduler, workers=workers)
    chosen, loso, _ = fitting.fit_all(config, training, validation, False)
    _same(chosen, _in_one_piece(config, training, validation, tuple(VARIANTS), True))
    subject = sorted(loso)[1]
    keep_t = np.array(training.groups) != subject
    keep_v = np.array(validation.groups) != subject
    alone = _in_one_piece(config, training.subset(keep_t), validation.subset(keep_v), LOSO_VARIANTS, False)
    assert list(loso[subject]) == list(alone.models)
    for name, model in loso[subject].items():
        assert model.config == alone.models[name].config
        np.testing.assert_array_equal(model.sensor_model_.log_lik_, alone.models[name].sensor_model_.log_lik_)
    assert fitting.choose_and_fit(config, training, validation, tuple(VARIANTS), False).clamps == chosen.clamps


def test_a_pool_with_its_maps_in_files_is_the_pool_in_memory_and_fits_alike(pools):
    config, training, validation, training_f, validation_f = pools
    for in_memory, in_files in ((training, training_f), (validation, validation_f)):
        assert isinstance(in_files.truth.bits, RowFile) and isinstance(in_files.states.unknown.bits, RowFile)
        np.testing.assert_array_equal(in_files.features, in_memory.features)
        np.testing.assert_array_equal(in_files.offsets, in_memory.offsets)
        assert in_files.groups == in_memory.groups
        for name in ("truth", "states", "pedestrian_truth", "covered"):
            np.testing.assert_array_equal(getattr(in_files, name)[:], getattr(in_memory, name)[:], err_msg=name)
    config = replace(config, scheduler=None, workers=2)  # the workers read the files
    _same(
        fitting.fit_all(config, training_f, validation_f, False)[0],
        fitting.fit_all(config, training, validation, False)[0],
    )


def test_a_fixed_k_skips_the_search(pools):
    config, training, validation = pools[:3]
    config = replace(config, n_actions=3, scheduler="synchronous")
    chosen, _, report = fitting.fit_all(config, training, validation, False)
    assert chosen.k == 3 and chosen.k_search == [] and all(r["k"] == 3 for r in report.values())


@pytest.mark.parametrize("block_rows", [16, 37, 10_000])
def test_validation_psi_by_blocks_is_psi_of_all_maps_at_once(pools, monkeypatch, block_rows):
    """The k search's validation psi, fused a block at a time, against the formula on every
    validation map at once (unpacked, one posterior call, one psi batch)."""
    from pasmap import imputation
    from pasmap.metrics import image_similarity_batch

    config, training, validation = pools[:3]
    model = fitting.fit_variant(config, 3, training)
    val = validation.subset(validation.everything(), config.validation_stride)
    ism = config.mapping.inverse_sensor_model
    prob = model.posterior(val.features, np.asarray(val.states), ism)
    want = float(image_similarity_batch(prob >= config.threshold, np.asarray(val.truth)).mean())
    monkeypatch.setattr(imputation, "_POSTERIOR_BLOCK_ROWS", block_rows)
    assert len(val.states) > 16  # several blocks at the small sizes
    assert fitting.validation_psi(config, model, val) == want
