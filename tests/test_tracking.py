"""The ego's tracker of the observed car, and what the pipeline takes from it."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pasmap.pipeline import GridSpec, MappingConfig, map_episode
from pasmap.sim import StudyConfig, simulate_study
from pasmap.tracking import (
    TrackerConfig,
    along_track,
    estimate_track,
    initial_covariance,
    measure_positions,
    settled_since,
    track_rng,
)
from pasmap.trajectory import AgentKind, Crosswalk, Episode, Track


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
        return Track(
            track.agent_id,
            track.kind,
            track.xy_m[:n],
            track.heading_rad[:n],
            track.speed_mps[:n],
            track.present[:n],
            track.length_m,
            track.width_m,
        )

    return Episode(
        episode.episode_id,
        episode.time_s[:n],
        cut(episode.observed),
        None if episode.ego is None else cut(episode.ego),
        tuple(cut(o) for o in episode.others),
        episode.static_obstacles,
        episode.crosswalk,
        episode.group,
        dict(episode.labels),
    )


def test_pipeline_features_are_causal_in_every_column():
    """Features of a prefix of the episode equal the first rows of the full episode's features."""
    episode = simulate_study(StudyConfig(n_trials=5), seed=0)[1]
    config = MappingConfig()
    full = map_episode(episode, config)
    for n in (20, episode.n_steps // 2, episode.n_steps - 1):
        prefix = map_episode(_prefix(episode, n), config)
        assert prefix.features == pytest.approx(full.features[:n], abs=1e-12)
        assert prefix.approach_features == pytest.approx(full.approach_features[:n], abs=1e-12)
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


# --- a settled start ---------------------------------------------------------------------------


def test_initial_covariance_is_the_covariance_of_two_point_differencing():
    """Monte Carlo of the two-point start against the closed form of initial_covariance."""
    rng = np.random.default_rng(5)
    sigma, dt, accel_sigma, n = 0.2, 1 / 30, 3.0, 400_000
    p, v = 10.0, 6.0
    a = rng.normal(0.0, accel_sigma, n)
    z0 = p - v * dt + 0.5 * a * dt * dt + rng.normal(0.0, sigma, n)
    z1 = p + rng.normal(0.0, sigma, n)
    errors = np.stack([z1 - p, (z1 - z0) / dt - v, -a])
    expected = initial_covariance(sigma, dt, accel_sigma)
    sd = np.sqrt(np.diag(expected))
    sampling_sd = np.outer(sd, sd) * np.sqrt(2.0 / n)  # of a sample covariance, at most
    assert np.all(np.abs(np.cov(errors) - expected) <= 4.0 * sampling_sd)


def test_first_step_knows_no_velocity_and_the_deviation_falls():
    t, v, xy = _straight(brake_at_s=1e9, n=60)
    est = estimate_track(t, xy, TrackerConfig())
    assert est.speed_mps[0] == 0.0 and est.speed_sigma_mps[0] == np.inf
    # Two-point start: sqrt(2) sigma / dt = 8.49 m/s at 30 Hz with 0.2 m noise.
    assert est.speed_sigma_mps[1] == pytest.approx(np.sqrt(2 * 0.2**2 * 30**2 + 9 / 4 / 900), rel=1e-9)
    assert est.speed_sigma_mps[-1] < 0.6


def test_settled_since_is_causal_and_restarts():
    t = np.arange(6.0)
    sigma = np.array([np.inf, 2.0, 0.5, 0.4, 0.9, 0.3])
    np.testing.assert_array_equal(settled_since(t, sigma, 0.8), [np.inf, np.inf, 2.0, 2.0, np.inf, 5.0])


def _constant_speed_episode(index: int, speed_mps: float = 6.3, n: int = 240) -> Episode:
    t = np.arange(n) / 30.0
    xy = np.column_stack([speed_mps * t, np.zeros(n)])

    def track(agent_id: str, offset_m: float) -> Track:
        return Track(
            agent_id,
            AgentKind.VEHICLE,
            xy + [offset_m, 0.0],
            np.zeros(n),
            np.full(n, speed_mps),
            np.ones(n, bool),
            4.5,
            1.8,
        )

    return Episode(
        f"steady_{index}",
        t,
        observed=track("driver", 0.0),
        ego=track("ego", -8.0),
        others=(),
        static_obstacles=(),
        crosswalk=Crosswalk((60.0, 0.0), np.pi / 2, 4.0),
        group="g",
    )


def test_no_valid_window_departs_from_a_constant_speed_by_more_than_three_sigma():
    """Constant 6.3 m/s, 0.2 m noise: every valid step's window speeds within 3 sigma of the truth.

    sigma is the speed deviation the tracker's measurement model gives at the settled bound.
    Without the settling gate (valid once 0.5 s of history exist) the same trials do depart.
    """
    config = MappingConfig(grid=GridSpec(ahead_m=10.0, half_width_m=4.0))
    bound = config.tracker.settled_speed_sigma_mps
    ungated_worst = 0.0
    for index in range(12):
        frames = map_episode(_constant_speed_episode(index), config)
        window_speeds = frames.features[:, 1 : 1 + config.window.n_samples]
        errors = np.abs(window_speeds - 6.3).max(axis=1)
        assert frames.valid_step.any()
        assert errors[frames.valid_step].max() <= 3.0 * bound
        full_window = frames.time_s >= frames.time_s[0] + config.window.window_s
        ungated_worst = max(ungated_worst, float(errors[full_window].max()))
    assert ungated_worst > 3.0 * bound


def _filterpy_track(t, z, config):
    """States (T, 6) and speed deviations (T,) of filterpy's KalmanFilter.predict() and update()."""
    from filterpy.common import Q_discrete_white_noise
    from filterpy.kalman import KalmanFilter

    sigma_m = config.measurement_sigma_m
    v0 = (z[1] - z[0]) / (t[1] - t[0])
    kf = KalmanFilter(dim_x=6, dim_z=2)
    kf.H = np.array([[1.0, 0, 0, 0, 0, 0], [0, 0, 0, 1.0, 0, 0]])
    kf.R = np.eye(2) * sigma_m**2
    kf.x = np.array([z[1, 0], v0[0], 0.0, z[1, 1], v0[1], 0.0])
    kf.P = np.kron(np.eye(2), initial_covariance(sigma_m, t[1] - t[0], config.initial_accel_sigma_mps2))
    states = [np.array([z[0, 0], 0.0, 0.0, z[0, 1], 0.0, 0.0]), kf.x.copy()]
    sigma = [np.inf, np.sqrt(max(kf.P[1, 1], kf.P[4, 4]))]
    for step in range(2, t.size):
        dt = round(float(t[step]) - float(t[step - 1]), 9)
        one = np.array([[1.0, dt, 0.5 * dt * dt], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
        kf.F = np.kron(np.eye(2), one)
        kf.Q = Q_discrete_white_noise(dim=3, dt=dt, var=config.jerk_noise_mps3**2, block_size=2, order_by_dim=True)
        kf.predict()
        kf.update(z[step])
        states.append(kf.x.copy())
        sigma.append(np.sqrt(max(kf.P[1, 1], kf.P[4, 4])))
    return np.array(states), np.array(sigma)


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_estimate_is_filterpys_predict_update_to_the_bit(seed):
    """The tracker's steps are filterpy's KalmanFilter.predict() and update(), bit for bit, and the
    speed and acceleration are along_track of each state (uneven steps, noisy turns)."""
    rng = np.random.default_rng(seed)
    config = TrackerConfig()
    t = np.cumsum(rng.uniform(0.02, 0.2, int(rng.integers(3, 60))))
    z = np.cumsum(rng.normal(0.0, 1.0, (t.size, 2)), axis=0) + rng.normal(0.0, 0.3, (t.size, 2))
    got = estimate_track(t, z, config)

    states_arr, sigma = _filterpy_track(t, z, config)
    np.testing.assert_array_equal(got.xy_m, states_arr[:, [0, 3]])
    np.testing.assert_array_equal(got.velocity_xy_mps, states_arr[:, [1, 4]])
    np.testing.assert_array_equal(got.speed_sigma_mps, sigma)
    expected = np.array([along_track(s) for s in states_arr])
    np.testing.assert_array_equal(got.speed_mps, expected[:, 0])
    np.testing.assert_array_equal(got.accel_mps2, expected[:, 1])


def test_tracks_that_share_a_start_but_not_their_later_steps_are_each_filterpys():
    """Tracks measured at the same times share the filter's covariances (they do not read the
    measurements): tracks that start alike and then part, longer and shorter, asked for in turn,
    each get filterpy's states and deviations to the bit."""
    config = TrackerConfig(jerk_noise_mps3=0.7)  # a config no other test uses: a fresh start
    rng = np.random.default_rng(5)
    even = np.arange(80) / 30.0
    late = even.copy()
    late[40:] += 0.013  # one longer step, then the same steps again
    tracks = [even, even[:30], late, even, even[:55], late[:60], np.arange(120) / 30.0]
    for t in tracks + tracks[::-1]:
        z = np.cumsum(rng.normal(0.0, 0.5, (t.size, 2)), axis=0)
        got = estimate_track(t, z, config)
        states, sigma = _filterpy_track(t, z, config)
        np.testing.assert_array_equal(got.xy_m, states[:, [0, 3]])
        np.testing.assert_array_equal(got.velocity_xy_mps, states[:, [1, 4]])
        np.testing.assert_array_equal(got.speed_sigma_mps, sigma)
