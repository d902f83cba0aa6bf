"""The ego's tracker of the observed car, and what the pipeline takes from it."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pasmap.pipeline import MappingConfig, map_episode
from pasmap.sim import StudyConfig, simulate_study
from pasmap.tracking import TrackerConfig, estimate_track, measure_positions, track_rng
from pasmap.trajectory import Episode, Track


def _straight(speed_mps=6.0, brake_at_s=3.0, decel_mps2=3.0, n=200, hz=30.0):
    t = np.arange(n) / hz
    v = np.where(t < brake_at_s, speed_mps, np.maximum(speed_mps - decel_mps2 * (t - brake_at_s), 0.0))
    x = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))])
    return t, v, np.column_stack([x, np.zeros(n)])


def test_noise_free_constant_speed_is_recovered():
    t, v, xy = _straight(brake_at_s=1e9)
    est = estimate_track(t, xy, TrackerConfig(position_noise_m=0.0))
    assert est.speed_mps[10:] == pytest.approx(6.0, abs=1e-3)
    assert est.accel_mps2[10:] == pytest.approx(0.0, abs=1e-3)
    assert est.xy_m == pytest.approx(xy, abs=1e-3)


def test_noise_free_braking_is_followed_with_lag_then_converges():
    t, v, xy = _straight(brake_at_s=2.0, decel_mps2=3.0, speed_mps=9.0)
    est = estimate_track(t, xy, TrackerConfig(position_noise_m=0.0))
    steady = (t > 2.8) & (v > 1.0)
    assert est.accel_mps2[steady] == pytest.approx(-3.0, abs=0.1)
    assert est.speed_mps[steady] == pytest.approx(v[steady], abs=0.1)


def test_measurement_noise_has_the_configured_spread():
    config = TrackerConfig(position_noise_m=0.2)
    xy = np.zeros((20_000, 2))
    noisy = measure_positions(xy, config, np.random.default_rng(0))
    assert noisy.std(axis=0) == pytest.approx([0.2, 0.2], rel=0.03)


def test_noisy_estimate_is_noisy_but_unbiased_at_constant_speed():
    t, v, xy = _straight(brake_at_s=1e9, n=600)
    config = TrackerConfig()
    est = estimate_track(t, measure_positions(xy, config, np.random.default_rng(1)), config)
    assert np.mean(est.speed_mps[60:]) == pytest.approx(6.0, abs=0.1)
    assert 0.05 < np.std(est.accel_mps2[60:]) < 2.0


@settings(max_examples=15, deadline=None)
@given(cut=st.integers(min_value=2, max_value=199), seed=st.integers(0, 2**16))
def test_estimate_is_causal(cut, seed):
    t, v, xy = _straight()
    config = TrackerConfig()
    z = measure_positions(xy, config, np.random.default_rng(seed))
    full = estimate_track(t, z, config)
    prefix = estimate_track(t[:cut], z[:cut], config)
    assert prefix.speed_mps == pytest.approx(full.speed_mps[:cut], abs=1e-12)
    assert prefix.accel_mps2 == pytest.approx(full.accel_mps2[:cut], abs=1e-12)


def test_same_seed_and_id_same_noise_other_id_other_noise():
    config = TrackerConfig(seed=3)
    a = track_rng(config, "trial_1").normal(size=5)
    assert np.array_equal(a, track_rng(config, "trial_1").normal(size=5))
    assert not np.array_equal(a, track_rng(config, "trial_2").normal(size=5))


def test_bad_input_is_refused():
    with pytest.raises(ValueError, match="strictly increasing"):
        estimate_track(np.array([0.0, 0.0, 1.0]), np.zeros((3, 2)), TrackerConfig())
    with pytest.raises(ValueError, match="finite"):
        estimate_track(np.arange(3.0), np.array([[0, 0], [np.nan, 0], [1, 0]]), TrackerConfig())
    with pytest.raises(ValueError):
        TrackerConfig(position_noise_m=-1)


def _prefix(episode: Episode, n: int) -> Episode:
    def cut(track: Track) -> Track:
        return Track(track.agent_id, track.kind, track.xy_m[:n], track.heading_rad[:n], track.speed_mps[:n],
                     track.present[:n], track.length_m, track.width_m)

    return Episode(episode.episode_id, episode.time_s[:n], cut(episode.observed),
                   None if episode.ego is None else cut(episode.ego), tuple(cut(o) for o in episode.others),
                   episode.static_obstacles, episode.crosswalk, episode.group, dict(episode.labels))


def test_pipeline_features_are_causal_in_every_column():
    """Features of a prefix of the episode equal the first rows of the full episode's features."""
    episode = simulate_study(StudyConfig(n_trials=5), seed=0)[1]
    config = MappingConfig()
    full = map_episode(episode, config)
    for n in (20, episode.n_steps // 2, episode.n_steps - 1):
        prefix = map_episode(_prefix(episode, n), config)
        assert prefix.features == pytest.approx(full.features[:n], abs=1e-12)
        assert np.array_equal(prefix.valid_step, full.valid_step[:n])


def test_pipeline_features_come_from_the_estimate_not_the_truth():
    episode = simulate_study(StudyConfig(n_trials=5), seed=0)[0]
    tracked = map_episode(episode, MappingConfig())
    true = map_episode(episode, MappingConfig(tracker=None))
    steps = tracked.valid_step
    speeds = slice(1, 11)
    assert not np.allclose(tracked.features[steps, speeds], true.features[steps, speeds])
    # ... but close to it: the tracker is noisy, not wrong.
    assert np.mean(np.abs(tracked.features[steps, speeds] - true.features[steps, speeds])) < 0.5
    assert np.array_equal(tracked.truth, true.truth)
    assert tracked.speed_mps.shape == (episode.n_steps,)
