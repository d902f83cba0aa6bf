"""Ray casting and the standard grid against closed forms and a plain stepping reference."""

from __future__ import annotations

import numpy as np
import pytest

from pasmap.geometry import Rectangle
from pasmap.grid import GridGeometry
from pasmap.lidar import CellState, InverseSensorModel, Lidar, scan_cell_states, standard_grid
from pasmap.raycast import cast_rays, ray_step_reference

NO_DISCS = np.zeros((0, 3))


def test_wall_at_known_range():
    wall = Rectangle(5.3 + 0.5, 0.0, 1.0, 40.0)  # face at x = 5.3
    angles = np.linspace(-0.9, 0.9, 41)
    ranges, hit = cast_rays([0.0, 0.0], angles, 50.0, wall.segments_xy_m(), NO_DISCS)
    assert hit.all()
    np.testing.assert_allclose(ranges, 5.3 / np.cos(angles), rtol=1e-12)


def test_disc_closed_form_and_miss():
    ranges, hit = cast_rays([0.0, 0.0], [0.0, np.pi / 2, np.pi], 30.0, np.zeros((0, 2, 2)), [[10.0, 0.0, 0.5]])
    assert hit.tolist() == [True, False, False]
    assert ranges[0] == pytest.approx(9.5)
    assert ranges[1] == 30.0
    # A ray tangent-ish at offset 0.3 from the centre: range = 10 - sqrt(0.25 - 0.09).
    angle = np.arcsin(0.3 / 10.0)
    r, _ = cast_rays([0.0, 0.0], [angle], 30.0, np.zeros((0, 2, 2)), [[10.0, 0.0, 0.5]])
    expected = 10.0 * np.cos(angle) - np.sqrt(0.25 - 0.09)
    assert r[0] == pytest.approx(expected, abs=1e-9)


def test_beyond_max_range_is_a_miss():
    wall = Rectangle(60.5, 0.0, 1.0, 10.0)
    ranges, hit = cast_rays([0.0, 0.0], [0.0], 50.0, wall.segments_xy_m(), NO_DISCS)
    assert not hit[0] and ranges[0] == 50.0


def test_matches_stepping_reference():
    rng = np.random.default_rng(1)
    rects = [Rectangle(8, -2, 4.5, 1.8, 0.2), Rectangle(15, 4, 4.0, 1.5, -0.4)]
    discs = np.array([[12.0, 1.0, 0.3], [20.0, -3.0, 0.3]])
    angles = rng.uniform(-np.pi, np.pi, 60)
    segs = np.concatenate([r.segments_xy_m() for r in rects])
    fast, fast_hit = cast_rays([0.0, 0.0], angles, 30.0, segs, discs)
    slow, slow_hit = ray_step_reference(
        [0.0, 0.0], angles, 30.0, np.array([r.corners_xy_m() for r in rects]), discs, step_m=0.01
    )
    np.testing.assert_array_equal(fast_hit, slow_hit)
    np.testing.assert_allclose(fast[fast_hit], slow[fast_hit], atol=0.011)


def test_standard_grid_wall_free_occupied_unknown():
    grid = GridGeometry((0.0, -5.0), 1.0, (10, 10))
    wall = Rectangle(5.3 + 0.5, 0.0, 1.0, 40.0)
    states = scan_cell_states([0.0, 0.3], grid, (0.0, 0.0, 0.0), wall.segments_xy_m(), NO_DISCS, Lidar())
    # Columns 0-4 (x < 5) are seen free, column 5 holds the wall face, columns 6+ are unknown.
    assert (states[:, :5] == CellState.FREE).all()
    assert (states[:, 5] == CellState.OCCUPIED).all()
    assert (states[:, 6:] == CellState.UNKNOWN).all()
    prob = standard_grid(states, InverseSensorModel())
    assert prob[0, 0] == 0.1 and prob[0, 5] == 0.9 and prob[0, 9] == 0.5


def test_beyond_range_cells_unknown_and_window_equals_full_sweep():
    grid = GridGeometry((0.0, -5.0), 1.0, (10, 60))
    ped = np.array([[20.5, 0.5, 0.3]])
    lidar = Lidar(n_beams=720, max_range_m=40.0)
    states = scan_cell_states([-5.0, 0.0], grid, (0.0, 0.0, 0.0), np.zeros((0, 2, 2)), ped, lidar)
    assert (states[:, 50:] == CellState.UNKNOWN).all()  # more than 40 m from the sensor
    assert states[5, 20] == CellState.OCCUPIED
    assert states[5, 25] == CellState.UNKNOWN  # in the pedestrian's shadow


def test_beam_window_equals_full_sweep(monkeypatch):
    import pasmap.lidar as lidar_module

    rng = np.random.default_rng(2)
    lidar = Lidar()
    for _ in range(20):
        heading = rng.uniform(-np.pi, np.pi)
        grid = GridGeometry.ahead_of_vehicle(30.0, 10.0, 1.0, 2.25)
        pose = (rng.uniform(-5, 5), rng.uniform(-5, 5), heading)
        origin = np.array(pose[:2]) - 10 * np.array([np.cos(heading), np.sin(heading)]) + rng.normal(0, 2, 2)
        car = Rectangle(pose[0], pose[1], 4.5, 1.8, heading)
        peds = np.column_stack([rng.uniform(-20, 20, (3, 2)) + pose[:2], np.full(3, 0.3)])
        args = (origin, grid, pose, car.segments_xy_m(), peds, lidar)
        windowed = scan_cell_states(*args)
        with monkeypatch.context() as m:
            m.setattr(lidar_module, "_beam_window", lambda o, c, lid: np.arange(lid.n_beams))
            full = scan_cell_states(*args)
        np.testing.assert_array_equal(windowed, full)


def test_invalid_parameters():
    with pytest.raises(ValueError):
        InverseSensorModel(p_occupied=1.2)
    with pytest.raises(ValueError):
        InverseSensorModel(p_free=0.6)
    with pytest.raises(ValueError):
        Lidar(n_beams=0)
