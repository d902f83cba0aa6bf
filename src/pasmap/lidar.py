"""A 360-degree 2-D lidar and the one-shot inverse sensor model: the *standard grid*.

The standard grid (paper Sec. II-A-1, one-shot, no time dependence) marks a cell occupied when a
beam ends in it, free when a beam passes through its centre before ending, and leaves every other
cell (behind an obstacle, beyond range) at the unknown prior.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property, lru_cache

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pasmap.geometry import world_from_body_points, wrap_angle
from pasmap.grid import GridGeometry
from pasmap.logodds import log_odds_from_probability
from pasmap.raycast import beam_angles, beam_directions, first_hit_distances, first_hit_distances_batch

__all__ = [
    "CellState",
    "InverseSensorModel",
    "Lidar",
    "Scan",
    "scan_cell_states",
    "scan_cell_states_batch",
    "standard_grid",
]


@dataclass(frozen=True)
class Lidar:
    """A planar 360-degree lidar.

    Attributes
    ----------
    n_beams : int
        Beams per revolution, evenly spaced starting at -pi.
    max_range_m : float
        Maximum range [m].
    """

    n_beams: int = 1440
    max_range_m: float = 50.0

    def __post_init__(self) -> None:
        if self.n_beams < 4:
            raise ValueError(f"n_beams must be at least 4, got {self.n_beams}")
        if not self.max_range_m > 0:
            raise ValueError(f"max_range_m must be positive, got {self.max_range_m}")

    @property
    def angular_step_rad(self) -> float:
        """Angle between adjacent beams [rad]."""
        return 2.0 * np.pi / self.n_beams

    def angles_rad(self) -> NDArray[np.float64]:
        """All beam directions, shape (n_beams,) [rad]."""
        return beam_angles(self.n_beams).copy()


@lru_cache(maxsize=8)
def _body_cell_centers(geometry: GridGeometry) -> NDArray[np.float64]:
    """``geometry.cell_centers_xy_m()``, computed once per grid (read-only)."""
    centers = geometry.cell_centers_xy_m()
    centers.flags.writeable = False
    return centers


@dataclass(frozen=True)
class Scan:
    """One lidar sweep: origin, beam directions and measured ranges."""

    origin_xy_m: NDArray[np.float64]
    angles_rad: NDArray[np.float64]
    ranges_m: NDArray[np.float64]
    hit: NDArray[np.bool_]
    max_range_m: float


@dataclass(frozen=True)
class InverseSensorModel:
    """Occupancy probabilities the one-shot model assigns (stored as log-odds too).

    Defaults follow the DUT protocol: 0.9 at a hit, 0.1 where seen free, 0.5 unknown.
    """

    p_occupied: float = 0.9
    p_free: float = 0.1
    p_unknown: float = 0.5

    def __post_init__(self) -> None:
        for name in ("p_occupied", "p_free", "p_unknown"):
            value = getattr(self, name)
            if not 0.0 < value < 1.0:
                raise ValueError(f"{name} must lie strictly between 0 and 1, got {value}")
        if not self.p_free < self.p_unknown < self.p_occupied:
            raise ValueError("need p_free < p_unknown < p_occupied")

    # Computed once per model (read-only arrays): they are looked up on every frame.
    @cached_property
    def probabilities(self) -> NDArray[np.float64]:
        """Probability for each :class:`CellState` code, shape (3,), read-only."""
        values = np.array([self.p_free, self.p_occupied, self.p_unknown])
        values.flags.writeable = False
        return values

    @cached_property
    def log_odds(self) -> NDArray[np.float64]:
        """Log-odds for each :class:`CellState` code, shape (3,), read-only."""
        values = np.asarray(log_odds_from_probability(self.probabilities))
        values.flags.writeable = False
        return values


class CellState:
    """Codes of what a scan says about a cell (int8 arrays)."""

    FREE = 0
    OCCUPIED = 1
    UNKNOWN = 2


def _beam_window(
    origin_xy_m: NDArray[np.float64], corners_world: NDArray[np.float64], lidar: Lidar
) -> NDArray[np.int64]:
    """Indices of the beams whose directions can reach the grid (all beams if unsure)."""
    rel = corners_world - origin_xy_m
    centre = rel.sum(axis=0) / rel.shape[0]  # rel.mean(axis=0), without its Python overhead
    centre_bearing = np.arctan2(centre[1], centre[0])
    offsets = wrap_angle(np.arctan2(rel[:, 1], rel[:, 0]) - centre_bearing)
    lo, hi = offsets.min(), offsets.max()
    if hi - lo >= np.pi * 0.999:
        return np.arange(lidar.n_beams)
    step = lidar.angular_step_rad
    first = int(np.floor((centre_bearing + lo + np.pi) / step)) - 1
    last = int(np.ceil((centre_bearing + hi + np.pi) / step)) + 1
    return np.arange(first, last + 1) % lidar.n_beams


def scan_cell_states(
    origin_xy_m: ArrayLike,
    geometry: GridGeometry,
    grid_pose: tuple[float, float, float],
    segments_xy_m: ArrayLike,
    discs_xyr_m: ArrayLike,
    lidar: Lidar,
    cell_centers_world_xy_m: NDArray[np.float64] | None = None,
) -> NDArray[np.int8]:
    """Scan from ``origin_xy_m`` and classify every grid cell as free / occupied / unknown.

    Parameters
    ----------
    origin_xy_m : array_like of shape (2,)
        Lidar position in the world [m].
    geometry : GridGeometry
        The grid, defined in the frame given by ``grid_pose``.
    grid_pose : tuple (x_m, y_m, heading_rad)
        Pose of the grid frame in the world (for a driver-frame grid, the driver's pose).
    segments_xy_m, discs_xyr_m : array_like
        Obstacles in the world, see :func:`pasmap.raycast.cast_rays`.
    lidar : Lidar
    cell_centers_world_xy_m : ndarray of shape (rows, cols, 2), optional
        Precomputed world positions of the cell centres.

    Returns
    -------
    ndarray of shape (rows, cols), int8
        :class:`CellState` codes.

    Notes
    -----
    Only beams whose directions can reach the grid are cast: a beam outside the grid's angular
    window can neither end in a cell nor pass through one, so the result equals a full sweep.
    """
    origin = np.asarray(origin_xy_m, dtype=float)
    x_m, y_m, heading_rad = grid_pose
    # The frame transforms of pasmap.geometry written out on x and y separately: the same
    # arithmetic, without assembling (..., 2) arrays on every frame.
    cos_h, sin_h = np.cos(heading_rad), np.sin(heading_rad)
    if cell_centers_world_xy_m is None:
        centers = _body_cell_centers(geometry)
        px, py = centers[..., 0], centers[..., 1]
        rel_x = (cos_h * px - sin_h * py + x_m) - origin[0]
        rel_y = (sin_h * px + cos_h * py + y_m) - origin[1]
    else:
        rel = cell_centers_world_xy_m - origin
        rel_x, rel_y = rel[..., 0], rel[..., 1]
    x0, x1, y0, y1 = geometry.extent_m
    corners = world_from_body_points(np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]]), x_m, y_m, heading_rad)
    beams = _beam_window(origin, corners, lidar)
    cos, sin = beam_directions(lidar.n_beams)
    dx, dy = cos[beams], sin[beams]
    # cast_rays, with the directions kept for the end points below
    ranges = first_hit_distances(origin, dx, dy, segments_xy_m, discs_xyr_m)
    hit = ranges <= lidar.max_range_m
    ranges = np.where(hit, ranges, float(lidar.max_range_m))

    # Free: the beam nearest to a cell's bearing passes its centre before ending.
    r_cell = np.hypot(rel_x, rel_y)
    bearing = np.arctan2(rel_y, rel_x)
    beam_index = np.rint((bearing + np.pi) / lidar.angular_step_rad).astype(np.int64) % lidar.n_beams
    # The cast beams are consecutive (modulo n_beams): a cell's beam is cast when its offset
    # from the first cast beam is within the window.
    local = (beam_index - beams[0]) % lidar.n_beams
    cast = local < beams.size
    r_beam = np.where(cast, ranges[np.where(cast, local, 0)], 0.0)
    states = np.where(r_cell < r_beam, np.int8(CellState.FREE), np.int8(CellState.UNKNOWN))

    # Occupied: a beam's end point lies in the cell.
    if hit.any():
        r_hit = ranges[hit]
        off_x = (origin[0] + r_hit * dx[hit]) - x_m  # end point in the world, minus the grid origin
        off_y = (origin[1] + r_hit * dy[hit]) - y_m
        ends_grid = np.empty((r_hit.size, 2))
        ends_grid[:, 0] = cos_h * off_x + sin_h * off_y
        ends_grid[:, 1] = -sin_h * off_x + cos_h * off_y
        ij, inside = geometry.ij_from_xy(ends_grid)
        ij = ij[inside]
        states[ij[:, 0], ij[:, 1]] = CellState.OCCUPIED
    return states


#: Upper bound on beams x obstacles x scans held at once by :func:`scan_cell_states_batch`. The
#: codes do not depend on it. With freed blocks kept for reuse (:mod:`pasmap.allocator`, as the
#: command runs) the time hardly does either; with glibc's defaults each float temporary of a
#: block over its mapping threshold is mapped and faulted in anew, and 1,000,000 elements (8 MB
#: a temporary) cast more than twice as slowly as 400,000 (``benchmarks/bench_lidar_blocks.py``).
_BATCH_ELEMENTS = 400_000


def scan_cell_states_batch(
    origins_xy_m: ArrayLike,
    geometry: GridGeometry,
    grid_poses: ArrayLike,
    segments_xy_m: ArrayLike,
    discs_xyr_m: ArrayLike,
    lidar: Lidar,
    cell_centers_world_xy_m: NDArray[np.float64] | None = None,
) -> NDArray[np.int8]:
    """:func:`scan_cell_states` of T scans at once (the same codes, bit for bit).

    Parameters
    ----------
    origins_xy_m : array_like of shape (T, 2)
        Lidar position of each scan in the world [m].
    geometry : GridGeometry
    grid_poses : array_like of shape (T, 3)
        ``(x_m, y_m, heading_rad)`` of the grid frame in the world, per scan.
    segments_xy_m : array_like of shape (T, S, 2, 2)
        Obstacle segments of each scan; rows of NaN stand for none, so scans may have fewer.
    discs_xyr_m : array_like of shape (T, D, 3)
        Obstacle discs of each scan, NaN rows likewise.
    lidar : Lidar
    cell_centers_world_xy_m : ndarray of shape (T, rows, cols, 2), optional
        Precomputed world positions of the cell centres.

    Returns
    -------
    ndarray of shape (T, rows, cols), int8
        :class:`CellState` codes.
    """
    origins = np.asarray(origins_xy_m, dtype=float).reshape(-1, 2)
    poses = np.asarray(grid_poses, dtype=float).reshape(-1, 3)
    segments = np.asarray(segments_xy_m, dtype=float).reshape(origins.shape[0], -1, 2, 2)
    discs = np.asarray(discs_xyr_m, dtype=float).reshape(origins.shape[0], -1, 3)
    n = origins.shape[0]
    states = np.empty((n, *geometry.shape), dtype=np.int8)
    if n == 0:
        return states
    x_m, y_m, heading_rad = poses[:, 0], poses[:, 1], poses[:, 2]
    x0, x1, y0, y1 = geometry.extent_m
    box = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])
    corners = world_from_body_points(box[None], x_m[:, None], y_m[:, None], heading_rad[:, None])
    first, count = _beam_windows(origins, corners, lidar)
    per_beam = max(1, segments.shape[1] + discs.shape[1])
    start = 0
    while start < n:
        # As many scans as keep (scans x beams x obstacles) within the bound (at least one).
        stop = start + 1
        while stop < n and (stop + 1 - start) * int(count[start : stop + 1].max()) * per_beam <= _BATCH_ELEMENTS:
            stop += 1
        rows = slice(start, stop)
        centers = None if cell_centers_world_xy_m is None else cell_centers_world_xy_m[rows]
        states[rows] = _scan_block(
            origins[rows], geometry, poses[rows], segments[rows], discs[rows], lidar, centers, first[rows], count[rows]
        )
        start = stop
    return states


def _beam_windows(
    origins: NDArray[np.float64], corners_world: NDArray[np.float64], lidar: Lidar
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """:func:`_beam_window` of each scan as (first beam, number of beams); all beams start at 0."""
    rel = corners_world - origins[:, None, :]
    centre = rel.sum(axis=1) / rel.shape[1]
    centre_bearing = np.arctan2(centre[:, 1], centre[:, 0])
    offsets = wrap_angle(np.arctan2(rel[..., 1], rel[..., 0]) - centre_bearing[:, None])
    lo, hi = offsets.min(axis=1), offsets.max(axis=1)
    step = lidar.angular_step_rad
    first = np.floor((centre_bearing + lo + np.pi) / step).astype(np.int64) - 1
    last = np.ceil((centre_bearing + hi + np.pi) / step).astype(np.int64) + 1
    whole = hi - lo >= np.pi * 0.999
    return np.where(whole, 0, first % lidar.n_beams), np.where(whole, lidar.n_beams, last - first + 1)


#: Segments nearer the lidar than this [m] are always cast (their bearings are ill-conditioned).
_NEAR_SEGMENT_M = 1.0


def _segments_in_reach(
    origins: NDArray[np.float64],
    segments: NDArray[np.float64],
    first: NDArray[np.int64],
    count: NDArray[np.int64],
    lidar: Lidar,
) -> NDArray[np.float64]:
    """Each scan's segments that a beam of its window can hit within range, the rest dropped.

    A segment is dropped when the beams that span it, widened by two beams on each side, miss
    the scan's window, or when all of it lies farther than the range (plus 1 m): such a segment
    cannot be a beam's first hit within range (the margins dwarf rounding), so the ranges that
    :func:`scan_cell_states` uses are unchanged. Kept segments are moved to the front (their
    order does not matter to a minimum) and the array is cut to the most kept by a scan.
    """
    if segments.shape[1] == 0:
        return segments
    n_beams, step = lidar.n_beams, lidar.angular_step_rad
    qx = segments[:, :, 0, 0] - origins[:, 0, None]
    qy = segments[:, :, 0, 1] - origins[:, 1, None]
    ex = segments[:, :, 1, 0] - origins[:, 0, None]
    ey = segments[:, :, 1, 1] - origins[:, 1, None]
    sx, sy = ex - qx, ey - qy
    with np.errstate(divide="ignore", invalid="ignore"):
        along = np.clip(-(qx * sx + qy * sy) / (sx * sx + sy * sy), 0.0, 1.0)
        along = np.where(np.isfinite(along), along, 0.0)  # a point-like segment: its start
        nearest_m = np.hypot(qx + along * sx, qy + along * sy)
        a0 = np.arctan2(qy, qx)
        delta = np.mod(np.arctan2(ey, ex) - a0 + np.pi, 2.0 * np.pi) - np.pi
        k_lo = np.floor((np.minimum(a0, a0 + delta) + np.pi) / step) - 2
        span = np.ceil(np.abs(delta) / step) + 5
    k_lo = np.where(np.isfinite(k_lo), k_lo, 0).astype(np.int64)
    span = np.where(np.isfinite(span), span, n_beams).astype(np.int64)
    window_first, window_count = first[:, None], count[:, None]
    overlap = (
        (window_count >= n_beams)
        | (span >= n_beams)
        | (np.mod(k_lo - window_first, n_beams) < window_count)
        | (np.mod(window_first - k_lo, n_beams) < span)
    )
    finite = np.isfinite(segments).all(axis=(2, 3))
    keep = finite & ((nearest_m < _NEAR_SEGMENT_M) | (overlap & (nearest_m <= lidar.max_range_m + 1.0)))
    width = int(keep.sum(axis=1).max())
    order = np.argsort(~keep, axis=1, kind="stable")[:, :width]
    out = np.take_along_axis(segments, order[:, :, None, None], axis=1)
    out[~np.take_along_axis(keep, order, axis=1)] = np.nan
    return out


def _scan_block(
    origins: NDArray[np.float64],
    geometry: GridGeometry,
    poses: NDArray[np.float64],
    segments: NDArray[np.float64],
    discs: NDArray[np.float64],
    lidar: Lidar,
    cell_centers_world_xy_m: NDArray[np.float64] | None,
    first: NDArray[np.int64],
    count: NDArray[np.int64],
) -> NDArray[np.int8]:
    """The body of :func:`scan_cell_states` with a leading scan axis (same arithmetic)."""
    n = origins.shape[0]
    x_m, y_m = poses[:, 0, None, None], poses[:, 1, None, None]
    cos_h, sin_h = np.cos(poses[:, 2])[:, None, None], np.sin(poses[:, 2])[:, None, None]
    ox, oy = origins[:, 0, None, None], origins[:, 1, None, None]
    if cell_centers_world_xy_m is None:
        centers = _body_cell_centers(geometry)
        px, py = centers[..., 0], centers[..., 1]
        rel_x = (cos_h * px - sin_h * py + x_m) - ox
        rel_y = (sin_h * px + cos_h * py + y_m) - oy
    else:
        rel_x = cell_centers_world_xy_m[..., 0] - ox
        rel_y = cell_centers_world_xy_m[..., 1] - oy
    width = int(count.max())
    offset = np.arange(width)
    in_window = offset[None, :] < count[:, None]
    beams = (first[:, None] + offset[None, :]) % lidar.n_beams
    cos, sin = beam_directions(lidar.n_beams)
    dx, dy = cos[beams], sin[beams]
    segments = _segments_in_reach(origins, segments, first, count, lidar)
    ranges = first_hit_distances_batch(origins, dx, dy, segments, discs)
    hit = (ranges <= lidar.max_range_m) & in_window
    ranges = np.where(hit, ranges, float(lidar.max_range_m))

    r_cell = np.hypot(rel_x, rel_y)
    bearing = np.arctan2(rel_y, rel_x)
    beam_index = np.rint((bearing + np.pi) / lidar.angular_step_rad).astype(np.int64) % lidar.n_beams
    local = (beam_index - first[:, None, None]) % lidar.n_beams
    cast = local < count[:, None, None]
    picked = np.take_along_axis(ranges, np.where(cast, local, 0).reshape(n, -1), axis=1).reshape(local.shape)
    r_beam = np.where(cast, picked, 0.0)
    states = np.where(r_cell < r_beam, np.int8(CellState.FREE), np.int8(CellState.UNKNOWN))

    scan, beam = np.nonzero(hit)
    if scan.size:
        r_hit = ranges[scan, beam]
        px0, py0 = poses[scan, 0], poses[scan, 1]
        off_x = (origins[scan, 0] + r_hit * dx[scan, beam]) - px0
        off_y = (origins[scan, 1] + r_hit * dy[scan, beam]) - py0
        c, s = cos_h[scan, 0, 0], sin_h[scan, 0, 0]
        ends_grid = np.empty((r_hit.size, 2))
        ends_grid[:, 0] = c * off_x + s * off_y
        ends_grid[:, 1] = -s * off_x + c * off_y
        ij, inside = geometry.ij_from_xy(ends_grid)
        states[scan[inside], ij[inside, 0], ij[inside, 1]] = CellState.OCCUPIED
    return states


def standard_grid(cell_states: ArrayLike, model: InverseSensorModel) -> NDArray[np.float64]:
    """Occupancy probabilities of the one-shot standard grid from :class:`CellState` codes."""
    return model.probabilities[np.asarray(cell_states, dtype=np.int64)]
