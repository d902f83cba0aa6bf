"""The standard (ego-only, one-shot) grid from *measured* ranges, in any grid frame.

The same rule as :func:`pasmap.lidar.scan_cell_states`, which ray-casts against known geometry:
a cell is free when the beam nearest to its bearing passes its centre before ending, occupied
when a beam's end point lies in it, unknown otherwise. Here the ranges come from the sensor
(``inf`` = no return: the beam is free out to the lidar's maximum range).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from pasmap.geometry import body_from_world_points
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
    free_range_m : ndarray of shape (n_beams,)
        How far each beam saw free space [m].
    ends_xy_m : ndarray of shape (n_hits, 2)
        World positions of the returns [m].
    """

    def __init__(
        self, origin_xy_m: NDArray[np.float64], heading_rad: float, free_range_m: NDArray[np.float64], ends_xy_m: NDArray[np.float64]
    ) -> None:
        self.origin_xy_m = origin_xy_m
        self.heading_rad = heading_rad
        self.free_range_m = free_range_m
        self.ends_xy_m = ends_xy_m


def beam_ends(ranges_m: NDArray[np.float64], origin_xy_m: NDArray[np.float64], heading_rad: float, lidar: Lidar) -> BeamEnds:
    """Free lengths and return points of one sweep (``ranges_m`` beyond the range count as no return)."""
    origin = np.asarray(origin_xy_m, dtype=float)
    hit = ranges_m <= lidar.max_range_m
    free = np.where(hit, ranges_m, float(lidar.max_range_m))
    angles = heading_rad + lidar.angles_rad()[hit]
    ends = origin + ranges_m[hit, None] * np.stack([np.cos(angles), np.sin(angles)], -1)
    return BeamEnds(origin, float(heading_rad), free, ends)


def cell_states_from_ranges(
    sweep: BeamEnds,
    lidar: Lidar,
    geometry: GridGeometry,
    grid_pose: tuple[float, float, float],
    cell_centers_world_xy_m: NDArray[np.float64],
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
    cell_centers_world_xy_m : ndarray of shape (rows, cols, 2)
        World positions of the cell centres.

    Returns
    -------
    ndarray of shape (rows, cols), int8
    """
    rel = cell_centers_world_xy_m - sweep.origin_xy_m
    r_cell = np.hypot(rel[..., 0], rel[..., 1])
    bearing = np.arctan2(rel[..., 1], rel[..., 0]) - sweep.heading_rad
    beam = np.rint((bearing + np.pi) / lidar.angular_step_rad).astype(np.int64) % lidar.n_beams
    states = np.full(geometry.shape, CellState.UNKNOWN, dtype=np.int8)
    states[r_cell < sweep.free_range_m[beam]] = CellState.FREE
    if sweep.ends_xy_m.shape[0]:
        ends = body_from_world_points(sweep.ends_xy_m, *grid_pose)
        ij, inside = geometry.ij_from_xy(ends)
        ij = ij[inside]
        states[ij[:, 0], ij[:, 1]] = CellState.OCCUPIED
    return states
