"""What the sensor-model tasks keep of a mapped trial, its features, and the mapping and test-scoring tasks.

A :class:`TrialData` holds only the scored steps' maps of one trial; the feature window of any
history is recomputed from the tracker's per-step estimate (distance, speed, acceleration), so
every model is scored on the same steps. :func:`map_chunk` and :func:`score_chunk` are tasks of
:func:`pasmap.experiments.engine.run_tasks`.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from pasmap.actionlets import WindowSpec, window_features
from pasmap.approach import model_inputs
from pasmap.evaluation.driver_evidence import TrialEvidence, trial_evidence
from pasmap.imputation import PeopleAsSensors
from pasmap.lidar import CellState
from pasmap.metrics import image_similarity_batch
from pasmap.pipeline import EpisodeFrames, MappingConfig, map_episode
from pasmap.trajectory import Episode

__all__ = [
    "ScoringShared",
    "TrialData",
    "evidence",
    "features",
    "map_chunk",
    "score_chunk",
    "thinned",
    "trial_data",
]


@dataclass(frozen=True)
class TrialData:
    """What a task needs of one mapped trial (only the scored steps' maps)."""

    episode_id: str
    group: str
    time_s: NDArray[np.float64]
    signals: NDArray[np.float64]  # (3, T): distance, speed, acceleration (tracker estimate)
    steps: NDArray[np.int64]
    truth: NDArray[np.bool_]  # (n, rows, cols)
    cell_states: NDArray[np.int8]
    covered: NDArray[np.bool_]
    pedestrian_hidden_each: NDArray[np.bool_]  # (n, D)
    pedestrian_seen_each: NDArray[np.bool_]
    approach: NDArray[np.float64] | None = None  # (T, 4): approach summaries (pasmap.approach)


def trial_data(frames: EpisodeFrames, stride: int = 1) -> TrialData:
    """Every ``stride``-th valid step of a mapped trial.

    Parameters
    ----------
    frames : EpisodeFrames
        The batch pipeline's frames of one trial.
    stride : int
        Keep every n-th valid step (1: all).

    Returns
    -------
    TrialData
    """
    steps = np.flatnonzero(frames.valid_step)[::stride]
    return TrialData(
        frames.episode_id,
        frames.group,
        frames.time_s,
        np.stack([frames.distance_m, frames.speed_mps, frames.accel_mps2]),
        steps,
        frames.truth[steps],
        frames.cell_states[steps],
        frames.vehicle_cells[steps],
        frames.pedestrian_hidden_each[steps],
        frames.pedestrian_seen_each[steps],
        frames.approach_features,
    )


def thinned(trial: TrialData, stride: int) -> TrialData:
    """Every ``stride``-th kept step of ``trial``: ``thinned(trial_data(f), s)`` holds ``trial_data(f, s)``'s values.

    Parameters
    ----------
    trial : TrialData
    stride : int
        Keep every n-th of the kept steps (1: ``trial`` itself).

    Returns
    -------
    TrialData
        Its per-step arrays are views of ``trial``'s.
    """
    if stride < 1:
        raise ValueError(f"stride must be at least 1, got {stride}")
    if stride == 1:
        return trial
    return replace(
        trial,
        steps=trial.steps[::stride],
        truth=trial.truth[::stride],
        cell_states=trial.cell_states[::stride],
        covered=trial.covered[::stride],
        pedestrian_hidden_each=trial.pedestrian_hidden_each[::stride],
        pedestrian_seen_each=trial.pedestrian_seen_each[::stride],
    )


def features(trial: TrialData, history_s: float, n_samples: int, feature_set: str = "all") -> NDArray[np.float64]:
    """Model inputs of the kept steps for a feature window of ``history_s`` [s].

    Parameters
    ----------
    trial : TrialData
    history_s : float
        Feature window [s] (a window longer than the track so far is padded with its first estimate).
    n_samples : int
        Speed and acceleration samples per window.
    feature_set : str
        Which inputs the model reads (:func:`pasmap.approach.model_inputs`).

    Returns
    -------
    ndarray of float, shape (n_steps, n_features)
    """
    d, v, a = trial.signals
    window, _ = window_features(trial.time_s, d, v, a, WindowSpec(history_s, n_samples))
    approach = None if trial.approach is None else trial.approach[trial.steps]
    return model_inputs(window[trial.steps], approach, feature_set)


def evidence(trial: TrialData, probabilities: dict[str, NDArray[np.float64]]) -> TrialEvidence:
    """The driver-evidence record of one trial for the given maps (one per method).

    Parameters
    ----------
    trial : TrialData
    probabilities : dict of str to ndarray, each (n_steps, rows, cols)

    Returns
    -------
    TrialEvidence
    """
    return trial_evidence(
        trial.episode_id,
        trial.group,
        trial.time_s[trial.steps],
        trial.truth,
        trial.cell_states == CellState.UNKNOWN,
        trial.covered,
        trial.pedestrian_hidden_each,
        trial.pedestrian_seen_each,
        probabilities,
    )


def map_chunk(episodes: list[Episode], mapping: MappingConfig) -> list[EpisodeFrames]:
    """Task: map a chunk of trials with the batch pipeline."""
    return [map_episode(e, mapping) for e in episodes]


@dataclass(frozen=True)
class ScoringShared:
    """What every test-scoring task shares: the refitted models and their histories."""

    models: dict[str, PeopleAsSensors]
    histories_s: dict[str, float]
    mapping: MappingConfig
    n_window_samples: int
    threshold: float


def score_chunk(
    episodes: list[Episode], shared: ScoringShared
) -> list[tuple[TrialEvidence, dict[str, NDArray[np.float64]]]]:
    """Task: map a chunk of test trials and score every model on them.

    Returns
    -------
    list of (TrialEvidence, dict of str to ndarray)
        Per trial: its driver-evidence record and psi per frame of every model.
    """
    out = []
    isd = shared.mapping.inverse_sensor_model
    for episode in episodes:
        trial = trial_data(map_episode(episode, shared.mapping))
        probs = {
            name: model.posterior(
                features(trial, shared.histories_s[name], shared.n_window_samples, model.config.feature_set),
                trial.cell_states,
                isd,
            )
            for name, model in shared.models.items()
        }
        psi = {name: image_similarity_batch(p >= shared.threshold, trial.truth) for name, p in probs.items()}
        out.append((evidence(trial, probs), psi))
    return out
