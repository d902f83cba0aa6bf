"""The per-frame scan is the plain formulation, to the bit: a sweep of every beam, classified cell by
cell through pasmap.geometry's transforms, on simulated frames and random scenes."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from pasmap.geometry import body_from_world_points, world_from_body_points
from pasmap.grid import GridGeometry
from pasmap.lidar import CellState, InverseSensorModel, Lidar, scan_cell_states, scan_cell_states_batch
from pasmap.pipeline import MappingConfig, driver_grid
from pasmap.raycast import cast_rays, segments_from_rectangles
from pasmap.sim import StudyConfig, simulate_study


def scan_reference(origin, geometry: GridGeometry, pose, segments, discs, lidar: Lidar, centers_world=None):
    """Every beam cast; a cell is free when the beam nearest its bearing ends beyond its centre."""
    origin = np.asarray(origin, dtype=float)
    if centers_world is None:
        centers_world = world_from_body_points(geometry.cell_centers_xy_m(), *pose)
    angles = -np.pi + lidar.angular_step_rad * np.arange(lidar.n_beams)
    ranges, hit = cast_rays(origin, angles, lidar.max_range_m, segments, discs)
    rel = centers_world - origin
    beam = np.rint((np.arctan2(rel[..., 1], rel[..., 0]) + np.pi) / lidar.angular_step_rad).astype(int) % lidar.n_beams
    states = np.full(geometry.shape, CellState.UNKNOWN, dtype=np.int8)
    states[np.hypot(rel[..., 0], rel[..., 1]) < ranges[beam]] = CellState.FREE
    ends = origin + ranges[hit, None] * np.stack([np.cos(angles[hit]), np.sin(angles[hit])], -1)
    ij, inside = geometry.ij_from_xy(body_from_world_points(ends, *pose))
    states[ij[inside, 0], ij[inside, 1]] = CellState.OCCUPIED
    return states


def test_simulated_frames_match_the_plain_sweep():
    config = MappingConfig()
    checked = 0
    for episode in simulate_study(StudyConfig(n_trials=5), seed=4):
        driver = episode.observed
        geometry = driver_grid(config.grid, driver.length_m)
        for step in range(0, episode.time_s.size, 9):
            pose = (float(driver.xy_m[step, 0]), float(driver.xy_m[step, 1]), float(driver.heading_rad[step]))
            rects = [r.corners_xy_m() for r in episode.static_obstacles] + [driver.footprint(step).corners_xy_m()]
            segments = segments_from_rectangles(np.array(rects))
            discs = np.array(
                [[p.xy_m[step, 0], p.xy_m[step, 1], p.width_m / 2] for p in episode.pedestrians if p.present[step]]
            ).reshape(-1, 3)
            centers = world_from_body_points(geometry.cell_centers_xy_m(), *pose)
            for origin in (episode.ego.xy_m[step], driver.xy_m[step] + [1.0, 3.5]):
                expected = scan_reference(origin, geometry, pose, segments, discs, config.lidar)
                np.testing.assert_array_equal(
                    scan_cell_states(origin, geometry, pose, segments, discs, config.lidar), expected
                )
                np.testing.assert_array_equal(
                    scan_cell_states(origin, geometry, pose, segments, discs, config.lidar, centers), expected
                )
                checked += 1
    assert checked > 50


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.sampled_from([8, 90, 360, 1440]))
def test_random_scenes_match_the_plain_sweep(seed, n_beams):
    rng = np.random.default_rng(seed)
    geometry = GridGeometry(
        (float(rng.uniform(-5, 5)), float(rng.uniform(-5, 5))),
        float(rng.uniform(0.3, 2)),
        (int(rng.integers(1, 12)), int(rng.integers(1, 12))),
    )
    pose = (float(rng.uniform(-10, 10)), float(rng.uniform(-10, 10)), float(rng.uniform(-np.pi, np.pi)))
    corners = rng.uniform(-15, 15, (int(rng.integers(0, 4)), 1, 2)) + rng.uniform(-2, 2, (1, 4, 2))
    segments = segments_from_rectangles(corners)
    discs = np.zeros((0, 3))
    if rng.random() < 0.5:
        discs = np.column_stack([rng.uniform(-15, 15, (2, 2)), rng.uniform(0.1, 1.0, 2)])
    origin = rng.uniform(-15, 15, 2)
    lidar = Lidar(n_beams=n_beams, max_range_m=float(rng.uniform(5, 50)))
    np.testing.assert_array_equal(
        scan_cell_states(origin, geometry, pose, segments, discs, lidar),
        scan_reference(origin, geometry, pose, segments, discs, lidar),
    )


def test_inverse_sensor_model_arrays_are_read_only_and_right():
    model = InverseSensorModel(0.8, 0.2, 0.5)
    assert model.probabilities.tolist() == [0.2, 0.8, 0.5]
    np.testing.assert_allclose(model.log_odds, np.log(model.probabilities / (1 - model.probabilities)))
    assert not model.probabilities.flags.writeable and not model.log_odds.flags.writeable
    assert model == InverseSensorModel(0.8, 0.2, 0.5) and hash(model) == hash(InverseSensorModel(0.8, 0.2, 0.5))


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**32 - 1), st.sampled_from([8, 90, 360, 1440]))
def test_batched_scans_match_the_plain_sweep_scan_by_scan(seed, n_beams):
    """Scans of different obstacle counts (NaN rows) in one call, each equal to the plain sweep."""
    rng = np.random.default_rng(seed)
    geometry = GridGeometry((float(rng.uniform(-5, 5)), float(rng.uniform(-5, 5))), 1.0, (7, 9))
    lidar = Lidar(n_beams=n_beams, max_range_m=float(rng.uniform(5, 50)))
    n_scans = int(rng.integers(1, 6))
    origins = rng.uniform(-15, 15, (n_scans, 2))
    poses = np.column_stack([rng.uniform(-10, 10, (n_scans, 2)), rng.uniform(-np.pi, np.pi, n_scans)])
    corners = rng.uniform(-15, 15, (n_scans, 3, 1, 2)) + rng.uniform(-2, 2, (n_scans, 3, 4, 2))
    segments = np.stack([segments_from_rectangles(c) for c in corners])
    discs = np.column_stack([rng.uniform(-15, 15, (2 * n_scans, 2)), rng.uniform(0.1, 1.0, 2 * n_scans)])
    discs = discs.reshape(n_scans, 2, 3)
    segments[rng.random(segments.shape[:2]) < 0.3] = np.nan  # absent obstacles
    discs[rng.random(discs.shape[:2]) < 0.4] = np.nan
    centers = np.stack([world_from_body_points(geometry.cell_centers_xy_m(), *p) for p in poses])
    expected = [
        scan_reference(o, geometry, tuple(p), s[np.isfinite(s).all(axis=(1, 2))], d[np.isfinite(d).all(axis=1)], lidar)
        for o, p, s, d in zip(origins, poses, segments, discs, strict=True)
    ]
    for given_centers in (None, centers):
        got = scan_cell_states_batch(origins, geometry, poses, segments, discs, lidar, given_centers)
        np.testing.assert_array_equal(got, np.stack(expected))
