"""One outer fold of the DUT study: fit every method on the training groups, score the held-out one.

An outer fold holds one group (a clip, or a session) out. :func:`evaluate_fold` fits the standard
grid's companions (the paper's recipe and its hidden-only ablation), tunes and fits the calibrated
methods on the training groups only (:func:`pasmap.selection.tune_by_grouped_cv`), optionally
chooses a sensor model (:func:`_choose_best`) and fixes the warning thresholds on out-of-fold
scores of the training groups (:func:`_fold_warning`), then scores the held-out interactions.
Folds are independent: :mod:`pasmap.experiments.dut.fold_tasks` runs them on the task engine.
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pasmap.actionlets import ActionletEncoder
from pasmap.errors import PasmapError
from pasmap.evaluation.driver_evidence import TrialEvidence, calibrate_thresholds, trial_evidence
from pasmap.evaluation.warning_rules import RULES, extra_frame_scores
from pasmap.experiments.dut.config import (
    BEST,
    BEST_CANDIDATES,
    BEST_DISTANCE_ONLY,
    CALIBRATED_OPTIONS,
    CALIBRATED_VARIANTS,
    EVIDENCE_REFERENCE,
    FEATURE_ABLATIONS,
    PAPER_OPTIONS,
    DutExperimentConfig,
)
from pasmap.experiments.dut.fits import FoldFits
from pasmap.experiments.dut.prepare import PreparedInteraction
from pasmap.experiments.dut.scoring import InteractionScores, score_interaction
from pasmap.imputation import ImputationConfig, PeopleAsSensors, select_features
from pasmap.lidar import CellState
from pasmap.selection import FitModel, SensorModelChoice, select_sensor_model_by_grouped_cv, tune_by_grouped_cv
from pasmap.splits import grouped_folds

__all__ = ["FoldCache", "FoldJob", "FoldResult", "evaluate_fold", "method_names"]


@dataclass(frozen=True)
class FoldJob:
    """One outer fold: which placement's interactions, split by what, which group held out, what else.

    Attributes
    ----------
    placement, split, held_out : str
        The ego placement (a key of the prepared data), ``"clip"`` or ``"session"``, the held-out group.
    feature_ablations : bool
        Also score the calibrated method on the distance feature only and on the motion
        features only (:data:`~pasmap.experiments.dut.config.FEATURE_ABLATIONS`).
    best_model : bool
        Also choose a sensor model among ``config.best_candidates`` (not empty) on the training
        groups and score it (:data:`BEST`) and its distance-only version
        (:data:`BEST_DISTANCE_ONLY`); needs ``feature_ablations``.
    evidence : bool
        Also return the driver-evidence record of every held-out interaction and each method's
        warning threshold, fixed on out-of-fold scores of the training interactions.
    examples : tuple of (int, int)
        ``(interaction, scored step)`` pairs whose maps of every method come back (for the figures).
    """

    placement: str
    split: str
    held_out: str
    feature_ablations: bool = False
    best_model: bool = False
    evidence: bool = False
    examples: tuple[tuple[int, int], ...] = ()


@dataclass(frozen=True)
class FoldResult:
    """What one outer fold gives back.

    Attributes
    ----------
    job : FoldJob
    record : dict
        The held-out group and what the calibrated methods (and the selection) chose on training groups.
    test : tuple of int
        The held-out interactions (indices into the placement's data).
    scores : dict of method -> list of InteractionScores
        In ``test`` order.
    evidence : list of TrialEvidence
        In ``test`` order (empty unless ``job.evidence``).
    warning : dict of method -> float
        Warning thresholds of this fold (empty unless ``job.evidence``).
    maps : dict of (interaction, step) -> dict of method -> ndarray of shape (rows, cols)
        p(occupied) of the examples among ``test``.
    """

    job: FoldJob
    record: dict[str, Any]
    test: tuple[int, ...]
    scores: dict[str, list[InteractionScores]]
    evidence: list[TrialEvidence]
    warning: dict[str, float]
    maps: dict[tuple[int, int], dict[str, NDArray[np.float64]]]


def _fingerprint(x: NDArray[np.float64]) -> str:
    """A digest of training features: a cached encoder is only reused for the very same data."""
    return hashlib.blake2b(np.ascontiguousarray(x).tobytes(), digest_size=16).hexdigest()


@dataclass
class FoldCache:
    """Fitted encoders shared by the folds of one task (features do not depend on the ego placement).

    Keys name everything an encoder depends on: k, the feature set and the training interactions
    (with a digest of their features), so a cached encoder is the very one a new fit would give.
    """

    outer: dict[tuple[Any, ...], ActionletEncoder] = field(default_factory=dict)
    inner: dict[tuple[Any, ...], dict[tuple[int, ...], ActionletEncoder]] = field(default_factory=dict)

    def encoder(self, options: ImputationConfig, x: NDArray[np.float64], train: tuple[int, ...]) -> ActionletEncoder:
        """The encoder of ``options`` fitted on ``x`` (the stacked features of ``train``)."""
        key = (
            options.n_actions,
            options.feature_set,
            options.group_weighting,
            options.random_state,
            train,
            _fingerprint(x),
        )
        if key not in self.outer:
            self.outer[key] = ActionletEncoder(
                options.n_actions, options.group_weighting, random_state=options.random_state
            ).fit(select_features(x, options.feature_set))
        return self.outer[key]


def _method_options(
    config: DutExperimentConfig, feature_ablations: bool
) -> tuple[dict[str, ImputationConfig], ImputationConfig, dict[str, ImputationConfig]]:
    """The fixed methods (paper threshold), the calibrated options and the tuned methods."""
    base = replace(config.imputation, random_state=config.seed)
    fixed = {
        "people_as_sensors": replace(base, **PAPER_OPTIONS),
        "people_as_sensors_hidden_only": replace(base, fuse_cells="hidden", hidden_prior="unknown"),
    }
    calibrated = replace(base, **CALIBRATED_OPTIONS)
    tuned = {name: replace(calibrated, **options) for name, options in CALIBRATED_VARIANTS.items()}
    if feature_ablations:
        tuned.update({name: replace(calibrated, **o) for name, o in FEATURE_ABLATIONS.items()})
    return fixed, calibrated, tuned


def method_names(config: DutExperimentConfig, feature_ablations: bool, best_model: bool) -> list[str]:
    """The methods a fold scores, in report order."""
    fixed, _, tuned = _method_options(config, feature_ablations)
    return ["standard_grid", *fixed, *tuned, *((BEST, BEST_DISTANCE_ONLY) if best_model else ())]


def evaluate_fold(
    data: Sequence[PreparedInteraction], job: FoldJob, config: DutExperimentConfig, cache: FoldCache
) -> FoldResult:
    """Fit every method on the groups other than ``job.held_out`` and score the held-out interactions."""
    ism = config.mapping.inverse_sensor_model
    groups = [d.group(job.split) for d in data]
    fixed, calibrated, tuned_variants = _method_options(config, job.feature_ablations)
    if job.best_model and not job.feature_ablations:
        raise PasmapError("the best-model selection needs the feature ablations (its distance-only reference)")
    train = tuple(i for i, g in enumerate(groups) if g != job.held_out)
    test = tuple(i for i, g in enumerate(groups) if g == job.held_out)
    if not train:
        raise PasmapError(f"split by {job.split}: only one group ({job.held_out}); need at least two to train and test")
    x = np.concatenate([data[i].features for i in train])
    y = np.concatenate([data[i].truth for i in train])
    m = np.concatenate([data[i].valid for i in train])
    s = np.concatenate([data[i].cell_states for i in train])
    if x.shape[0] < config.imputation.n_actions:
        raise PasmapError(
            f"fold without {job.held_out}: {x.shape[0]} training maps, fewer than k = {config.imputation.n_actions}"
        )
    every = slice(None, None, config.tuning_stride)  # neighbouring frames are near-duplicates
    train_args = (
        [data[i].features[every] for i in train],
        [data[i].truth[every] for i in train],
        [data[i].cell_states[every] for i in train],
        [data[i].valid[every] for i in train],
        [groups[i] for i in train],
    )
    models: dict[str, tuple[PeopleAsSensors, float]] = {}
    for name, options in fixed.items():
        models[name] = (
            PeopleAsSensors(options).fit(x, y, m, cache.encoder(options, x, train), cell_states=s),
            config.paper_threshold,
        )
    record: dict[str, Any] = {
        "held_out": job.held_out,
        "n_train_interactions": len(train),
        "n_train_maps": int(x.shape[0]),
    }
    for name, options in tuned_variants.items():
        sigmas = config.sigma_candidates if options.n_actions > 1 else (0.0,)  # k = 1: no evidence to pool
        inner = cache.inner.setdefault((options.n_actions, options.feature_set, train, _fingerprint(x)), {})
        tuned = tune_by_grouped_cv(
            *train_args,
            options,
            ism,
            sigmas,
            config.threshold_candidates,
            config.inner_folds,
            inner,
            config.prior_clamp_candidates,
        )
        chosen = replace(options, spatial_sigma_cells=tuned.spatial_sigma_cells)
        if tuned.prior_clamp_low is not None:
            chosen = replace(chosen, prior_clamp=(tuned.prior_clamp_low, options.prior_clamp[1]))
        models[name] = (
            PeopleAsSensors(chosen).fit(x, y, m, cache.encoder(chosen, x, train), cell_states=s),
            tuned.threshold,
        )
        record[name] = {
            "sigma_cells": tuned.spatial_sigma_cells,
            "threshold": tuned.threshold,
            "inner_folds": tuned.n_folds,
            "prior_clamp": list(chosen.prior_clamp),
            "log_loss_by_clamp": {repr(c): v for c, v in tuned.log_loss_by_clamp.items()},
        }
    # This fold's fits on subsets of its training interactions: the selection's inner fits
    # are the ones the warning thresholds need, so they are made once.
    fitted = stacked_fits(data)
    if job.best_model:
        record[BEST] = _choose_best(data, train, groups, calibrated, models, config, fitted)
    warning: dict[str, float] = {}
    if job.evidence:
        options_by_name = {n: mo.config for n, (mo, _) in models.items()}
        warning = fold_warning(data, train, groups, options_by_name, config, fitted)
    scores: dict[str, list[InteractionScores]] = {}
    evidence, maps = [], {}
    for i in test:
        d = data[i]
        probabilities = {"standard_grid": (ism.probabilities[d.cell_states.astype(np.int64)], config.paper_threshold)}
        for name, (model, threshold) in models.items():
            probabilities[name] = (model.posterior(d.features, d.cell_states, ism), threshold)
        for name, (prob, threshold) in probabilities.items():
            scores.setdefault(name, []).append(score_interaction(prob, d.truth, d.cell_states, d.valid, threshold))
        for k, step in job.examples:
            if k == i:
                maps[(k, step)] = {name: prob[step] for name, (prob, _) in probabilities.items()}
        if job.evidence:
            evidence.append(_evidence(d, groups[i], {n: p for n, (p, _) in probabilities.items()}))
    return FoldResult(job, record, test, scores, evidence, warning, maps)


def _choose_best(
    data: Sequence[PreparedInteraction],
    train: tuple[int, ...],
    groups: list[str],
    calibrated: ImputationConfig,
    models: dict[str, tuple[PeopleAsSensors, float]],
    config: DutExperimentConfig,
    fitted: FitModel,
) -> dict[str, Any]:
    """Choose this fold's sensor model on its training interactions and add it to ``models``.

    :func:`~pasmap.selection.select_sensor_model_by_grouped_cv` sees only the
    interactions ``train`` (the held-out group is never among them): inner folds by group, the
    lowest held-out log-loss of hidden scored cells wins, and its threshold is the one with the
    lowest held-out psi. The winner is fitted on all of ``train`` as :data:`BEST`. Its
    distance-only version (:data:`BEST_DISTANCE_ONLY`) is the same family on the distance feature:
    for ``kmeans`` that is the reference ``calibrated_distance_only`` itself (same options, same
    threshold); otherwise its threshold comes from the same inner folds. The inner fits land in
    ``fitted``, where :func:`fold_warning` finds them. ``models`` must already hold
    ``people_as_sensors_calibrated`` (whose strength sharing the ``kmeans`` candidate takes) and
    the reference.

    Returns
    -------
    dict
        The fold's record: ``chosen``, ``log_loss`` per candidate, ``threshold``, ``inner_folds``,
        ``distance_only_threshold``.
    """
    sigma = models["people_as_sensors_calibrated"][0].config.spatial_sigma_cells
    clamp = models["people_as_sensors_calibrated"][0].config.prior_clamp  # chosen on the same clips
    candidates = {}
    for name in config.best_candidates:
        options = dict(BEST_CANDIDATES[name])
        options["prior_clamp"] = clamp
        if name == "kmeans":  # as people_as_sensors_calibrated, so a k-means winner is that very model
            options["spatial_sigma_cells"] = sigma
        if options.get("sensor_model") == "mlp":
            options["mlp_max_pairs"] = config.mlp_max_pairs
        candidates[name] = replace(calibrated, **options)
    lists = (
        [data[i].features for i in train],
        [data[i].truth for i in train],
        [data[i].cell_states for i in train],
        [data[i].valid for i in train],
        [groups[i] for i in train],
    )

    def fit(options: ImputationConfig, inner: tuple[int, ...]) -> PeopleAsSensors:
        return fitted(options, tuple(train[j] for j in inner))

    def select(options: dict[str, ImputationConfig]) -> SensorModelChoice:
        return select_sensor_model_by_grouped_cv(
            *lists, options, config.mapping.inverse_sensor_model, config.inner_folds, config.threshold_candidates, fit
        )

    choice = select(candidates)
    winner = candidates[choice.best]
    models[BEST] = (_reuse(models, winner) or fitted(winner, train), choice.threshold)
    if choice.best == "kmeans":
        models[BEST_DISTANCE_ONLY] = models[EVIDENCE_REFERENCE]
    else:
        distance = replace(winner, feature_set="distance_only")
        distance_threshold = select({choice.best: distance}).threshold
        models[BEST_DISTANCE_ONLY] = (fitted(distance, train), distance_threshold)
    return {
        "chosen": choice.best,
        "log_loss": choice.log_loss,
        "threshold": choice.threshold,
        "inner_folds": choice.n_folds,
        "distance_only_threshold": models[BEST_DISTANCE_ONLY][1],
    }


def stacked_fits(data: Sequence[PreparedInteraction]) -> FoldFits:
    """Cached fits on subsets of ``data`` (indices into it), sharing encoders and posteriors (:class:`FoldFits`)."""
    return FoldFits(data)


def _reuse(models: dict[str, tuple[PeopleAsSensors, float]], options: ImputationConfig) -> PeopleAsSensors | None:
    """A model of this fold already fitted with ``options`` on all its training interactions."""
    return next((model for model, _ in models.values() if model.config == options), None)


def _evidence(d: PreparedInteraction, group: str, probabilities: dict[str, NDArray[np.float64]]) -> TrialEvidence:
    """Driver-evidence record of one interaction: pedestrian cells are hidden, scored, vehicle-free cells.

    With the rules and ``always_warn`` (:mod:`pasmap.evaluation.warning_rules`; no reaction
    oracle on real drivers).
    """
    f = d.frames
    return trial_evidence(
        d.episode.episode_id,
        group,
        f.time_s[d.steps],
        d.truth,
        d.cell_states == CellState.UNKNOWN,
        ~d.valid,
        f.pedestrian_hidden_each[d.steps],
        f.pedestrian_seen_each[d.steps],
        probabilities,
        extra_frame_scores(f.time_s, f.speed_mps, f.accel_mps2, f.valid_step, d.steps),
    )


def fold_warning(
    data: Sequence[PreparedInteraction],
    train: tuple[int, ...],
    groups: list[str],
    options: dict[str, ImputationConfig],
    config: DutExperimentConfig,
    fitted: FitModel | None = None,
) -> dict[str, float]:
    """Warning thresholds of one outer fold from out-of-fold scores of its training interactions.

    The training groups are dealt into ``inner_folds`` folds (sorted, round robin, as in
    :func:`pasmap.selection.tune_by_grouped_cv`); each is scored by models with the outer fold's
    options fitted on the others. A model never scores interactions it was fitted on. Fits found
    in ``fitted`` (the best-model selection's, on the same inner folds) are reused.
    """
    ism = config.mapping.inverse_sensor_model
    if fitted is None:
        fitted = stacked_fits(data)
    inner_fold, n_folds = grouped_folds([groups[i] for i in train], config.inner_folds)
    names = ["standard_grid", *options, *RULES]
    if n_folds < 2:
        return dict.fromkeys(names, 0.0)
    oof: list[TrialEvidence] = []
    for k in range(n_folds):
        inner_train = tuple(i for i, f in zip(train, inner_fold, strict=True) if f != k)
        inner_test = [i for i, f in zip(train, inner_fold, strict=True) if f == k]
        n_maps = sum(data[i].steps.size for i in inner_train)
        inner_models = {name: fitted(opts, inner_train) for name, opts in options.items() if n_maps >= opts.n_actions}
        for i in inner_test:
            d = data[i]
            probs = {"standard_grid": ism.probabilities[d.cell_states.astype(np.int64)]}
            probs.update({n: model.posterior(d.features, d.cell_states, ism) for n, model in inner_models.items()})
            for name in options:  # a model that could not be fitted warns never (score 0)
                probs.setdefault(name, np.zeros_like(probs["standard_grid"]))
            oof.append(_evidence(d, groups[i], probs))
    return calibrate_thresholds(oof, names, config.max_false_warning_share, config.warning_confidence)
