"""Warning thresholds fixed on out-of-fold scores of the training and validation trials.

Split by trial: every pool trial is scored by models with the chosen options refitted on the
other folds. Leave one subject out: per held-out subject, each other subject's pool trials are
scored by models refitted without both. Never a test trial, never a trial a scoring model saw.
"""

from __future__ import annotations

import sys
from typing import Any

import numpy as np
from tqdm import tqdm

from pasmap.actionlets import ActionletEncoder
from pasmap.evaluation.driver_evidence import (
    ThresholdChoice,
    TrialEvidence,
    calibrate_threshold_choices,
    choice_record,
    trial_evidence,
)
from pasmap.evaluation.warning_rules import RULES
from pasmap.experiments.occupancy.config import OccupancyExperimentConfig
from pasmap.experiments.occupancy.training import TrainingPool
from pasmap.imputation import PeopleAsSensors, select_features
from pasmap.lidar import CellState
from pasmap.pipeline import MappingConfig
from pasmap.splits import trial_folds
from pasmap.variants import target_of

__all__ = [
    "loso_out_of_fold_evidence",
    "loso_warning_thresholds",
    "out_of_fold_evidence",
    "warning_thresholds",
]


def warning_thresholds(
    config: OccupancyExperimentConfig,
    pool: TrainingPool,
    models: dict[str, PeopleAsSensors],
    methods: list[str],
    progress: bool,
) -> tuple[dict[str, float], dict[str, ThresholdChoice]]:
    """Per method (and warning rule): the lowest threshold whose Clopper-Pearson bound of the
    out-of-fold false-warning share is within target; returns the thresholds and the choices."""
    oof = out_of_fold_evidence(config, pool, models, progress)
    choices = calibrate_threshold_choices(
        oof, [*methods, *RULES], config.max_false_warning_share, config.warning_confidence
    )
    return {m: c.threshold for m, c in choices.items()}, choices


def loso_warning_thresholds(
    config: OccupancyExperimentConfig,
    pool: TrainingPool,
    loso_models: dict[str, dict[str, PeopleAsSensors]],
    methods: list[str],
    progress: bool,
) -> tuple[dict[str, dict[str, float]], dict[str, dict[str, Any]]]:
    """Per method and held-out subject: its warning threshold, fixed on the other subjects' trials
    scored by models that saw neither; returns ``{method: {subject: threshold}}`` and the records."""
    warning: dict[str, dict[str, float]] = {m: {} for m in [*methods, *RULES]}
    choices: dict[str, dict[str, Any]] = {}
    for subject, records in loso_out_of_fold_evidence(config, pool, loso_models, progress).items():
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
) -> dict[str, PeopleAsSensors]:
    """The same options as ``models`` fitted on ``data``.

    k-means runs on every ``stride``-th row (shared by feature set: the costly part); the sensor
    model and the base rate are counted on every row, so that their counts, and with them the
    evidence's strength after smoothing, match a model fitted on as many maps. ``encoders``
    (keyed by what k-means depends on) may be shared by calls on the same ``data``.
    """
    encoders = {} if encoders is None else encoders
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
        out[name] = PeopleAsSensors(options).fit(data.features, truth, encoder=encoders[key], cell_states=data.states)
    return out


def _pool_evidence(
    pool: TrainingPool, index: int, models: dict[str, PeopleAsSensors], mapping: MappingConfig
) -> TrialEvidence:
    """Driver-evidence record of pool trial ``index`` under ``models`` (with the rules)."""
    rows = pool.trial_rows(index)
    extra = pool.extras[index]
    states = pool.states[rows]
    ism = mapping.inverse_sensor_model
    probabilities = {"standard_grid": ism.probabilities[states.astype(np.int64)]}
    for name, model in models.items():
        probabilities[name] = model.posterior(pool.features[rows], states, ism)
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
    )


def out_of_fold_evidence(
    config: OccupancyExperimentConfig,
    pool: TrainingPool,
    models: dict[str, PeopleAsSensors],
    progress: bool,
) -> list[TrialEvidence]:
    """Every pool trial scored by models with ``models``' options fitted on the other folds."""
    fold = trial_folds(pool.groups, config.threshold_folds, config.seed)
    out: list[TrialEvidence | None] = [None] * len(pool.groups)
    for f in tqdm(range(config.threshold_folds), desc="out-of-fold scores", disable=not progress, file=sys.stderr):
        fold_models = _refit(models, pool.subset(fold != f), config.threshold_fit_stride)
        for i in np.flatnonzero(fold == f).tolist():
            out[i] = _pool_evidence(pool, i, fold_models, config.mapping)
    return [e for e in out if e is not None]


def loso_out_of_fold_evidence(
    config: OccupancyExperimentConfig,
    pool: TrainingPool,
    loso_models: dict[str, dict[str, PeopleAsSensors]],
    progress: bool,
) -> dict[str, list[TrialEvidence]]:
    """Per held-out subject s: each other subject j's pool trials, scored by models with s's options
    fitted on the pool trials of the remaining subjects (neither s nor j): new drivers both ways."""
    groups = np.array(pool.groups)
    cache: dict[tuple[Any, ...], PeopleAsSensors] = {}
    encoders: dict[tuple[Any, ...], dict[tuple[Any, ...], ActionletEncoder]] = {}
    out: dict[str, list[TrialEvidence]] = {}
    for subject in tqdm(
        sorted(loso_models), desc="leave one subject out, out-of-fold", disable=not progress, file=sys.stderr
    ):
        records: list[TrialEvidence] = []
        for other in sorted(set(pool.groups) - {subject}):
            pair = tuple(sorted((subject, other)))
            missing = {n: m for n, m in loso_models[subject].items() if (pair, n, m.config) not in cache}
            if missing:
                fitted = _refit(
                    missing,
                    pool.subset((groups != subject) & (groups != other)),
                    config.threshold_fit_stride,
                    encoders.setdefault(pair, {}),
                )
                cache.update({(pair, n, m.config): fitted[n] for n, m in missing.items()})
            fold_models = {n: cache[(pair, n, m.config)] for n, m in loso_models[subject].items()}
            records += [
                _pool_evidence(pool, int(i), fold_models, config.mapping) for i in np.flatnonzero(groups == other)
            ]
        out[subject] = records
    return out
