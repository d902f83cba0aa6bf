"""Behaviour of the simulated drivers and pedestrians: visibility, yielding, no collisions."""

from __future__ import annotations

import dataclasses
from collections import Counter

import numpy as np
import pytest

from pasmap.sim import (
    SceneConfig,
    StudyConfig,
    default_subjects,
    scene_from_episode,
    simulate_study,
    simulate_trial,
)
from pasmap.sim.driver import DriverAgent, draw_driver_plan
from pasmap.sim.world import disc_visible, driver_eye_xy, rectangle_disc_overlap
from pasmap.trajectory import Episode

CONFIG = StudyConfig()
SCENE = SceneConfig()
DT = CONFIG.dt_s
SEED = 0


def _kerb_y(ep: Episode) -> float:
    """Where pedestrians stand at the kerb in this trial's street."""
    return scene_from_episode(ep).right_kerb_y_m - 0.3 - 0.1


@pytest.fixture(scope="module")
def study() -> list[Episode]:
    return simulate_study(CONFIG, seed=SEED)


def _visible(ep: Episode) -> np.ndarray:
    ped = ep.others[0]
    eye = driver_eye_xy(ep.observed.xy_m[:, 0], ep.observed.xy_m[:, 1], 0.0, SCENE.driver_eye_offset_m)
    return disc_visible(eye, ped.xy_m, 0.3, ep.static_obstacles) & ped.present


def _ped_trials(study: list[Episode], behaviour: str | None = None) -> list[Episode]:
    return [ep for ep in study if ep.others and (behaviour is None or ep.labels["pedestrian"] == behaviour)]


def test_pedestrian_hidden_behind_the_bus_stop_at_appearance(study: list[Episode]) -> None:
    for ep in _ped_trials(study):
        ped = ep.others[0]
        assert ped.present.any()
        k = int(np.argmax(ped.present))
        assert ped.present[k:].all()  # present from appearance to the end
        assert not _visible(ep)[k], ep.episode_id
        scene = scene_from_episode(ep)
        assert ped.xy_m[k, 1] < scene.right_kerb_y_m - 1.0  # starts on the sidewalk
        assert ped.xy_m[k, 0] < scene.crosswalk_near_x_m + 2.5


def test_pedestrian_appears_while_the_driver_is_2_to_6_s_away(study: list[Episode]) -> None:
    for ep in _ped_trials(study):
        k = int(np.argmax(ep.others[0].present))
        front = ep.observed.xy_m[k, 0] + 2.25
        tta = (scene_from_episode(ep).crosswalk_near_x_m - front) / ep.observed.speed_mps[0]
        assert 1.7 < tta < 6.3 or k == 0


def test_standing_pedestrian_at_the_kerb_is_visible(study: list[Episode]) -> None:
    n_checked = 0
    for ep in _ped_trials(study, "stand"):
        ped = ep.others[0]
        kerb_y = _kerb_y(ep)
        at_kerb = ped.present & (np.abs(ped.xy_m[:, 1] - kerb_y) < 1e-9) & (ped.speed_mps == 0)
        ahead = ep.observed.xy_m[:, 0] + 2.25 < ped.xy_m[:, 0]
        mask = at_kerb & ahead
        n_checked += int(mask.sum())
        assert _visible(ep)[mask].all(), ep.episode_id
        assert np.all(ped.xy_m[:, 1] <= kerb_y + 1e-9)  # never steps into the road
    assert n_checked > 1000


def test_no_collisions_between_the_car_and_the_pedestrian(study: list[Episode]) -> None:
    n_yield = 0
    for ep in _ped_trials(study):
        ped = ep.others[0]
        hit = rectangle_disc_overlap(ep.observed.xy_m, ep.observed.heading_rad, 4.5, 1.8, ped.xy_m, 0.3)
        assert not (hit & ped.present).any(), ep.episode_id
        n_yield += ep.labels["driver_response"] == "yield"
    assert n_yield > 150


def test_pedestrian_never_walks_through_the_bus_stop(study: list[Episode]) -> None:
    for ep in _ped_trials(study):
        ped = ep.others[0]
        bus = scene_from_episode(ep).bus_stop()
        hit = rectangle_disc_overlap(
            np.array([bus.center_x_m, bus.center_y_m]),
            0.0,
            bus.length_m,
            bus.width_m,
            ped.xy_m,
            0.3,
        )
        assert not (hit & ped.present).any()


def test_pedestrian_kinematics(study: list[Episode]) -> None:
    lo, hi = CONFIG.pedestrian.walk_speed_range_mps
    for ep in _ped_trials(study):
        ped = ep.others[0]
        p = ped.present
        assert ped.speed_mps.max() <= hi + 1e-9
        both = p[1:] & p[:-1]
        step = np.linalg.norm(np.diff(ped.xy_m, axis=0), axis=1)
        bound = np.maximum(ped.speed_mps[1:], ped.speed_mps[:-1]) * DT + 1e-9
        assert np.all(step[both] <= bound[both])
        # Once in the road the pedestrian keeps walking across (+y) until the trial ends.
        scene = scene_from_episode(ep)
        in_road = p & (ped.xy_m[:, 1] > scene.right_kerb_y_m)
        if in_road.any():
            k = int(np.argmax(in_road))
            assert np.all(np.diff(ped.xy_m[k:, 1]) > 0)
            assert np.all(np.abs(ped.heading_rad[k:] - np.pi / 2) < 1e-12)
            assert scene.crosswalk_near_x_m < ped.xy_m[k, 0] < scene.crosswalk_far_x_m


def test_pedestrian_walks_off_the_far_side(study: list[Episode]) -> None:
    """A slow-moving trial: the crossing pedestrian reaches y > 3.5 and keeps going."""
    cfg = StudyConfig()
    subject = default_subjects()[0]
    far_side = 0
    for i in range(40):
        ep = simulate_trial(cfg, subject, "cross", np.random.default_rng(i), i)
        y = ep.others[0].xy_m[:, 1]
        if y[-1] > scene_from_episode(ep).left_edge_y_m:
            far_side += 1
            assert y[-1] == y.max()
    crossed = [
        ep for ep in _ped_trials(study, "cross") if ep.others[0].xy_m[-1, 1] > scene_from_episode(ep).left_edge_y_m
    ]
    assert far_side + len(crossed) > 0


def test_yielding_drivers_keep_out_of_the_pedestrians_path(study: list[Episode]) -> None:
    """Whenever a pedestrian is in the car's lane ahead of it, the car stays clear and yields."""
    n_cases = 0
    for ep in _ped_trials(study):
        scene = scene_from_episode(ep)
        lane_top = scene.right_lane_center_y_m + scene.lane_width_m / 2
        ped = ep.others[0]
        front = ep.observed.xy_m[:, 0] + 2.25
        in_lane = ped.present & (ped.xy_m[:, 1] > scene.right_kerb_y_m - 0.3) & (ped.xy_m[:, 1] < lane_top + 0.3)
        ahead = in_lane & (front < ped.xy_m[:, 0])
        if ahead.any():
            n_cases += 1
            assert (ped.xy_m[ahead, 0] - 0.3 - front[ahead]).min() > 1.0
            # ... and the driver yields, unless the trial ended before they could have seen it.
            if (ep.n_steps - int(np.argmax(ahead))) * DT > 1.5:
                assert ep.labels["driver_response"] == "yield", ep.episode_id
    assert n_cases > 100


def test_yielding_driver_stops_before_the_crosswalk() -> None:
    """Hand-made: a pedestrian standing in the lane at the crosswalk, seen from the start."""
    cfg = StudyConfig()
    for subject in default_subjects():
        plan = draw_driver_plan(cfg, subject, np.random.default_rng(subject.subject_id))
        # Without crosswalk caution (its slower approach may not come to rest within a trial).
        plan = dataclasses.replace(plan, caution_factor=1.0)
        driver = DriverAgent(subject, plan, cfg)
        x, v, a = 58.0 - 25.0 - 2.25, plan.initial_speed_mps, 0.0
        for k in range(cfg.n_max_steps - 1):
            a = driver.acceleration(k, x, v, a, (60.0, -1.75, 0.0))
            assert -subject.emergency_decel_mps2 - 1e-9 <= a <= cfg.accel_bound_mps2
            x, v = x + v * DT + 0.5 * a * DT * DT, max(0.0, v + a * DT)
        assert driver.response == "yield"
        assert v < 0.05
        assert 58.0 - 3.0 < x + 2.25 < 58.0  # stopped short of the crosswalk's near edge


def test_late_sighting_forces_hard_but_bounded_braking() -> None:
    cfg = StudyConfig()
    subject = default_subjects()[1]
    plan = draw_driver_plan(cfg, subject, np.random.default_rng(0))
    driver = DriverAgent(subject, plan, cfg)
    x, v, a = 58.0 - 6.0 - 2.25, 6.0, 0.0
    decel = []
    for k in range(200):
        a = driver.acceleration(k, x, v, a, (60.0, -2.5, 1.3))
        decel.append(-a)
        x, v = x + v * DT + 0.5 * a * DT * DT, max(0.0, v + a * DT)
    assert max(decel) > 5.0  # firm-to-emergency
    assert max(decel) <= subject.emergency_decel_mps2 + 1e-9
    assert v < 0.05 and x + 2.25 < 60.0 - 0.3


def test_driver_reacts_only_to_what_it_sees(study: list[Episode]) -> None:
    """Until the pedestrian is first visible, the car drives exactly as in the same trial without one."""
    seeds = np.random.SeedSequence(SEED).spawn(CONFIG.n_trials)
    checked = 0
    for i, ep in enumerate(study):
        if not ep.others or checked >= 60:
            continue
        vis = _visible(ep)
        k_seen = int(np.argmax(vis)) if vis.any() else ep.n_steps
        twin = simulate_trial(CONFIG, default_subjects()[i % 5], "none", np.random.default_rng(seeds[i]), i)
        n = min(k_seen + 1, twin.n_steps, ep.n_steps)
        assert np.array_equal(ep.observed.speed_mps[:n], twin.observed.speed_mps[:n])
        checked += 1
        if ep.labels["driver_response"] == "none":
            looked_away = np.zeros(ep.n_steps, dtype=bool)
            if ep.labels["driver_distraction_s"] != "none":
                t0, t1 = (float(t) for t in ep.labels["driver_distraction_s"].split("-"))
                looked_away = (ep.time_s >= t0 - 1e-9) & (ep.time_s < t1 - 1e-9)
            assert not (vis & ~looked_away)[: ep.n_steps - int(2.0 / DT)].any()
        else:
            assert vis.any()


def test_wait_pedestrians_go_only_when_the_car_slows_or_has_passed(study: list[Episode]) -> None:
    n = 0
    for ep in _ped_trials(study, "wait"):
        ped = ep.others[0]
        off = ped.present & (ped.xy_m[:, 1] > _kerb_y(ep) + 1e-9)
        if not off.any():
            continue
        k = int(np.argmax(off)) - 1
        v = ep.observed.speed_mps
        front, rear = ep.observed.xy_m[k, 0] + 2.25, ep.observed.xy_m[k, 0] - 2.25
        line = ped.xy_m[k, 0] - 0.6
        passed = rear > ped.xy_m[k, 0] + 0.6 - 1e-9
        slowed = v[k] < 0.7 * v[: k + 1].max() + 0.1
        far = v[k] > 0 and (line - front) / v[k] > 3.9
        assert passed or slowed or far, ep.episode_id
        n += 1
    assert n > 50


def test_bold_crossers_leave_the_car_at_least_1_5_s(study: list[Episode]) -> None:
    for ep in _ped_trials(study, "cross"):
        ped = ep.others[0]
        off = ped.present & (ped.xy_m[:, 1] > _kerb_y(ep) + 1e-9)
        if not off.any():
            continue
        k = int(np.argmax(off))
        front, v = ep.observed.xy_m[k, 0] + 2.25, ep.observed.speed_mps[k]
        line = ped.xy_m[k, 0] - 0.6
        if front < line and v > 0.3:
            assert (line - front) / v > 1.5, ep.episode_id


def test_subjects_differ_in_how_readily_they_yield(study: list[Episode]) -> None:
    rates = {}
    for k in range(5):
        seen = [
            ep.labels["driver_response"]
            for ep in study
            if ep.group == f"subject_{k}" and ep.labels["driver_response"] != "none"
        ]
        rates[k] = Counter(seen)
        rates[k] = {r: c / len(seen) for r, c in rates[k].items()}
    assert rates[0]["yield"] > rates[1]["yield"] + 0.15  # cautious vs assertive
    assert rates[1].get("speed_up", 0) > max(rates[k].get("speed_up", 0) for k in (0, 2, 3, 4))
    yield_rates = [rates[k]["yield"] for k in range(5)]
    assert min(yield_rates) > 0.15 and max(yield_rates) < 0.9  # Fitzpatrick et al.: ~20 % to >70 %
