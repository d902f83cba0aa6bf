"""The engine's tasks: map trials, and map and score the test trials (module level, so any process runs them)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from pasmap.experiments.engine import chunked, iter_tasks
from pasmap.experiments.scoring import HistogramSums, TrialResult, score_frames
from pasmap.imputation import PeopleAsSensors
from pasmap.pipeline import EpisodeFrames, MappingConfig, map_episode
from pasmap.sim import StudyConfig, reaction_onset_steps
from pasmap.trajectory import Episode

__all__ = ["ChunkResult", "ScoringShared", "map_only", "map_trials", "score_chunk", "score_test_trials"]

#: Test trials per scoring task.
CHUNK_TRIALS = 8


@dataclass(frozen=True)
class ScoringShared:
    """What every worker that maps or scores trials reads (sent once per worker)."""

    mapping: MappingConfig
    models: dict[str, PeopleAsSensors] = field(default_factory=dict)
    threshold: float = 0.6
    thresholds: dict[str, float] = field(default_factory=dict)
    loso_models: dict[str, dict[str, PeopleAsSensors]] = field(default_factory=dict)


def map_only(episode: Episode, shared: ScoringShared) -> EpisodeFrames:
    """The maps of one trial (ground truth, standard grid, driver features)."""
    return map_episode(episode, shared.mapping)


@dataclass(frozen=True)
class ChunkResult:
    """The per-trial scores of a chunk of test trials and their summed histograms."""

    trials: list[TrialResult]
    sums: HistogramSums


def score_chunk(items: list[tuple[Episode, int | None]], shared: ScoringShared) -> ChunkResult:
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
    return ChunkResult(trials, sums)


def map_trials(episodes: list[Episode], mapping: MappingConfig, engine: dict[str, Any]) -> list[EpisodeFrames]:
    """The maps of ``episodes``, in order, through the engine (``engine``: its keyword options)."""
    return list(
        iter_tasks(map_only, episodes, ScoringShared(mapping), desc="mapping train/val", unit="trial", **engine)
    )


def score_test_trials(
    study: StudyConfig,
    seed: int,
    episodes: list[Episode],
    test: list[int],
    shared: ScoringShared,
    engine: dict[str, Any],
) -> tuple[list[TrialResult], HistogramSums]:
    """Map and score the test trials ``episodes[i] for i in test`` under ``shared``'s models.

    Each trial is scored with its driver's reaction onset (for the oracle's lead time) and, where
    ``shared.loso_models`` has its subject, by the models fitted without that subject too.
    """
    test_episodes = [episodes[i] for i in test]
    onsets = reaction_onset_steps(study, seed, test_episodes, test)
    chunks = chunked(list(zip(test_episodes, onsets, strict=True)), CHUNK_TRIALS)
    sums = HistogramSums()
    results: list[TrialResult] = []
    sizes = [len(c) for c in chunks]
    for chunk in iter_tasks(score_chunk, chunks, shared, desc="mapping test", unit="trial", sizes=sizes, **engine):
        sums.add(chunk.sums)  # reduced as it arrives: memory stays flat in the number of trials
        results.extend(chunk.trials)
    return results, sums
