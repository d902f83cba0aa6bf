"""The mapping front end on a hand-made scene: a pedestrian hidden behind the observed car."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.typing import NDArray

from pasmap.geometry import Rectangle
from pasmap.imputation import ImputationConfig, PeopleAsSensors
from pasmap.lidar import CellState, Lidar
from pasmap.pipeline import MappingConfig, map_episode
from pasmap.raycast import first_hit_distances
from pasmap.trajectory import AgentKind, Crosswalk, Episode, Track


def _track(agent_id, kind, xy, speed, length=4.5, width=1.8, present=None):
    n = xy.shape[0]
    return Track(
        agent_id,
        kind,
        xy,
        np.zeros(n),
        np.full(n, speed),
        np.ones(n, bool) if present is None else present,
        length,
        width,
    )


def _scene(n=31, ped_y=-1.5):
    t = np.arange(n) / 30.0
    driver_xy = np.column_stack([5.0 * t, np.zeros(n)])
    ego_xy = np.column_stack([5.0 * t - 6.0, np.full(n, 0.0)])  # directly behind the driver
    ped_xy = np.tile([[12.5, ped_y]], (n, 1))  # 12.5 m ahead of the driver's centre
    return Episode(
        "scene",
        t,
        observed=_track("driver", AgentKind.VEHICLE, driver_xy, 5.0),
        ego=_track("ego", AgentKind.VEHICLE, ego_xy, 5.0),
        others=(_track("ped", AgentKind.PEDESTRIAN, ped_xy, 0.0, 0.6, 0.6),),
        static_obstacles=(Rectangle(20.5, 6.5, 2.0, 1.0),),
        crosswalk=Crosswalk((30.0, 0.0), np.pi / 2, 4.0),
        group="g",
    )


def test_truth_hidden_and_features_on_hand_made_scene():
    config = MappingConfig(tracker=None)  # true track: features in closed form
    frames = map_episode(_scene(ped_y=0.5), config)
    g = frames.geometry
    assert g.shape == (20, 30)
    # Step 0: pedestrian at body x = 12.5, y = 0.5 -> column floor(12.5 - 2.25) = 10, row 10.
    ped_cells = frames.truth[0] & ~frames.vehicle_cells[0]
    assert ped_cells[10, 10] and ped_cells.sum() <= 4
    # The pedestrian is straight ahead of the ego behind the driver's car: hidden.
    assert frames.cell_states[0, 10, 10] == CellState.UNKNOWN
    # Shelter at world (20.5, 6.5): body x 20.5 -> col 18, y 6.5 -> row 16; in truth, visible to the ego.
    assert frames.truth[0, 16, 18] and frames.vehicle_cells[0, 16, 18]
    # A cell far to the side is visible and free.
    assert frames.cell_states[0, 0, 5] == CellState.FREE
    # Features: distance from the driver's centre to the crosswalk line, constant speed, zero accel.
    assert frames.features[0, 0] == pytest.approx(30.0)
    assert frames.features[-1, 0] == pytest.approx(30.0 - 5.0 * 1.0)
    np.testing.assert_allclose(frames.features[-1, 1:11], 5.0)
    assert frames.valid_step.sum() == 31 - 15


def test_people_as_sensors_uninformative_model_keeps_standard_grid():
    frames = map_episode(_scene(), MappingConfig())
    steps = np.flatnonzero(frames.valid_step)
    rng = np.random.default_rng(0)
    features = rng.normal(size=(400, 21))
    truth = np.zeros((400, 20, 30), bool)  # every cell always free: flat p(a | free)...
    model = PeopleAsSensors(ImputationConfig(n_actions=3)).fit(features, truth)
    # ...and p(a | occupied) is the smoothing's uniform 1/k: the ratio is p_uniform / p_free(a).
    llr = model.sensor_model_.log_likelihood_ratio(np.arange(3))
    assert np.isfinite(llr).all()
    post = model.posterior(frames.features[steps], frames.cell_states[steps], MappingConfig().inverse_sensor_model)
    assert post.shape == (steps.size, 20, 30)
    assert ((post >= 0) & (post <= 1)).all()
    hidden_only = PeopleAsSensors(ImputationConfig(n_actions=3, fuse_cells="hidden")).fit(features, truth)
    post_hidden = hidden_only.posterior(
        frames.features[steps], frames.cell_states[steps], MappingConfig().inverse_sensor_model
    )
    seen = frames.cell_states[steps] != CellState.UNKNOWN
    standard = frames.standard_grid(MappingConfig().inverse_sensor_model)[steps]
    np.testing.assert_allclose(post_hidden[seen], standard[seen])


def test_needs_an_ego():
    episode = _scene()
    no_ego = Episode("x", episode.time_s, episode.observed, None, episode.others, (), episode.crosswalk, "g")
    with pytest.raises(ValueError, match="ego"):
        map_episode(no_ego, MappingConfig())


def test_pedestrian_hidden_behind_the_car_and_seen_beside_it():
    hidden = map_episode(_scene(ped_y=0.0), MappingConfig())  # straight ahead, behind the observed car
    assert not hidden.pedestrian_seen.any() and hidden.pedestrian_present.all()
    assert hidden.pedestrian_hidden_each[:, 0].all()
    beside = map_episode(_scene(ped_y=-6.0), MappingConfig())  # 6 m to the right: in the ego's view
    assert beside.pedestrian_seen.all() and beside.pedestrian_seen_each[:, 0].all()
    assert not beside.pedestrian_hidden_each.any()


def test_pedestrians_seen_by_lidar_against_a_per_beam_reference():
    """Seen if a beam's first return is on the disc: compare with casting every beam."""
    from pasmap.lidar import Lidar
    from pasmap.pipeline import pedestrians_seen_by_lidar
    from pasmap.raycast import cast_rays

    rng = np.random.default_rng(3)
    lidar = Lidar()
    wall = np.array([[[8.0, -1.0], [8.0, 1.0]]])  # a short wall 8 m ahead
    for _ in range(30):
        discs = np.column_stack([rng.uniform(2, 20, 3), rng.uniform(-4, 4, 3), np.full(3, 0.3)])
        got = pedestrians_seen_by_lidar(np.zeros(2), discs, wall, lidar)
        angles = lidar.angles_rad()
        expected = np.zeros(3, bool)
        for j in range(3):
            others = np.delete(discs, j, axis=0)
            with_j, _ = cast_rays(np.zeros(2), angles, lidar.max_range_m, wall, discs)
            without_j, _ = cast_rays(np.zeros(2), angles, lidar.max_range_m, wall, others)
            expected[j] = np.any(with_j < without_j - 1e-9)
        assert np.array_equal(got, expected)


def _seen_one_scan(
    origin_xy_m: NDArray[np.float64],
    pedestrian_discs_xyr_m: NDArray[np.float64],
    segments_xy_m: NDArray[np.float64],
    lidar: Lidar,
) -> NDArray[np.bool_]:
    """The one-scan arithmetic, written out beam by beam (the reference of the batch): which
    pedestrian discs a beam of ``lidar`` at ``origin_xy_m`` has its first return on, shape (D,).

    Only the beams whose directions cross a disc are cast, once with and once without the
    pedestrians: a beam that comes back shorter with them ended on a pedestrian, the one whose
    rim its end point lies on. Pedestrians occlude each other, as they do for the lidar.
    """
    origin = np.asarray(origin_xy_m, dtype=float)
    discs = np.asarray(pedestrian_discs_xyr_m, dtype=float).reshape(-1, 3)
    seen = np.zeros(discs.shape[0], dtype=bool)
    rel = discs[:, :2] - origin
    dist = np.hypot(rel[:, 0], rel[:, 1])
    reachable = dist - discs[:, 2] <= lidar.max_range_m
    if not reachable.any():
        return seen
    step = lidar.angular_step_rad
    beams = []
    for (dx, dy), d, r in zip(rel[reachable], dist[reachable], discs[reachable, 2], strict=True):
        half = np.pi if d <= r else float(np.arcsin(min(r / d, 1.0)))
        centre = np.arctan2(dy, dx)
        lo = int(np.floor((centre - half + np.pi) / step))
        hi = int(np.ceil((centre + half + np.pi) / step))
        beams.append(np.arange(lo, hi + 1) % lidar.n_beams)
    angles = lidar.angles_rad()[np.unique(np.concatenate(beams))]
    # cast_rays with and without the pedestrians, sharing the segments' distances: the first hit
    # with them is the nearer of the segments' and the discs' (the same minimum, bit for bit).
    dx, dy = np.cos(angles), np.sin(angles)
    to_segment = first_hit_distances(origin, dx, dy, segments_xy_m, np.zeros((0, 3)))
    to_any = np.minimum(to_segment, first_hit_distances(origin, dx, dy, np.zeros((0, 2, 2)), discs))
    max_range = float(lidar.max_range_m)
    with_peds = np.where(to_any <= max_range, to_any, max_range)
    without = np.where(to_segment <= max_range, to_segment, max_range)
    on_pedestrian = with_peds < without - 1e-9
    if on_pedestrian.any():
        a = angles[on_pedestrian]
        ends = origin + with_peds[on_pedestrian, None] * np.stack([np.cos(a), np.sin(a)], axis=-1)
        rim = np.abs(
            np.hypot(ends[:, None, 0] - discs[None, :, 0], ends[:, None, 1] - discs[None, :, 1]) - discs[None, :, 2]
        )
        seen[np.unique(np.argmin(rim, axis=1))] = True
    return seen


@pytest.mark.parametrize("block_cells", [None, 1, 5_000])
def test_pedestrians_seen_by_lidar_batch_equals_each_scan_on_its_own(monkeypatch, block_cells):
    """The batch (all steps of a trial at once, NaN for absent pedestrians and segments) gives
    exactly the one-scan answers, scan by scan, in one block or in blocks of scans (one scan,
    a few)."""
    from pasmap import pipeline
    from pasmap.pipeline import pedestrians_seen_by_lidar_batch

    if block_cells is not None:
        monkeypatch.setattr(pipeline, "SIGHT_BLOCK_CELLS", block_cells)

    rng = np.random.default_rng(11)
    lidar = Lidar()
    n_scans, n_discs, n_segments = 60, 4, 6
    origins = rng.uniform(-3, 3, (n_scans, 2))
    discs = np.column_stack(
        [
            rng.uniform(-25, 25, n_scans * n_discs),
            rng.uniform(-25, 25, n_scans * n_discs),
            np.full(n_scans * n_discs, 0.3),
        ]
    ).reshape(n_scans, n_discs, 3)
    discs[rng.random((n_scans, n_discs)) < 0.3] = np.nan  # absent pedestrians
    discs[0, 0, :2] = origins[0] + 0.1  # an origin inside a disc
    discs[1] = np.nan  # a scan without pedestrians
    starts = rng.uniform(-15, 15, (n_scans, n_segments, 2))
    segments = np.stack([starts, starts + rng.uniform(-4, 4, (n_scans, n_segments, 2))], axis=2)
    segments[rng.random((n_scans, n_segments)) < 0.3] = np.nan  # absent vehicles' edges
    got = pedestrians_seen_by_lidar_batch(origins, discs, segments, lidar)
    assert got.shape == (n_scans, n_discs) and got.any() and not got.all()
    for t in range(n_scans):
        alive = np.flatnonzero(~np.isnan(discs[t, :, 0]))
        expected = np.zeros(n_discs, dtype=bool)
        if alive.size:
            expected[alive] = _seen_one_scan(origins[t], discs[t, alive], segments[t], lidar)
        assert np.array_equal(got[t], expected), t
    empty = pedestrians_seen_by_lidar_batch(origins[:0], discs[:0], segments[:0], lidar)
    assert empty.shape == (0, n_discs)
