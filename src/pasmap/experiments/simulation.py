"""Simulating a study's trials as engine tasks (each trial has its own random stream)."""

from __future__ import annotations

from typing import Any

from pasmap.experiments.engine import chunked, iter_tasks
from pasmap.sim import StudyConfig, simulate_trials
from pasmap.trajectory import Episode

__all__ = ["simulate_study_on_engine"]

#: Trials per simulation task.
CHUNK_TRIALS = 48


def _simulate_chunk(indices: list[int], shared: tuple[StudyConfig, int]) -> list[Episode]:
    study, seed = shared
    return simulate_trials(study, seed, indices)


def simulate_study_on_engine(study: StudyConfig, seed: int, engine: dict[str, Any]) -> list[Episode]:
    """``simulate_study(study, seed)``, its trials simulated as tasks of the engine.

    Parameters
    ----------
    study : StudyConfig
    seed : int
        The study's master seed.
    engine : dict
        :func:`~pasmap.experiments.engine.iter_tasks` options (``scheduler``, ``workers``,
        ``progress``).

    Returns
    -------
    list of Episode
        The same episodes, bit for bit and in the same order, as :func:`pasmap.sim.simulate_study`.
    """
    chunks = chunked(list(range(study.n_trials)), CHUNK_TRIALS)
    episodes: list[Episode] = []
    sizes = [len(c) for c in chunks]
    for part in iter_tasks(
        _simulate_chunk, chunks, (study, seed), desc="simulating trials", unit="trial", sizes=sizes, **engine
    ):
        episodes.extend(part)
    return episodes
