"""Case 1 on real drivers: occupancy grids on the DUT crosswalk (``pasmap reproduce dut``).

Load the crosswalk clips, infer the crossing band from pedestrian crossings, build one episode per
observed driver with a virtual ego behind it, map every episode with the shared Case 1 pipeline
(:func:`pasmap.pipeline.map_episode`) and score three methods with clip- (and session-) grouped
splits: the standard grid, the paper's people-as-sensors recipe, and the calibrated variant whose
data-dependent options (hidden-cell base rate, strength sharing, decision threshold) are learned
on the training clips only. Two ablations: the paper's recipe fused into hidden cells only, and the
calibrated prior without the driver (k = 1 actionlet), which separates what the driver adds from
what the base rate adds. On the main placement, each leave-one-clip-out fold also chooses a sensor
model (k-means, GMM or MLP) on its training clips only and scores it beside the paper's
(:func:`_choose_best`; the report is in :mod:`pasmap.experiments.dut_best`). Protocol:
``docs/protocols.md``.
"""

from __future__ import annotations

import argparse
import hashlib
import sys
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from threadpoolctl import threadpool_limits
from tqdm import tqdm

from pasmap.actionlets import ActionletEncoder
from pasmap.datasets.crosswalk import CrosswalkEstimate
from pasmap.datasets.dut import DutClip, infer_dut_crosswalk, load_dut
from pasmap.datasets.dut_interactions import DutInteractionConfig, interactions_from_dut
from pasmap.errors import DataFormatError, PasmapError
from pasmap.evaluation.driver_evidence import (
    TrialEvidence,
    calibrate_thresholds,
    driver_evidence_block,
    threshold_rule,
    trial_evidence,
)
from pasmap.evaluation.warning_rules import RULES, extra_frame_scores
from pasmap.experiments.argtypes import name_list
from pasmap.experiments.dut_best import (
    BEST,
    BEST_CANDIDATES,
    BEST_DISTANCE_ONLY,
    best_block,
    best_candidates_from_arg,
    best_markdown,
)
from pasmap.experiments.dut_scoring import InteractionScores, bootstrap_summary, score_interaction
from pasmap.experiments.evidence_report import driver_evidence_markdown
from pasmap.experiments.io import ensure_out_dir, markdown_table, report_written, write_json
from pasmap.geometry import world_from_body_points
from pasmap.imputation import PRIOR_CLAMP_CANDIDATES, ImputationConfig, PeopleAsSensors, select_features
from pasmap.lidar import CellState
from pasmap.pipeline import EpisodeFrames, GridSpec, MappingConfig, map_episode
from pasmap.selection import (
    DEFAULT_THRESHOLDS,
    SensorModelChoice,
    StackedFits,
    select_sensor_model_by_grouped_cv,
    tune_by_grouped_cv,
)
from pasmap.splits import grouped_folds
from pasmap.trajectory import Episode

__all__ = ["DutExperimentConfig", "Placement", "PreparedInteraction", "run", "run_from_args"]

METHODS = (
    "standard_grid",
    "people_as_sensors",
    "people_as_sensors_calibrated",
    "people_as_sensors_hidden_only",
    "calibrated_prior_only",
)
REFERENCES = ("standard_grid", "calibrated_prior_only")
#: The driver-evidence reference: the calibrated model on the distance feature alone (the map prior).
EVIDENCE_REFERENCE = "calibrated_distance_only"
#: Calibrated methods whose threshold (and sigma) are tuned on training clips: name -> options.
CALIBRATED_VARIANTS: dict[str, dict[str, Any]] = {
    "people_as_sensors_calibrated": {},
    "calibrated_prior_only": {"n_actions": 1},  # one actionlet: p(a | m) = 1, the base rate alone
}
#: Main-placement ablations: which driver features carry the information.
FEATURE_ABLATIONS: dict[str, dict[str, Any]] = {
    "calibrated_distance_only": {"feature_set": "distance_only"},  # where the car is
    "calibrated_motion_only": {"feature_set": "motion_only"},  # how the driver moves
}
#: The paper's recipe: every cell fused, hidden cells start at the unknown 0.5, threshold 0.6.
PAPER_OPTIONS: dict[str, Any] = {"fuse_cells": "all", "hidden_prior": "unknown"}
#: The calibrated variant (same options as the simulator's ``people_as_sensors_calibrated``).
CALIBRATED_OPTIONS: dict[str, Any] = {"fuse_cells": "hidden", "hidden_prior": "base_rate"}


@dataclass(frozen=True)
class Placement:
    """Where the virtual ego sits: ``behind_m`` along the observed car's path, ``left_m`` to its left."""

    name: str
    behind_m: float
    left_m: float = 0.0

    def __post_init__(self) -> None:
        if not self.name or not self.behind_m >= 0:
            raise PasmapError(f"placement needs a name and behind_m >= 0, got {self.name!r}, {self.behind_m}")


def _default_placements() -> tuple[Placement, ...]:
    return (
        Placement("behind_10m", 10.0),
        Placement("behind_8m", 8.0),
        Placement("behind_12m", 12.0),
        Placement("adjacent_lane", 3.0, 3.5),
    )


def _default_mapping() -> MappingConfig:
    # DUT protocol: +-10 m sideways, 20 m ahead of the front bumper, 1 m cells; 0.4 m truth discs
    return MappingConfig(
        grid=GridSpec(ahead_m=20.0, half_width_m=10.0, resolution_m=1.0), pedestrian_truth_radius_m=0.2
    )


@dataclass(frozen=True)
class DutExperimentConfig:
    """Every parameter of ``pasmap reproduce dut`` (written to ``config.json``).

    Attributes
    ----------
    seed : int
        Seeds k-means and the bootstrap.
    clips : tuple of str or None
        Crosswalk clips to use (all ``intersection_*`` clips if None).
    mapping : MappingConfig
        Grid, lidar, inverse sensor model, feature window, ground-truth disc.
    interactions : DutInteractionConfig
        Observed drivers, footprints, t = 0 / T rules (its ego placement is set per placement).
    placements : tuple of Placement
        Ego placements; the first is the main one, the others form the per-placement study.
    tracked_margin_m : float
        Cells whose centre lies within this of the crop edge (or outside it) are not scored [m].
    imputation : ImputationConfig
        Shared estimator options (k, group weighting, smoothing); the methods set the rest.
    paper_threshold : float
        Decision threshold of the standard grid and the paper's recipe (Sec. III-B).
    sigma_candidates, threshold_candidates : tuple of float
        What the calibrated method may choose from, on training clips only.
    inner_folds : int
        Folds of the inner, grouped cross-validation on the training clips.
    tuning_stride : int
        The inner cross-validation uses every n-th frame (speed; frames 42 ms apart are nearly
        identical). The final models are fitted on every training frame.
    n_bootstrap : int
        Bootstrap resamples of interactions for the 95% intervals.
    max_false_warning_share : float
        Target false-warning share: each warning threshold is the lowest whose one-sided
        Clopper-Pearson upper bound (``warning_confidence``) of the share of out-of-fold training
        frames without a hidden pedestrian that warn is at most this (every interaction has a
        hidden pedestrian at some frame, so frames, not interactions, are the negatives).
    warning_confidence : float
        Confidence of that bound.
    prior_clamp_candidates : tuple of float
        Lower bounds of the base-rate prior the calibrated methods choose from (lowest held-out
        log-loss of hidden cells in the inner folds of each fold's training clips).
    best_candidates : tuple of str
        Sensor models the best-model selection chooses from (keys of :data:`BEST_CANDIDATES`),
        in each leave-one-clip-out fold of the main placement, on its training clips only;
        empty: no selection.
    mlp_max_pairs : int
        Training (frame, cell) pairs of the MLP candidate (10,000: the lowest inner log-loss of
        5k/10k/20k/40k on the training clips of two folds, and about 1 s per fit).
    """

    seed: int = 0
    clips: tuple[str, ...] | None = None
    mapping: MappingConfig = field(default_factory=_default_mapping)
    interactions: DutInteractionConfig = field(default_factory=DutInteractionConfig)
    placements: tuple[Placement, ...] = field(default_factory=_default_placements)
    tracked_margin_m: float = 1.0
    imputation: ImputationConfig = field(
        default_factory=lambda: ImputationConfig(n_actions=10, group_weighting="equal")
    )
    paper_threshold: float = 0.6
    sigma_candidates: tuple[float, ...] = (0.0, 1.0, 2.0)
    threshold_candidates: tuple[float, ...] = DEFAULT_THRESHOLDS
    inner_folds: int = 4
    tuning_stride: int = 3
    n_bootstrap: int = 2000
    max_false_warning_share: float = 0.1
    warning_confidence: float = 0.95
    prior_clamp_candidates: tuple[float, ...] = PRIOR_CLAMP_CANDIDATES
    best_candidates: tuple[str, ...] = ("kmeans", "gmm", "mlp")
    mlp_max_pairs: int = 10_000

    def __post_init__(self) -> None:
        if not self.placements:
            raise PasmapError("need at least one ego placement")
        if self.tracked_margin_m < 0:
            raise PasmapError(f"tracked_margin_m must be >= 0, got {self.tracked_margin_m}")
        if not 0 < self.paper_threshold < 1:
            raise PasmapError(f"paper_threshold must lie in (0, 1), got {self.paper_threshold}")
        if self.inner_folds < 2 or self.n_bootstrap < 10 or self.tuning_stride < 1:
            raise PasmapError("inner_folds must be >= 2, n_bootstrap >= 10 and tuning_stride >= 1")
        if not self.sigma_candidates or not self.threshold_candidates:
            raise PasmapError("sigma and threshold candidates must not be empty")
        unknown = sorted(set(self.best_candidates) - set(BEST_CANDIDATES))
        if unknown or len(set(self.best_candidates)) != len(self.best_candidates):
            raise PasmapError(
                f"best_candidates must be distinct names among {list(BEST_CANDIDATES)}, got {self.best_candidates}"
            )
        if self.mlp_max_pairs < 2:
            raise PasmapError(f"mlp_max_pairs must be at least 2, got {self.mlp_max_pairs}")


@dataclass(frozen=True)
class PreparedInteraction:
    """One interaction's scored steps, ready for fitting and scoring.

    Attributes
    ----------
    episode : Episode
    frames : EpisodeFrames
    steps : ndarray of shape (n,), int
        The scored (valid) steps: t = 0 .. T.
    features : ndarray of shape (n, n_features)
    truth, cell_states : ndarray of shape (n, rows, cols)
    valid : ndarray of shape (n, rows, cols), bool
        Scored cells: inside the tracked area and not covered by a vehicle.
    """

    episode: Episode
    frames: EpisodeFrames
    steps: NDArray[np.int64]
    features: NDArray[np.float64]
    truth: NDArray[np.bool_]
    cell_states: NDArray[np.int8]
    valid: NDArray[np.bool_]

    def group(self, split: str) -> str:
        """The interaction's clip or session."""
        return self.episode.labels["clip" if split == "clip" else "session"]


def tracked_mask(frames: EpisodeFrames, clip: DutClip, margin_m: float) -> NDArray[np.bool_]:
    """Cells whose centre lies inside the clip's crop shrunk by ``margin_m``, shape (T, rows, cols)."""
    x0, y0, x1, y1 = clip.crop_bounds_m(margin_m)
    centres = frames.geometry.cell_centers_xy_m()
    pose = frames.driver_pose
    world = world_from_body_points(
        centres[None], pose[:, None, None, 0], pose[:, None, None, 1], pose[:, None, None, 2]
    )
    return (world[..., 0] >= x0) & (world[..., 0] <= x1) & (world[..., 1] >= y0) & (world[..., 1] <= y1)


def prepare(
    episodes: Sequence[Episode], clips: dict[str, DutClip], config: DutExperimentConfig, progress: bool, desc: str
) -> list[PreparedInteraction]:
    """Map every episode and cut it to its scored steps and cells."""
    prepared = []
    for episode in tqdm(episodes, desc=desc, unit="interaction", disable=not progress, file=sys.stderr):
        frames = map_episode(episode, config.mapping)
        steps = np.flatnonzero(frames.valid_step)
        if steps.size == 0:
            continue
        valid = tracked_mask(frames, clips[episode.labels["clip"]], config.tracked_margin_m) & ~frames.vehicle_cells
        prepared.append(PreparedInteraction(
            episode, frames, steps, frames.features[steps], frames.truth[steps], frames.cell_states[steps],
            valid[steps],
        ))  # fmt: skip
    return prepared


def _fingerprint(x: NDArray[np.float64]) -> str:
    """A digest of training features: a cached encoder is only reused for the very same data."""
    return hashlib.blake2b(np.ascontiguousarray(x).tobytes(), digest_size=16).hexdigest()


@dataclass
class _FoldCache:
    """Fitted encoders shared by all placements and methods (features do not depend on the ego).

    Keys name everything an encoder depends on: k, the feature set and the training interactions.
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


def evaluate_split(
    data: list[PreparedInteraction],
    split: str,
    config: DutExperimentConfig,
    cache: _FoldCache,
    progress: bool,
    desc: str,
    keep_posteriors: bool = False,
    feature_ablations: bool = False,
    evidence: list[TrialEvidence] | None = None,
    warning: dict[str, dict[str, float]] | None = None,
    best_model: bool = False,
) -> tuple[dict[str, list[InteractionScores]], list[dict[str, Any]], dict[str, list[NDArray[np.float64]]]]:
    """Leave one group (clip or session) out: fit on the others, score the held-out interactions.

    Parameters
    ----------
    feature_ablations : bool
        Also score the calibrated method on the distance feature only and on the motion
        features only (:data:`FEATURE_ABLATIONS`).
    best_model : bool
        Also choose a sensor model among ``config.best_candidates`` in each fold, on its training
        groups only, and score it (:data:`BEST`) and its distance-only version
        (:data:`BEST_DISTANCE_ONLY`); see :func:`_choose_best`. Needs ``feature_ablations``.
    evidence, warning : list and dict, optional
        When given, filled with the driver-evidence record of every held-out interaction (in
        ``data`` order) and, per method, each held-out group's warning threshold, fixed on
        out-of-fold scores of that fold's training interactions (:func:`_fold_warning`).

    Returns
    -------
    scores : dict of method -> list of InteractionScores (in ``data`` order)
    folds : list of dict
        Per fold: the held-out group and what the calibrated methods chose on training clips.
    posteriors : dict of method -> list of ndarray
        Per interaction, when ``keep_posteriors`` (for the figures); else empty.
    """
    ism = config.mapping.inverse_sensor_model
    groups = [d.group(split) for d in data]
    base = replace(config.imputation, random_state=config.seed)
    fixed = {  # name -> options, scored at the paper's threshold
        "people_as_sensors": replace(base, **PAPER_OPTIONS),
        "people_as_sensors_hidden_only": replace(base, fuse_cells="hidden", hidden_prior="unknown"),
    }
    calibrated = replace(base, **CALIBRATED_OPTIONS)
    tuned_variants = {name: replace(calibrated, **options) for name, options in CALIBRATED_VARIANTS.items()}
    if feature_ablations:
        tuned_variants.update({name: replace(calibrated, **o) for name, o in FEATURE_ABLATIONS.items()})
    best_model = best_model and bool(config.best_candidates)
    if best_model and not feature_ablations:
        raise PasmapError("the best-model selection needs the feature ablations (its distance-only reference)")
    names = ["standard_grid", *fixed, *tuned_variants, *((BEST, BEST_DISTANCE_ONLY) if best_model else ())]
    scores: dict[str, list[InteractionScores | None]] = {m: [None] * len(data) for m in names}
    posteriors: dict[str, list[Any]] = {m: [None] * len(data) for m in names} if keep_posteriors else {}
    folds = []
    for held_out in tqdm(sorted(set(groups)), desc=desc, unit="fold", disable=not progress, file=sys.stderr):
        train = tuple(i for i, g in enumerate(groups) if g != held_out)
        test = [i for i, g in enumerate(groups) if g == held_out]
        if not train:
            raise PasmapError(f"split by {split}: only one group ({held_out}); need at least two to train and test")
        x = np.concatenate([data[i].features for i in train])
        y = np.concatenate([data[i].truth for i in train])
        m = np.concatenate([data[i].valid for i in train])
        s = np.concatenate([data[i].cell_states for i in train])
        if x.shape[0] < base.n_actions:
            raise PasmapError(f"fold without {held_out}: {x.shape[0]} training maps, fewer than k = {base.n_actions}")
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
        fold: dict[str, Any] = {
            "held_out": held_out,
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
            fold[name] = {
                "sigma_cells": tuned.spatial_sigma_cells,
                "threshold": tuned.threshold,
                "inner_folds": tuned.n_folds,
                "prior_clamp": list(chosen.prior_clamp),
                "log_loss_by_clamp": {repr(c): v for c, v in tuned.log_loss_by_clamp.items()},
            }
        # This fold's fits on subsets of its training interactions: the selection's inner fits
        # are the ones the warning thresholds need, so they are made once.
        fitted = _stacked_fits(data)
        if best_model:
            fold[BEST] = _choose_best(data, train, groups, calibrated, models, config, fitted)
        folds.append(fold)
        if warning is not None:
            for name, value in _fold_warning(
                data, train, groups, {n: mo.config for n, (mo, _) in models.items()}, config, fitted
            ).items():
                warning.setdefault(name, {})[held_out] = value
        for i in test:
            d = data[i]
            probabilities = {
                "standard_grid": (ism.probabilities[d.cell_states.astype(np.int64)], config.paper_threshold)
            }
            for name, (model, threshold) in models.items():
                probabilities[name] = (model.posterior(d.features, d.cell_states, ism), threshold)
            for name, (prob, threshold) in probabilities.items():
                scores[name][i] = score_interaction(prob, d.truth, d.cell_states, d.valid, threshold)
                if keep_posteriors:
                    posteriors[name][i] = prob
            if evidence is not None:
                evidence.append(_evidence(d, groups[i], {n: p for n, (p, _) in probabilities.items()}))
    if evidence is not None:  # back in data order (folds visit groups in sorted order)
        order = {d.episode.episode_id: index for index, d in enumerate(data)}
        evidence.sort(key=lambda e: order[e.episode_id])
    return scores, folds, posteriors  # type: ignore[return-value]


def _choose_best(
    data: list[PreparedInteraction],
    train: tuple[int, ...],
    groups: list[str],
    calibrated: ImputationConfig,
    models: dict[str, tuple[PeopleAsSensors, float]],
    config: DutExperimentConfig,
    fitted: StackedFits,
) -> dict[str, Any]:
    """Choose this fold's sensor model on its training interactions and add it to ``models``.

    :func:`~pasmap.selection.select_sensor_model_by_grouped_cv` sees only the
    interactions ``train`` (the held-out group is never among them): inner folds by group, the
    lowest held-out log-loss of hidden scored cells wins, and its threshold is the one with the
    lowest held-out psi. The winner is fitted on all of ``train`` as :data:`BEST`. Its
    distance-only version (:data:`BEST_DISTANCE_ONLY`) is the same family on the distance feature:
    for ``kmeans`` that is the reference ``calibrated_distance_only`` itself (same options, same
    threshold); otherwise its threshold comes from the same inner folds. The inner fits land in
    ``fitted``, where :func:`_fold_warning` finds them. ``models`` must already hold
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


def _stacked_fits(data: list[PreparedInteraction]) -> StackedFits:
    """Cached fits on subsets of ``data`` (indices into it)."""
    return StackedFits(
        [d.features for d in data], [d.truth for d in data], [d.cell_states for d in data], [d.valid for d in data]
    )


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


def _fold_warning(
    data: list[PreparedInteraction],
    train: tuple[int, ...],
    groups: list[str],
    options: dict[str, ImputationConfig],
    config: DutExperimentConfig,
    fitted: StackedFits | None = None,
) -> dict[str, float]:
    """Warning thresholds of one outer fold from out-of-fold scores of its training interactions.

    The training groups are dealt into ``inner_folds`` folds (sorted, round robin, as in
    :func:`pasmap.selection.tune_by_grouped_cv`); each is scored by models with the outer fold's
    options fitted on the others. A model never scores interactions it was fitted on. Fits found
    in ``fitted`` (the best-model selection's, on the same inner folds) are reused.
    """
    ism = config.mapping.inverse_sensor_model
    if fitted is None:
        fitted = _stacked_fits(data)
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


def _hidden_share(data: list[PreparedInteraction]) -> dict[str, float]:
    occupied = hidden = 0
    for d in data:
        occ = d.truth & d.valid
        occupied += int(occ.sum())
        hidden += int((occ & (d.cell_states == CellState.UNKNOWN)).sum())
    return {"occupied_cells": occupied, "hidden_share_of_occupied": hidden / occupied if occupied else float("nan")}


def run(config: DutExperimentConfig, dut_path: Path, out_dir: Path, progress: bool = True) -> dict[str, Any]:
    """Run the whole study and write ``dut_table.json``, ``dut_table.md``, ``config.json`` and figures.

    BLAS/OpenMP pools are limited to one thread: the fits are small, and on a shared 2-core
    machine oversubscribed k-means threads were 10-40x slower than one thread.
    """
    with threadpool_limits(limits=1):
        return _run(config, dut_path, out_dir, progress)


def _run(config: DutExperimentConfig, dut_path: Path, out_dir: Path, progress: bool) -> dict[str, Any]:
    out = ensure_out_dir(out_dir)
    started = time.perf_counter()
    clips = load_dut(dut_path, clips=config.clips, scene="intersection")
    by_name = {c.name: c for c in clips}
    estimate = infer_dut_crosswalk(clips)
    crosswalk_per_fold = _crosswalk_per_fold(clips, estimate)
    cache = _FoldCache()
    main, *others = config.placements
    per_placement: dict[str, Any] = {}
    main_data: list[PreparedInteraction] = []
    main_posteriors: dict[str, list[NDArray[np.float64]]] = {}
    table: dict[str, Any] = {}
    for placement in config.placements:
        inter = replace(config.interactions, ego_behind_m=placement.behind_m, ego_left_m=placement.left_m)
        episodes = interactions_from_dut(clips, estimate.crosswalk, inter)
        if len(episodes) < 2:
            raise PasmapError(f"{dut_path}: found {len(episodes)} observed-driver interaction(s); need at least 2")
        data = prepare(episodes, by_name, config, progress, f"mapping ({placement.name})")
        is_main = placement is main
        evidence: list[TrialEvidence] | None = [] if is_main else None
        warning: dict[str, dict[str, float]] | None = {} if is_main else None
        scores, folds, posteriors = evaluate_split(
            data,
            "clip",
            config,
            cache,
            progress,
            f"leave one clip out ({placement.name})",
            keep_posteriors=is_main,
            feature_ablations=is_main,
            evidence=evidence,
            warning=warning,
            best_model=is_main,
        )
        summary = bootstrap_summary(scores, config.n_bootstrap, config.seed, REFERENCES)
        main_only = (*FEATURE_ABLATIONS, BEST, BEST_DISTANCE_ONLY)
        per_placement[placement.name] = {
            "behind_m": placement.behind_m,
            "left_m": placement.left_m,
            "methods": {name: value for name, value in summary.items() if name not in main_only},
            **_hidden_share(data),
        }
        if is_main:
            main_data, main_posteriors = data, posteriors
            sessions = sorted({d.group("session") for d in data})
            session_split: dict[str, Any] = {"split": "leave_one_session_out", "sessions": sessions}
            if len(sessions) >= 2:
                session_scores, session_folds, _ = evaluate_split(
                    data, "session", config, cache, progress, f"leave one session out ({placement.name})"
                )
                session_split["methods"] = bootstrap_summary(
                    session_scores, config.n_bootstrap, config.seed, REFERENCES
                )
                session_split["folds"] = session_folds
            else:
                session_split["skipped"] = "fewer than two sessions among the chosen clips"
            headline = [*METHODS[:3], *((BEST,) if BEST in summary else ())]
            table = {
                "methods": {name: summary[name] for name in headline},
                "ablations": {name: value for name, value in summary.items() if name not in headline},
                "split": "leave_one_clip_out",
                "folds": folds,
                "session_split": session_split,
                "main_placement": placement.name,
                "n_interactions": len(data),
                "n_frames": int(sum(d.steps.size for d in data)),
                "n_clips": len({d.group("clip") for d in data}),
                "interactions": [_interaction_row(d) for d in data],
                "crosswalk": _crosswalk_dict(estimate),
                **_hidden_share(data),
            }
            assert evidence is not None and warning is not None
            names = list(evidence[0].frame_score) if evidence else []
            table["driver_evidence"] = driver_evidence_block(
                evidence,
                names,
                EVIDENCE_REFERENCE,
                warning,
                config.n_bootstrap,
                config.seed,
                config.max_false_warning_share,
            )
            table["driver_evidence"]["warning_confidence"] = config.warning_confidence
            table["driver_evidence"]["warning_threshold_by_clip"] = warning
            table["driver_evidence"]["warning_threshold_rule"] = threshold_rule(evidence)
            if BEST in scores:
                table[BEST] = best_block(
                    scores,
                    folds,
                    evidence,
                    warning,
                    config.best_candidates,
                    EVIDENCE_REFERENCE,
                    "calibrated_prior_only",
                    config.n_bootstrap,
                    config.seed,
                )
    table["placements"] = per_placement
    table["crosswalk_per_fold"] = crosswalk_per_fold
    table["seed"] = config.seed
    table["n_bootstrap"] = config.n_bootstrap
    from pasmap.experiments import dut_plots

    dut_plots.write_figures(out, dut_path, clips, estimate, main_data, main_posteriors, config)
    write_json(out / "dut_table.json", table)
    (out / "dut_table.md").write_text(dut_markdown(table), encoding="utf-8")
    write_json(out / "config.json", {"experiment": "dut", "dut": str(dut_path), **_config_dict(config)})
    table["_run_time_s"] = round(time.perf_counter() - started, 1)  # not written: files stay reproducible
    return table


def _crosswalk_per_fold(clips: list[DutClip], estimate: CrosswalkEstimate) -> dict[str, Any]:
    """The crossing band inferred without each clip, against the band from all clips.

    The band is a map prior (where the crosswalk is); inferring it inside each leave-one-clip-out
    fold from the training clips only is the leak-free alternative. This records how far each
    fold's band lies from the one used, so that a reader can see whether it matters.
    """
    rows: dict[str, dict[str, Any]] = {}
    cw = estimate.crosswalk
    for clip in clips:
        rest = [c for c in clips if c.name != clip.name]
        if not rest:
            continue
        try:
            other = infer_dut_crosswalk(rest).crosswalk
        except PasmapError as error:  # too few crossings without this clip
            rows[clip.name] = {"error": str(error)}
            continue
        heading = float(np.degrees(np.angle(np.exp(1j * (other.line_heading_rad - cw.line_heading_rad)))))
        rows[clip.name] = {
            "center_shift_m": float(np.hypot(*(np.asarray(other.center_xy_m) - np.asarray(cw.center_xy_m)))),
            "line_heading_change_deg": heading,
            "width_change_m": float(other.width_m - cw.width_m),
        }
    ok = [r for r in rows.values() if "error" not in r]
    return {
        "folds": rows,
        "max_center_shift_m": max((r["center_shift_m"] for r in ok), default=float("nan")),
        "max_abs_heading_change_deg": max((abs(r["line_heading_change_deg"]) for r in ok), default=float("nan")),
        "max_abs_width_change_m": max((abs(r["width_change_m"]) for r in ok), default=float("nan")),
    }


def _interaction_row(d: PreparedInteraction) -> dict[str, Any]:
    e = d.episode
    return {
        "episode_id": e.episode_id, "clip": e.labels["clip"], "session": e.labels["session"],
        "n_frames": int(d.steps.size), "duration_s": float(e.time_s[d.steps[-1]] - e.time_s[d.steps[0]]),
        "n_pedestrians": len(e.pedestrians), "occupied_cells": int((d.truth & d.valid).sum()),
    }  # fmt: skip


def _crosswalk_dict(estimate: CrosswalkEstimate) -> dict[str, Any]:
    cw = estimate.crosswalk
    return {
        "center_xy_m": list(cw.center_xy_m), "line_heading_deg": float(np.degrees(cw.line_heading_rad)),
        "width_m": cw.width_m, "road_heading_deg": float(np.degrees(estimate.road_heading_rad)),
        "walk_heading_deg": float(np.degrees(estimate.walk_heading_rad)),
        "road_extent_m": list(estimate.road_extent_m), "n_crossings": int(estimate.crossing_along_m.size),
        "n_crossings_in_band": int(estimate.in_band.sum()),
    }  # fmt: skip


def _config_dict(config: DutExperimentConfig) -> dict[str, Any]:
    payload = asdict(config)
    payload["methods"] = {
        "standard_grid": {"threshold": config.paper_threshold},
        "people_as_sensors": {**PAPER_OPTIONS, "threshold": config.paper_threshold},
        "people_as_sensors_calibrated": {
            **CALIBRATED_OPTIONS,
            "spatial_sigma_cells": "chosen on training clips",
            "prior_clamp": "lower bound chosen on training clips",
            "threshold": "chosen on training clips",
        },
        "people_as_sensors_hidden_only": {
            "fuse_cells": "hidden",
            "hidden_prior": "unknown",
            "threshold": config.paper_threshold,
        },
        "calibrated_prior_only": {**CALIBRATED_OPTIONS, "n_actions": 1, "threshold": "chosen on training clips"},
        **{
            name: {
                **CALIBRATED_OPTIONS,
                **options,
                "spatial_sigma_cells": "chosen on training clips",
                "threshold": "chosen on training clips",
            }
            for name, options in FEATURE_ABLATIONS.items()
        },
    }
    if config.best_candidates:
        candidates = {
            name: {**BEST_CANDIDATES[name], **({"mlp_max_pairs": config.mlp_max_pairs} if name == "mlp" else {})}
            for name in config.best_candidates
        }
        payload["methods"][BEST] = {
            **CALIBRATED_OPTIONS,
            "candidates": candidates,
            "sensor_model": "chosen on training clips (held-out log-loss)",
            "threshold": "chosen on training clips",
        }
        payload["methods"][BEST_DISTANCE_ONLY] = {
            **CALIBRATED_OPTIONS,
            "feature_set": "distance_only",
            "sensor_model": f"as {BEST} in the same fold",
            "threshold": "chosen on training clips",
        }
    return payload


LABELS = {
    "standard_grid": "Standard grid",
    "people_as_sensors": "People as sensors (paper recipe)",
    "people_as_sensors_calibrated": "People as sensors, calibrated",
    "people_as_sensors_hidden_only": "Paper recipe, hidden cells only (ablation)",
    "calibrated_prior_only": "Calibrated prior, no driver (ablation)",
    "calibrated_distance_only": "Calibrated, distance feature only (ablation)",
    "calibrated_motion_only": "Calibrated, speed and acceleration only (ablation)",
    BEST: "Best sensor model (chosen on training clips)",
    BEST_DISTANCE_ONLY: "Best sensor model, distance feature only (ablation)",
}


def _ci(value: float, ci: Sequence[float], digits: int = 2) -> str:
    return f"{value:.{digits}f} [{ci[0]:.{digits}f}, {ci[1]:.{digits}f}]"


def _method_rows(methods: dict[str, Any]) -> list[list[str]]:
    rows = []
    order = list(LABELS)
    for name, m in sorted(methods.items(), key=lambda item: order.index(item[0]) if item[0] in order else len(order)):
        rows.append([
            LABELS.get(name, name), *[_ci(m["psi"][k], m["psi_ci95"][k]) for k in ("avg", "t0", "t_half", "t_end")],
            _ci(m["auroc_hidden"], m["auroc_hidden_ci95"], 3), _ci(m["brier_hidden"], m["brier_hidden_ci95"], 3),
        ])  # fmt: skip
    return rows


def dut_markdown(table: dict[str, Any]) -> str:
    """The DUT tables: main placement (clip and session splits) and the per-placement study."""
    header = ["Method", "psi avg", "psi t = 0", "psi t = T/2", "psi t = T", "AUROC hidden", "Brier hidden"]
    methods = {**table["methods"], **table["ablations"]}
    text = "# Case 1 on real drivers: DUT crosswalk\n\n"
    text += (
        f"{table['n_interactions']} observed-driver interactions in {table['n_clips']} clips, "
        f"{table['n_frames']} scored frames; ego {table['main_placement']}; "
        f"95% bootstrap intervals over interactions ({table['n_bootstrap']} resamples). "
        "psi: lower is better; AUROC: higher is better; Brier: lower is better.\n\n"
    )
    if "driver_evidence" in table:
        text += driver_evidence_markdown(
            table["driver_evidence"],
            "Driver evidence, leave one clip out",
            "Trials are interactions. Warning thresholds come from out-of-fold scores of each fold's training "
            "clips; every interaction has a hidden pedestrian at some frame, so the negatives are frames: each "
            "threshold is the lowest whose one-sided 95% Clopper-Pearson upper bound of the share of out-of-fold "
            "frames without a hidden pedestrian that warn is within the target, and the false-warning share "
            "reported is that of the test frames without one.",
        )
        text += "\n"
    if BEST in table:
        text += best_markdown(table[BEST]) + "\n"
    if "crosswalk_per_fold" in table:
        band = table["crosswalk_per_fold"]
        text += (
            f"Crossing band inferred without each clip, against the band from all clips: centre moves at most "
            f"{band['max_center_shift_m']:.2f} m, heading {band['max_abs_heading_change_deg']:.2f} deg, width "
            f"{band['max_abs_width_change_m']:.2f} m.\n\n"
        )
    text += "## Leave one clip out\n\n" + markdown_table(header, _method_rows(methods))
    session = table["session_split"]
    text += "\n## Leave one session out\n\n"
    if "methods" in session:
        text += markdown_table(header, _method_rows(session["methods"]))
    else:
        text += f"Skipped: {session['skipped']}.\n"
    text += "\n## Paired differences (leave one clip out; same bootstrap resamples)\n\n"
    rows = []
    for reference in REFERENCES:
        for name, m in methods.items():
            key = f"delta_vs_{reference}"
            versus_prior = ("people_as_sensors_calibrated", *FEATURE_ABLATIONS, BEST, BEST_DISTANCE_ONLY)
            if key not in m or (reference != "standard_grid" and name not in versus_prior):
                continue
            d = m[key]
            rows.append(
                [
                    f"{LABELS.get(name, name)} minus {LABELS[reference].lower()}",
                    _ci(d["avg"]["value"], d["avg"]["ci95"]),
                    _ci(d["auroc_hidden"]["value"], d["auroc_hidden"]["ci95"], 3),
                    _ci(d["brier_hidden"]["value"], d["brier_hidden"]["ci95"], 3),
                ]
            )
    text += markdown_table(["Difference", "psi avg", "AUROC hidden", "Brier hidden"], rows)
    text += "\n## Per ego placement (leave one clip out)\n\n"
    rows = []
    for pname, p in table["placements"].items():
        for name, m in p["methods"].items():
            rows.append(
                [
                    pname,
                    f"{p['hidden_share_of_occupied']:.2f}",
                    LABELS.get(name, name),
                    _ci(m["psi"]["avg"], m["psi_ci95"]["avg"]),
                    _ci(m["auroc_hidden"], m["auroc_hidden_ci95"], 3),
                    _ci(m["brier_hidden"], m["brier_hidden_ci95"], 3),
                ]
            )
    text += markdown_table(
        ["Ego", "hidden share of occupied cells", "Method", "psi avg", "AUROC hidden", "Brier hidden"], rows
    )
    chosen = table["folds"]
    sigmas = sorted({f["people_as_sensors_calibrated"]["sigma_cells"] for f in chosen})
    thresholds = [f["people_as_sensors_calibrated"]["threshold"] for f in chosen]
    text += (
        f"\nCalibrated options chosen on the training clips of each fold: strength sharing sigma in "
        f"{sigmas} cells, threshold {min(thresholds):.2f}-{max(thresholds):.2f} "
        f"(median {float(np.median(thresholds)):.2f}).\n"
    )
    cw = table["crosswalk"]
    text += (
        f"Crossing band inferred from {cw['n_crossings']} pedestrian crossings: centre "
        f"({cw['center_xy_m'][0]:.1f}, {cw['center_xy_m'][1]:.1f}) m, width {cw['width_m']:.1f} m, "
        f"centre line at {cw['line_heading_deg']:.1f} deg (perpendicular to the road), pedestrians "
        f"walking at {cw['walk_heading_deg']:.1f} deg on average.\n"
    )
    return text


# --- command line -----------------------------------------------------------------------------


#: Largest --bootstrap the command accepts (the intervals are stable to 0.01 long before).
MAX_BOOTSTRAP = 100_000


def run_from_args(args: argparse.Namespace) -> int:
    """Entry point of ``pasmap reproduce dut``."""
    clips = tuple(c.strip() for c in args.clips.split(",") if c.strip()) if args.clips else None
    placements = _default_placements()
    if args.placements:
        known = {p.name: p for p in placements}
        wanted = name_list(args.placements, "--placements", tuple(known), "ego placement")
        placements = tuple(known[name] for name in wanted)
    if clips is not None and len(set(clips)) != len(clips):
        raise PasmapError(f"--clips: a clip is named twice in {args.clips!r}")
    config = DutExperimentConfig(
        seed=args.seed,
        clips=clips,
        n_bootstrap=args.bootstrap,
        placements=placements,
        best_candidates=best_candidates_from_arg(args.best_candidates),
    )
    try:
        table = run(config, args.dut, args.out, progress=not args.no_progress)
    except DataFormatError as error:
        if clips and any(clip in str(error) for clip in clips):  # a clip the data does not have
            raise DataFormatError(f"--clips {args.clips}: {error}") from None
        raise
    print(dut_markdown(table))
    report_written(args.out)
    return 0
