"""Online building blocks against hand-made truths: standard grid, resampling, fusion rules, tracks."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from pasmap.actionlets import WindowSpec, acceleration_mps2, window_features
from pasmap.grid import GridGeometry
from pasmap.lidar import CellState, Lidar
from pasmap.online.frames import TrackedAgent
from pasmap.online.fusion_rules import (
    dempster_combine,
    dempster_shafer,
    log_odds_sum,
    masses_from_evidence,
    masses_from_probability,
    pignistic_probability,
)
from pasmap.online.resample import resample_into_world
from pasmap.online.standard import beam_ends, cell_states_from_ranges
from pasmap.online.tracks import TrackBuffer
from pasmap.trajectory import AgentKind, Crosswalk


def _states(ranges, heading=0.0, lidar=None, geometry=None):
    lidar = lidar or Lidar(n_beams=360, max_range_m=20.0)
    geometry = geometry or GridGeometry((-10.0, -10.0), 1.0, (20, 20))
    sweep = beam_ends(np.asarray(ranges, dtype=float), np.zeros(2), heading, lidar)
    centres = geometry.cell_centers_xy_m()
    return cell_states_from_ranges(sweep, lidar, geometry, (0.0, 0.0, 0.0), centres[..., 0], centres[..., 1])


def test_wall_at_5_m_free_before_occupied_at_unknown_beyond():
    lidar = Lidar(n_beams=360, max_range_m=20.0)
    angles = lidar.angles_rad()
    ranges = np.full(360, np.inf)
    wall = np.abs(angles) < np.radians(40)  # a wall x = 5.2 in front of the sensor
    ranges[wall] = 5.2 / np.cos(angles[wall])
    states = _states(ranges, lidar=lidar)
    row = 10  # y in [0, 1)
    assert states[row, 10:15].tolist() == [CellState.FREE] * 5  # x = 0.5 .. 4.5
    assert states[row, 15] == CellState.OCCUPIED  # the return at x = 5.2
    assert (states[row, 16:] == CellState.UNKNOWN).all()
    # No return: free out to the range everywhere else within 20 m.
    assert states[10, 5] == CellState.FREE and states[0, 10] == CellState.FREE


def test_heading_rotates_the_beams():
    ranges = np.full(360, np.inf)
    ranges[180] = 5.2  # the sensor's forward beam; the sensor faces +y
    states = _states(ranges, heading=np.pi / 2)
    assert states[15, 10] == CellState.OCCUPIED  # (x, y) = (0.x, 5.2)
    assert states[15, 9] != CellState.OCCUPIED


def test_resampling_a_known_grid_shifted_and_rotated():
    source = GridGeometry((0.0, 0.0), 1.0, (2, 3))  # rows along body y, cols along body x
    values = np.arange(6, dtype=float).reshape(2, 3)
    world = GridGeometry((-10.0, -10.0), 1.0, (20, 20))
    # Pure shift by (2, 3): cell (i, j) lands on world cell (i + 3 + 10, j + 2 + 10).
    out, covered = resample_into_world(values, source, (2.0, 3.0, 0.0), world)
    np.testing.assert_array_equal(out[13:15, 12:15], values)
    assert covered.sum() == 6 and np.isnan(out[~covered]).all()
    # Rotation by +90 degrees about (5, 5): body +x is world +y, body +y is world -x.
    out, covered = resample_into_world(values, source, (5.0, 5.0, np.pi / 2), world)
    assert covered.sum() == 6
    for i, j in itertools.product(range(2), range(3)):
        bx, by = j + 0.5, i + 0.5
        wx, wy = 5.0 - by, 5.0 + bx
        wi, wj = int(np.floor(wy + 10)), int(np.floor(wx + 10))
        assert out[wi, wj] == values[i, j]


def test_resampling_outside_the_world_grid_is_empty():
    world = GridGeometry((0.0, 0.0), 1.0, (5, 5))
    out, covered = resample_into_world(
        np.ones((2, 2)), GridGeometry((0.0, 0.0), 1.0, (2, 2)), (50.0, 50.0, 0.3), world, 0.0
    )
    assert not covered.any() and (out == 0).all()


def test_log_odds_sum_order_independent_and_nan_neutral():
    rng = np.random.default_rng(0)
    prior = rng.normal(-3.0, 0.5, size=(4, 3, 3))
    post = prior + rng.normal(size=(4, 3, 3))
    post[1, 0, 0] = np.nan
    ref = log_odds_sum(post, prior)
    for perm in itertools.permutations(range(4)):
        np.testing.assert_allclose(log_odds_sum(post[list(perm)], prior[list(perm)]), ref, rtol=0, atol=1e-12)
    # Closed form: the covering drivers' mean prior once, plus each one's evidence.
    covering = [0, 2, 3]
    expected = prior[covering, 0, 0].mean() + sum(post[k, 0, 0] - prior[k, 0, 0] for k in covering)
    assert ref[0, 0] == pytest.approx(expected, abs=1e-12)
    assert np.isnan(log_odds_sum(np.full((2, 1), np.nan), np.full((2, 1), np.nan))).all()


def test_log_odds_sum_counts_the_map_prior_once():
    prior = np.full((2, 5), -4.6)  # a base rate of 1%, the same cells seen by two drivers
    # Two drivers that add no evidence leave the prior unchanged (not 2 x the prior).
    np.testing.assert_allclose(log_odds_sum(prior.copy(), prior), prior[0], atol=1e-12)
    # One driver: the fused map is its posterior.
    post = prior[:1] + 1.5
    np.testing.assert_allclose(log_odds_sum(post, prior[:1]), post[0], atol=1e-12)
    # Two with evidence +1.5 and -0.5: the prior once, both evidences.
    both = np.stack([prior[0] + 1.5, prior[1] - 0.5])
    np.testing.assert_allclose(log_odds_sum(both, prior), -4.6 + 1.0, atol=1e-12)


def test_dempster_shafer_closed_forms():
    # Masses as MAVOI assigns them to a posterior (kept for reference).
    np.testing.assert_allclose(masses_from_probability(np.array(0.8)), [0.76, 0.19, 0.05])
    # Evidence masses: simple support, vacuous without evidence.
    np.testing.assert_allclose(masses_from_evidence(np.array(0.0)), [0.0, 0.0, 1.0])
    np.testing.assert_allclose(masses_from_evidence(np.array(2.0)), [0.95 * np.tanh(1.0), 0.0, 1 - 0.95 * np.tanh(1.0)])
    np.testing.assert_allclose(
        masses_from_evidence(np.array(-2.0)), [0.0, 0.95 * np.tanh(1.0), 1 - 0.95 * np.tanh(1.0)]
    )
    # Drivers that add no evidence leave the prior unchanged.
    p0 = 0.01
    prior = np.full((2, 3), np.log(p0 / (1 - p0)))
    np.testing.assert_allclose(dempster_shafer(prior.copy(), prior), p0, atol=1e-12)
    # One driver with evidence e > 0 on a Bayesian prior p: BetP = p / (1 - (1 - p) s), s = 0.95 tanh(e / 2).
    e = 2.0
    s = 0.95 * np.tanh(e / 2)
    got = dempster_shafer(prior[:1] + e, prior[:1])
    np.testing.assert_allclose(got, p0 / (1 - (1 - p0) * s), atol=1e-12)
    # Two drivers by hand: m1 = Bayesian prior, then (s, 0, 1 - s), then (0, s2, 1 - s2).
    s2 = 0.95 * np.tanh(0.5 / 2)
    m = dempster_combine(np.array([p0, 1 - p0, 0.0]), np.array([s, 0.0, 1 - s]))
    m = dempster_combine(m, np.array([0.0, s2, 1 - s2]))
    both = dempster_shafer(np.stack([prior[0] + e, prior[1] - 0.5]), prior)
    np.testing.assert_allclose(both, pignistic_probability(m), atol=1e-12)
    # A driver that does not cover a cell (NaN) adds nothing; no driver gives NaN.
    with_gap = dempster_shafer(np.array([[prior[0, 0] + e], [np.nan]]), np.array([[prior[0, 0]], [np.nan]]))
    np.testing.assert_allclose(with_gap, got[:1], atol=1e-12)
    assert np.isnan(dempster_shafer(np.full((1, 1), np.nan), np.full((1, 1), np.nan))).all()


def test_dempster_shafer_order_independent():
    rng = np.random.default_rng(1)
    prior = rng.normal(-3.0, 0.5, size=(4, 5, 5))
    post = prior + rng.normal(size=(4, 5, 5))
    post[2, 1, 1] = np.nan
    ref = dempster_shafer(post, prior)
    for perm in itertools.permutations(range(4)):
        np.testing.assert_allclose(dempster_shafer(post[list(perm)], prior[list(perm)]), ref, rtol=0, atol=1e-12)


def _agent(t, x, v=None, tid="car"):
    return TrackedAgent(tid, AgentKind.VEHICLE, x, 0.0, 0.0, speed_mps=v)


def test_track_buffer_features_equal_batch_window_features():
    t = np.arange(40) / 30.0
    speed = 5.0 + np.sin(t * 3.0)
    x = np.cumsum(speed) / 30.0
    crosswalk = Crosswalk((20.0, 0.0), np.pi / 2, 3.0)
    spec = WindowSpec()
    ref, valid = window_features(
        t, crosswalk.signed_distance_m(np.column_stack([x, 0 * x]), 0 * x), speed, acceleration_mps2(t, speed), spec
    )
    buffer = TrackBuffer(24)  # smaller than the track: the ring wraps
    for k in range(40):
        buffer.append(float(t[k]), _agent(t[k], float(x[k]), float(speed[k])), max_gap_s=0.25)
        got = buffer.features(spec, crosswalk)
        assert (got is not None) == bool(valid[k])
        if got is not None:
            np.testing.assert_allclose(got, ref[k], rtol=0, atol=1e-12)


def test_track_gap_restarts_the_window():
    buffer = TrackBuffer(64)
    crosswalk = Crosswalk((20.0, 0.0), np.pi / 2, 3.0)
    for k in range(20):
        buffer.append(k / 30.0, _agent(k / 30.0, k * 0.2, 6.0), max_gap_s=0.25)
    assert buffer.features(WindowSpec(), crosswalk) is not None
    buffer.append(2.0, _agent(2.0, 10.0, 6.0), max_gap_s=0.25)  # back after 1.4 s
    assert len(buffer) == 1 and buffer.features(WindowSpec(), crosswalk) is None


def test_the_filtered_mapper_clamps_hidden_cells_to_octomaps_bounds():
    """Evidence that keeps pushing saturates hidden cells exactly at OctoMap's 0.12 and 0.97 in the
    filtered map (without the clamp, 3 s of it would sum to about 25 times one frame's)."""
    import math

    from pasmap.imputation import ImputationConfig, PeopleAsSensors
    from pasmap.online import MapperConfig, OcclusionMapper, SensorFrame
    from pasmap.trajectory import Crosswalk

    rng = np.random.default_rng(0)
    # One actionlet: the evidence is each cell's base rate, from almost never to almost always occupied.
    truth = rng.random((400, 20, 30)) < np.linspace(0.005, 0.995, 30)[None, None, :]
    model = PeopleAsSensors(ImputationConfig(n_actions=1, hidden_prior="base_rate")).fit(
        rng.normal(size=(400, 21)), truth
    )
    lidar = Lidar()
    crosswalk = Crosswalk((60.0, 0.0), math.pi / 2, 3.0)
    car = TrackedAgent("car", AgentKind.VEHICLE, 10.0, 0.0, 0.0, speed_mps=0.0)
    filtered = OcclusionMapper(model, MapperConfig(evidence_gain=1.0))
    one_shot = OcclusionMapper(model, MapperConfig(mode="one_shot"))
    for k in range(90):  # 3 s at 30 Hz; every range 1 m: all beyond is hidden
        frame = SensorFrame(k / 30, 0.0, 0.0, 0.0, np.full(lidar.n_beams, 1.0), (car,), crosswalk)
        f, s = filtered.update(frame), one_shot.update(frame)
    assert s.drivers, "the driver's window never filled"
    # Hidden cells with clear driver evidence (one frame's log-odds beyond +-0.2, l0 = 0).
    pushed_up, pushed_down = s.hidden & (s.log_odds > 0.2), s.hidden & (s.log_odds < -0.2)
    assert pushed_up.sum() > 20 and pushed_down.sum() > 20
    assert s.probability[pushed_up].min() < 0.9  # one frame alone stays well inside the bounds
    np.testing.assert_allclose(f.probability[pushed_up], 0.97, rtol=0, atol=1e-12)
    np.testing.assert_allclose(f.probability[pushed_down], 0.12, rtol=0, atol=1e-12)
    seen = ~f.hidden
    np.testing.assert_array_equal(f.probability[seen], f.standard[seen])  # the clamp is for hidden cells only
