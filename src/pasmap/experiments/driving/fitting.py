"""Open loop of the driving study: the sensor models fitted on training frames, ``best`` chosen on validation.

``map_prior`` (calibrated, distance only) and ``people_as_sensors`` (calibrated, all features) are
fitted on the pedestrian layer of the training trials' frames; ``best`` is the candidate of
:attr:`~pasmap.experiments.driving.config.DrivingConfig.best_candidates` with the highest frame AP
on the validation trials' frames (pooled), as ``reproduce sensor-models`` chooses.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from pasmap.errors import PasmapError
from pasmap.evaluation.driver_evidence import score_histograms, trial_evidence
from pasmap.evaluation.histograms import average_precision_from_histograms
from pasmap.experiments.driving.config import DrivingConfig
from pasmap.imputation import ImputationConfig, PeopleAsSensors
from pasmap.lidar import CellState
from pasmap.pipeline import EpisodeFrames, MappingConfig
from pasmap.variants import ModelSpec, estimator_config

__all__ = ["FittedModels", "Stacked", "fit_models", "frame_ap", "stack_training"]


@dataclass(frozen=True, eq=False)
class FittedModels:
    """The open loop's outcome.

    Attributes
    ----------
    models : dict of str to PeopleAsSensors
        The model of each map policy (``map_prior``, ``people_as_sensors``, ``best``).
    candidates : list of dict
        Per candidate of ``best``: ``family``, ``k``, ``name``, ``validation_frame_ap``, ``model``.
    chosen : dict
        The chosen candidate (one of ``candidates``).
    best_is_people_as_sensors : bool
        Whether ``best`` is the very ``people_as_sensors`` model (then it is not driven twice).
    """

    models: dict[str, PeopleAsSensors]
    candidates: list[dict[str, Any]]
    chosen: dict[str, Any]
    best_is_people_as_sensors: bool


#: Training data of the sensor models: features, pedestrian cells, cell states, one row per valid frame.
Stacked = tuple[np.ndarray, np.ndarray, np.ndarray]


def stack_training(frames: list[EpisodeFrames]) -> Stacked:
    """The training rows of ``frames``: every valid step's features, pedestrian layer and cell states.

    Parameters
    ----------
    frames : list of EpisodeFrames
        Mapped training trials.

    Returns
    -------
    tuple of ndarray
        Features (n, n_features), pedestrian cells (truth less vehicle cells) and cell states
        (n, *grid).
    """
    feats, peds, states = [], [], []
    for f in frames:
        steps = np.flatnonzero(f.valid_step)
        feats.append(f.features[steps])
        peds.append(f.truth[steps] & ~f.vehicle_cells[steps])
        states.append(f.cell_states[steps])
    return np.concatenate(feats), np.concatenate(peds), np.concatenate(states)


def _fit(options: ImputationConfig, stacked: Stacked) -> PeopleAsSensors:
    x, y, states = stacked
    if x.shape[0] < max(options.n_actions, 2):
        raise PasmapError(f"only {x.shape[0]} training frames for {options.n_actions} actionlets; use more --trials")
    with threadpool_limits(limits=1):  # as the engine's tasks: the same sums whatever the machine
        return PeopleAsSensors(options).fit(x, y, cell_states=states)


def frame_ap(model: PeopleAsSensors, frames: list[EpisodeFrames], mapping: MappingConfig) -> float:
    """Frame AP of a model over ``frames`` (pooled), the selection score of ``reproduce sensor-models``.

    Parameters
    ----------
    model : PeopleAsSensors
        A fitted model.
    frames : list of EpisodeFrames
        Mapped validation trials.
    mapping : MappingConfig
        The mapping the frames were made with (its inverse sensor model).

    Returns
    -------
    float
        NaN when no frame is valid or none is positive.
    """
    hist = None
    for f in frames:
        steps = np.flatnonzero(f.valid_step)
        if not steps.size:
            continue
        with threadpool_limits(limits=1):
            prob = model.posterior(f.features[steps], f.cell_states[steps], mapping.inverse_sensor_model)
        record = trial_evidence(
            f.episode_id,
            f.group,
            f.time_s[steps],
            f.truth[steps],
            f.cell_states[steps] == CellState.UNKNOWN,
            f.vehicle_cells[steps],
            f.pedestrian_hidden_each[steps],
            f.pedestrian_seen_each[steps],
            {"m": prob},
        )
        h = score_histograms(record.frame_score["m"], record.frame_positive)
        hist = h if hist is None else hist + h
    return float(average_precision_from_histograms(hist)) if hist is not None else float("nan")


def _calibrated(seed: int, n_actions: int, feature_set: str) -> ImputationConfig:
    return ImputationConfig(
        n_actions=n_actions, fuse_cells="hidden", hidden_prior="base_rate", feature_set=feature_set, random_state=seed
    )  # type: ignore[arg-type]


def fit_models(
    config: DrivingConfig,
    stacked: Stacked,
    validation_frames: list[EpisodeFrames],
    mapping: MappingConfig,
) -> FittedModels:
    """Fit the map policies' models on ``stacked``; choose ``best`` by frame AP on ``validation_frames``.

    Parameters
    ----------
    config : DrivingConfig
        Its seed, ``n_actions`` and ``best_candidates``.
    stacked : tuple of ndarray
        The training rows (:func:`stack_training` of the training trials' frames).
    validation_frames : list of EpisodeFrames
        Open-loop frames of the validation trials.
    mapping : MappingConfig
        The mapping the frames were made with.

    Returns
    -------
    FittedModels
        Ties in validation frame AP go to the smaller k.
    """
    models = {
        "map_prior": _fit(_calibrated(config.seed, config.n_actions, "distance_only"), stacked),
        "people_as_sensors": _fit(_calibrated(config.seed, config.n_actions, "all"), stacked),
    }
    candidates: list[dict[str, Any]] = []
    for family, k in config.best_candidates:
        spec = ModelSpec(family, mapping.window.window_s, k, config.seed)
        if family == "kmeans" and k == config.n_actions:
            model = models["people_as_sensors"]
        else:
            model = _fit(estimator_config(spec), stacked)
        candidates.append(
            {
                "family": family,
                "k": k,
                "name": spec.name,
                "validation_frame_ap": frame_ap(model, validation_frames, mapping),
                "model": model,
            }
        )
    chosen = max(candidates, key=lambda c: (round(c["validation_frame_ap"], 12), -c["k"]))
    models["best"] = chosen["model"]
    return FittedModels(models, candidates, chosen, chosen["model"] is models["people_as_sensors"])
