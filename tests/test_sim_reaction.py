"""Reaction onset: the trial re-simulated without its pedestrian, same random stream."""

from __future__ import annotations

import numpy as np

from pasmap.sim import (
    StudyConfig,
    reaction_onset_step,
    reaction_onset_steps,
    simulate_study,
    simulate_trial,
)
from pasmap.sim.reaction import trial_generator


def _study():
    config = StudyConfig(n_trials=40)
    return config, simulate_study(config, seed=5)


def test_trial_generator_reproduces_the_study() -> None:
    config, episodes = _study()
    subjects = config.resolved_subjects()
    for i in (0, 7, 39):
        again = simulate_trial(
            config, subjects[i % config.n_subjects], episodes[i].labels["pedestrian"], trial_generator(5, i), i
        )
        assert np.array_equal(again.observed.xy_m, episodes[i].observed.xy_m)
        assert np.array_equal(again.observed.speed_mps, episodes[i].observed.speed_mps)


def test_onsets_none_without_pedestrian_or_reaction_and_a_true_departure_otherwise() -> None:
    config, episodes = _study()
    onsets = reaction_onset_steps(config, 5, episodes, list(range(len(episodes))))
    subjects = config.resolved_subjects()
    reacted = 0
    for i, (episode, onset) in enumerate(zip(episodes, onsets, strict=True)):
        if episode.labels["pedestrian"] == "none":
            assert onset is None
            continue
        if episode.labels["driver_response"] == "none":  # the driver never saw the pedestrian
            assert onset is None
            continue
        if onset is None:
            continue
        reacted += 1
        without = simulate_trial(config, subjects[i % config.n_subjects], "none", trial_generator(5, i), i)
        # Identical before the onset, different at it.
        assert np.array_equal(episode.observed.speed_mps[:onset], without.observed.speed_mps[:onset])
        assert np.array_equal(episode.observed.xy_m[:onset], without.observed.xy_m[:onset])
        assert episode.observed.speed_mps[onset] != without.observed.speed_mps[onset] or np.any(
            episode.observed.xy_m[onset] != without.observed.xy_m[onset]
        )
        assert onset > 0
    assert reacted > 3  # the study has drivers who react


def test_onset_of_a_trial_against_itself_is_none() -> None:
    _, episodes = _study()
    assert reaction_onset_step(episodes[1], episodes[1]) is None
