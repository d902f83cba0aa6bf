"""The engine's tasks: map trials, and simulate, map and score the test trials (module level, so any process runs them)."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field, replace
from typing import Any

from pasmap.experiments.engine import chunked, iter_tasks
from pasmap.experiments.occupancy.figure_data import example_steps_of
from pasmap.experiments.scoring import HistogramSums, TrialResult, score_frames
from pasmap.experiments.trial_store import TrialStore
from pasmap.imputation import PeopleAsSensors
from pasmap.pipeline import EpisodeFrames, MappingConfig, map_episode
from pasmap.sim import StudyConfig, reaction_onset_steps, simulate_trials
from pasmap.trajectory import Episode

__all__ = ["ChunkResult", "ExampleSteps", "ScoringShared", "map_only", "map_trials", "score_chunk", "score_test_trials"]

#: Test trials per scoring task.
CHUNK_TRIALS = 8


@dataclass(frozen=True)
class ScoringShared:
    """What every worker that maps or scores trials reads (one copy per machine: :mod:`pasmap.experiments.transport`)."""

    mapping: MappingConfig
    models: dict[str, PeopleAsSensors] = field(default_factory=dict)
    threshold: float = 0.6
    thresholds: dict[str, float] = field(default_factory=dict)
    loso_models: dict[str, dict[str, PeopleAsSensors]] = field(default_factory=dict)
    study: StudyConfig | None = None
    seed: int = 0


def map_only(episode: Episode, shared: ScoringShared) -> EpisodeFrames:
    """The maps of one trial (ground truth, standard grid, driver features)."""
    return map_episode(episode, shared.mapping)


#: Per test trial that could be a figure example: acceleration sign -> its example step (or None).
ExampleSteps = dict[str, dict[float, tuple[float, int] | None]]


@dataclass(frozen=True)
class ChunkResult:
    """The per-trial scores of a chunk of test trials, their summed histograms, and the example
    steps of Figs. 4-5 found while the trials' maps were at hand."""

    trials: list[TrialResult]
    sums: HistogramSums
    example_steps: ExampleSteps = field(default_factory=dict)


def score_chunk(indices: list[int], shared: ScoringShared) -> ChunkResult:
    """Simulate, map and score a chunk of test trials, given by their indices in the study
    ``shared.study`` of seed ``shared.seed`` (which also give each driver's reaction onset);
    histograms come back summed."""
    if shared.study is None:
        raise ValueError("score_chunk needs the study (ScoringShared.study) to simulate its trials")
    sums = HistogramSums()
    trials = []
    examples: ExampleSteps = {}
    episodes = simulate_trials(shared.study, shared.seed, indices)
    onsets = reaction_onset_steps(shared.study, shared.seed, episodes, indices)
    for episode, onset in zip(episodes, onsets, strict=True):
        frames = map_episode(episode, shared.mapping)
        steps = example_steps_of(episode, frames, shared.mapping.window.window_s)
        if steps is not None:
            examples[episode.episode_id] = steps
        trials.append(
            score_frames(
                frames, episode.labels.get("pedestrian", "unknown"), shared.models, shared.mapping, shared.threshold,
                shared.thresholds, shared.loso_models.get(episode.group), sums, oracle=True, onset_step=onset,
            )
        )  # fmt: skip
    return ChunkResult(trials, sums, examples)


def map_trials(episodes: list[Episode], mapping: MappingConfig, engine: dict[str, Any]) -> Iterator[EpisodeFrames]:
    """The maps of ``episodes``, in order, through the engine (``engine``: its keyword options),
    yielded as they come (a caller that keeps only part of each holds no more)."""
    return iter_tasks(map_only, episodes, ScoringShared(mapping), desc="mapping train/val", unit="trial", **engine)


def score_test_trials(
    study: StudyConfig,
    seed: int,
    test: list[int],
    shared: ScoringShared,
    engine: dict[str, Any],
    store: TrialStore,
) -> tuple[HistogramSums, ExampleSteps]:
    """Simulate, map and score the test trials ``test`` (their indices in ``study`` of ``seed``)
    under ``shared``'s models, appending each trial's record to ``store`` in the order of ``test``.

    The trials are simulated again in the tasks (bit for bit the study's: each has its own random
    stream), so that no process holds them all. Each trial is scored with its driver's reaction
    onset (for the oracle's lead time) and, where ``shared.loso_models`` has its subject, by the
    models fitted without that subject too. Returns the summed histograms and the figure-example
    steps of the trials.
    """
    shared = replace(shared, study=study, seed=seed)
    chunks = chunked(test, CHUNK_TRIALS)
    sums = HistogramSums()
    examples: ExampleSteps = {}
    sizes = [len(c) for c in chunks]
    for chunk in iter_tasks(score_chunk, chunks, shared, desc="mapping test", unit="trial", sizes=sizes, **engine):
        sums.add(chunk.sums)  # reduced as it arrives: memory stays flat in the number of trials
        store.extend(chunk.trials)  # the records go to files as they arrive
        examples.update(chunk.example_steps)
    return sums, examples
