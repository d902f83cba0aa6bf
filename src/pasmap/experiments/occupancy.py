"""Case 1 on the built-in simulator: Table I and Figs. 4-6 (``pasmap reproduce occupancy``).

Simulate the study, split trials (by trial, every subject in every split), map every trial
(ground truth, the ego's standard grid, driver features), choose k on validation trials, fit the
people-as-sensors model on the training trials and score both maps on the test trials.
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray
from tqdm import tqdm

from pasmap.actionlets import ActionletEncoder
from pasmap.errors import PasmapError
from pasmap.evaluation import TrialScores, summarise_psi
from pasmap.evaluation.driver_evidence import TrialEvidence, calibrate_threshold_choices, choice_record, trial_evidence
from pasmap.evaluation.evidence_block import driver_evidence_block
from pasmap.evaluation.warning_rules import CEILINGS, RULES, rule_frame_scores
from pasmap.experiments.engine import check_scheduler, chunked, iter_tasks
from pasmap.experiments.evidence_report import driver_evidence_markdown
from pasmap.experiments.io import ensure_out_dir, markdown_table, report_written, write_json
from pasmap.experiments.scoring import (
    HistogramSums,
    TrialResult,
    score_frames,
)
from pasmap.experiments.simstudy import check_simulated_k, check_simulated_split
from pasmap.imputation import (
    ImputationConfig,
    PeopleAsSensors,
    TooFewMapsError,
    select_features,
    with_prior_clamp,
)
from pasmap.lidar import CellState
from pasmap.metrics import image_similarity_batch
from pasmap.pipeline import EpisodeFrames, MappingConfig, map_episode
from pasmap.selection import PRIOR_CLAMP_CANDIDATES, tune_by_grouped_cv, tune_prior_clamp
from pasmap.sim import StudyConfig, reaction_onset_steps, simulate_study
from pasmap.splits import split_by_trial, trial_folds
from pasmap.trajectory import Episode
from pasmap.variants import VARIANTS, target_of

__all__ = ["OccupancyExperimentConfig", "run", "run_from_args"]

#: Table I of the paper (image similarity, lower is better).
PAPER_TABLE1 = {
    "standard_grid": {"avg": 1.085, "t0": 1.863, "t_half": 1.071, "t_end": 0.377},
    "people_as_sensors": {"avg": 0.169, "t0": 0.218, "t_half": 0.068, "t_end": 0.289},
}

#: Variants whose pooling strength and decision threshold are chosen by grouped cross-validation
#: over the training subjects (the same procedure as the DUT study, ``tune_by_grouped_cv``).
TUNED_VARIANTS = ("people_as_sensors_calibrated", "people_as_sensors_calibrated_distance_only")


@dataclass(frozen=True)
class OccupancyExperimentConfig:
    """Every parameter of ``pasmap reproduce occupancy`` (written to ``config.json``).

    Attributes
    ----------
    n_trials : int
        Simulated trials (paper: 1,440).
    seed : int
        Seeds the simulator, the split and k-means.
    train_fraction : float
        Share of trials that train the sensor model (paper: 20%).
    validation_fraction : float
        Share of trials used to choose k; the rest are test trials.
    k_candidates : tuple of int
        Grid of k searched on validation trials (ignored when ``n_actions`` is set).
    n_actions : int or None
        Fix k instead of searching.
    imputation : ImputationConfig
        Options of the estimator (its ``n_actions`` is replaced by the chosen k).
    mapping : MappingConfig
        Grid, lidar, inverse sensor model, feature window.
    threshold : float
        Occupancy threshold before psi (paper: 0.6).
    validation_stride : int
        Score every n-th validation step during the k search (speed).
    workers : int
        Local processes that map and score trials (results do not depend on it).
    scheduler : str or None
        A Dask scheduler address to run those tasks on instead, or ``"synchronous"``
        (:mod:`pasmap.experiments.engine`; results do not depend on it).
    max_false_warning_share : float
        Target false-warning share: a warning threshold is the lowest whose one-sided
        Clopper-Pearson upper bound (``warning_confidence``) of the share of calibration trials
        without a hidden pedestrian that warn is at most this.
    warning_confidence : float
        Confidence of that bound.
    threshold_folds : int
        Folds (by trial, within each subject) of the training and validation trials whose
        out-of-fold scores fix the warning thresholds; each fold's models are refitted on the
        others.
    threshold_fit_stride : int
        Those refits cluster every n-th scored step (speed; neighbouring steps are
        near-duplicates) and count every step.
    prior_clamp_candidates : tuple of float
        Lower bounds of the base-rate prior searched on validation trials (held-out log-loss of
        hidden cells) for every variant with ``hidden_prior = "base_rate"``.
    n_bootstrap : int
        Resamples of test trials for the paired intervals.
    """

    n_trials: int = 1440
    seed: int = 0
    train_fraction: float = 0.2
    validation_fraction: float = 0.1
    k_candidates: tuple[int, ...] = (2, 4, 6, 8, 10, 12, 15, 20, 30)
    n_actions: int | None = None
    imputation: ImputationConfig = field(default_factory=ImputationConfig)
    mapping: MappingConfig = field(default_factory=MappingConfig)
    threshold: float = 0.6
    validation_stride: int = 3
    workers: int = 2
    scheduler: str | None = None
    max_false_warning_share: float = 0.1
    warning_confidence: float = 0.95
    threshold_folds: int = 5
    threshold_fit_stride: int = 3
    prior_clamp_candidates: tuple[float, ...] = PRIOR_CLAMP_CANDIDATES
    n_bootstrap: int = 1000

    def __post_init__(self) -> None:
        if self.n_trials < 10:
            raise PasmapError(f"--trials must be at least 10 (every split needs trials), got {self.n_trials}")
        if not (0 < self.train_fraction < 1 and 0 < self.validation_fraction < 1):
            raise PasmapError("train and validation fractions must lie in (0, 1)")
        if self.train_fraction + self.validation_fraction >= 1:
            raise PasmapError("train + validation fractions must leave test trials")
        if self.n_actions is not None and self.n_actions < 1:
            raise PasmapError(f"--k must be at least 1, got {self.n_actions}")
        if not self.k_candidates or min(self.k_candidates) < 1:
            raise PasmapError("k_candidates must be positive integers")
        if not 0 <= self.threshold <= 1:
            raise PasmapError(f"threshold must lie in [0, 1], got {self.threshold}")
        if self.workers < 1 or self.validation_stride < 1 or self.threshold_fit_stride < 1:
            raise PasmapError("workers, validation_stride and threshold_fit_stride must be at least 1")
        if self.threshold_folds < 2:
            raise PasmapError(f"threshold_folds must be at least 2, got {self.threshold_folds}")
        if not 0 < self.max_false_warning_share < 1 or not 0 < self.warning_confidence < 1:
            raise PasmapError("max_false_warning_share and warning_confidence must lie in (0, 1)")
        if not self.prior_clamp_candidates or not all(0 < c < 0.97 for c in self.prior_clamp_candidates):
            raise PasmapError("prior_clamp_candidates must be bounds in (0, 0.97)")


def quick_config(seed: int = 0) -> OccupancyExperimentConfig:
    """A small configuration for smoke tests (well under a minute)."""
    return OccupancyExperimentConfig(n_trials=60, seed=seed, k_candidates=(4, 10), validation_stride=4)


# --- worker functions (module level so that they can run in other processes) ---------------------

#: The driver-evidence reference: where the car is, not how it moves (the map prior).
REFERENCE = "people_as_sensors_calibrated_distance_only"
#: The pedestrian layer's own distance-only reference (paired differences reported beside).
PEDESTRIAN_REFERENCE = "pedestrian_layer_calibrated_distance_only"
#: Variants refitted for the leave-one-subject-out evaluation (with the references).
LOSO_VARIANTS = (
    "people_as_sensors",
    "people_as_sensors_calibrated",
    REFERENCE,
    "pedestrian_layer_calibrated",
    PEDESTRIAN_REFERENCE,
)


@dataclass(frozen=True)
class _ScoringShared:
    """What every worker that maps or scores trials reads (sent once per worker)."""

    mapping: MappingConfig
    models: dict[str, PeopleAsSensors] = field(default_factory=dict)
    threshold: float = 0.6
    thresholds: dict[str, float] = field(default_factory=dict)
    loso_models: dict[str, dict[str, PeopleAsSensors]] = field(default_factory=dict)


def _map_only(episode: Episode, shared: _ScoringShared) -> EpisodeFrames:
    return map_episode(episode, shared.mapping)


@dataclass(frozen=True)
class _ChunkResult:
    trials: list[TrialResult]
    sums: HistogramSums


def _score_chunk(items: list[tuple[Episode, int | None]], shared: _ScoringShared) -> _ChunkResult:
    """Map and score a chunk of test trials (with their reaction onsets); histograms come back summed."""
    sums = HistogramSums()
    trials = []
    for episode, onset in items:
        frames = map_episode(episode, shared.mapping)
        trials.append(
            score_frames(
                frames, episode.labels.get("pedestrian", "unknown"), shared.models, shared.mapping, shared.threshold,
                shared.thresholds, shared.loso_models.get(episode.group), sums, oracle=True, onset_step=onset,
            )
        )  # fmt: skip
    return _ChunkResult(trials, sums)


# --- the experiment ---------------------------------------------------------------------------


class _TrialExtra(NamedTuple):
    """Per-trial, per-scored-step records the driver-evidence scores need (small)."""

    episode_id: str
    time_s: NDArray[np.float64]
    hidden_each: NDArray[np.bool_]
    seen_each: NDArray[np.bool_]
    rules: dict[str, NDArray[np.float64]]


class _Training(NamedTuple):
    """Maps of every trial's scored steps, stacked once.

    Rows ``offsets[i]:offsets[i + 1]`` are trial ``i``'s steps with a full feature window, in
    order; ``groups[i]`` is its subject. Per-trial views are slices, so tuning and the
    leave-one-subject-out folds need no second copy of the maps. ``covered`` (static obstacles
    and vehicles) and ``extras`` let a trial be scored for driver evidence.
    """

    features: NDArray[np.float64]
    truth: NDArray[np.bool_]
    states: NDArray[np.int8]
    pedestrian_truth: NDArray[np.bool_]
    offsets: NDArray[np.int64]
    groups: tuple[str, ...]
    covered: NDArray[np.bool_]
    extras: tuple[_TrialExtra, ...]

    def trial_rows(self, index: int, stride: int = 1) -> slice:
        """Rows of trial ``index`` (every ``stride``-th scored step): a slice, so indexing gives views."""
        return slice(int(self.offsets[index]), int(self.offsets[index + 1]), stride)

    def subset(self, keep: NDArray[np.bool_], stride: int = 1) -> _Training:
        """The trials where ``keep`` is True, every ``stride``-th of their rows (a copy)."""
        parts = [np.arange(self.offsets[i], self.offsets[i + 1])[::stride] for i in np.flatnonzero(keep)]
        rows = np.concatenate(parts) if parts else np.zeros(0, dtype=np.int64)
        sizes = [p.size for p in parts]
        return _Training(
            self.features[rows], self.truth[rows], self.states[rows], self.pedestrian_truth[rows],
            np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64),
            tuple(g for g, k in zip(self.groups, keep, strict=True) if k), self.covered[rows],
            tuple(e for e, k in zip(self.extras, keep, strict=True) if k) if stride == 1 else (),
        )  # fmt: skip

    def everything(self) -> NDArray[np.bool_]:
        """A mask keeping every trial."""
        return np.ones(len(self.groups), dtype=bool)


def _stack_training(frames: list[EpisodeFrames], stride: int = 1) -> _Training:
    feats, truth, states, peds, covered, extras = [], [], [], [], [], []
    for f in frames:
        steps = np.flatnonzero(f.valid_step)[::stride]
        feats.append(f.features[steps])
        truth.append(f.truth[steps])
        states.append(f.cell_states[steps])
        peds.append(f.truth[steps] & ~f.vehicle_cells[steps])
        covered.append(f.vehicle_cells[steps])
        rules = rule_frame_scores(f.time_s, f.speed_mps, f.accel_mps2, f.valid_step)
        extras.append(
            _TrialExtra(
                f.episode_id,
                f.time_s[steps],
                f.pedestrian_hidden_each[steps],
                f.pedestrian_seen_each[steps],
                {n: r[steps] for n, r in rules.items()},
            )
        )
    offsets = np.concatenate([[0], np.cumsum([len(x) for x in feats])]).astype(np.int64)
    return _Training(
        np.concatenate(feats),
        np.concatenate(truth),
        np.concatenate(states),
        np.concatenate(peds),
        offsets,
        tuple(f.group for f in frames),
        np.concatenate(covered),
        tuple(extras),
    )


def _fit(
    config: OccupancyExperimentConfig,
    k: int,
    training: _Training,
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
    training: _Training,
    validation: _Training,
    progress: bool,
    record_calibrated: bool = True,
) -> tuple[int, list[dict[str, float]]]:
    """Grid search of k: mean validation psi of the paper's recipe for each candidate.

    The calibrated variant's validation psi is recorded beside it (not used to choose).
    """
    val = validation.subset(validation.everything(), config.validation_stride)
    val_features, val_truth, val_states = val.features, val.truth, val.states
    rows = []
    candidates = [k for k in config.k_candidates if k <= training.features.shape[0]]
    for k in tqdm(candidates, desc="k search", disable=not progress, file=sys.stderr):
        encoders: dict[str, ActionletEncoder] = {}
        model = _fit(config, k, training, encoders=encoders)
        prob = model.posterior(val_features, val_states, config.mapping.inverse_sensor_model)
        psi = image_similarity_batch(prob >= config.threshold, val_truth)
        row = {"k": int(k), "validation_psi": float(psi.mean())}
        if not record_calibrated:
            rows.append(row)
            continue
        calibrated = _fit(config, k, training, VARIANTS["people_as_sensors_calibrated"], encoders)
        prob = calibrated.posterior(val_features, val_states, config.mapping.inverse_sensor_model)
        row["validation_psi_calibrated"] = float(image_similarity_batch(prob >= config.threshold, val_truth).mean())
        rows.append(row)
    best = min(rows, key=lambda r: (r["validation_psi"], r["k"]))
    return int(best["k"]), rows


def _tune(
    config: OccupancyExperimentConfig,
    models: dict[str, PeopleAsSensors],
    training: _Training,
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


def _tune_clamps(
    config: OccupancyExperimentConfig, models: dict[str, PeopleAsSensors], validation: _Training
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


class _Chosen(NamedTuple):
    k: int
    k_search: list[dict[str, float]]
    models: dict[str, PeopleAsSensors]
    psi_thresholds: dict[str, float]
    tuning: dict[str, Any]
    clamps: dict[str, Any]


def _choose_and_fit(
    config: OccupancyExperimentConfig,
    training: _Training,
    validation: _Training,
    variants: tuple[str, ...],
    progress: bool,
    record_calibrated: bool = True,
) -> _Chosen:
    """k on validation trials, the variants fitted on training trials, pooling by CV, clamps on validation."""
    if config.n_actions is None:
        k, k_search = search_k(config, training, validation, progress, record_calibrated)
    else:
        k, k_search = config.n_actions, []
    encoders: dict[str, ActionletEncoder] = {}
    models = {name: _fit(config, k, training, VARIANTS[name], encoders) for name in variants}
    thresholds, tuning = _tune(config, models, training, progress)
    clamps = _tune_clamps(config, models, validation)
    return _Chosen(k, k_search, models, thresholds, tuning, clamps)


def _loso_models(
    config: OccupancyExperimentConfig,
    training: _Training,
    validation: _Training,
    progress: bool,
) -> tuple[dict[str, dict[str, PeopleAsSensors]], dict[str, Any]]:
    """Per held-out subject: k, pooling and prior clamp chosen without it, and the LOSO variants fitted.

    Each fold repeats the whole choice on the other subjects' trials only: k on their validation
    trials, pooling by CV over their training subjects, the clamp on their validation trials.
    """
    out: dict[str, dict[str, PeopleAsSensors]] = {}
    report: dict[str, Any] = {}
    train_groups, val_groups = np.array(training.groups), np.array(validation.groups)
    for subject in tqdm(
        sorted(set(training.groups)), desc="leave one subject out", disable=not progress, file=sys.stderr
    ):
        chosen = _choose_and_fit(
            config,
            training.subset(train_groups != subject),
            validation.subset(val_groups != subject),
            LOSO_VARIANTS,
            False,
            record_calibrated=False,
        )
        out[subject] = chosen.models
        report[subject] = {
            "k": chosen.k,
            "spatial_sigma_cells": {n: m.config.spatial_sigma_cells for n, m in chosen.models.items()},
            "prior_clamp": {
                n: list(m.config.prior_clamp) for n, m in chosen.models.items() if m.config.hidden_prior == "base_rate"
            },
        }
    return out, report


def _refit(
    models: dict[str, PeopleAsSensors],
    data: _Training,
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
    pool: _Training, index: int, models: dict[str, PeopleAsSensors], mapping: MappingConfig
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


def _out_of_fold_evidence(
    config: OccupancyExperimentConfig,
    pool: _Training,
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


def _loso_out_of_fold_evidence(
    config: OccupancyExperimentConfig,
    pool: _Training,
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


def run(config: OccupancyExperimentConfig, out_dir: Path, progress: bool = True) -> dict[str, Any]:
    """Run the whole experiment and write every result file into ``out_dir``; returns table1."""
    out = ensure_out_dir(out_dir)
    started = time.perf_counter()
    timings: dict[str, float] = {}

    def lap(name: str, since: float) -> float:
        now = time.perf_counter()
        timings[name] = round(now - since, 3)
        return now

    t = time.perf_counter()
    study = StudyConfig(n_trials=config.n_trials)
    episodes = simulate_study(study, seed=config.seed, progress=progress)
    t = lap("simulate_s", t)
    split = split_by_trial([e.group for e in episodes], config.train_fraction, config.validation_fraction, config.seed)

    engine: dict[str, Any] = {"scheduler": config.scheduler, "workers": config.workers, "progress": progress}
    fit_episodes = [episodes[i] for i in split["train"] + split["validation"]]
    fit_frames = list(iter_tasks(_map_only, fit_episodes, _ScoringShared(config.mapping), desc="mapping train/val",
                                 unit="trial", **engine))  # fmt: skip
    # The training and validation maps are kept once, stacked; their per-trial frames are let go.
    pool = _stack_training(fit_frames)
    del fit_frames
    is_train = np.arange(len(pool.groups)) < len(split["train"])
    training, validation = pool.subset(is_train), pool.subset(~is_train)
    t = lap("map_train_validation_s", t)

    chosen = _choose_and_fit(config, training, validation, tuple(VARIANTS), progress)
    k, k_search, models, thresholds = chosen.k, chosen.k_search, chosen.models, chosen.psi_thresholds
    t = lap("fit_and_tune_s", t)
    loso_models, loso_tuning = _loso_models(config, training, validation, progress)
    t = lap("loso_fit_and_tune_s", t)

    # Warning thresholds: out-of-fold scores of the training and validation trials (never a test
    # trial, never a trial the scoring model was fitted on), Clopper-Pearson bound within target.
    methods = ["standard_grid", *VARIANTS]
    calibrated_methods = [*methods, *RULES]
    oof = _out_of_fold_evidence(config, pool, models, progress)
    choices = calibrate_threshold_choices(
        oof, calibrated_methods, config.max_false_warning_share, config.warning_confidence
    )
    warning: dict[str, Any] = {m: c.threshold for m, c in choices.items()}
    del oof
    t = lap("warning_thresholds_s", t)
    loso_methods = ["standard_grid", *LOSO_VARIANTS]
    loso_warning: dict[str, dict[str, float]] = {m: {} for m in [*loso_methods, *RULES]}
    loso_choices: dict[str, dict[str, Any]] = {}
    for subject, records in _loso_out_of_fold_evidence(config, pool, loso_models, progress).items():
        fold_choices = calibrate_threshold_choices(
            records, [*loso_methods, *RULES], config.max_false_warning_share, config.warning_confidence
        )
        loso_choices[subject] = {m: choice_record(c) for m, c in fold_choices.items()}
        for name, c in fold_choices.items():
            loso_warning[name][subject] = c.threshold
    n_training_maps = training.features.shape[0]
    del training, validation, pool
    t = lap("loso_warning_thresholds_s", t)

    test_episodes = [episodes[i] for i in split["test"]]
    onsets = reaction_onset_steps(study, config.seed, test_episodes, split["test"])
    chunks = chunked(list(zip(test_episodes, onsets, strict=True)), 8)
    sums = HistogramSums()
    results: list[TrialResult] = []
    shared = _ScoringShared(config.mapping, models, config.threshold, thresholds, loso_models)
    sizes = [len(c) for c in chunks]
    for chunk in iter_tasks(_score_chunk, chunks, shared, desc="mapping test", unit="trial", sizes=sizes, **engine):
        sums.add(chunk.sums)  # reduced as it arrives: memory stays flat in the number of trials
        results.extend(chunk.trials)
    t = lap("map_and_score_test_s", t)

    table = _table(config, k, k_search, split, results, sums, n_training_maps)
    table["tuning"] = chosen.tuning
    table["prior_clamp"] = chosen.clamps
    table["leave_one_subject_out_tuning"] = loso_tuning
    target = config.max_false_warning_share
    reported = [*methods, *RULES, *CEILINGS]
    table["driver_evidence"] = driver_evidence_block(
        [r.evidence for r in results], reported, REFERENCE, warning, config.n_bootstrap, config.seed, target
    )
    table["driver_evidence"]["warning_threshold_calibration"] = {
        "rule": "lowest threshold whose one-sided Clopper-Pearson upper bound of the calibration false-warning "
        "share is within the target",
        "calibration_trials": "out-of-fold: training and validation trials",
        "n_folds": config.threshold_folds,
        "fit_stride": config.threshold_fit_stride,
        "confidence": config.warning_confidence,
        "target": target,
        "methods": {m: choice_record(c) for m, c in choices.items()},
    }
    loso_reported = [*loso_methods, *RULES, *CEILINGS]
    loso_trials = [r.loso_evidence for r in results if r.loso_evidence is not None]
    table["driver_evidence_leave_one_subject_out"] = driver_evidence_block(
        loso_trials,
        loso_reported,
        REFERENCE,
        loso_warning,
        config.n_bootstrap,
        config.seed,
        target,
    )
    table["driver_evidence_leave_one_subject_out"]["warning_threshold_by_subject"] = loso_warning
    table["driver_evidence_leave_one_subject_out"]["warning_threshold_calibration"] = {
        "calibration_trials": "each other subject's training and validation trials, scored by models fitted "
        "without that subject and without the held-out one",
        "fit_stride": config.threshold_fit_stride,
        "confidence": config.warning_confidence,
        "target": target,
        "by_subject": loso_choices,
    }
    for key, trials, warn in (
        ("driver_evidence", [r.evidence for r in results], warning),
        ("driver_evidence_leave_one_subject_out", loso_trials, loso_warning),
    ):
        pair = ["pedestrian_layer_calibrated", PEDESTRIAN_REFERENCE]
        table[key]["paired_vs_pedestrian_layer_reference"] = driver_evidence_block(
            trials, pair, PEDESTRIAN_REFERENCE, {m: warn[m] for m in pair}, config.n_bootstrap, config.seed, target
        )["paired_vs_reference"]
    t = lap("driver_evidence_s", t)
    from pasmap.experiments import occupancy_plots

    occupancy_plots.write_figures(
        out, config, models["people_as_sensors"], episodes, split, results, models["people_as_sensors_calibrated"]
    )
    occupancy_plots.write_lead_time_figure(
        out / "fig_lead_time.png",
        [r.evidence for r in results],
        methods,
        warning,
        config.max_false_warning_share,
        occupancy_plots.run_note(config, split),
    )
    lap("figures_s", t)
    timings["total_s"] = round(time.perf_counter() - started, 3)
    write_json(out / "table1.json", table)
    (out / "table1.md").write_text(table1_markdown(table), encoding="utf-8")
    write_json(out / "config.json", {"experiment": "occupancy", **_config_dict(config)})
    write_json(out / "timings.json", timings)  # kept apart: wall times differ run to run
    return table


def _config_dict(config: OccupancyExperimentConfig, k: int | None = None) -> dict[str, Any]:
    """Every parameter of the run; with ``k``, the number of actionlets actually used.

    ``imputation.n_actions`` is the k every model was fitted with (the dataclass default of 10 is
    replaced by the search's choice or ``--k``); ``k_source`` says which.
    """
    payload = asdict(config)
    payload["study"] = asdict(StudyConfig(n_trials=config.n_trials))
    payload["variants"] = VARIANTS
    payload["driver_evidence_reference"] = REFERENCE
    payload["leave_one_subject_out_variants"] = list(LOSO_VARIANTS)
    if k is not None:
        payload["k"] = int(k)
        payload["imputation"]["n_actions"] = int(k)
        payload["k_source"] = "fixed (n_actions)" if config.n_actions is not None else "search on validation trials"
    return payload


def _honest_psi(results: list[TrialResult], name: str) -> dict[str, float]:
    psi = np.concatenate([r.psi[name] for r in results])
    empty = np.concatenate([r.empty_penalty[name] for r in results])
    return {
        "avg": float(psi.mean()),
        "empty_penalty_frame_share": float(empty.mean()),
        "avg_without_penalty_frames": float(psi[~empty].mean()) if (~empty).any() else float("nan"),
    }


def _table(
    config: OccupancyExperimentConfig,
    k: int,
    k_search: list[dict[str, float]],
    split: dict[str, list[int]],
    results: list[TrialResult],
    sums: HistogramSums,
    n_train_maps: int,
) -> dict[str, Any]:
    if not results:
        raise PasmapError("no test trials to score: use more --trials")
    names = ["standard_grid", *VARIANTS]
    methods: dict[str, Any] = {}
    hidden: dict[str, Any] = {}
    for name in names:
        trials = [TrialScores(r.episode_id, r.psi[name], r.tau) for r in results]
        methods[name] = summarise_psi(trials)
        auroc = sums.auroc["hidden"][name]
        ped = sums.auroc["pedestrian"][name]
        detection = sums.auroc["detection"][name]
        hidden[name] = {
            "auroc": auroc.auroc,
            "brier": auroc.brier,
            "pedestrian_auroc": ped.auroc,
            "pedestrian_brier": ped.brier,
            "hidden_pedestrian_detection_auroc": detection.auroc,
        }
    honest = {name: _honest_psi(results, name) for name in names}

    by_behaviour: dict[str, Any] = {}
    for behaviour in sorted({r.behaviour for r in results}):
        chosen = [r for r in results if r.behaviour == behaviour]
        by_behaviour[behaviour] = {
            "n_trials": len(chosen),
            **{name: summarise_psi([TrialScores(r.episode_id, r.psi[name], r.tau) for r in chosen]) for name in names},
        }
    by_subject: dict[str, Any] = {}
    for group in sorted({r.group for r in results}):
        chosen = [r for r in results if r.group == group]
        by_subject[group] = {
            name: summarise_psi([TrialScores(r.episode_id, r.psi[name], r.tau) for r in chosen])["avg"]
            for name in names
        }
    return {
        "methods": {"standard_grid": methods["standard_grid"], "people_as_sensors": methods["people_as_sensors"]},
        "frames_without_occupied_cell": {name: honest[name]["empty_penalty_frame_share"] for name in names},
        "psi_empty_penalty": honest,
        "variants": {name: methods[name] for name in VARIANTS if name != "people_as_sensors"},
        "hidden_cells": hidden,
        "by_pedestrian_behaviour": by_behaviour,
        "by_subject_avg": by_subject,
        "paper": PAPER_TABLE1,
        "k": int(k),
        "k_search": k_search,
        "seed": config.seed,
        "n_trials": config.n_trials,
        "n_train_trials": len(split["train"]),
        "n_validation_trials": len(split["validation"]),
        "n_test_trials": len(split["test"]),
        "n_train_maps": int(n_train_maps),
        "n_test_maps": int(sums.counts["n_maps"]),
        "n_test_hidden_cells": int(sums.counts["n_hidden"]),
        "n_test_hidden_occupied_cells": int(sums.counts["n_hidden_occupied"]),
        "n_test_hidden_dynamic_cells": int(sums.counts["n_hidden_dynamic"]),
        "threshold": config.threshold,
    }


def table1_markdown(table: dict[str, Any]) -> str:
    """Table I laid out like the paper's, with the paper's numbers beside ours."""
    keys = ["avg", "t0", "t_half", "t_end"]
    label = {"standard_grid": "Standard grid", "people_as_sensors": "People as sensors (our work)"}
    rows = []
    for name in ("standard_grid", "people_as_sensors"):
        ours = table["methods"][name]
        paper = table["paper"][name]
        rows.append([label[name] + ", pasmap", *[f"{ours[k]:.3f}" for k in keys]])
        rows.append([label[name] + ", paper", *[f"{paper[k]:.3f}" for k in keys]])
    for name, values in table["variants"].items():
        rows.append([f"{name} (variant), pasmap", *[f"{values[k]:.3f}" for k in keys]])
    text = "# Case 1 on the simulator: what the driver tells us, then Table I\n\n"
    if "driver_evidence" in table:
        text += driver_evidence_markdown(table["driver_evidence"], "Driver evidence, split by trial")
        text += "\n" + driver_evidence_markdown(
            table["driver_evidence_leave_one_subject_out"], "Driver evidence, a new driver (leave one subject out)"
        )
        text += "\n"
    text += "## Table I: image similarity psi of occupancy grids (lower is better)\n\n"
    text += markdown_table(["Method", "Avg.", "t = 0", "t = T/2", "t = T"], rows)
    text += (
        f"\n{table['n_test_trials']} test trials ({table['n_test_maps']} maps), sensor model from "
        f"{table['n_train_trials']} training trials ({table['n_train_maps']} maps), k = {table['k']}, "
        f"seed {table['seed']}. Paper: 1,440 trials of a human-subject driving-simulator study; "
        "pasmap: its own crosswalk simulator.\n"
    )
    text += (
        "\nShare of test frames whose thresholded map has no occupied cell while the truth has some (psi "
        "then adds its fixed penalty of 2 (rows + cols) = 100): "
        + ", ".join(f"{n} {v:.1%}" for n, v in table["frames_without_occupied_cell"].items())
        + ".\n"
    )
    if "psi_empty_penalty" in table:
        text += "\n## psi with and without the frames that pay the empty-class penalty\n\n"
        text += markdown_table(
            ["Method", "psi avg", "share of frames paying the penalty", "psi avg without those frames"],
            [
                [
                    n,
                    f"{v['avg']:.3f}",
                    f"{v['empty_penalty_frame_share']:.1%}",
                    f"{v['avg_without_penalty_frames']:.3f}",
                ]
                for n, v in table["psi_empty_penalty"].items()
            ],
        )
    text += "\n## Hidden cells (unknown in the standard grid): how well the map ranks them\n\n"
    hidden_rows = [
        [
            n,
            f"{v['auroc']:.3f}",
            f"{v['brier']:.4f}",
            f"{v['pedestrian_auroc']:.3f}",
            f"{v['pedestrian_brier']:.4f}",
            f"{v['hidden_pedestrian_detection_auroc']:.3f}",
        ]
        for n, v in table["hidden_cells"].items()
    ]
    text += markdown_table(
        [
            "Method",
            "AUROC, all hidden",
            "Brier, all hidden",
            "AUROC, hidden off the static map",
            "Brier, hidden off the static map",
            "AUROC, frame has a hidden pedestrian",
        ],
        hidden_rows,
    )
    text += (
        "\nHidden cells off the static map are those no shelter or building covers: only a pedestrian "
        f"can occupy them ({table['n_test_hidden_dynamic_cells']} cell-frames). The last column scores each "
        "frame by its largest occupancy probability among those cells and asks whether a pedestrian is "
        "hidden there: knowing only where the car is cannot tell these frames apart.\n"
    )
    if table.get("by_subject_avg"):
        text += "\n## Average psi by subject (test trials)\n\n"
        subject_names = ["standard_grid", "people_as_sensors", "people_as_sensors_calibrated"]
        subject_rows = [
            [subject, *[f"{values[n]:.3f}" if n in values else "-" for n in subject_names]]
            for subject, values in table["by_subject_avg"].items()
        ]
        text += markdown_table(
            ["Subject", "Standard grid", "People as sensors", "People as sensors, calibrated"], subject_rows
        )
    text += "\n## Average psi by pedestrian behaviour\n\n"
    beh_rows = [
        [
            b,
            str(v["n_trials"]),
            f"{v['standard_grid']['avg']:.3f}",
            f"{v['people_as_sensors']['avg']:.3f}",
            f"{v['people_as_sensors_calibrated']['avg']:.3f}",
        ]
        for b, v in table["by_pedestrian_behaviour"].items()
    ]
    text += markdown_table(
        ["Pedestrian", "Test trials", "Standard grid", "People as sensors", "People as sensors, calibrated"],
        beh_rows,
    )
    if table.get("tuning"):
        text += "\n## Options chosen by cross-validation over the training subjects\n\n"
        text += markdown_table(
            ["Variant", "spatial pooling sigma [cells]", "decision threshold"],
            [[n, f"{v['spatial_sigma_cells']:g}", f"{v['threshold']:.2f}"] for n, v in table["tuning"].items()],
        )
    if table["k_search"]:
        text += "\n## Grid search of k (validation trials)\n\n"
        text += markdown_table(
            ["k", "validation psi (paper recipe, chooses k)", "validation psi (calibrated)"],
            [
                [str(r["k"]), f"{r['validation_psi']:.4f}", f"{r['validation_psi_calibrated']:.4f}"]
                for r in table["k_search"]
            ],
        )
    return text


# --- command line -----------------------------------------------------------------------------


def _check_split(config: OccupancyExperimentConfig) -> dict[str, int]:
    return check_simulated_split(config.n_trials, config.train_fraction, config.validation_fraction, config.seed)


def _check_k(config: OccupancyExperimentConfig, n_train_trials: int) -> None:
    check_simulated_k(config.n_actions, n_train_trials, config.n_trials)


def run_from_args(args: argparse.Namespace) -> int:
    """Entry point of ``pasmap reproduce occupancy``: checks everything it can, then runs."""
    config = quick_config(args.seed) if args.quick else OccupancyExperimentConfig(seed=args.seed)
    check_scheduler(args.scheduler)
    overrides: dict[str, Any] = {"workers": args.workers, "scheduler": args.scheduler}
    if args.trials is not None:
        overrides["n_trials"] = args.trials
    if args.k is not None:
        overrides["n_actions"] = args.k
    config = replace(config, **overrides)  # its __post_init__ checks the values
    sizes = _check_split(config)
    _check_k(config, sizes["train"])
    try:
        table = run(config, args.out, progress=not args.no_progress)
    except TooFewMapsError as error:  # found only once the training trials are mapped
        raise PasmapError(f"--k {config.n_actions}: {error}") from None
    if "k" in table:  # config.json with the k every model was fitted with
        write_json(Path(args.out) / "config.json", {"experiment": "occupancy", **_config_dict(config, table["k"])})
    print(table1_markdown(table))
    report_written(args.out)
    return 0
