"""The best sensor model of ``pasmap reproduce dut``: chosen on each fold's training clips only, and
the inner fits it shares with the warning thresholds change nothing. (Same seed, same files:
``tests/test_dut_experiment.py``.)"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest
from threadpoolctl import threadpool_limits

from pasmap.datasets.dut import infer_dut_crosswalk, load_dut
from pasmap.datasets.dut_interactions import interactions_from_dut
from pasmap.errors import PasmapError
from pasmap.experiments.dut import config as dut
from pasmap.experiments.dut import folds
from pasmap.experiments.dut.fold_tasks import evaluate_split
from pasmap.experiments.dut.prepare import PreparedInteraction, prepare

FIXTURE = Path(__file__).parent / "fixtures" / "dut"


@pytest.fixture(autouse=True)
def _one_thread():
    """As the study's runner and tasks do: small fits on a shared machine are far slower with oversubscribed pools."""
    with threadpool_limits(limits=1):
        yield


@pytest.fixture(scope="module")
def prepared() -> tuple[dut.DutExperimentConfig, list[PreparedInteraction]]:
    config = dut.DutExperimentConfig(seed=3, n_bootstrap=20, placements=(dut.Placement("behind_10m", 10.0),))
    clips = load_dut(FIXTURE, scene="intersection")
    episodes = interactions_from_dut(
        clips, infer_dut_crosswalk(clips).crosswalk, replace(config.interactions, ego_behind_m=10.0)
    )
    return config, prepare(episodes, {c.name: c for c in clips}, config, False, "")


def _evaluate(config: dut.DutExperimentConfig, data: list[PreparedInteraction]) -> tuple[Any, ...]:
    split = evaluate_split(data, "clip", config, feature_ablations=True, evidence=True, best_model=True)
    assert set(split.scores) >= {dut.BEST, dut.BEST_DISTANCE_ONLY}
    assert set(split.warning) >= {dut.BEST, dut.BEST_DISTANCE_ONLY}
    return split.scores, split.folds, split.warning


def test_selection_never_sees_the_held_out_clip(prepared, monkeypatch):
    config, data = prepared
    clips = {d.group("clip") for d in data}
    selections: list[tuple[set[str], set[int]]] = []
    fits: list[tuple[set[int], set[int]]] = []
    current: dict[str, set[int]] = {}
    select, choose = folds.select_sensor_model_by_grouped_cv, folds._choose_best

    def spy_select(features, truth, cell_states, valid, groups, *args, **kwargs):
        selections.append((set(groups), {id(f) for f in features}))
        return select(features, truth, cell_states, valid, groups, *args, **kwargs)

    def spy_choose(data_, train, groups, *args):
        current["train"] = set(train)
        try:
            return choose(data_, train, groups, *args)
        finally:
            current.clear()

    class SpyFits(folds.FoldFits):
        def __call__(self, options, indices):
            if "train" in current:
                fits.append((set(indices), current["train"]))
            return super().__call__(options, indices)

    monkeypatch.setattr(folds, "select_sensor_model_by_grouped_cv", spy_select)
    monkeypatch.setattr(folds, "_choose_best", spy_choose)
    monkeypatch.setattr(folds, "FoldFits", SpyFits)
    _, records, _ = _evaluate(config, data)
    assert selections and fits
    missing = set()
    for groups, feature_ids in selections:
        (held_out,) = clips - groups  # exactly one clip is left out of every selection: its fold's
        missing.add(held_out)
        assert not feature_ids & {id(d.features) for d in data if d.group("clip") == held_out}
    assert missing == clips == {f["held_out"] for f in records}
    for indices, train in fits:  # every fit made while choosing is on the fold's training interactions
        assert indices <= train
    for fold in records:
        record = fold[dut.BEST]
        assert record["chosen"] in config.best_candidates and set(record["log_loss"]) == set(config.best_candidates)
        assert 0 < record["threshold"] < 1 and 0 < record["distance_only_threshold"] < 1


def test_shared_inner_fits_give_the_same_warning_thresholds(prepared):
    config, data = prepared
    groups = [d.group("clip") for d in data]
    held_out = sorted(set(groups))[0]
    train = tuple(i for i, g in enumerate(groups) if g != held_out)
    base = replace(config.imputation, random_state=config.seed)
    calibrated = replace(base, **dut.CALIBRATED_OPTIONS)
    fresh = folds.stacked_fits(data)
    models = {
        name: (fresh(replace(calibrated, **options), train), 0.5)
        for name, options in {"people_as_sensors_calibrated": {}, **dut.FEATURE_ABLATIONS}.items()
    }
    fitted = folds.stacked_fits(data)
    folds._choose_best(data, train, groups, calibrated, models, config, fitted)
    assert len(fitted) > 0  # the selection's inner fits
    options = {name: model.config for name, (model, _) in models.items()}
    shared = folds.fold_warning(data, train, groups, options, config, fitted)
    assert shared == folds.fold_warning(data, train, groups, options, config)  # refitted from scratch


def test_best_candidates_are_checked():
    with pytest.raises(PasmapError, match="best_candidates"):
        dut.DutExperimentConfig(best_candidates=("kmeans", "svm"))
    with pytest.raises(PasmapError, match="mlp_max_pairs"):
        dut.DutExperimentConfig(mlp_max_pairs=1)
