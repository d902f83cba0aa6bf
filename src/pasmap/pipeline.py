"""From an episode to per-step maps: ground truth, the ego's standard grid, and driver features.

This is the shared Case 1 front end (simulator and real data alike). For each time step the grid
is laid in the observed driver's body frame (ahead of its front bumper), the ego's lidar is swept
against every vehicle, static obstacle and pedestrian, and the observed driver's actionlet
features are computed from what the ego's tracker reports of that car (noisy positions, causally
filtered; :mod:`pasmap.tracking`), never from its true speed. The grid itself stays in the true
driver frame: that is where the map is scored.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from pasmap.actionlets import WindowSpec, acceleration_mps2, window_features
from pasmap.approach import approach_features, model_inputs
from pasmap.geometry import body_from_world_points, world_from_body_points
from pasmap.grid import GridGeometry
from pasmap.lidar import CellState, InverseSensorModel, Lidar, scan_cell_states_batch
from pasmap.raster import cells_covered_by_discs_batch, cells_covered_by_rectangles_batch
from pasmap.raycast import first_hit_distances_batch, segments_from_rectangles
from pasmap.tracking import (
    TrackerConfig,
    estimate_track,
    measure_positions,
    settled_since,
    track_rng,
)
from pasmap.trajectory import AgentKind, Episode, Track

__all__ = ["EpisodeFrames", "GridSpec", "MappingConfig", "driver_grid", "map_episode"]


@dataclass(frozen=True)
class GridSpec:
    """Extent of the driver-frame grid: ``ahead_m`` past the front bumper, ``half_width_m`` each side."""

    ahead_m: float = 30.0
    half_width_m: float = 10.0
    resolution_m: float = 1.0

    def __post_init__(self) -> None:
        for name in ("ahead_m", "half_width_m", "resolution_m"):
            if not getattr(self, name) > 0:
                raise ValueError(f"GridSpec.{name} must be positive, got {getattr(self, name)}")


@dataclass(frozen=True)
class MappingConfig:
    """Everything that turns an episode into maps and features.

    Attributes
    ----------
    grid : GridSpec
        Driver-frame grid (default 30 m ahead x 20 m wide, 1 m cells: 20 x 30 cells).
    lidar : Lidar
        The ego's 360-degree lidar.
    inverse_sensor_model : InverseSensorModel
        Probabilities of the standard grid.
    window : WindowSpec
        Feature history window.
    truth_includes_static : bool
        Whether static obstacles (the bus stop) are part of the ground-truth map.
    truth_includes_vehicles : bool
        Whether other vehicles are part of the ground-truth map.
    pedestrian_truth_radius_m : float or None
        Disc radius used for ground truth; None uses each pedestrian's own footprint.
    tracker : TrackerConfig or None
        How the ego perceives the observed car: features come from a Kalman estimate over noisy
        positions, and a step is valid only once the estimate has settled. None reads the true
        track (the behaviour before the tracker existed; for ablations only).
    """

    grid: GridSpec = field(default_factory=GridSpec)
    lidar: Lidar = field(default_factory=Lidar)
    inverse_sensor_model: InverseSensorModel = field(default_factory=InverseSensorModel)
    window: WindowSpec = field(default_factory=WindowSpec)
    truth_includes_static: bool = True
    truth_includes_vehicles: bool = False
    pedestrian_truth_radius_m: float | None = None
    tracker: TrackerConfig | None = field(default_factory=TrackerConfig)


@dataclass(frozen=True)
class EpisodeFrames:
    """Per-step maps and features of one episode (T steps, grid of shape (rows, cols)).

    Attributes
    ----------
    episode_id : str
    group : str
    time_s : ndarray of shape (T,)
    truth : ndarray of shape (T, rows, cols), bool
        Ground-truth occupancy.
    cell_states : ndarray of shape (T, rows, cols), int8
        What the ego's lidar saw (:class:`pasmap.lidar.CellState` codes).
    vehicle_cells : ndarray of shape (T, rows, cols), bool
        Cells covered by other vehicles or static obstacles.
    features : ndarray of shape (T, n_features)
        Observed-driver window features (from the tracker's estimate).
    valid_step : ndarray of shape (T,), bool
        Steps whose whole feature window lies in the settled part of the tracker's estimate
        (speed deviation at most ``TrackerConfig.settled_speed_sigma_mps``, see
        :func:`pasmap.tracking.settled_since`); without a tracker, steps with a full window.
    distance_m, speed_mps, accel_mps2 : ndarray of shape (T,)
        The tracker's causal estimate of the observed car's signed distance to the crosswalk
        [m], speed [m/s] and acceleration [m/s^2]: features of any other window length can be
        computed from these with :func:`pasmap.actionlets.window_features`.
    pedestrian_present : ndarray of shape (T,), bool
        Some pedestrian is in the scene.
    pedestrian_seen : ndarray of shape (T,), bool
        Some lidar beam's first return is on a pedestrian (the ego sees one).
    pedestrian_seen_each : ndarray of shape (T, D), bool
        Per pedestrian track (``episode.pedestrians`` order): a beam's first return is on it.
    pedestrian_hidden_each : ndarray of shape (T, D), bool
        Per pedestrian: it covers a cell hidden from the ego that no obstacle covers (a
        pedestrian cell) and no beam returns from it.
    approach_features : ndarray of shape (T, 4)
        Summaries of the approach since the tracker's estimate settled
        (:func:`pasmap.approach.approach_features`: speed drop since the peak, 1 s and 2 s mean
        accelerations, time since the peak); causal.
    driver_pose : ndarray of shape (T, 3)
        ``(x_m, y_m, heading_rad)`` of the grid frame (the observed driver) in the world.
    geometry : GridGeometry
        The driver-frame grid.
    """

    episode_id: str
    group: str
    time_s: NDArray[np.float64]
    truth: NDArray[np.bool_]
    cell_states: NDArray[np.int8]
    vehicle_cells: NDArray[np.bool_]
    features: NDArray[np.float64]
    valid_step: NDArray[np.bool_]
    driver_pose: NDArray[np.float64]
    geometry: GridGeometry
    distance_m: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    speed_mps: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    accel_mps2: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    pedestrian_present: NDArray[np.bool_] = field(default_factory=lambda: np.zeros(0, dtype=bool))
    pedestrian_seen: NDArray[np.bool_] = field(default_factory=lambda: np.zeros(0, dtype=bool))
    pedestrian_seen_each: NDArray[np.bool_] = field(default_factory=lambda: np.zeros((0, 0), dtype=bool))
    pedestrian_hidden_each: NDArray[np.bool_] = field(default_factory=lambda: np.zeros((0, 0), dtype=bool))
    approach_features: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 4)))

    def model_features(self, feature_set: str) -> NDArray[np.float64]:
        """What a model of ``feature_set`` reads at every step, shape (T, n): the window features,
        with :attr:`approach_features` appended for the approach feature sets
        (:data:`pasmap.approach.APPROACH_FEATURE_SETS`)."""
        return model_inputs(self.features, self.approach_features, feature_set)

    @property
    def n_steps(self) -> int:
        """Number of time steps T."""
        return int(self.time_s.shape[0])

    def cell_centers_world_xy_m(self, step: int) -> NDArray[np.float64]:
        """Where each cell centre is in the world at ``step``, shape (rows, cols, 2) [m]."""
        x_m, y_m, heading_rad = self.driver_pose[step]
        return world_from_body_points(self.geometry.cell_centers_xy_m(), x_m, y_m, heading_rad)

    @property
    def hidden(self) -> NDArray[np.bool_]:
        """Cells the ego could not observe, shape (T, rows, cols)."""
        return self.cell_states == CellState.UNKNOWN

    def standard_grid(self, model: InverseSensorModel) -> NDArray[np.float64]:
        """Standard-grid probabilities, shape (T, rows, cols)."""
        return model.probabilities[self.cell_states.astype(np.int64)]


def driver_grid(spec: GridSpec, vehicle_length_m: float) -> GridGeometry:
    """The driver-frame grid geometry for a vehicle of the given length."""
    return GridGeometry.ahead_of_vehicle(spec.ahead_m, spec.half_width_m, spec.resolution_m, vehicle_length_m / 2.0)


def map_episode(episode: Episode, config: MappingConfig) -> EpisodeFrames:
    """Ground truth, standard-grid cell states and driver features for every step of ``episode``.

    Raises
    ------
    ValueError
        If the episode has no ego track (real-data episodes must place a virtual ego first).
    """
    if episode.ego is None:
        raise ValueError(f"episode {episode.episode_id}: needs an ego track to carry the lidar")
    driver, ego = episode.observed, episode.ego
    geometry = driver_grid(config.grid, driver.length_m)
    n_steps = episode.n_steps
    centers_body = geometry.cell_centers_xy_m()
    poses = np.column_stack([driver.xy_m, driver.heading_rad]).astype(float)
    px, py, ph = poses[:, 0, None], poses[:, 1, None], poses[:, 2, None]

    vehicles = [driver] + [t for t in episode.others if t.kind == AgentKind.VEHICLE]
    pedestrians = [t for t in episode.others if t.kind == AgentKind.PEDESTRIAN]
    statics = episode.static_obstacles

    # Ground truth and vehicle cells, all steps at once, in the driver frame.
    truth = np.zeros((n_steps, *geometry.shape), dtype=bool)
    ped_body_xy = np.zeros((n_steps, 0, 2))
    ped_radius = np.zeros((1, 0))
    if pedestrians:
        ped_xy = np.stack([p.xy_m for p in pedestrians], axis=1)  # (T, D, 2)
        radius = (
            np.array([p.width_m / 2.0 for p in pedestrians])[None, :]
            if config.pedestrian_truth_radius_m is None
            else config.pedestrian_truth_radius_m
        )
        ped_body_xy = body_from_world_points(ped_xy, px, py, ph)
        ped_radius = np.broadcast_to(np.asarray(radius, dtype=float), (1, len(pedestrians)))
        truth |= cells_covered_by_discs_batch(
            geometry,
            ped_body_xy,
            radius,
            np.stack([p.present for p in pedestrians], axis=1),
        )
    covered_static = np.zeros_like(truth)
    if statics:
        centre = np.array([[r.center_x_m, r.center_y_m] for r in statics])[None, :, :]
        covered_static = cells_covered_by_rectangles_batch(
            geometry,
            body_from_world_points(np.broadcast_to(centre, (n_steps, len(statics), 2)), px, py, ph),
            np.array([r.heading_rad for r in statics])[None, :] - ph,
            np.array([r.length_m for r in statics])[None, :],
            np.array([r.width_m for r in statics])[None, :],
        )
    covered_vehicles = np.zeros_like(truth)
    if len(vehicles) > 1:
        others = vehicles[1:]
        covered_vehicles = cells_covered_by_rectangles_batch(
            geometry,
            body_from_world_points(np.stack([v.xy_m for v in others], axis=1), px, py, ph),
            np.stack([v.heading_rad for v in others], axis=1) - ph,
            np.array([v.length_m for v in others])[None, :],
            np.array([v.width_m for v in others])[None, :],
            np.stack([v.present for v in others], axis=1),
        )
    vehicle_cells = covered_vehicles | covered_static
    if config.truth_includes_static:
        truth |= covered_static
    if config.truth_includes_vehicles:
        truth |= covered_vehicles

    # The ego's scan: every step's obstacles (absent ones as NaN rows, which never hit), all
    # steps cast together; each step casts only the beams that can reach the grid.
    static_corners = np.array([r.corners_xy_m() for r in statics]).reshape(-1, 4, 2)
    static_seg = segments_from_rectangles(static_corners)
    centers_world = world_from_body_points(centers_body[None], px[..., None], py[..., None], ph[..., None])
    segments = np.concatenate(
        [np.broadcast_to(static_seg, (n_steps, *static_seg.shape)), _vehicle_segments(vehicles)], axis=1
    )
    discs = np.full((n_steps, len(pedestrians), 3), np.nan)
    for j, p in enumerate(pedestrians):
        discs[p.present, j, 0] = p.xy_m[p.present, 0]
        discs[p.present, j, 1] = p.xy_m[p.present, 1]
        discs[p.present, j, 2] = p.width_m / 2.0
    states = scan_cell_states_batch(ego.xy_m, geometry, poses, segments, discs, config.lidar, centers_world)
    seen_each = np.zeros((n_steps, len(pedestrians)), dtype=bool)
    present = (
        np.any(np.stack([p.present for p in pedestrians]), axis=0) if pedestrians else np.zeros(n_steps, dtype=bool)
    )
    if present.any():
        steps = np.flatnonzero(present)
        seen_each[steps] = pedestrians_seen_by_lidar_batch(ego.xy_m[steps], discs[steps], segments[steps], config.lidar)
    hidden_each = np.zeros_like(seen_each)
    if pedestrians:
        open_cells = (states == CellState.UNKNOWN) & ~vehicle_cells
        for j, p in enumerate(pedestrians):
            own = cells_covered_by_discs_batch(
                geometry, ped_body_xy[:, j : j + 1], ped_radius[:, j : j + 1], p.present[:, None]
            )
            hidden_each[:, j] = (own & open_cells).any(axis=(1, 2)) & ~seen_each[:, j]

    if config.tracker is None:
        xy, speed = driver.xy_m, driver.speed_mps
        accel = acceleration_mps2(episode.time_s, speed)
        settled_s = np.full(n_steps, episode.time_s[0])
    else:
        measured = measure_positions(driver.xy_m, config.tracker, track_rng(config.tracker, episode.episode_id))
        estimate = estimate_track(episode.time_s, measured, config.tracker)
        xy, speed, accel = estimate.xy_m, estimate.speed_mps, estimate.accel_mps2
        settled_s = settled_since(episode.time_s, estimate.speed_sigma_mps, config.tracker.settled_speed_sigma_mps)
    distance = episode.crosswalk.signed_distance_m(xy, driver.heading_rad)
    features, valid = window_features(episode.time_s, distance, speed, accel, config.window)
    approach = approach_features(episode.time_s, speed, settled_s)
    # A window is behaviour only if the whole of it lies in the settled part of the track.
    valid &= episode.time_s >= settled_s + config.window.window_s - 1e-9
    return EpisodeFrames(
        episode_id=episode.episode_id,
        group=episode.group,
        time_s=episode.time_s,
        truth=truth,
        cell_states=states,
        vehicle_cells=vehicle_cells,
        features=features,
        valid_step=valid,
        approach_features=approach,
        driver_pose=poses,
        geometry=geometry,
        distance_m=np.asarray(distance, dtype=float),
        speed_mps=np.asarray(speed, dtype=float),
        accel_mps2=np.asarray(accel, dtype=float),
        pedestrian_present=present,
        pedestrian_seen=np.asarray(seen_each.any(axis=1), dtype=bool),
        pedestrian_seen_each=seen_each,
        pedestrian_hidden_each=hidden_each,
    )


def _vehicle_segments(vehicles: list[Track]) -> NDArray[np.float64]:
    """Edges of every vehicle's footprint at every step, shape (T, 4 V, 2, 2); NaN where absent.

    The corners are :meth:`pasmap.trajectory.Track.footprint`'s, computed for all steps at once.
    """
    parts = []
    for vehicle in vehicles:
        hl, hw = vehicle.length_m / 2.0, vehicle.width_m / 2.0
        body = np.array([[hl, hw], [-hl, hw], [-hl, -hw], [hl, -hw]])
        xy = np.asarray(vehicle.xy_m, dtype=float)
        heading = np.asarray(vehicle.heading_rad, dtype=float)
        corners = world_from_body_points(body[None], xy[:, 0, None], xy[:, 1, None], heading[:, None])
        seg = np.stack([corners, np.roll(corners, -1, axis=1)], axis=2)
        seg[~np.asarray(vehicle.present, dtype=bool)] = np.nan
        parts.append(seg)
    return np.concatenate(parts, axis=1)


#: Largest (scans x beams x segments or discs) block of :func:`pedestrians_seen_by_lidar_batch`
#: (8 bytes each, a few temporaries of this size).
SIGHT_BLOCK_CELLS = 2_000_000


def pedestrians_seen_by_lidar_batch(
    origins_xy_m: NDArray[np.float64],
    pedestrian_discs_xyr_m: NDArray[np.float64],
    segments_xy_m: NDArray[np.float64],
    lidar: Lidar,
) -> NDArray[np.bool_]:
    """:func:`pedestrians_seen_by_lidar` of T scans at once, the same answers bit for bit, shape (T, D).

    Parameters
    ----------
    origins_xy_m : ndarray of shape (T, 2)
    pedestrian_discs_xyr_m : ndarray of shape (T, D, 3)
        Each scan's pedestrian discs; NaN rows for pedestrians absent from a scan.
    segments_xy_m : ndarray of shape (T, S, 2, 2)
        Each scan's blocking segments; NaN rows for none.
    lidar : Lidar

    Each scan casts the beams its own discs span (the union, in beam order), padded to the
    longest scan's count with beams that hit nothing; the arithmetic per beam and disc is that
    of the one-scan function. Scans go in blocks of :data:`SIGHT_BLOCK_CELLS` (scans x beams x
    segments or discs), so that memory stays bounded for long tracks among many pedestrians.
    """
    origins = np.asarray(origins_xy_m, dtype=float).reshape(-1, 2)
    discs = np.asarray(pedestrian_discs_xyr_m, dtype=float)
    segments = np.asarray(segments_xy_m, dtype=float)
    n_scans, n_discs = discs.shape[0], discs.shape[1]
    seen = np.zeros((n_scans, n_discs), dtype=bool)
    if n_scans == 0 or n_discs == 0:
        return seen
    rel = discs[:, :, :2] - origins[:, None, :]
    dist = np.hypot(rel[..., 0], rel[..., 1])
    radius = discs[..., 2]
    with np.errstate(invalid="ignore", divide="ignore"):
        reachable = dist - radius <= lidar.max_range_m  # False for absent (NaN) discs
    if not reachable.any():
        return seen
    scan_of, disc_of = np.nonzero(reachable)
    d, r = dist[scan_of, disc_of], radius[scan_of, disc_of]
    with np.errstate(invalid="ignore", divide="ignore"):
        half = np.where(d <= r, np.pi, np.arcsin(np.minimum(r / d, 1.0)))
    centre = np.arctan2(rel[scan_of, disc_of, 1], rel[scan_of, disc_of, 0])
    step = lidar.angular_step_rad
    lo = np.floor((centre - half + np.pi) / step).astype(np.int64)
    hi = np.ceil((centre + half + np.pi) / step).astype(np.int64)
    widths = hi - lo + 1
    starts = np.repeat(lo - np.concatenate([[0], np.cumsum(widths)[:-1]]), widths)
    beams = (starts + np.arange(int(widths.sum()))) % lidar.n_beams
    cast = np.zeros((n_scans, lidar.n_beams), dtype=bool)
    cast[np.repeat(scan_of, widths), beams] = True
    counts = cast.sum(axis=1)
    # Blocks of scans bound every (scans, beams, segments or discs) temporary.
    block = max(1, SIGHT_BLOCK_CELLS // (int(counts.max()) * max(n_discs, segments.shape[1], 1)))
    for start in range(0, n_scans, block):
        rows = slice(start, start + block)
        seen[rows] = _seen_in_block(origins[rows], discs[rows], segments[rows], cast[rows], counts[rows], lidar)
    return seen


def _seen_in_block(
    origins: NDArray[np.float64],
    discs: NDArray[np.float64],
    segments: NDArray[np.float64],
    cast: NDArray[np.bool_],
    counts: NDArray[np.int64],
    lidar: Lidar,
) -> NDArray[np.bool_]:
    """:func:`pedestrians_seen_by_lidar_batch` of a block of scans whose beams to cast are known
    (``cast``: scans x beams, ``counts`` per scan)."""
    n_scans = discs.shape[0]
    seen = np.zeros((n_scans, discs.shape[1]), dtype=bool)
    width = int(counts.max())
    if width == 0:
        return seen
    # Each scan's beams in beam order, then padding (a NaN direction meets nothing).
    order = np.argsort(~cast, axis=1, kind="stable")[:, :width]
    real = np.arange(width)[None, :] < counts[:, None]
    angles = np.where(real, lidar.angles_rad()[order], np.nan)
    dx, dy = np.cos(angles), np.sin(angles)
    no_segments = np.zeros((n_scans, 0, 2, 2))
    no_discs = np.zeros((n_scans, 0, 3))
    to_segment = first_hit_distances_batch(origins, dx, dy, segments, no_discs)
    to_any = np.minimum(to_segment, first_hit_distances_batch(origins, dx, dy, no_segments, discs))
    max_range = float(lidar.max_range_m)
    with_peds = np.where(to_any <= max_range, to_any, max_range)
    without = np.where(to_segment <= max_range, to_segment, max_range)
    on_pedestrian = real & (with_peds < without - 1e-9)
    if not on_pedestrian.any():
        return seen
    hit_scan, hit_beam = np.nonzero(on_pedestrian)
    a = angles[hit_scan, hit_beam]
    ends = origins[hit_scan] + with_peds[hit_scan, hit_beam, None] * np.stack([np.cos(a), np.sin(a)], axis=-1)
    own = discs[hit_scan]  # (H, D, 3)
    with np.errstate(invalid="ignore"):
        rim = np.abs(np.hypot(ends[:, None, 0] - own[:, :, 0], ends[:, None, 1] - own[:, :, 1]) - own[:, :, 2])
    rim = np.where(np.isnan(own[:, :, 2]), np.inf, rim)  # absent pedestrians are never the one hit
    seen[hit_scan, np.argmin(rim, axis=1)] = True
    return seen


def pedestrians_seen_by_lidar(
    origin_xy_m: NDArray[np.float64],
    pedestrian_discs_xyr_m: NDArray[np.float64],
    segments_xy_m: NDArray[np.float64],
    lidar: Lidar,
) -> NDArray[np.bool_]:
    """Which pedestrian discs a beam of ``lidar`` at ``origin_xy_m`` has its first return on, shape (D,).

    Only the beams whose directions cross a disc are cast, once with and once without the
    pedestrians: a beam that comes back shorter with them ended on a pedestrian, the one whose
    rim its end point lies on. Pedestrians occlude each other, as they do for the lidar. One scan
    of :func:`pedestrians_seen_by_lidar_batch`.
    """
    discs = np.asarray(pedestrian_discs_xyr_m, dtype=float).reshape(1, -1, 3)
    segments = np.asarray(segments_xy_m, dtype=float).reshape(1, -1, 2, 2)
    return pedestrians_seen_by_lidar_batch(np.asarray(origin_xy_m, dtype=float)[None], discs, segments, lidar)[0]
