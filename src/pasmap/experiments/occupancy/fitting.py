"""Choosing and fitting the sensor models: k on validation trials, pooling by grouped CV, prior clamps.

The same choice runs once on every training subject (split by trial) and once per held-out
subject on the others (leave one subject out), all as tasks of one engine call (:func:`fit_all`).
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, replace
from typing import Any, NamedTuple

import numpy as np
from tqdm import tqdm

from pasmap.actionlets import ActionletEncoder
from pasmap.experiments.engine import run_tasks
from pasmap.experiments.occupancy.config import LOSO_VARIANTS, TUNED_VARIANTS, OccupancyExperimentConfig
from pasmap.experiments.occupancy.training import TrainingPool
from pasmap.imputation import PeopleAsSensors, with_prior_clamp
from pasmap.metrics import image_similarity_batch
from pasmap.selection import tune_by_grouped_cv, tune_prior_clamp
from pasmap.splits import leave_one_group_out
from pasmap.variants import VARIANTS, target_of

__all__ = ["Chosen", "choose_and_fit", "fit_all", "fit_variant", "search_k", "tune", "tune_clamps"]


def fit_variant(
    config: OccupancyExperimentConfig,
    k: int,
    training: TrainingPool,
    variant: dict[str, Any] | None = None,
    encoders: dict[str, ActionletEncoder] | None = None,
    spatial_sigma_cells: float | None = None,
) -> PeopleAsSensors:
    """Fit one variant; ``encoders`` (by feature set) lets variants share their k-means.

    A variant with ``"target": "pedestrians"`` learns the pedestrian layer (truth without static
    obstacles); the others learn occupancy by anything, as the paper does.
    """
    options_given = dict(variant or {})
    target = options_given.pop("target", "occupancy")
    states = training.states
    truth = training.pedestrian_truth if target == "pedestrians" else training.truth
    options = replace(config.imputation, n_actions=k, random_state=config.seed, **options_given)
    features = training.features
    if spatial_sigma_cells is not None:
        options = replace(options, spatial_sigma_cells=spatial_sigma_cells)
    encoder = None if encoders is None else encoders.get(options.feature_set)
    model = PeopleAsSensors(options).fit(features, truth, encoder=encoder, cell_states=states)
    if encoders is not None:
        encoders[options.feature_set] = model.encoder_
    return model


def search_k(
    config: OccupancyExperimentConfig,
    training: TrainingPool,
    validation: TrainingPool,
    progress: bool,
    record_calibrated: bool = True,
) -> tuple[int, list[dict[str, float]], dict[str, ActionletEncoder]]:
    """Grid search of k: mean validation psi of the paper's recipe for each candidate.

    The calibrated variant's validation psi is recorded beside it (not used to choose). Returns
    the chosen k, the rows of the search and the k-means fitted at that k (by feature set), which
    the variants fitted next reuse: the same data, k and seed give the same centres.
    """
    val = validation.subset(validation.everything(), config.validation_stride)
    val_features, val_truth, val_states = val.features, val.truth, val.states
    rows = []
    encoders_by_k: dict[int, dict[str, ActionletEncoder]] = {}
    candidates = [k for k in config.k_candidates if k <= training.features.shape[0]]
    for k in tqdm(candidates, desc="k search", disable=not progress, file=sys.stderr):
        encoders = encoders_by_k[int(k)] = {}
        model = fit_variant(config, k, training, encoders=encoders)
        prob = model.posterior(val_features, val_states, config.mapping.inverse_sensor_model)
        psi = image_similarity_batch(prob >= config.threshold, val_truth)
        row = {"k": int(k), "validation_psi": float(psi.mean())}
        if not record_calibrated:
            rows.append(row)
            continue
        calibrated = fit_variant(config, k, training, VARIANTS["people_as_sensors_calibrated"], encoders)
        prob = calibrated.posterior(val_features, val_states, config.mapping.inverse_sensor_model)
        row["validation_psi_calibrated"] = float(image_similarity_batch(prob >= config.threshold, val_truth).mean())
        rows.append(row)
    best = min(rows, key=lambda r: (r["validation_psi"], r["k"]))
    return int(best["k"]), rows, encoders_by_k[int(best["k"])]


def tune(
    config: OccupancyExperimentConfig,
    models: dict[str, PeopleAsSensors],
    training: TrainingPool,
    progress: bool,
) -> tuple[dict[str, float], dict[str, Any]]:
    """Choose pooling and threshold of the tuned variants by CV over training subjects; refit them."""
    rows = [training.trial_rows(i, config.validation_stride) for i in range(len(training.groups))]
    args = (  # views into the stacked training maps (every validation_stride-th scored step)
        [training.features[r] for r in rows],
        [training.truth[r] for r in rows],
        [training.states[r] for r in rows],
        [np.broadcast_to(np.True_, training.truth[r].shape) for r in rows],
        list(training.groups),
    )
    features, truth, states = training.features, training.truth, training.states
    thresholds: dict[str, float] = {}
    report: dict[str, Any] = {}
    for name in tqdm([n for n in TUNED_VARIANTS if n in models], desc="tuning", disable=not progress, file=sys.stderr):
        options = models[name].config
        tuned = tune_by_grouped_cv(*args, options, config.mapping.inverse_sensor_model, n_folds=5)
        chosen = replace(options, spatial_sigma_cells=tuned.spatial_sigma_cells)
        models[name] = PeopleAsSensors(chosen).fit(features, truth, encoder=models[name].encoder_, cell_states=states)
        thresholds[name] = tuned.threshold
        report[name] = {
            "spatial_sigma_cells": tuned.spatial_sigma_cells,
            "threshold": tuned.threshold,
            "inner_folds": tuned.n_folds,
            "brier_by_sigma": {str(key): value for key, value in tuned.brier_by_sigma.items()},
            "psi_by_threshold": {str(key): value for key, value in tuned.psi_by_threshold.items()},
        }
    return thresholds, report


def tune_clamps(
    config: OccupancyExperimentConfig, models: dict[str, PeopleAsSensors], validation: TrainingPool
) -> dict[str, Any]:
    """Choose the base-rate prior's lower bound of every calibrated variant on validation trials.

    Held-out log-loss of the validation trials' hidden cells (every ``validation_stride``-th
    scored step; the pedestrian layer against its own truth). The models are not refitted: the
    bound only moves their prior. Returns the record written to ``table1.json``.
    """
    rows = [validation.trial_rows(i, config.validation_stride) for i in range(len(validation.groups))]
    report: dict[str, Any] = {}
    for name, model in models.items():
        if model.config.hidden_prior != "base_rate":
            continue
        truth = validation.pedestrian_truth if target_of(name) == "pedestrians" else validation.truth
        low, loss = tune_prior_clamp(
            model,
            [validation.features[r] for r in rows],
            [truth[r] for r in rows],
            [validation.states[r] for r in rows],
            None,
            config.mapping.inverse_sensor_model,
            config.prior_clamp_candidates,
        )
        models[name] = with_prior_clamp(model, low)
        report[name] = {
            "prior_clamp": list(models[name].config.prior_clamp),
            "validation_log_loss_by_low": {repr(c): v for c, v in loss.items()},
        }
    return report


class Chosen(NamedTuple):
    """What :func:`choose_and_fit` chose: k (and its search), the fitted variants by name, the
    psi thresholds and the pooling tuned by grouped CV, and the prior clamps (JSON records)."""

    k: int
    k_search: list[dict[str, float]]
    models: dict[str, PeopleAsSensors]
    psi_thresholds: dict[str, float]
    tuning: dict[str, Any]
    clamps: dict[str, Any]


def choose_and_fit(
    config: OccupancyExperimentConfig,
    training: TrainingPool,
    validation: TrainingPool,
    variants: tuple[str, ...],
    progress: bool,
    record_calibrated: bool = True,
) -> Chosen:
    """k on validation trials, the variants fitted on training trials, pooling by CV, clamps on validation."""
    encoders: dict[str, ActionletEncoder] = {}
    if config.n_actions is None:
        k, k_search, encoders = search_k(config, training, validation, progress, record_calibrated)
    else:
        k, k_search = config.n_actions, []
    models = {name: fit_variant(config, k, training, VARIANTS[name], encoders) for name in variants}
    thresholds, tuning = tune(config, models, training, progress)
    clamps = tune_clamps(config, models, validation)
    return Chosen(k, k_search, models, thresholds, tuning, clamps)


def fit_all(
    config: OccupancyExperimentConfig,
    training: TrainingPool,
    validation: TrainingPool,
    progress: bool,
) -> tuple[Chosen, dict[str, dict[str, PeopleAsSensors]], dict[str, Any]]:
    """The choice and fit on every training subject, and once per held-out subject on the others.

    Returns :func:`choose_and_fit`'s choice over all variants, and per held-out subject the
    leave-one-subject-out variants with the record of what was chosen without it (k, pooling and
    prior clamp: each fold repeats the whole choice on the other subjects' trials only, k on their
    validation trials, pooling by CV over their training subjects, the clamp on their validation
    trials). All of them are tasks of one engine call, the largest first, so that the cores stay
    busy.
    """
    subjects = [subject for subject, _ in leave_one_group_out(training.groups)]
    shared = _FitShared(config, training, validation)
    fitted = run_tasks(
        _fit_task, [None, *subjects], shared, scheduler=config.scheduler, workers=config.workers,
        progress=progress, desc="fitting (all subjects, then leave one out)", unit="fit",
    )  # fmt: skip
    chosen, folds = fitted[0], fitted[1:]
    out: dict[str, dict[str, PeopleAsSensors]] = {}
    report: dict[str, Any] = {}
    for subject, fold in zip(subjects, folds, strict=True):
        out[subject] = fold.models
        report[subject] = {
            "k": fold.k,
            "spatial_sigma_cells": {n: m.config.spatial_sigma_cells for n, m in fold.models.items()},
            "prior_clamp": {
                n: list(m.config.prior_clamp) for n, m in fold.models.items() if m.config.hidden_prior == "base_rate"
            },
        }
    return chosen, out, report


@dataclass(frozen=True)
class _FitShared:
    """What every fitting task reads (one copy per machine: :mod:`pasmap.experiments.transport`)."""

    config: OccupancyExperimentConfig
    training: TrainingPool
    validation: TrainingPool


def _fit_task(subject: str | None, shared: _FitShared) -> Chosen:
    """An engine task: with ``subject`` None, the choice and fit of every variant on all training
    subjects; otherwise the leave-one-subject-out choice and fit on every subject but ``subject``."""
    if subject is None:
        return choose_and_fit(shared.config, shared.training, shared.validation, tuple(VARIANTS), False)
    keep = np.array(shared.training.groups) != subject
    return choose_and_fit(
        shared.config,
        shared.training.subset(keep),
        shared.validation.subset(np.array(shared.validation.groups) != subject),
        LOSO_VARIANTS,
        False,
        record_calibrated=False,
    )
