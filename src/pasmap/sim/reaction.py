"""When the observed driver reacts to the pedestrian: the trial re-simulated without one.

A trial draws its street, drivers and extra cars before the pedestrian
(:func:`pasmap.sim.simulate_trial`), and nothing in a car's motion depends on the pedestrian
until a driver perceives it. The same trial simulated with behaviour ``"none"`` from the same
random stream is therefore identical, step for step, until the first reaction. The reaction onset
is the first step at which the observed car's position or speed departs from that counterfactual:
the earliest step at which anything outside the driver's head could know that the driver has
seen someone. It bounds what any reading of the driver's trajectory can tell (a "reaction
oracle").
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from pasmap.sim.config import StudyConfig
from pasmap.sim.simulate import simulate_trial
from pasmap.trajectory import Episode

__all__ = ["reaction_onset_step", "reaction_onset_steps", "trial_generator"]


def trial_generator(seed: int, trial_index: int) -> np.random.Generator:
    """The generator :func:`pasmap.sim.simulate_study` gives trial ``trial_index`` of a study.

    ``SeedSequence(seed).spawn(n)[i]`` is ``SeedSequence(seed, spawn_key=(i,))`` for every ``n``.
    """
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(trial_index,)))


def reaction_onset_step(with_pedestrian: Episode, without_pedestrian: Episode) -> int | None:
    """First step at which the observed car's position or speed differs between the two runs.

    Parameters
    ----------
    with_pedestrian, without_pedestrian : Episode
        The same trial (same random stream) with its pedestrian and without.

    Returns
    -------
    int or None
        None when the two agree on every step both have (the driver never reacted).
    """
    a, b = with_pedestrian.observed, without_pedestrian.observed
    n = min(a.xy_m.shape[0], b.xy_m.shape[0])
    differs = np.any(a.xy_m[:n] != b.xy_m[:n], axis=1) | (a.speed_mps[:n] != b.speed_mps[:n])
    hits = np.flatnonzero(differs)
    return int(hits[0]) if hits.size else None


def reaction_onset_steps(
    config: StudyConfig, seed: int, episodes: Sequence[Episode], trial_indices: Sequence[int]
) -> list[int | None]:
    """Reaction onset (:func:`reaction_onset_step`) of trials of ``simulate_study(config, seed)``.

    Parameters
    ----------
    config : StudyConfig
        The study the trials came from.
    seed : int
        Its master seed.
    episodes : sequence of Episode
        The trials, as ``simulate_study`` made them.
    trial_indices : sequence of int
        Each trial's index in the study (trial ``i`` is driven by subject ``i % n_subjects``).

    Returns
    -------
    list of int or None
        None for a trial without a pedestrian and for one whose driver never reacted.
    """
    if len(episodes) != len(trial_indices):
        raise ValueError(f"{len(episodes)} episodes for {len(trial_indices)} trial indices")
    subjects = config.resolved_subjects()
    out: list[int | None] = []
    for episode, index in zip(episodes, trial_indices, strict=True):
        if episode.labels.get("pedestrian", "none") == "none":
            out.append(None)
            continue
        subject = subjects[index % config.n_subjects]
        counterfactual = simulate_trial(config, subject, "none", trial_generator(seed, index), index)
        out.append(reaction_onset_step(episode, counterfactual))
    return out
