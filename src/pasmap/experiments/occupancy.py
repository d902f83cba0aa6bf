"""Case 1 on the built-in simulator: Table I and Figs. 4-6 (``pasmap reproduce occupancy``).

Simulate the study, split trials (by trial, every subject in every split), map every trial
(ground truth, the ego's standard grid, driver features), choose k on validation trials, fit the
people-as-sensors model on the training trials and score both maps on the test trials.
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from tqdm import tqdm

from pasmap.actionlets import ActionletEncoder
from pasmap.errors import PasmapError
from pasmap.evaluation import HistogramAuroc, TrialScores, summarise_psi
from pasmap.experiments.argtypes import int_in_range, positive_int, seed
from pasmap.experiments.io import ensure_out_dir, markdown_table, write_json
from pasmap.imputation import ImputationConfig, PeopleAsSensors, TooFewMapsError, tune_by_grouped_cv
from pasmap.lidar import CellState
from pasmap.metrics import image_similarity_batch
from pasmap.pipeline import EpisodeFrames, MappingConfig, map_episode
from pasmap.sim import StudyConfig, simulate_study
from pasmap.trajectory import Episode

__all__ = ["OccupancyExperimentConfig", "add_arguments", "run", "run_from_args"]

#: Table I of the paper (image similarity, lower is better).
PAPER_TABLE1 = {
    "standard_grid": {"avg": 1.085, "t0": 1.863, "t_half": 1.071, "t_end": 0.377},
    "people_as_sensors": {"avg": 0.169, "t0": 0.218, "t_half": 0.068, "t_end": 0.289},
}

#: Imputation variants scored besides the paper's recipe (name -> options).
VARIANTS: dict[str, dict[str, str]] = {
    "people_as_sensors": {"fuse_cells": "all", "hidden_prior": "unknown"},
    "people_as_sensors_hidden_only": {"fuse_cells": "hidden", "hidden_prior": "unknown"},
    "people_as_sensors_calibrated": {"fuse_cells": "hidden", "hidden_prior": "base_rate"},
    # Ablations: actionlets from the distance to the crosswalk alone (where the car is, not how
    # it moves). What these reach is map knowledge; what the full model adds is the driver.
    "people_as_sensors_distance_only": {"fuse_cells": "all", "hidden_prior": "unknown", "feature_set": "distance_only"},
    "people_as_sensors_calibrated_distance_only": {
        "fuse_cells": "hidden", "hidden_prior": "base_rate", "feature_set": "distance_only",
    },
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
        Processes used to map trials (results do not depend on it).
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
        if self.workers < 1 or self.validation_stride < 1:
            raise PasmapError("workers and validation_stride must be at least 1")


def quick_config(seed: int = 0) -> OccupancyExperimentConfig:
    """A small configuration for smoke tests (well under a minute)."""
    return OccupancyExperimentConfig(n_trials=60, seed=seed, k_candidates=(4, 10), validation_stride=4)


def split_by_trial(
    groups: list[str], train_fraction: float, validation_fraction: float, seed: int
) -> dict[str, list[int]]:
    """Split trial indices into train / validation / test, separately within each group (subject).

    Every group is represented in every split whenever it has at least three trials.
    """
    rng = np.random.default_rng(np.random.SeedSequence([seed, 2024]))
    split: dict[str, list[int]] = {"train": [], "validation": [], "test": []}
    for group in sorted(set(groups)):
        members = np.array([i for i, g in enumerate(groups) if g == group])
        members = members[rng.permutation(members.size)]
        n_train = max(1, round(train_fraction * members.size))
        n_val = max(1, round(validation_fraction * members.size))
        split["train"] += members[:n_train].tolist()
        split["validation"] += members[n_train : n_train + n_val].tolist()
        split["test"] += members[n_train + n_val :].tolist()
    return {name: sorted(indices) for name, indices in split.items()}


# --- worker functions (module level so that they can run in other processes) ---------------------

_WORKER_STATE: dict[str, Any] = {}


def _init_worker(
    mapping: MappingConfig,
    models: dict[str, PeopleAsSensors] | None,
    threshold: float,
    thresholds: dict[str, float] | None = None,
) -> None:
    _WORKER_STATE.update(mapping=mapping, models=models, threshold=threshold, thresholds=thresholds or {})


def _map_only(episode: Episode) -> EpisodeFrames:
    return map_episode(episode, _WORKER_STATE["mapping"])


@dataclass(frozen=True)
class _EpisodeResult:
    episode_id: str
    tau: NDArray[np.float64]
    psi: dict[str, NDArray[np.float64]]
    hidden_positive: dict[str, NDArray[np.int64]]
    hidden_negative: dict[str, NDArray[np.int64]]
    hidden_brier_sum: dict[str, float]
    pedestrian_positive: dict[str, NDArray[np.int64]]
    pedestrian_negative: dict[str, NDArray[np.int64]]
    pedestrian_brier_sum: dict[str, float]
    detection_positive: dict[str, NDArray[np.int64]]
    detection_negative: dict[str, NDArray[np.int64]]
    n_empty_map: dict[str, int]
    n_hidden: int
    n_hidden_occupied: int
    n_hidden_dynamic: int


def _score_episode(episode: Episode) -> _EpisodeResult:
    mapping: MappingConfig = _WORKER_STATE["mapping"]
    models: dict[str, PeopleAsSensors] = _WORKER_STATE["models"]
    frames = map_episode(episode, mapping)
    return score_frames(frames, models, mapping, _WORKER_STATE["threshold"], _WORKER_STATE["thresholds"])


def score_frames(
    frames: EpisodeFrames,
    models: dict[str, PeopleAsSensors],
    mapping: MappingConfig,
    threshold: float,
    thresholds: dict[str, float] | None = None,
) -> _EpisodeResult:
    """psi per valid step for the standard grid and every model, plus hidden-cell statistics.

    ``thresholds`` gives a model its own decision threshold (default ``threshold``).
    """
    thresholds = thresholds or {}
    steps = np.flatnonzero(frames.valid_step)
    truth = frames.truth[steps]
    states = frames.cell_states[steps]
    hidden = states == CellState.UNKNOWN
    # Hidden cells off the static map: only a pedestrian can occupy them.
    dynamic = hidden & ~frames.vehicle_cells[steps]
    probabilities = {"standard_grid": frames.standard_grid(mapping.inverse_sensor_model)[steps]}
    for name, model in models.items():
        probabilities[name] = model.posterior(frames.features[steps], states, mapping.inverse_sensor_model)
    psi, positive, negative, brier = {}, {}, {}, {}
    ped_positive, ped_negative, ped_brier = {}, {}, {}
    det_positive, det_negative, empty = {}, {}, {}
    truth_has_occupied = truth.any(axis=(1, 2))
    # Frame-level detection: is a pedestrian hidden anywhere off the static map? Scored by the
    # largest occupancy probability among those cells; a model that only knows where the car is
    # gives the same score with and without a pedestrian.
    has_dynamic = dynamic.any(axis=(1, 2))
    detected = (truth & dynamic).any(axis=(1, 2))[has_dynamic]
    for name, prob in probabilities.items():
        detector = HistogramAuroc()
        detector.update(np.where(dynamic, prob, 0.0).max(axis=(1, 2))[has_dynamic], detected)
        det_positive[name], det_negative[name] = detector.positive, detector.negative
        occupied = prob >= thresholds.get(name, threshold)
        psi[name] = image_similarity_batch(occupied, truth)
        # Frames where psi pays its fixed empty-class penalty: no occupied cell, truth has some.
        empty[name] = int((truth_has_occupied & ~occupied.any(axis=(1, 2))).sum())
        auroc = HistogramAuroc()
        auroc.update(prob[hidden], truth[hidden])
        positive[name], negative[name], brier[name] = auroc.positive, auroc.negative, auroc.brier_sum
        auroc = HistogramAuroc()
        auroc.update(prob[dynamic], truth[dynamic])
        ped_positive[name], ped_negative[name], ped_brier[name] = auroc.positive, auroc.negative, auroc.brier_sum
    span = max(int(steps[-1] - steps[0]), 1)
    return _EpisodeResult(
        episode_id=frames.episode_id,
        tau=(steps - steps[0]) / span,
        psi=psi,
        hidden_positive=positive,
        hidden_negative=negative,
        hidden_brier_sum=brier,
        pedestrian_positive=ped_positive,
        pedestrian_negative=ped_negative,
        pedestrian_brier_sum=ped_brier,
        detection_positive=det_positive,
        detection_negative=det_negative,
        n_empty_map=empty,
        n_hidden=int(hidden.sum()),
        n_hidden_occupied=int((hidden & truth).sum()),
        n_hidden_dynamic=int(dynamic.sum()),
    )


def _parallel_map(func: Any, items: list[Episode], config: OccupancyExperimentConfig, desc: str,
                  models: dict[str, PeopleAsSensors] | None, progress: bool,
                  thresholds: dict[str, float] | None = None) -> list[Any]:
    init_args = (config.mapping, models, config.threshold, thresholds)
    bar = tqdm(total=len(items), desc=desc, unit="trial", disable=not progress, file=sys.stderr)
    results: list[Any] = []
    if config.workers == 1 or len(items) < 8:
        _init_worker(*init_args)
        for item in items:
            results.append(func(item))
            bar.update(1)
    else:
        # "spawn", not fork: forking after k-means has started OpenMP/BLAS threads can deadlock.
        context = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(
            max_workers=config.workers, mp_context=context, initializer=_init_worker, initargs=init_args
        ) as pool:
            for result in pool.map(func, items, chunksize=4):
                results.append(result)
                bar.update(1)
    bar.close()
    return results


# --- the experiment ---------------------------------------------------------------------------


def _stack_training(frames: list[EpisodeFrames], stride: int = 1) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    feats, truth = [], []
    for f in frames:
        steps = np.flatnonzero(f.valid_step)[::stride]
        feats.append(f.features[steps])
        truth.append(f.truth[steps])
    return np.concatenate(feats), np.concatenate(truth)


def _fit(config: OccupancyExperimentConfig, k: int, features: NDArray[np.float64], truth: NDArray[np.bool_],
         variant: dict[str, Any] | None = None, encoders: dict[str, ActionletEncoder] | None = None) -> PeopleAsSensors:
    """Fit one variant; ``encoders`` (by feature set) lets variants share their k-means."""
    options = replace(config.imputation, n_actions=k, random_state=config.seed, **(variant or {}))
    encoder = None if encoders is None else encoders.get(options.feature_set)
    model = PeopleAsSensors(options).fit(features, truth, encoder=encoder)
    if encoders is not None:
        encoders[options.feature_set] = model.encoder_
    return model


def search_k(
    config: OccupancyExperimentConfig,
    train: list[EpisodeFrames],
    validation: list[EpisodeFrames],
    progress: bool,
) -> tuple[int, list[dict[str, float]]]:
    """Grid search of k: mean validation psi of the paper's recipe for each candidate.

    The calibrated variant's validation psi is recorded beside it (not used to choose).
    """
    features, truth = _stack_training(train)
    val_features, val_truth = _stack_training(validation, config.validation_stride)
    val_states = np.concatenate(
        [f.cell_states[np.flatnonzero(f.valid_step)[:: config.validation_stride]] for f in validation]
    )
    rows = []
    candidates = [k for k in config.k_candidates if k <= features.shape[0]]
    for k in tqdm(candidates, desc="k search", disable=not progress, file=sys.stderr):
        encoders: dict[str, ActionletEncoder] = {}
        model = _fit(config, k, features, truth, encoders=encoders)
        prob = model.posterior(val_features, val_states, config.mapping.inverse_sensor_model)
        psi = image_similarity_batch(prob >= config.threshold, val_truth)
        row = {"k": int(k), "validation_psi": float(psi.mean())}
        calibrated = _fit(config, k, features, truth, VARIANTS["people_as_sensors_calibrated"], encoders)
        prob = calibrated.posterior(val_features, val_states, config.mapping.inverse_sensor_model)
        row["validation_psi_calibrated"] = float(image_similarity_batch(prob >= config.threshold, val_truth).mean())
        rows.append(row)
    best = min(rows, key=lambda r: (r["validation_psi"], r["k"]))
    return int(best["k"]), rows


def _tune(
    config: OccupancyExperimentConfig,
    k: int,
    train_frames: list[EpisodeFrames],
    models: dict[str, PeopleAsSensors],
    features: NDArray[np.float64],
    truth: NDArray[np.bool_],
    progress: bool,
) -> tuple[dict[str, float], dict[str, Any]]:
    """Choose pooling and threshold of the tuned variants by CV over training subjects; refit them."""
    stride = config.validation_stride
    steps = [np.flatnonzero(f.valid_step)[::stride] for f in train_frames]
    args = (
        [f.features[s] for f, s in zip(train_frames, steps, strict=True)],
        [f.truth[s] for f, s in zip(train_frames, steps, strict=True)],
        [f.cell_states[s] for f, s in zip(train_frames, steps, strict=True)],
        [np.ones(f.truth[s].shape, dtype=bool) for f, s in zip(train_frames, steps, strict=True)],
        [f.group for f in train_frames],
    )
    thresholds: dict[str, float] = {}
    report: dict[str, Any] = {}
    for name in tqdm(TUNED_VARIANTS, desc="tuning", disable=not progress, file=sys.stderr):
        options = models[name].config
        tuned = tune_by_grouped_cv(*args, options, config.mapping.inverse_sensor_model, n_folds=5)
        chosen = replace(options, spatial_sigma_cells=tuned.spatial_sigma_cells)
        models[name] = PeopleAsSensors(chosen).fit(features, truth, encoder=models[name].encoder_)
        thresholds[name] = tuned.threshold
        report[name] = {
            "spatial_sigma_cells": tuned.spatial_sigma_cells,
            "threshold": tuned.threshold,
            "inner_folds": tuned.n_folds,
            "brier_by_sigma": {str(key): value for key, value in tuned.brier_by_sigma.items()},
            "psi_by_threshold": {str(key): value for key, value in tuned.psi_by_threshold.items()},
        }
    return thresholds, report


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
    episodes = simulate_study(StudyConfig(n_trials=config.n_trials), seed=config.seed, progress=progress)
    t = lap("simulate_s", t)
    split = split_by_trial([e.group for e in episodes], config.train_fraction, config.validation_fraction, config.seed)

    fit_frames = _parallel_map(
        _map_only, [episodes[i] for i in split["train"] + split["validation"]], config, "mapping train/val", None,
        progress,
    )
    train_frames = fit_frames[: len(split["train"])]
    val_frames = fit_frames[len(split["train"]) :]
    t = lap("map_train_validation_s", t)

    if config.n_actions is None:
        k, k_search = search_k(config, train_frames, val_frames, progress)
    else:
        k, k_search = config.n_actions, []
    t = lap("k_search_s", t)

    features, truth = _stack_training(train_frames)
    encoders: dict[str, ActionletEncoder] = {}
    models = {name: _fit(config, k, features, truth, variant, encoders) for name, variant in VARIANTS.items()}
    t = lap("fit_s", t)
    thresholds, tuning = _tune(config, k, train_frames, models, features, truth, progress)
    t = lap("tune_s", t)

    test_episodes = [episodes[i] for i in split["test"]]
    results: list[_EpisodeResult] = _parallel_map(_score_episode, test_episodes, config, "mapping test", models,
                                                  progress, thresholds)
    t = lap("map_and_score_test_s", t)

    table = _table(config, k, k_search, split, train_frames, test_episodes, results, features.shape[0])
    table["tuning"] = tuning
    from pasmap.experiments import occupancy_plots

    occupancy_plots.write_figures(
        out, config, models["people_as_sensors"], episodes, split, results, models["people_as_sensors_calibrated"]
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
    if k is not None:
        payload["k"] = int(k)
        payload["imputation"]["n_actions"] = int(k)
        payload["k_source"] = "fixed (n_actions)" if config.n_actions is not None else "search on validation trials"
    return payload


def _table(
    config: OccupancyExperimentConfig,
    k: int,
    k_search: list[dict[str, float]],
    split: dict[str, list[int]],
    train_frames: list[EpisodeFrames],
    test_episodes: list[Episode],
    results: list[_EpisodeResult],
    n_train_maps: int,
) -> dict[str, Any]:
    names = ["standard_grid", *VARIANTS]
    methods: dict[str, Any] = {}
    hidden: dict[str, Any] = {}
    for name in names:
        trials = [TrialScores(r.episode_id, r.psi[name], r.tau) for r in results]
        methods[name] = summarise_psi(trials)
        auroc = HistogramAuroc()
        ped = HistogramAuroc()
        detection = HistogramAuroc()
        for r in results:
            detection.positive += r.detection_positive[name]
            detection.negative += r.detection_negative[name]
            auroc.positive += r.hidden_positive[name]
            auroc.negative += r.hidden_negative[name]
            auroc.brier_sum += r.hidden_brier_sum[name]
            ped.positive += r.pedestrian_positive[name]
            ped.negative += r.pedestrian_negative[name]
            ped.brier_sum += r.pedestrian_brier_sum[name]
        auroc.count = sum(r.n_hidden for r in results)
        ped.count = sum(r.n_hidden_dynamic for r in results)
        hidden[name] = {
            "auroc": auroc.auroc,
            "brier": auroc.brier,
            "pedestrian_auroc": ped.auroc,
            "pedestrian_brier": ped.brier,
            "hidden_pedestrian_detection_auroc": detection.auroc,
        }
        n_maps = sum(r.tau.size for r in results)
        methods[name]["frames_without_occupied_cell"] = sum(r.n_empty_map[name] for r in results) / n_maps

    by_behaviour: dict[str, Any] = {}
    labels = [e.labels.get("pedestrian", "unknown") for e in test_episodes]
    for behaviour in sorted(set(labels)):
        chosen = [r for r, lab in zip(results, labels, strict=True) if lab == behaviour]
        by_behaviour[behaviour] = {
            "n_trials": len(chosen),
            **{name: summarise_psi([TrialScores(r.episode_id, r.psi[name], r.tau) for r in chosen]) for name in names},
        }
    by_subject: dict[str, Any] = {}
    groups = [e.group for e in test_episodes]
    for group in sorted(set(groups)):
        chosen = [r for r, g in zip(results, groups, strict=True) if g == group]
        by_subject[group] = {
            name: summarise_psi([TrialScores(r.episode_id, r.psi[name], r.tau) for r in chosen])["avg"]
            for name in names
        }
    empty_fraction = {name: methods[name].pop("frames_without_occupied_cell") for name in names}
    return {
        "methods": {"standard_grid": methods["standard_grid"], "people_as_sensors": methods["people_as_sensors"]},
        "frames_without_occupied_cell": empty_fraction,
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
        "n_test_maps": int(sum(r.tau.size for r in results)),
        "n_test_hidden_cells": int(sum(r.n_hidden for r in results)),
        "n_test_hidden_occupied_cells": int(sum(r.n_hidden_occupied for r in results)),
        "n_test_hidden_dynamic_cells": int(sum(r.n_hidden_dynamic for r in results)),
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
    text = "# Table I: image similarity psi of occupancy grids (lower is better)\n\n"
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
    text += "\n## Hidden cells (unknown in the standard grid): how well the map ranks them\n\n"
    hidden_rows = [
        [n, f"{v['auroc']:.3f}", f"{v['brier']:.4f}", f"{v['pedestrian_auroc']:.3f}", f"{v['pedestrian_brier']:.4f}",
         f"{v['hidden_pedestrian_detection_auroc']:.3f}"]
        for n, v in table["hidden_cells"].items()
    ]
    text += markdown_table(
        ["Method", "AUROC, all hidden", "Brier, all hidden", "AUROC, hidden off the static map",
         "Brier, hidden off the static map", "AUROC, frame has a hidden pedestrian"],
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
        [b, str(v["n_trials"]), f"{v['standard_grid']['avg']:.3f}", f"{v['people_as_sensors']['avg']:.3f}",
         f"{v['people_as_sensors_calibrated']['avg']:.3f}"]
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
            [[str(r["k"]), f"{r['validation_psi']:.4f}", f"{r['validation_psi_calibrated']:.4f}"]
             for r in table["k_search"]],
        )
    return text


# --- command line -----------------------------------------------------------------------------


#: Largest --trials the command accepts (10x the paper's study; memory grows with the trials).
MAX_TRIALS = 14_400


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``pasmap reproduce occupancy``."""
    parser.add_argument("--trials", type=int_in_range(1, MAX_TRIALS), default=None,
                        help="number of simulated trials (default 1440, the paper's; 60 with --quick; "
                             f"at most {MAX_TRIALS:,})")
    parser.add_argument("--seed", type=seed, default=0, help="random seed (default 0)")
    parser.add_argument("--out", type=Path, default=Path("results/occupancy"),
                        help="output folder (default results/occupancy)")
    parser.add_argument("--quick", action="store_true", help="a small run for smoke tests (60 trials)")
    parser.add_argument("--k", type=positive_int, default=None, help="fix the number of actionlets (skip the search)")
    cpus = os.cpu_count() or 1
    parser.add_argument("--workers", type=int_in_range(1, cpus), default=min(2, cpus),
                        help=f"processes for mapping (results do not depend on it; at most {cpus}, the CPUs)")
    parser.add_argument("--no-progress", action="store_true", help="hide progress bars")


def _check_split(config: OccupancyExperimentConfig) -> dict[str, int]:
    """Split sizes of ``config``'s trials, before simulating; raises if a split would be empty.

    Trial ``i`` is driven by subject ``i % n_subjects`` (:class:`pasmap.sim.StudyConfig`), so the
    split's sizes are known from the trial count alone.
    """
    n_subjects = StudyConfig(n_trials=config.n_trials).n_subjects

    def sizes(n_trials: int) -> dict[str, int]:
        groups = [str(i % n_subjects) for i in range(n_trials)]
        split = split_by_trial(groups, config.train_fraction, config.validation_fraction, config.seed)
        return {name: len(indices) for name, indices in split.items()}

    found = sizes(config.n_trials)
    if min(found.values()) < 1:
        least = next(n for n in range(config.n_trials, config.n_trials + 10 * n_subjects) if min(sizes(n).values()) > 0)
        raise PasmapError(
            f"--trials {config.n_trials}: too few trials for a train / validation / test split "
            f"({found['train']} / {found['validation']} / {found['test']} trials over {n_subjects} subjects); "
            f"use at least {least}"
        )
    return found


def _check_k(config: OccupancyExperimentConfig, n_train_trials: int) -> None:
    """Refuse a fixed k that cannot fit: more actionlets than the training trials can have maps."""
    study = StudyConfig(n_trials=config.n_trials)
    most_maps = n_train_trials * (int(np.ceil(study.max_duration_s / study.dt_s)) + 1)
    if config.n_actions is not None and config.n_actions > most_maps:
        raise PasmapError(
            f"--k {config.n_actions}: more actionlets than training maps; the {n_train_trials} training "
            f"trials have at most {most_maps:,} maps"
        )


def run_from_args(args: argparse.Namespace) -> int:
    """Entry point of ``pasmap reproduce occupancy``: checks everything it can, then runs."""
    config = quick_config(args.seed) if args.quick else OccupancyExperimentConfig(seed=args.seed)
    overrides: dict[str, Any] = {"workers": args.workers}
    if args.trials is not None:
        overrides["n_trials"] = args.trials
    if args.k is not None:
        overrides["n_actions"] = args.k
    try:
        config = replace(config, **overrides)
    except PasmapError as error:
        raise PasmapError(str(error)) from None
    sizes = _check_split(config)
    _check_k(config, sizes["train"])
    try:
        table = run(config, args.out, progress=not args.no_progress)
    except TooFewMapsError as error:  # found only once the training trials are mapped
        raise PasmapError(f"--k {config.n_actions}: {error}") from None
    if "k" in table:  # config.json with the k every model was fitted with
        write_json(Path(args.out) / "config.json", {"experiment": "occupancy", **_config_dict(config, table["k"])})
    print(table1_markdown(table))
    print(f"pasmap: results written to {Path(args.out).absolute()}/ (table1.json, table1.md, config.json, "
          "timings.json, figures)", file=sys.stderr)
    return 0
