"""Warning thresholds fixed on out-of-fold scores of the training and validation trials.

Split by trial: every pool trial is scored by models with the chosen options refitted on the
other folds (the fold tasks of :mod:`pasmap.evaluation.out_of_fold`, as in ``reproduce
sensor-models``). Leave one subject out: per held-out subject, each other subject's pool trials
are scored by models refitted without both. Never a test trial, never a trial a scoring model saw.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from pasmap.actionlets import ActionletEncoder
from pasmap.evaluation.driver_evidence import (
    ThresholdChoice,
    TrialEvidence,
    calibrate_threshold_choices,
    choice_record,
    trial_evidence,
)
from pasmap.evaluation.out_of_fold import FoldTask, assemble_out_of_fold, fold_tasks
from pasmap.evaluation.warning_rules import RULES
from pasmap.experiments.engine import iter_tasks
from pasmap.experiments.occupancy.config import OccupancyExperimentConfig
from pasmap.experiments.occupancy.training import TrainingPool
from pasmap.experiments.trial_store import TrialStore
from pasmap.imputation import PeopleAsSensors, select_features
from pasmap.lidar import CellState
from pasmap.pipeline import MappingConfig
from pasmap.posteriors import posteriors
from pasmap.refits import SharedFits
from pasmap.splits import trial_folds
from pasmap.variants import target_of

__all__ = ["loso_warning_thresholds", "out_of_fold_scores", "warning_thresholds"]


def warning_thresholds(
    config: OccupancyExperimentConfig, oof: list[TrialEvidence], methods: list[str]
) -> tuple[dict[str, float], dict[str, ThresholdChoice]]:
    """Per method (and warning rule): the lowest threshold whose Clopper-Pearson bound of the
    out-of-fold false-warning share (``oof``, from :func:`out_of_fold_scores`) is within target;
    returns the thresholds and the choices."""
    choices = calibrate_threshold_choices(
        oof, [*methods, *RULES], config.max_false_warning_share, config.warning_confidence
    )
    return {m: c.threshold for m, c in choices.items()}, choices


def loso_warning_thresholds(
    config: OccupancyExperimentConfig, loso_oof: dict[str, list[TrialEvidence]], methods: list[str]
) -> tuple[dict[str, dict[str, float]], dict[str, dict[str, Any]]]:
    """Per method and held-out subject: its warning threshold, fixed on the other subjects' trials
    scored by models that saw neither (``loso_oof``, from :func:`out_of_fold_scores`); returns
    ``{method: {subject: threshold}}`` and the records."""
    warning: dict[str, dict[str, float]] = {m: {} for m in [*methods, *RULES]}
    choices: dict[str, dict[str, Any]] = {}
    for subject, records in loso_oof.items():
        fold_choices = calibrate_threshold_choices(
            records, [*methods, *RULES], config.max_false_warning_share, config.warning_confidence
        )
        choices[subject] = {m: choice_record(c) for m, c in fold_choices.items()}
        for name, c in fold_choices.items():
            warning[name][subject] = c.threshold
    return warning, choices


def _refit(
    models: dict[str, PeopleAsSensors],
    data: TrainingPool,
    stride: int,
    encoders: dict[tuple[Any, ...], ActionletEncoder] | None = None,
    fits: SharedFits | None = None,
) -> dict[str, PeopleAsSensors]:
    """The same options as ``models`` fitted on ``data``.

    k-means runs on every ``stride``-th row (shared by feature set: the costly part); the sensor
    model and the base rate are counted on every row, so that their counts, and with them the
    evidence's strength after smoothing, match a model fitted on as many maps. ``encoders``
    (keyed by what k-means depends on) and ``fits`` (the fits of variants that learn alike) may
    be shared by calls on the same ``data``.
    """
    encoders = {} if encoders is None else encoders
    fits = SharedFits() if fits is None else fits
    thinned = data.features[::stride]
    out = {}
    for name, model in models.items():
        options = model.config
        truth = data.pedestrian_truth if target_of(name) == "pedestrians" else data.truth
        key = (options.feature_set, options.n_actions, options.group_weighting, options.random_state)
        if key not in encoders:
            encoders[key] = ActionletEncoder(
                options.n_actions, options.group_weighting, random_state=options.random_state
            ).fit(select_features(thinned, options.feature_set))
        out[name] = fits.fit(
            target_of(name), options, data.features, truth, encoder=encoders[key], cell_states=data.states
        )
    return out


def _pool_evidence(
    pool: TrainingPool, index: int, models: dict[str, PeopleAsSensors], mapping: MappingConfig
) -> TrialEvidence:
    """Driver-evidence record of pool trial ``index`` under ``models`` (with the rules)."""
    rows = pool.trial_rows(index)
    extra = pool.extras[index]
    states = pool.states[rows]
    ism = mapping.inverse_sensor_model
    features = pool.features[rows]
    probabilities = {
        "standard_grid": ism.probabilities[states.astype(np.int64)],
        **posteriors(models, lambda _: features, states, ism),
    }
    return trial_evidence(
        extra.episode_id,
        pool.groups[index],
        extra.time_s,
        pool.truth[rows],
        states == CellState.UNKNOWN,
        pool.covered[rows],
        extra.hidden_each,
        extra.seen_each,
        probabilities,
        extra.rules,
        cell_histograms=False,  # the thresholds read the frame scores only
    )


def out_of_fold_scores(
    config: OccupancyExperimentConfig,
    pool: TrainingPool,
    models: dict[str, PeopleAsSensors],
    loso_models: dict[str, dict[str, PeopleAsSensors]],
    progress: bool,
) -> tuple[list[TrialEvidence], dict[str, list[TrialEvidence]]]:
    """The out-of-fold driver-evidence records the warning thresholds are fixed on.

    Split by trial: every pool trial, scored by models with ``models``' options fitted on the
    other folds (``config.threshold_folds``, by trial within subject). Leave one subject out: per
    held-out subject s, each other subject j's pool trials, scored by models with s's options
    fitted on the pool trials of the remaining subjects (neither s nor j): new drivers both ways.

    One engine call: a task per fold and one per pair of subjects {s, j}, whose refits (on the
    trials of neither) serve both directions. The records are kept in a
    :class:`~pasmap.experiments.trial_store.TrialStore` as they arrive (its files go when the
    records are let go). Returns the split-by-trial records in pool order and, per held-out subject (sorted), its records by other subject (sorted)
    and pool order.
    """
    subjects = sorted(set(pool.groups))
    held_out = sorted(loso_models)
    pairs = [(a, b) for i, a in enumerate(subjects) for b in subjects[i + 1 :] if a in loso_models or b in loso_models]
    folds = fold_tasks(trial_folds(pool.groups, config.threshold_folds, config.seed))
    tasks: list[tuple[Any, ...]] = [("fold", f) for f in folds] + [("pair", *p) for p in pairs]
    store = TrialStore()  # the records go to files as they arrive; the lists below are views of them
    results = iter_tasks(
        _score_task, tasks, _ScoreShared(config, pool, models, loso_models), scheduler=config.scheduler,
        workers=config.workers, progress=progress, desc="out-of-fold scores", unit="refit",
    )  # fmt: skip
    done: list[Any] = []
    for task, result in zip(tasks, results, strict=True):
        if task[0] == "fold":
            done.append(store.add_evidence(result, "out_of_fold"))
        else:
            done.append({key: store.add_evidence(records, "out_of_fold_loso") for key, records in result.items()})
        del result
    oof = assemble_out_of_fold(folds, done[: len(folds)])
    by_direction: dict[tuple[str, str], list[TrialEvidence]] = {}
    for views in done[len(folds) :]:
        by_direction.update(views)
    loso = {s: [r for other in subjects if other != s for r in by_direction[(s, other)]] for s in held_out}
    return oof, loso


@dataclass(frozen=True)
class _ScoreShared:
    """What every out-of-fold task reads (one copy per machine: :mod:`pasmap.experiments.transport`)."""

    config: OccupancyExperimentConfig
    pool: TrainingPool
    models: dict[str, PeopleAsSensors]
    loso_models: dict[str, dict[str, PeopleAsSensors]]


def _score_task(task: tuple[Any, ...], shared: _ScoreShared) -> Any:
    """One out-of-fold task: ``("fold", FoldTask)`` gives the records of the fold's trials (in its
    ``score`` order), scored by models refitted on its ``fit`` trials; ``("pair", a, b)`` gives
    ``{(s, j): records}`` for each held-out s of the pair and the other j."""
    config, pool = shared.config, shared.pool
    if task[0] == "fold":
        fold: FoldTask = task[1]
        fit = np.zeros(len(pool.groups), dtype=bool)
        fit[list(fold.fit)] = True
        fold_models = _refit(shared.models, pool.subset(fit), config.threshold_fit_stride)
        return [_pool_evidence(pool, i, fold_models, config.mapping) for i in fold.score]
    _, a, b = task
    groups = np.array(pool.groups)
    data = pool.subset((groups != a) & (groups != b))
    encoders: dict[tuple[Any, ...], ActionletEncoder] = {}
    fits = SharedFits()
    fitted: dict[tuple[str, Any], PeopleAsSensors] = {}  # (name, options) -> model: the same options fit once
    out: dict[tuple[str, str], list[TrialEvidence]] = {}
    for s, other in ((a, b), (b, a)):
        if s not in shared.loso_models:
            continue
        options = shared.loso_models[s]
        missing = {n: m for n, m in options.items() if (n, m.config) not in fitted}
        if missing:
            fitted.update(
                {
                    (n, missing[n].config): m
                    for n, m in _refit(missing, data, config.threshold_fit_stride, encoders, fits).items()
                }
            )
        fold_models = {n: fitted[(n, m.config)] for n, m in options.items()}
        out[(s, other)] = [
            _pool_evidence(pool, int(i), fold_models, config.mapping) for i in np.flatnonzero(groups == other)
        ]
    return out
