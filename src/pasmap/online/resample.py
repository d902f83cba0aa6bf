"""Resampling a grid laid in one frame (an observed driver's body frame) into the world grid.

Each world cell takes the value of the source cell that contains its centre (nearest-cell
lookup); world cells whose centre falls outside the source grid get ``fill``. Only the world
cells inside the source grid's bounding box are transformed.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from pasmap.geometry import body_from_world_points, world_from_body_points
from pasmap.grid import GridGeometry

__all__ = ["resample_into_world"]


def resample_into_world(
    values: NDArray[np.float64],
    source: GridGeometry,
    source_pose: tuple[float, float, float],
    world: GridGeometry,
    fill: float = np.nan,
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Values of a posed source grid at the world grid's cell centres.

    Parameters
    ----------
    values : ndarray of shape source.shape
    source : GridGeometry
        The source grid in its own frame.
    source_pose : (x_m, y_m, heading_rad)
        Pose of the source frame in the world.
    world : GridGeometry
        A world-aligned grid (its frame is the world frame).
    fill : float
        Value where no source cell covers a world cell.

    Returns
    -------
    resampled : ndarray of shape world.shape
    covered : ndarray of shape world.shape, bool
    """
    out = np.full(world.shape, fill, dtype=float)
    covered = np.zeros(world.shape, dtype=bool)
    x0, x1, y0, y1 = source.extent_m
    corners = world_from_body_points(np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]]), *source_pose)
    res = world.resolution_m
    wx0, wy0 = world.origin_xy_m
    rows, cols = world.shape
    j0 = max(int(np.floor((corners[:, 0].min() - wx0) / res)), 0)
    j1 = min(int(np.ceil((corners[:, 0].max() - wx0) / res)), cols)
    i0 = max(int(np.floor((corners[:, 1].min() - wy0) / res)), 0)
    i1 = min(int(np.ceil((corners[:, 1].max() - wy0) / res)), rows)
    if i0 >= i1 or j0 >= j1:
        return out, covered
    xs = wx0 + (np.arange(j0, j1) + 0.5) * res
    ys = wy0 + (np.arange(i0, i1) + 0.5) * res
    centres = np.stack(np.meshgrid(xs, ys), axis=-1)
    ij, inside = source.ij_from_xy(body_from_world_points(centres, *source_pose))
    block = np.full(inside.shape, fill, dtype=float)
    block[inside] = values[ij[inside, 0], ij[inside, 1]]
    out[i0:i1, j0:j1] = block
    covered[i0:i1, j0:j1] = inside
    return out, covered
