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

from pasmap import imputation
from pasmap.actionlets import ActionletEncoder
from pasmap.experiments.engine import run_tasks
from pasmap.experiments.occupancy.config import LOSO_VARIANTS, TUNED_VARIANTS, OccupancyExperimentConfig
from pasmap.experiments.occupancy.training import TrainingPool
from pasmap.imputation import PeopleAsSensors, with_prior_clamp
from pasmap.metrics import image_similarity_batch
from pasmap.refits import SharedFits, with_options
from pasmap.selection import tune_by_grouped_cv, tune_prior_clamp
from pasmap.splits import leave_one_group_out
from pasmap.variants import VARIANTS, target_of

__all__ = [
    "Chosen",
    "FitPart",
    "assemble_fit",
    "best_k",
    "choose_and_fit",
    "fit_all",
    "fit_part",
    "fit_parts",
    "fit_variant",
    "k_candidates",
    "k_search_row",
    "search_k",
    "tune",
    "tune_clamps",
    "validation_psi",
]


def fit_variant(
    config: OccupancyExperimentConfig,
    k: int,
    training: TrainingPool,
    variant: dict[str, Any] | None = None,
    encoders: dict[str, ActionletEncoder] | None = None,
    spatial_sigma_cells: float | None = None,
    fits: SharedFits | None = None,
) -> PeopleAsSensors:
    """Fit one variant; ``encoders`` (by feature set) lets variants share their k-means, and
    ``fits`` (given for one ``training`` only) their counts, where they learn alike.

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
    fits = SharedFits() if fits is None else fits
    model = fits.fit(target, options, features, truth, encoder=encoder, cell_states=states)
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
    candidates = k_candidates(config, training.features.shape[0])
    searched = [
        k_search_row(config, training, validation, k, record_calibrated)
        for k in tqdm(candidates, desc="k search", disable=not progress, file=sys.stderr)
    ]
    return best_k(searched)


def k_candidates(config: OccupancyExperimentConfig, n_maps: int) -> list[int]:
    """The candidates of the k search that ``n_maps`` training maps can be clustered into."""
    return [int(k) for k in config.k_candidates if k <= n_maps]


def k_search_row(
    config: OccupancyExperimentConfig,
    training: TrainingPool,
    validation: TrainingPool,
    k: int,
    record_calibrated: bool = True,
) -> tuple[dict[str, float], dict[str, ActionletEncoder]]:
    """One candidate of :func:`search_k`: its row (validation psi of the paper's recipe, and of
    the calibrated variant with ``record_calibrated``) and the k-means fitted at ``k`` (by
    feature set)."""
    val = validation.subset(validation.everything(), config.validation_stride)  # every n-th step
    encoders: dict[str, ActionletEncoder] = {}
    fits = SharedFits()  # the calibrated variant learns what the paper's recipe learns
    model = fit_variant(config, k, training, encoders=encoders, fits=fits)
    row = {"k": int(k), "validation_psi": validation_psi(config, model, val)}
    if record_calibrated:
        calibrated = fit_variant(config, k, training, VARIANTS["people_as_sensors_calibrated"], encoders, fits=fits)
        row["validation_psi_calibrated"] = validation_psi(config, calibrated, val)
    return row, encoders


def validation_psi(config: OccupancyExperimentConfig, model: PeopleAsSensors, val: TrainingPool) -> float:
    """Mean psi over the maps of ``val`` of ``model``'s posterior at ``config.threshold``.

    The maps are unpacked and fused a block of rows at a time, the blocks the posterior fuses
    anyway, and psi is a function of each map alone: the same number as all maps at once, with
    a block's maps in memory instead of every validation map as probabilities.
    """
    block = imputation._POSTERIOR_BLOCK_ROWS
    psi = [np.zeros(0)]
    for start in range(0, len(val.states), block):
        rows = slice(start, start + block)
        prob = model.posterior(val.features[rows], val.states[rows], config.mapping.inverse_sensor_model)
        psi.append(image_similarity_batch(prob >= config.threshold, val.truth[rows]))
    return float(np.concatenate(psi).mean())


def best_k(
    searched: list[tuple[dict[str, float], dict[str, ActionletEncoder]]],
) -> tuple[int, list[dict[str, float]], dict[str, ActionletEncoder]]:
    """The k of the lowest validation psi (ties to the smaller k) among :func:`k_search_row`
    results in candidate order; returns it, the rows and its k-means."""
    rows = [row for row, _ in searched]
    best = min(range(len(rows)), key=lambda i: (rows[i]["validation_psi"], rows[i]["k"]))
    return int(rows[best]["k"]), rows, searched[best][1]


def tune(
    config: OccupancyExperimentConfig,
    models: dict[str, PeopleAsSensors],
    training: TrainingPool,
    progress: bool,
) -> tuple[dict[str, float], dict[str, Any]]:
    """Choose pooling and threshold of the tuned variants by CV over training subjects; refit them."""
    rows = [training.trial_rows(i, config.validation_stride) for i in range(len(training.groups))]
    # Every validation_stride-th scored step, packed, read into memory once: the CV reads each
    # trial many times, and the pool's maps may be in files.
    steps = [np.arange(r.start, r.stop, r.step) for r in rows]
    ends = np.cumsum([0, *(s.size for s in steps)])
    kept = np.concatenate([np.zeros(0, dtype=np.int64), *steps])
    truth, states = training.truth.take(kept).loaded(), training.states.take(kept).loaded()
    own = [slice(int(a), int(b)) for a, b in zip(ends[:-1], ends[1:], strict=True)]
    truth_by_trial = [truth.take(r) for r in own]
    args = (
        [training.features[r] for r in rows],
        truth_by_trial,
        [states.take(r) for r in own],
        [np.broadcast_to(np.True_, t.shape) for t in truth_by_trial],
        list(training.groups),
    )
    thresholds: dict[str, float] = {}
    report: dict[str, Any] = {}
    for name in tqdm([n for n in TUNED_VARIANTS if n in models], desc="tuning", disable=not progress, file=sys.stderr):
        options = models[name].config
        tuned = tune_by_grouped_cv(*args, options, config.mapping.inverse_sensor_model, n_folds=5)
        chosen = replace(options, spatial_sigma_cells=tuned.spatial_sigma_cells)
        models[name] = with_options(models[name], chosen)  # the fit at this pooling, without counting again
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
    searched: tuple[int, list[dict[str, float]], dict[str, ActionletEncoder]] | None = None,
) -> Chosen:
    """k on validation trials, the variants fitted on training trials, pooling by CV, clamps on validation.

    ``searched`` is :func:`search_k`'s result where the search has run already (as separate
    tasks: :func:`fit_all`). The fit runs as its parts (:func:`fit_parts`), one after the other;
    :func:`fit_all` runs the same parts as tasks side by side.
    """
    if searched is None and config.n_actions is None:
        searched = search_k(config, training, validation, progress, record_calibrated)
    k, k_search, encoders = _searched_or_fixed(config, searched)
    parts = [
        fit_part(config, training, validation, variants, k, encoders, part) for part in fit_parts(config, variants)
    ]
    return assemble_fit(k, k_search, variants, parts)


#: One part of a fit (:func:`fit_part`): its fitted models, psi thresholds, tuning and clamp records.
FitPart = tuple[dict[str, PeopleAsSensors], dict[str, float], dict[str, Any], dict[str, Any]]


def fit_parts(config: OccupancyExperimentConfig, variants: tuple[str, ...]) -> list[str]:
    """The parts of a fit of ``variants``: one per feature set (in the order the variants name
    them), so that the variants of a part share its k-means and no k-means is fitted twice."""
    return list(dict.fromkeys(_feature_set_of(config, name) for name in variants))


def fit_part(
    config: OccupancyExperimentConfig,
    training: TrainingPool,
    validation: TrainingPool,
    variants: tuple[str, ...],
    k: int,
    encoders: dict[str, ActionletEncoder],
    part: str,
) -> FitPart:
    """Fit the variants of ``variants`` that read feature set ``part`` at ``k`` (:func:`fit_parts`),
    with the pooling and threshold of the tuned ones by grouped CV and their refit, and the prior
    clamp of each.

    A variant's model depends on its data, k, seed and options only, not on the variants fitted
    beside it, so the parts together are the whole fit.
    """
    names = [n for n in variants if _feature_set_of(config, n) == part]
    own = dict(encoders)
    fits = SharedFits()  # variants that learn alike are fitted once
    models = {name: fit_variant(config, k, training, VARIANTS[name], own, fits=fits) for name in names}
    thresholds, tuning = tune(config, models, training, False)
    clamps = tune_clamps(config, models, validation)
    return models, thresholds, tuning, clamps


def _feature_set_of(config: OccupancyExperimentConfig, name: str) -> str:
    return str(VARIANTS[name].get("feature_set", config.imputation.feature_set))


def _variants_of(subject: str | None) -> tuple[str, ...]:
    """The variants of the fit on every subject (``subject`` None) or on all but one."""
    return tuple(VARIANTS) if subject is None else LOSO_VARIANTS


def assemble_fit(k: int, k_search: list[dict[str, float]], variants: tuple[str, ...], parts: list[FitPart]) -> Chosen:
    """The :class:`Chosen` of a fit from its parts, every record in the order of ``variants``."""
    models: dict[str, PeopleAsSensors] = {}
    thresholds: dict[str, float] = {}
    tuning: dict[str, Any] = {}
    clamps: dict[str, Any] = {}
    for part_models, part_thresholds, part_tuning, part_clamps in parts:
        models.update(part_models)
        thresholds.update(part_thresholds)
        tuning.update(part_tuning)
        clamps.update(part_clamps)
    tuned = [name for name in TUNED_VARIANTS if name in thresholds]
    return Chosen(
        k,
        k_search,
        {name: models[name] for name in variants},
        {name: thresholds[name] for name in tuned},
        {name: tuning[name] for name in tuned},
        {name: clamps[name] for name in variants if name in clamps},
    )


def _searched_or_fixed(
    config: OccupancyExperimentConfig, searched: tuple[int, list[dict[str, float]], dict[str, ActionletEncoder]] | None
) -> tuple[int, list[dict[str, float]], dict[str, ActionletEncoder]]:
    if searched is not None:
        return searched[0], searched[1], dict(searched[2])
    if config.n_actions is None:
        raise ValueError("no k: search it first (search_k) or fix n_actions")
    return config.n_actions, [], {}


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
    trials). Two engine calls: the k search as one task per fit and candidate k (the largest k
    first), then the rest of each fit as its parts (:func:`fit_parts`: one per feature set, with
    its variants' pooling chosen by grouped CV), one task each. Small tasks keep every core busy to
    the end; each task is the computation :func:`choose_and_fit` runs in turn, so the result is
    the same on any engine.
    """
    subjects = [subject for subject, _ in leave_one_group_out(training.groups)]
    shared = _FitShared(config, training, validation)
    fits: list[str | None] = [None, *subjects]
    searched: list[Any] = [None] * len(fits)
    if config.n_actions is None:
        # The k search first, one task per fit and candidate (the largest k first: the cores stay
        # busy to the end).
        maps = np.diff(training.offsets)
        groups = np.array(training.groups)
        candidates = {f: k_candidates(config, int(maps.sum() if f is None else maps[groups != f].sum())) for f in fits}
        tasks = sorted(((f, k) for f in fits for k in candidates[f]), key=lambda t: -t[1])
        rows = run_tasks(
            _k_task, tasks, shared, scheduler=config.scheduler, workers=config.workers,
            progress=progress, desc="k search (all subjects, then leave one out)", unit="fit",
        )  # fmt: skip
        by_task = dict(zip(tasks, rows, strict=True))
        searched = [best_k([by_task[(f, k)] for k in candidates[f]]) for f in fits]
    # The rest of each fit as its parts, one per feature set.
    parts_of = {f: fit_parts(config, _variants_of(f)) for f in fits}
    part_tasks = [(i, part, searched[i]) for i, f in enumerate(fits) for part in parts_of[f]]
    done = run_tasks(
        _fit_task, [(fits[i], part, found) for i, part, found in part_tasks], shared, scheduler=config.scheduler,
        workers=config.workers, progress=progress, desc="fitting (all subjects, then leave one out)", unit="part",
    )  # fmt: skip
    by_part = {(i, part): result for (i, part, _), result in zip(part_tasks, done, strict=True)}
    fitted = []
    for i, f in enumerate(fits):
        k, k_search, _ = _searched_or_fixed(config, searched[i])
        fitted.append(assemble_fit(k, k_search, _variants_of(f), [by_part[(i, part)] for part in parts_of[f]]))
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


def _data_of(subject: str | None, shared: _FitShared) -> tuple[TrainingPool, TrainingPool]:
    """The training and validation trials of a fit: every subject's, or all but ``subject``'s."""
    if subject is None:
        return shared.training, shared.validation
    return (
        shared.training.subset(np.array(shared.training.groups) != subject),
        shared.validation.subset(np.array(shared.validation.groups) != subject),
    )


def _k_task(task: tuple[str | None, int], shared: _FitShared) -> tuple[dict[str, float], dict[str, ActionletEncoder]]:
    """An engine task: :func:`k_search_row` of candidate k for the fit on every subject (``subject``
    None, with the calibrated variant's psi recorded) or on every subject but ``subject``."""
    subject, k = task
    training, validation = _data_of(subject, shared)
    return k_search_row(shared.config, training, validation, k, record_calibrated=subject is None)


def _fit_task(task: tuple[str | None, str, Any], shared: _FitShared) -> FitPart:
    """An engine task: one part (:func:`fit_part`) of the fit on every training subject
    (``subject`` None) or on every subject but ``subject``, at the k its search chose
    (``searched``, :func:`best_k`; None with a fixed k)."""
    subject, part, searched = task
    training, validation = _data_of(subject, shared)
    k, _, encoders = _searched_or_fixed(shared.config, searched)
    return fit_part(shared.config, training, validation, _variants_of(subject), k, encoders, part)
