"""The standard (ego-only, one-shot) grid from *measured* ranges, in any grid frame.

The same rule as :func:`pasmap.lidar.scan_cell_states`, which ray-casts against known geometry:
a cell is free when the beam nearest to its bearing passes its centre before ending, occupied
when a beam's end point lies in it, unknown otherwise. Here the ranges come from the sensor
(``inf`` = no return: the beam is free out to the lidar's maximum range).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pasmap.geometry import wrap_angle
from pasmap.grid import GridGeometry
from pasmap.lidar import CellState, Lidar

__all__ = ["BeamEnds", "beam_ends", "cell_states_from_ranges"]


class BeamEnds:
    """The measured sweep prepared once per frame: free length per beam and hit end points.

    Attributes
    ----------
    origin_xy_m : ndarray of shape (2,)
    heading_rad : float
        Direction of beam ``n_beams / 2`` (the sensor's forward axis).
    heading_rad : float
        Sensor heading wrapped to [-pi, pi).
    free_range_sq_m2 : ndarray of shape (3 n_beams,)
        Square of how far each beam saw free space [m^2], three times over (index ``k + n_beams``
        for beam ``k``, and its neighbours either side wrap around).
    ends_xy_m : ndarray of shape (n_hits, 2)
        World positions of the returns [m].
    """

    def __init__(
        self,
        origin_xy_m: NDArray[np.float64],
        heading_rad: float,
        free_range_sq_m2: NDArray[np.float64],
        ends_xy_m: NDArray[np.float64],
    ) -> None:
        self.origin_xy_m = origin_xy_m
        self.heading_rad = heading_rad
        self.free_range_sq_m2 = free_range_sq_m2
        self.ends_xy_m = ends_xy_m


def beam_ends(
    ranges_m: NDArray[np.float64], origin_xy_m: NDArray[np.float64], heading_rad: float, lidar: Lidar
) -> BeamEnds:
    """Free lengths and return points of one sweep (``ranges_m`` beyond the range count as no return)."""
    origin = np.asarray(origin_xy_m, dtype=float)
    n = ranges_m.shape[0]
    max_range = float(lidar.max_range_m)
    hit = ranges_m <= max_range
    # Three copies of the squared free lengths: a beam index computed from a bearing in
    # [-2 pi, 2 pi] plus n_beams always lands inside, which replaces a modulo per cell by one
    # offset. fmin(r, max) is where(r <= max, r, max) (NaN included: fmin takes the number).
    table = np.empty(3 * n)
    free = np.fmin(ranges_m, max_range)
    np.multiply(free, free, out=free)
    table.reshape(3, n)[:] = free
    dir_x, dir_y = _rotated_directions(lidar, float(heading_rad))
    beams = np.flatnonzero(hit)
    r = ranges_m.take(beams)
    ends = np.empty((r.size, 2))
    np.add(origin[0], np.multiply(r, dir_x.take(beams)), out=ends[:, 0])
    np.add(origin[1], np.multiply(r, dir_y.take(beams), out=r), out=ends[:, 1])
    return BeamEnds(origin, float(wrap_angle(heading_rad)), table, ends)


_ROTATED: dict[tuple[int, float, float, float], tuple[NDArray[np.float64], NDArray[np.float64]]] = {}


def _rotated_directions(lidar: Lidar, heading_rad: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """World directions of the beams at ``heading_rad``: ``cos h cos a - sin h sin a`` and ``sin h cos a + cos h sin a``.

    cos(h + a) written as the sum keeps the sensor-frame directions computed once per lidar (at
    h = 0 it is bit-identical to cos(a), sin(a)); the products are kept per heading (a vehicle's
    sensor keeps its heading for many frames), a few at a time.
    """
    key = (lidar.n_beams, lidar.max_range_m, heading_rad, math.copysign(1.0, heading_rad))  # -0.0 is its own
    found = _ROTATED.get(key)
    if found is None:
        cos_a, sin_a = _directions(lidar)
        ch, sh = float(np.cos(heading_rad)), float(np.sin(heading_rad))
        found = (ch * cos_a - sh * sin_a, sh * cos_a + ch * sin_a)
        if len(_ROTATED) >= 16:
            _ROTATED.clear()
        _ROTATED[key] = found
    return found


_DIRECTIONS: dict[tuple[int, float], tuple[NDArray[np.float64], NDArray[np.float64]]] = {}


def _directions(lidar: Lidar) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    key = (lidar.n_beams, lidar.max_range_m)
    if key not in _DIRECTIONS:
        angles = lidar.angles_rad()
        _DIRECTIONS[key] = (np.cos(angles), np.sin(angles))
    return _DIRECTIONS[key]


def cell_states_from_ranges(
    sweep: BeamEnds,
    lidar: Lidar,
    geometry: GridGeometry,
    grid_pose: tuple[float, float, float],
    cell_x_m: NDArray[np.floating[Any]],
    cell_y_m: NDArray[np.floating[Any]],
    relative: bool = False,
) -> NDArray[np.int8]:
    """:class:`pasmap.lidar.CellState` code of every cell of a grid posed at ``grid_pose``.

    Parameters
    ----------
    sweep : BeamEnds
        From :func:`beam_ends`.
    lidar : Lidar
    geometry : GridGeometry
        The grid in its own frame.
    grid_pose : (x_m, y_m, heading_rad)
        Pose of the grid frame in the world.
    cell_x_m, cell_y_m : ndarray broadcastable to (rows, cols)
        World coordinates of the cell centres (separate arrays: numpy is slow on a trailing
        axis of length 2; a world-aligned grid passes a row and a column). Bearings and
        distances are computed in their dtype (the mapper passes float32 for its world grid,
        three times faster in ``arctan2``; float64 reproduces the batch pipeline bit for bit).
    relative : bool
        The cell coordinates are already relative to the sweep's origin.

    Returns
    -------
    ndarray of shape (rows, cols), int8
    """
    dx = cell_x_m if relative else cell_x_m - sweep.origin_xy_m[0]
    dy = cell_y_m if relative else cell_y_m - sweep.origin_xy_m[1]
    # bearing - heading + pi, over the step, rounded: in place, in the cells' dtype.
    index = np.arctan2(dy, dx)
    if sweep.heading_rad != 0.0:  # x - 0.0 is x
        np.subtract(index, sweep.heading_rad, out=index)
    np.add(index, np.pi, out=index)
    np.divide(index, lidar.angular_step_rad, out=index)
    np.rint(index, out=index)
    # The table from the middle copy on: an index in [-n_beams, 2 n_beams) reads the entry that
    # index + n_beams reads in the whole table (a negative one counts from the end, a period on).
    ahead = sweep.free_range_sq_m2[lidar.n_beams :]
    # Squared distances instead of numpy's slow hypot: the same comparison up to rounding at an
    # exact tie (the batch-equality test would show a difference).
    free = dx * dx + dy * dy < ahead.take(index.astype(np.intp))
    if free.shape != geometry.shape:
        raise ValueError(f"cell coordinates give shape {free.shape}, the grid has {geometry.shape}")
    # FREE (0) where free, UNKNOWN (2) elsewhere.
    states = np.logical_not(free).view(np.int8)
    states <<= 1
    if sweep.ends_xy_m.shape[0]:
        px, py, heading = grid_pose
        rows, cols = geometry.shape
        res = geometry.resolution_m
        if heading == 0.0:
            # Both coordinates at once (x - 0.0 is x, x / 1.0 is x: those steps are skipped).
            cell = sweep.ends_xy_m
            if px != 0.0 or py != 0.0:
                cell = cell - np.array([px, py])
            cell = cell - np.asarray(geometry.origin_xy_m, dtype=float)
            if res != 1.0:
                np.divide(cell, res, out=cell)
            np.floor(cell, out=cell)
            col, row = cell[:, 0], cell[:, 1]
        else:
            ex = sweep.ends_xy_m[:, 0] - px
            ey = sweep.ends_xy_m[:, 1] - py
            c, s = np.cos(heading), np.sin(heading)
            ex, ey = c * ex + s * ey, -s * ex + c * ey
            col = np.floor((ex - geometry.origin_xy_m[0]) / res)
            row = np.floor((ey - geometry.origin_xy_m[1]) / res)
        inside = (row >= 0) & (row < rows) & (col >= 0) & (col < cols)
        flat = row[inside].astype(np.intp) * cols + col[inside].astype(np.intp)
        states.reshape(-1)[flat] = CellState.OCCUPIED
    return states
