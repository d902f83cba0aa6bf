"""The online mapper over simulated trials, shared by ``reproduce online``, ``fit occupancy`` and ``replay``.

The simulated study (with extra cars when asked), the people-as-sensors fit on mapped training
trials, one trial run through the online mapper and scored on the batch pipeline's cells
(:mod:`pasmap.online.driver_cells`), and the mapper configuration a saved model was fitted with.
"""

from __future__ import annotations

import time
from dataclasses import replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pasmap.actionlets import WindowSpec
from pasmap.errors import PasmapError
from pasmap.evaluation.driver_evidence import TrialEvidence
from pasmap.experiments.scoring import evidence_of_frames
from pasmap.imputation import ImputationConfig, PeopleAsSensors
from pasmap.online import MapEstimate, MapperConfig, OcclusionMapper, frames_from_episode
from pasmap.online.driver_cells import driver_frame_probability, with_world_cell_states
from pasmap.pipeline import EpisodeFrames, GridSpec, MappingConfig, map_episode
from pasmap.sim import StudyConfig
from pasmap.trajectory import Episode
from pasmap.variants import VARIANTS

__all__ = ["evaluate_trial", "fit_model", "mapper_config_of", "run_mapper", "study_config"]


def study_config(n_trials: int, lead_cars: int = 0, left_lane_cars: int = 0) -> tuple[StudyConfig, bool]:
    """The simulated study, with extra cars when the simulator supports traffic.

    Parameters
    ----------
    n_trials : int
        Simulated trials.
    lead_cars, left_lane_cars : int
        Extra human-driven cars per trial (queued ahead of the observed car, in the left lane).

    Returns
    -------
    StudyConfig
        The study.
    bool
        Whether its scenes have several drivers.
    """
    if lead_cars == 0 and left_lane_cars == 0:
        return StudyConfig(n_trials=n_trials), False
    try:
        from pasmap.sim import TrafficConfig  # type: ignore[attr-defined]
    except ImportError:
        return StudyConfig(n_trials=n_trials), False
    traffic = TrafficConfig(n_lead_cars=lead_cars, n_left_lane_cars=left_lane_cars)
    return StudyConfig(n_trials=n_trials, traffic=traffic), True  # type: ignore[call-arg]


def fit_model(frames: list[EpisodeFrames], variant: str, n_actions: int, seed_value: int) -> PeopleAsSensors:
    """Fit the people-as-sensors model on the valid steps of mapped training trials.

    Parameters
    ----------
    frames : list of EpisodeFrames
        Mapped training trials.
    variant : str
        Imputation options (a name of :data:`pasmap.variants.VARIANTS`).
    n_actions : int
        Actionlets k.
    seed_value : int
        Seed of the k-means fit.

    Returns
    -------
    PeopleAsSensors
        The fitted model.

    Raises
    ------
    PasmapError
        When the training trials have fewer valid frames than actionlets.
    """
    x = np.concatenate([f.features[f.valid_step] for f in frames])
    y = np.concatenate([f.truth[f.valid_step] for f in frames])
    if x.shape[0] < n_actions:
        raise PasmapError(
            f"--k {n_actions}: only {x.shape[0]} training frames for {n_actions} actionlets; use more --trials"
        )
    options = ImputationConfig(n_actions=n_actions, random_state=seed_value, **VARIANTS[variant])  # type: ignore[arg-type]
    return PeopleAsSensors(options).fit(x, y)


def run_mapper(model: PeopleAsSensors, config: MapperConfig, frames: list[Any]) -> tuple[list[MapEstimate], float]:
    """Every estimate of one frame sequence, and the update rate [frames per second, wall clock].

    Parameters
    ----------
    model : PeopleAsSensors
        The fitted model the mapper reads drivers with.
    config : MapperConfig
        The mapper's options.
    frames : list of SensorFrame
        The frames, in time order.

    Returns
    -------
    list of MapEstimate
        One estimate per frame.
    float
        Frames per second of the updates (inf when too fast to time).
    """
    mapper = OcclusionMapper(model, config)
    start = time.perf_counter()
    estimates = [mapper.update(frame) for frame in frames]
    elapsed = time.perf_counter() - start
    return estimates, len(frames) / elapsed if elapsed > 0 else float("inf")


def evaluate_trial(
    episode: Episode, model: PeopleAsSensors, mapping: MappingConfig, methods: dict[str, MapperConfig]
) -> tuple[TrialEvidence, dict[str, float], int]:
    """Driver-evidence record of one trial under every method.

    Parameters
    ----------
    episode : Episode
        The simulated trial.
    model : PeopleAsSensors
        The fitted model.
    mapping : MappingConfig
        The batch pipeline's configuration (truth, driver grid, lidar, tracker).
    methods : dict of str to MapperConfig
        The mapper variants, by name.

    Returns
    -------
    TrialEvidence
        Scores of every method and of ``standard_grid`` (the ego-only grid), on the batch cells.
    dict of str to float
        Update rate of each method [frames per second].
    int
        Most cars seen as drivers in one frame.
    """
    batch = map_episode(episode, mapping)
    frames = list(frames_from_episode(episode, mapping.lidar, tracker=mapping.tracker))
    probabilities: dict[str, NDArray[np.float64]] = {}
    rates: dict[str, float] = {}
    n_drivers = 0
    for name, config in methods.items():
        estimates, rates[name] = run_mapper(model, config, frames)
        probabilities[name] = driver_frame_probability(estimates, batch)
        n_drivers = max(n_drivers, max((len(e.drivers) for e in estimates), default=0))
    # The ego-only grid is the same under every method: read it from the last one.
    probabilities["standard_grid"] = driver_frame_probability(estimates, batch, which="standard")
    scored = with_world_cell_states(estimates, batch)
    return evidence_of_frames(scored, {}, mapping, probabilities=probabilities), rates, n_drivers


def mapper_config_of(extra: dict[str, Any], base: MapperConfig | None = None) -> MapperConfig:
    """A MapperConfig with the driver grid and window the model was fitted with.

    Parameters
    ----------
    extra : dict
        The ``extra`` saved with the model (``pasmap fit occupancy`` writes its ``mapping``).
    base : MapperConfig, optional
        The options to start from (default: ``MapperConfig()``).

    Returns
    -------
    MapperConfig
        ``base`` with the saved grid and window, where saved.
    """
    config = base or MapperConfig()
    mapping = extra.get("mapping", {})
    if "grid" in mapping:
        config = replace(config, driver_grid=GridSpec(**mapping["grid"]))
    if "window" in mapping:
        config = replace(config, window=WindowSpec(**mapping["window"]))
    return config
