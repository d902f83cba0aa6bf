"""The mapper's in-place and culled paths against the formulas written out, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from pasmap.geometry import wrap_angle
from pasmap.grid import GridGeometry
from pasmap.lidar import CellState, Lidar
from pasmap.online.frames import TrackedAgent
from pasmap.online.standard import beam_ends, cell_states_from_ranges
from pasmap.online.tracks import TrackBuffer
from pasmap.raycast import first_hit_distances, segments_from_rectangles, sweep_segment_distances
from pasmap.trajectory import AgentKind, Crosswalk


def _written_out(ranges, origin, heading, lidar, geometry, pose, cx, cy, relative):
    """The standard grid's rule as plain array expressions (tiled table, bearing, rounding, ends)."""
    n, step = lidar.n_beams, 2.0 * np.pi / lidar.n_beams
    hit = ranges <= lidar.max_range_m
    free_len = np.where(hit, ranges, float(lidar.max_range_m))
    table = np.tile(free_len * free_len, 3)
    dx = cx if relative else cx - origin[0]
    dy = cy if relative else cy - origin[1]
    bearing = np.arctan2(dy, dx) - float(wrap_angle(heading))
    beam = np.rint((bearing + np.pi) / step).astype(np.intp) + n
    states = np.where(dx * dx + dy * dy < table[beam], np.int8(CellState.FREE), np.int8(CellState.UNKNOWN))
    angles = lidar.angles_rad()
    ca, sa = np.cos(angles)[hit], np.sin(angles)[hit]
    ch, sh = np.cos(heading), np.sin(heading)
    ex = origin[0] + ranges[hit] * (ch * ca - sh * sa) - pose[0]
    ey = origin[1] + ranges[hit] * (sh * ca + ch * sa) - pose[1]
    if pose[2] != 0.0:
        c, s = np.cos(pose[2]), np.sin(pose[2])
        ex, ey = c * ex + s * ey, -s * ex + c * ey
    col = np.floor((ex - geometry.origin_xy_m[0]) / geometry.resolution_m)
    row = np.floor((ey - geometry.origin_xy_m[1]) / geometry.resolution_m)
    inside = (row >= 0) & (row < geometry.shape[0]) & (col >= 0) & (col < geometry.shape[1])
    states[row[inside].astype(np.int64), col[inside].astype(np.int64)] = CellState.OCCUPIED
    return states


@pytest.mark.parametrize("heading", [0.0, 0.7, -2.9, np.pi - 1e-9, -np.pi])
def test_world_grid_states_equal_the_rule_written_out(heading):
    rng = np.random.default_rng(5)
    lidar = Lidar()
    for _ in range(5):
        ranges = rng.uniform(0.5, 60.0, lidar.n_beams)  # some beyond the range: no return
        ranges[rng.random(lidar.n_beams) < 0.2] = np.inf
        ego = rng.uniform(-300.0, 300.0, 2)
        res, n = 1.0, 80
        origin_ij = (int(np.floor(ego[0] / res)) - n // 2, int(np.floor(ego[1] / res)) - n // 2)
        geometry = GridGeometry((origin_ij[0] * res, origin_ij[1] * res), res, (n, n))
        lattice = (np.arange(n) + 0.5) * res
        xs = (geometry.origin_xy_m[0] - ego[0] + lattice)[None, :].astype(np.float32)
        ys = (geometry.origin_xy_m[1] - ego[1] + lattice)[:, None].astype(np.float32)
        sweep = beam_ends(ranges, ego, heading, lidar)
        got = cell_states_from_ranges(sweep, lidar, geometry, (0.0, 0.0, 0.0), xs, ys, relative=True)
        want = _written_out(ranges, ego, heading, lidar, geometry, (0.0, 0.0, 0.0), xs, ys, True)
        assert got.dtype == np.int8
        np.testing.assert_array_equal(got, want)
        assert (got == CellState.FREE).any() and (got == CellState.OCCUPIED).any()


@pytest.mark.parametrize("aligned", [False, True])
def test_posed_float64_grid_states_equal_the_rule_written_out(aligned):
    """A grid posed anywhere, and one posed at heading 0 away from the origin (its return cells
    found without a rotation)."""
    rng = np.random.default_rng(7 if aligned else 6)
    lidar = Lidar(n_beams=720, max_range_m=40.0)
    geometry = GridGeometry((-5.0, -10.0), 0.5, (40, 60))
    centres = geometry.cell_centers_xy_m()
    for _ in range(5):
        ranges = rng.uniform(0.5, 45.0, lidar.n_beams)
        origin, heading = rng.uniform(-20.0, 20.0, 2), float(rng.uniform(-np.pi, np.pi))
        x, y = float(rng.uniform(-15, 15)), float(rng.uniform(-15, 15))
        pose = (x, y, 0.0 if aligned else float(rng.uniform(-np.pi, np.pi)))
        if aligned:
            cx, cy = pose[0] + centres[..., 0], pose[1] + centres[..., 1]
        else:
            c, s = np.cos(pose[2]), np.sin(pose[2])
            cx = pose[0] + c * centres[..., 0] - s * centres[..., 1]
            cy = pose[1] + s * centres[..., 0] + c * centres[..., 1]
        sweep = beam_ends(ranges, origin, heading, lidar)
        got = cell_states_from_ranges(sweep, lidar, geometry, pose, cx, cy)
        want = _written_out(ranges, origin, heading, lidar, geometry, pose, cx, cy, False)
        np.testing.assert_array_equal(got, want)
        if aligned:
            assert (got == CellState.OCCUPIED).any()


def test_sweep_without_culling_equals_the_brute_force_ray_cast():
    rng = np.random.default_rng(2)
    angles = -np.pi + 2 * np.pi / 1440 * np.arange(1440)
    for _ in range(10):
        centres = rng.uniform(-30.0, 30.0, (6, 2))
        corners = centres[:, None, :] + np.array([[2.0, 1.0], [-2.0, 1.0], [-2.0, -1.0], [2.0, -1.0]])
        segments = segments_from_rectangles(corners)
        origin = rng.uniform(-30.0, 30.0, 2)
        brute = first_hit_distances(origin, np.cos(angles), np.sin(angles), segments, np.zeros((0, 3)))
        got = sweep_segment_distances(origin, 1440, segments, front_faces_of_ccw_polygons=False)
        np.testing.assert_array_equal(got, brute)
        assert np.isfinite(got).any()


def _agent(t, x, v=None):
    return TrackedAgent("car", AgentKind.VEHICLE, x, 0.0, 0.0, speed_mps=v)


def test_track_buffer_copy_has_every_field_and_is_independent():
    crosswalk = Crosswalk((20.0, 0.0), np.pi / 2, 3.0)
    from pasmap.actionlets import WindowSpec

    spec = WindowSpec()
    a, b = TrackBuffer(24), TrackBuffer(24)
    for k in range(30):
        a.append(k / 30.0, _agent(k / 30.0, k * 0.2), max_gap_s=0.25)
        b.append(k / 30.0, _agent(k / 30.0, k * 0.2), max_gap_s=0.25)
    clone = a.copy()
    assert sorted(vars(clone)) == sorted(vars(a))
    for k in range(30, 45):  # only the clone moves on; the original must not
        clone.append(k / 30.0, _agent(k / 30.0, k * 0.2 + 0.01 * k), max_gap_s=0.25)
    np.testing.assert_array_equal(a.features(spec, crosswalk), b.features(spec, crosswalk))
    for k in range(30, 45):
        a.append(k / 30.0, _agent(k / 30.0, k * 0.2 + 0.01 * k), max_gap_s=0.25)
    np.testing.assert_array_equal(a.features(spec, crosswalk), clone.features(spec, crosswalk))
    assert not np.array_equal(a.features(spec, crosswalk), b.features(spec, crosswalk))
