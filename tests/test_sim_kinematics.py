"""The simulator obeys its kinematics, its trial design and the Episode interface."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest

from pasmap.sim import (
    StudyConfig,
    default_subjects,
    scene_from_episode,
    simulate_study,
    simulate_trial,
    simulate_trials,
)
from pasmap.sim.simulate import assign_behaviours
from pasmap.trajectory import AgentKind, Episode

CONFIG = StudyConfig()
DT = CONFIG.dt_s


@pytest.fixture(scope="module")
def study() -> list[Episode]:
    return simulate_study(CONFIG, seed=0)


def test_episode_interface(study: list[Episode]) -> None:
    assert len(study) == 1440
    for i, ep in enumerate(study):
        assert ep.episode_id == f"trial_{i:04d}"
        assert ep.group == f"subject_{i % 5}"
        assert set(ep.labels) == {
            "pedestrian",
            "subject",
            "driver_response",
            "scene",
            "driver_caution",
            "driver_distraction_s",
        }
        assert ep.labels["subject"] == str(i % 5)
        assert ep.labels["driver_response"] in {"yield", "slow", "speed_up", "ignore", "none"}
        assert ep.time_s[0] == 0.0
        np.testing.assert_allclose(np.diff(ep.time_s), DT, rtol=1e-9)
        for track, agent_id in ((ep.observed, "driver"), (ep.ego, "ego")):
            assert track.agent_id == agent_id and track.kind == AgentKind.VEHICLE
            assert (track.length_m, track.width_m) == (4.5, 1.8)
            assert track.present.all()
        scene = scene_from_episode(ep)
        # The shelter (and parked car, if any) first, then the facade blocks on both sides.
        assert ep.static_obstacles == scene.static_obstacles()
        assert ep.static_obstacles[0] == scene.bus_stop()
        assert ep.crosswalk == scene.crosswalk()
        if ep.labels["pedestrian"] == "none":
            assert ep.others == ()
            assert ep.labels["driver_response"] == "none"
        else:
            (ped,) = ep.others
            assert ped.agent_id == "pedestrian" and ped.kind == AgentKind.PEDESTRIAN
            assert ped.width_m == pytest.approx(0.6)


def test_car_state_obeys_the_exact_update(study: list[Episode]) -> None:
    """x_{k+1} = x_k + v_k dt + a_k dt^2/2 with a_k = (v_{k+1} - v_k)/dt, i.e. trapezoidal."""
    for ep in study:
        x, v = ep.observed.xy_m[:, 0], ep.observed.speed_mps
        a = np.diff(v) / DT
        np.testing.assert_allclose(x[1:], x[:-1] + v[:-1] * DT + 0.5 * a * DT**2, rtol=0, atol=1e-9)
        lane_y = scene_from_episode(ep).right_lane_center_y_m
        assert np.all(ep.observed.xy_m[:, 1] == ep.observed.xy_m[0, 1])  # keeps its lane position
        assert abs(ep.observed.xy_m[0, 1] - lane_y) <= CONFIG.scene_variation.lane_offset_max_m + 1e-9
        assert np.all(ep.observed.heading_rad == 0.0)


def test_speed_never_negative_and_acceleration_bounded(study: list[Episode]) -> None:
    subjects = default_subjects()
    for i, ep in enumerate(study):
        v = ep.observed.speed_mps
        assert np.all(v >= 0.0)
        assert np.all(np.diff(ep.observed.xy_m[:, 0]) >= 0.0)  # never reverses
        a = np.diff(v) / DT
        assert a.max() <= CONFIG.accel_bound_mps2 + 1e-9
        assert a.min() >= -subjects[i % 5].emergency_decel_mps2 - 1e-9


def test_initial_conditions(study: list[Episode]) -> None:
    lo, hi = CONFIG.instructed_speed_range_mps
    for ep in study:
        v0 = ep.observed.speed_mps[0]
        assert lo <= v0 <= hi
        gap = ep.observed.xy_m[0, 0] - ep.ego.xy_m[0, 0]
        assert 8.0 <= gap <= 12.0
        assert 0.9 * v0 - 1e-12 <= ep.ego.speed_mps[0] <= v0 + 1e-12
        # starts before the crosswalk
        assert ep.observed.xy_m[0, 0] + 2.25 < scene_from_episode(ep).crosswalk_near_x_m


def test_ego_moves_at_constant_velocity_exactly(study: list[Episode]) -> None:
    for ep in study:
        ego = ep.ego
        assert np.all(ego.speed_mps == ego.speed_mps[0])
        assert np.array_equal(ego.xy_m[:, 0], ego.xy_m[0, 0] + ego.speed_mps[0] * ep.time_s)
        lane_y = scene_from_episode(ep).left_lane_center_y_m
        assert np.all(ego.xy_m[:, 1] == lane_y) and np.all(ego.heading_rad == 0.0)


def test_trial_ends_at_the_first_end_condition(study: list[Episode]) -> None:
    durations = np.array([ep.time_s[-1] for ep in study])
    assert durations.min() >= CONFIG.min_duration_s
    assert durations.max() <= CONFIG.max_duration_s + 1e-9
    assert 6.0 < durations.mean() < 7.0
    frames = sum(ep.n_steps for ep in study)
    assert 260_000 < frames < 300_000  # the paper: 281,506 maps
    n_min = CONFIG.n_min_steps
    for ep in study:
        rear = ep.observed.xy_m[:, 0] - 2.25
        done = (rear > scene_from_episode(ep).crosswalk_far_x_m) | (ep.ego.xy_m[:, 0] + 2.25 >= rear)
        assert done[-1] or ep.n_steps == CONFIG.n_max_steps
        assert not done[n_min - 1 : -1].any()
        assert not (ep.ego.xy_m[:-1, 0] + 2.25 >= rear[:-1]).any()  # the ego never overtakes


def test_determinism_and_per_trial_seeds() -> None:
    small = StudyConfig(n_trials=30)
    a = simulate_study(small, seed=7)
    b = simulate_study(small, seed=7)
    c = simulate_study(small, seed=8)
    for ea, eb in zip(a, b, strict=True):
        assert ea.labels == eb.labels
        for ta, tb in zip([ea.observed, ea.ego, *ea.others], [eb.observed, eb.ego, *eb.others], strict=True):
            assert np.array_equal(ta.xy_m, tb.xy_m) and np.array_equal(ta.speed_mps, tb.speed_mps)
            assert np.array_equal(ta.present, tb.present)
    assert any(
        ea.n_steps != ec.n_steps or not np.array_equal(ea.observed.speed_mps, ec.observed.speed_mps)
        for ea, ec in zip(a, c, strict=True)
    )
    # Trial i is simulate_trial with the i-th spawned seed: independent of the other trials.
    seeds = np.random.SeedSequence(7).spawn(30)
    for i in (0, 13, 29):
        ep = simulate_trial(
            small,
            default_subjects()[i % 5],
            a[i].labels["pedestrian"],
            np.random.default_rng(seeds[i]),
            i,
        )
        assert np.array_equal(ep.observed.xy_m, a[i].observed.xy_m)
        assert ep.labels == a[i].labels


def test_behaviours_and_subjects_are_balanced(study: list[Episode]) -> None:
    counts = Counter(ep.labels["pedestrian"] for ep in study)
    assert counts == {"none": 720, "cross": 240, "wait": 240, "stand": 240}
    per_subject = Counter((ep.group, ep.labels["pedestrian"]) for ep in study)
    for k in range(5):
        assert per_subject[(f"subject_{k}", "none")] == 144
        for b in ("cross", "wait", "stand"):
            assert per_subject[(f"subject_{k}", b)] == 48
    # The order is random: not the same behaviour sequence for another seed.
    rng1, rng2 = np.random.default_rng(1), np.random.default_rng(2)
    assert assign_behaviours(CONFIG, rng1) != assign_behaviours(CONFIG, rng2)


@pytest.mark.parametrize("n_trials", [1, 7, 11, 100])
def test_balance_for_odd_sizes(n_trials: int) -> None:
    cfg = StudyConfig(n_trials=n_trials)
    out = assign_behaviours(cfg, np.random.default_rng(0))
    counts = Counter(out)
    n_ped = round(n_trials * 0.5)
    assert counts["none"] == n_trials - n_ped
    ped_counts = [counts[b] for b in ("cross", "wait", "stand")]
    assert sum(ped_counts) == n_ped and max(ped_counts) - min(ped_counts) <= 1


def test_no_two_trials_alike(study: list[Episode]) -> None:
    v0 = np.array([ep.observed.speed_mps[0] for ep in study])
    assert len(np.unique(v0)) == len(v0)
    # Speed keeping: a few tenths of a m/s around the target in trials without a pedestrian.
    spread = [np.ptp(ep.observed.speed_mps) for ep in study if ep.labels["pedestrian"] == "none"]
    assert 0.1 < np.median(spread) < 1.0


def _same_episode(a: Episode, b: Episode) -> None:
    assert a.episode_id == b.episode_id and a.group == b.group and a.labels == b.labels
    assert np.array_equal(a.time_s, b.time_s)
    for ta, tb in zip([a.observed, a.ego, *a.others], [b.observed, b.ego, *b.others], strict=True):
        assert np.array_equal(ta.xy_m, tb.xy_m) and np.array_equal(ta.speed_mps, tb.speed_mps)
        assert np.array_equal(ta.present, tb.present)


def test_any_subset_of_trials_comes_out_as_in_the_whole_study() -> None:
    small = StudyConfig(n_trials=30)
    whole = simulate_study(small, seed=7)
    picked = [29, 3, 3, 17, 0]
    for index, episode in zip(picked, simulate_trials(small, 7, picked), strict=True):
        _same_episode(episode, whole[index])
    with pytest.raises(IndexError, match="outside a study of 30"):
        simulate_trials(small, 7, [30])


def test_trials_simulated_as_engine_tasks_equal_the_serial_study() -> None:
    from pasmap.experiments.simulation import CHUNK_TRIALS, simulate_study_on_engine

    config = StudyConfig(n_trials=4 * CHUNK_TRIALS + 5)  # enough chunks for worker processes
    serial = simulate_study(config, seed=11)
    parallel = simulate_study_on_engine(config, 11, {"workers": 2, "progress": False})
    assert len(parallel) == len(serial)
    for a, b in zip(parallel, serial, strict=True):
        _same_episode(a, b)
