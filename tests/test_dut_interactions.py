"""DUT episodes: t = 0 / T rules, the virtual ego, and the driver-frame grid against hand-computed poses."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pasmap.datasets.dut import REAL_LEFT_SIGN, DutClip, DutTrack, infer_dut_crosswalk, load_dut
from pasmap.datasets.dut_interactions import (
    DutInteractionConfig,
    find_observed_drivers,
    interactions_from_dut,
    virtual_ego_track,
)
from pasmap.experiments.dut.prepare import tracked_mask
from pasmap.pipeline import GridSpec, MappingConfig, map_episode
from pasmap.trajectory import AgentKind, Crosswalk, Track

FPS = 23.98
CROSSWALK = Crosswalk(center_xy_m=(30.0, 18.0), line_heading_rad=0.0, width_m=4.0)  # band y = 16-20


def _vehicle(track_id: int, xy: np.ndarray, heading: np.ndarray, first_frame: int = 1) -> DutTrack:
    n = xy.shape[0]
    frames = np.arange(first_frame, first_frame + n)
    speed = np.r_[np.hypot(*np.diff(xy, axis=0).T) * FPS, 0.0]
    speed[-1] = speed[-2]
    return DutTrack(track_id, AgentKind.VEHICLE, frames, xy, heading, speed)


def _clip(vehicles: list[DutTrack], pedestrians: list[DutTrack] = ()) -> DutClip:
    return DutClip("intersection_90", FPS, 28.0, (280.0, 0.0), (1400.0, 1120.0), tuple(vehicles), tuple(pedestrians))


def _southbound(n: int = 120, speed_mps: float = 3.0, y0: float = 8.0) -> DutTrack:
    y = y0 + speed_mps * np.arange(n) / FPS
    return _vehicle(0, np.column_stack([np.full(n, 30.0), y]), np.full(n, np.pi / 2))


def test_t0_and_end_at_far_edge() -> None:
    car = _southbound()
    (found,) = find_observed_drivers(_clip([car]), CROSSWALK)
    assert found.t0_index == 12  # 0.5 s at 23.98 fps: 12 frames of history
    y = car.xy_m[:, 1]
    assert y[found.crossing_index] >= 18.0 > y[found.crossing_index - 1]
    assert y[found.end_index] > 20.0 >= y[found.end_index - 1]


def test_turn_after_centre_line_ends_episode_and_parked_cars_are_not_drivers() -> None:
    n = 120
    car = _southbound(n)
    heading = car.heading_rad.copy()
    crossing = int(np.argmax(car.xy_m[:, 1] >= 18.0))
    heading[crossing + 5 :] = np.pi / 2 + np.radians(60)  # turns hard right after the centre line
    turning = DutTrack(0, AgentKind.VEHICLE, car.frame, car.xy_m, heading, car.speed_mps)
    parked = _vehicle(1, np.tile([[38.0, 15.0]], (n, 1)), np.zeros(n))
    parked = DutTrack(1, AgentKind.VEHICLE, parked.frame, parked.xy_m, parked.heading_rad, np.full(n, 0.01))
    found = find_observed_drivers(_clip([turning, parked]), CROSSWALK)
    assert len(found) == 1 and found[0].end_index == crossing + 5
    # starting inside the band or never crossing: no interaction
    assert find_observed_drivers(_clip([_southbound(y0=17.0)]), CROSSWALK) == []
    assert find_observed_drivers(_clip([_southbound(n=40)]), CROSSWALK) == []


def test_virtual_ego_on_straight_and_bent_paths() -> None:
    n = 50
    x = 2.0 * np.arange(n) / FPS
    car = Track(
        "car",
        AgentKind.VEHICLE,
        np.column_stack([x, np.zeros(n)]),
        np.zeros(n),
        np.full(n, 2.0),
        np.ones(n, bool),
        4.5,
        1.8,
    )
    ego = virtual_ego_track(car, behind_m=10.0)
    assert np.allclose(ego.xy_m[:, 0], x - 10.0) and np.allclose(ego.xy_m[:, 1], 0.0)
    assert np.allclose(ego.heading_rad, 0.0)
    left = virtual_ego_track(car, behind_m=3.0, left_m=3.5)
    assert np.allclose(left.xy_m[:, 1], REAL_LEFT_SIGN * 3.5) and np.allclose(left.xy_m[:, 0], x - 3.0)
    # an L-shaped path: 10 m along +x, then 5 m along +y; 5 m behind the end is the corner
    path = np.r_[
        np.column_stack([np.linspace(0, 10, 101), np.zeros(101)]),
        np.column_stack([np.full(50, 10.0), np.linspace(0.1, 5.0, 50)]),
    ]
    heading = np.r_[np.zeros(101), np.full(50, np.pi / 2)]
    bent = Track("car", AgentKind.VEHICLE, path, heading, np.ones(151), np.ones(151, bool), 4.5, 1.8)
    ego = virtual_ego_track(bent, behind_m=5.0)
    assert ego.xy_m[-1] == pytest.approx([10.0, 0.0], abs=1e-9)
    assert ego.xy_m[60] == pytest.approx([1.0, 0.0], abs=1e-9)  # the car at x = 6 m
    assert ego.heading_rad[60] == pytest.approx(0.0)


def test_driver_frame_grid_against_hand_computed_poses() -> None:
    n = 30
    car = _southbound(n=n)  # heading +pi/2 in the (y-down) data frame
    ped_xy = np.tile([29.5, 0.0], (n, 1))
    ped_xy[:, 1] = car.xy_m[:, 1] + 2.25 + 3.5  # body (5.75, 0.5): 3.5 m past the bumper, 0.5 m to body-left
    ped = DutTrack(0, AgentKind.PEDESTRIAN, car.frame, ped_xy, np.zeros(n), np.full(n, 1.0))
    clip = _clip([car], [ped])
    config = DutInteractionConfig(ego_behind_m=10.0)
    cw = Crosswalk(center_xy_m=(30.0, 9.5), line_heading_rad=0.0, width_m=1.0)
    (episode,) = interactions_from_dut([clip], cw, config)
    frames = map_episode(episode, MappingConfig(grid=GridSpec(20.0, 10.0, 1.0), pedestrian_truth_radius_m=0.2))
    assert frames.geometry.shape == (20, 20)
    step = 3
    x, y, h = frames.driver_pose[step]
    assert (x, h) == pytest.approx((30.0, np.pi / 2))
    centres = frames.cell_centers_world_xy_m(step)
    # cell (0, 0): body (2.25 + 0.5, -10 + 0.5) -> world (x + 9.5, y + 2.75) for a heading of +pi/2
    assert centres[0, 0] == pytest.approx([x + 9.5, y + 2.75])
    # cell (19, 19): body (2.25 + 19.5, 9.5) -> world (x - 9.5, y + 21.75)
    assert centres[19, 19] == pytest.approx([x - 9.5, y + 21.75])
    truth = frames.truth[step]
    assert truth[10, 3] and truth.sum() == 1
    # the ego 10 m behind along the path, heading the same way
    assert episode.ego.xy_m[step] == pytest.approx([30.0, y - 10.0])
    # tracked area: the crop is x 10-60 m, y 0-40 m; at step 3 the far column lies at y + 21.75 = 30.1 m
    assert y + 21.75 == pytest.approx(8.0 + 9.0 / FPS + 21.75)
    assert tracked_mask(frames, clip, margin_m=1.0)[step].all()
    shrunk = tracked_mask(frames, clip, margin_m=10.0)[step]  # y <= 30 m now
    assert not shrunk[:, 19].any() and shrunk[:, :19].all()


def test_others_present_masks_and_ego_overlap() -> None:
    car = _southbound()
    follower = _vehicle(1, car.xy_m - [0.0, 10.0], car.heading_rad, first_frame=1)  # exactly where the ego goes
    late = _vehicle(2, car.xy_m[:40] + [3.0, 0.0], car.heading_rad[:40], first_frame=60)
    (episode,) = interactions_from_dut([_clip([car, follower, late])], CROSSWALK)
    ids = {t.agent_id: t for t in episode.others}
    assert "veh1" not in ids  # the virtual ego replaces the real car it sits in
    veh2 = ids["veh2"]
    frames = np.arange(1, episode.n_steps + 1)
    assert np.array_equal(veh2.present, (frames >= 60) & (frames < 100))
    assert episode.labels["t0_step"] == "12" and episode.group == "intersection_90"
    assert np.all(np.isfinite(veh2.xy_m))


@pytest.mark.realdata
def test_shared_zip_interactions_match_protocol(dut_zip_version: Path) -> None:
    """On the DUT version with sha256 ``conftest.DUT_ZIP_SHA256``, the default rules find 18 interactions."""
    clips = load_dut(dut_zip_version, scene="intersection")
    episodes = interactions_from_dut(clips, infer_dut_crosswalk(clips).crosswalk)
    assert len(episodes) == 18  # a fact of this data version and these rules (PROTOCOLS.md: about 18)
    assert 2800 < sum(e.n_steps for e in episodes) < 3800  # about 3,300 vehicle-frames
    assert {e.labels["session"] for e in episodes} >= {"intersection_parked", "intersection_01"}
    parked = [t for e in episodes for t in e.others if t.kind == AgentKind.VEHICLE and t.speed_mps.max() < 0.3]
    assert parked
