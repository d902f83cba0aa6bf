"""Several human-driven cars react to the same pedestrian (issue 9), opt-in via TrafficConfig."""

from __future__ import annotations

import numpy as np
import pytest

from pasmap.sim import (
    StudyConfig,
    TrafficConfig,
    default_subjects,
    scene_from_episode,
    simulate_study,
    simulate_trial,
)
from pasmap.sim.world import disc_visible, driver_eye_xy, rectangle_disc_overlap
from pasmap.trajectory import AgentKind, Episode

TRAFFIC = TrafficConfig(n_lead_cars=1, n_following_cars=1, n_left_lane_cars=2)
CONFIG = StudyConfig(n_trials=150, traffic=TRAFFIC)
DT = CONFIG.dt_s
SEED = 0


@pytest.fixture(scope="module")
def study() -> list[Episode]:
    return simulate_study(CONFIG, seed=SEED)


def _cars(ep: Episode):
    return [t for t in ep.others if t.kind == AgentKind.VEHICLE]


def test_default_study_has_one_observed_driver() -> None:
    assert StudyConfig().traffic.n_cars == 0
    for ep in simulate_study(StudyConfig(n_trials=20), seed=0):
        assert _cars(ep) == []
        assert not any(k.startswith("car_") for k in ep.labels)


def test_extra_cars_are_well_formed_vehicle_tracks(study: list[Episode]) -> None:
    for ep in study:
        cars = _cars(ep)
        assert [c.agent_id for c in cars] == ["car_1", "car_2", "car_3", "car_4"]
        assert ep.others[: len(ep.pedestrians)] == ep.pedestrians  # the pedestrian first
        scene = scene_from_episode(ep)
        lanes = []
        for car in cars:
            assert car.n_steps == ep.n_steps and car.present.all()
            assert (car.length_m, car.width_m) == (4.5, 1.8)
            assert np.all(car.heading_rad == 0.0) and np.all(car.xy_m[:, 1] == car.xy_m[0, 1])
            lane = ep.labels[f"{car.agent_id}_lane"]
            lanes.append(lane)
            centre = scene.left_lane_center_y_m if lane == "left" else scene.right_lane_center_y_m
            assert car.xy_m[0, 1] == centre
            assert ep.labels[f"{car.agent_id}_response"] in {
                "yield",
                "slow",
                "speed_up",
                "ignore",
                "none",
            }
            assert int(ep.labels[f"{car.agent_id}_subject"]) in range(5)
            # The same exact update as the observed car: never reverses, bounded acceleration.
            x, v = car.xy_m[:, 0], car.speed_mps
            a = np.diff(v) / DT
            np.testing.assert_allclose(x[1:], x[:-1] + v[:-1] * DT + 0.5 * a * DT**2, rtol=0, atol=1e-9)
            assert np.all(v >= 0) and a.max() <= CONFIG.accel_bound_mps2 + 1e-9 and a.min() >= -8.0 - 1e-9
        assert lanes == ["right", "right", "left", "left"]
        lead, follower = cars[0], cars[1]
        assert np.all(lead.xy_m[0, 0] > ep.observed.xy_m[0, 0] > follower.xy_m[0, 0])
        assert cars[3].xy_m[0, 0] > cars[2].xy_m[0, 0] > ep.observed.xy_m[0, 0]


def test_no_contacts_between_cars_or_with_the_pedestrian(study: list[Episode]) -> None:
    for ep in study:
        cars = [ep.observed, *_cars(ep)]
        for i, a in enumerate(cars):
            for b in cars[i + 1 :]:
                same_lane = abs(a.xy_m[0, 1] - b.xy_m[0, 1]) < 1.8
                assert not (same_lane and (np.abs(a.xy_m[:, 0] - b.xy_m[:, 0]) < 4.5).any()), ep.episode_id
        for ped in ep.pedestrians:
            for car in cars:
                hit = rectangle_disc_overlap(car.xy_m, car.heading_rad, 4.5, 1.8, ped.xy_m, 0.3)
                assert not (hit & ped.present).any(), (ep.episode_id, car.agent_id)
        ego_front = ep.ego.xy_m[:, 0] + 2.25
        for car in cars:
            if abs(car.xy_m[0, 1] - ep.ego.xy_m[0, 1]) < 1.8:
                assert np.all(ego_front[:-1] < car.xy_m[:-1, 0] - 2.25)  # the ego never runs into it


def test_several_drivers_react_to_the_same_pedestrian(study: list[Episode]) -> None:
    ped_trials = [ep for ep in study if ep.pedestrians]
    n_reacting = [
        sum(ep.labels[k] in ("yield", "slow") for k in ep.labels if k.endswith("_response")) for ep in ped_trials
    ]
    assert np.mean(np.array(n_reacting) >= 2) > 0.3
    for ep in study:
        if not ep.pedestrians:
            assert all(ep.labels[f"{c.agent_id}_response"] == "none" for c in _cars(ep))


def test_the_lead_car_reacts_only_to_what_its_driver_can_see(study: list[Episode]) -> None:
    """Until the pedestrian could first be seen from the lead car's eye (past the static occluders;
    the other cars hide it further), the lead car drives as in the same trial without a pedestrian."""
    seeds = np.random.SeedSequence(SEED).spawn(CONFIG.n_trials)
    subjects = default_subjects()
    checked = 0
    for i, ep in enumerate(study):
        if not ep.pedestrians or checked >= 30:
            continue
        scene = scene_from_episode(ep)
        lead, ped = _cars(ep)[0], ep.pedestrians[0]
        eye = driver_eye_xy(lead.xy_m[:, 0], lead.xy_m[:, 1], 0.0, scene.driver_eye_offset_m)
        vis = disc_visible(eye, ped.xy_m, 0.3, scene.occluders()) & ped.present
        k_seen = int(np.argmax(vis)) if vis.any() else ep.n_steps
        twin = simulate_trial(CONFIG, subjects[i % 5], "none", np.random.default_rng(seeds[i]), i)
        n = min(k_seen + 1, twin.n_steps, ep.n_steps)
        assert np.array_equal(lead.speed_mps[:n], _cars(twin)[0].speed_mps[:n]), ep.episode_id
        checked += 1
    assert checked == 30


def test_traffic_is_deterministic() -> None:
    cfg = StudyConfig(n_trials=20, traffic=TrafficConfig(n_lead_cars=2, n_left_lane_cars=1))
    a, b = simulate_study(cfg, seed=3), simulate_study(cfg, seed=3)
    for ea, eb in zip(a, b, strict=True):
        assert ea.labels == eb.labels
        for ta, tb in zip(ea.others, eb.others, strict=True):
            assert np.array_equal(ta.xy_m, tb.xy_m) and np.array_equal(ta.speed_mps, tb.speed_mps)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"n_lead_cars": -1}, "n_lead_cars"),
        ({"n_left_lane_cars": 6}, "n_left_lane_cars"),
        ({"n_following_cars": 1.5}, "n_following_cars"),
        ({"headway_range_s": (2.0, 1.0)}, "headway_range_s"),
    ],
)
def test_invalid_traffic_raises(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        TrafficConfig(**kwargs)
