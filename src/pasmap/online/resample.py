"""Resampling a grid laid in one frame (an observed driver's body frame) into the world grid.

Each world cell takes the value of the source cell that contains its centre (nearest-cell
lookup); world cells whose centre falls outside the source grid get ``fill``. Only the world
cells inside the source grid's bounding box are transformed.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from pasmap.grid import GridGeometry

__all__ = ["block_index", "resample_block", "resample_into_world", "sample_world"]


def resample_block(
    values: NDArray[np.float64],
    source: GridGeometry,
    source_pose: tuple[float, float, float],
    world: GridGeometry,
) -> tuple[tuple[slice, slice], NDArray[np.float64], NDArray[np.bool_]] | None:
    """The world block that a posed source grid can cover, its values and coverage.

    Returns ``((rows, cols), block_values, inside)`` with slices into the world grid (values are
    0 where ``inside`` is False), or None when the source grid misses the world grid.
    """
    found = block_index(source, source_pose, world)
    if found is None:
        return None
    where, flat, inside = found
    return where, np.where(inside, values.reshape(-1).take(flat, mode="clip"), 0.0), inside


def block_index(
    source: GridGeometry, source_pose: tuple[float, float, float], world: GridGeometry
) -> tuple[tuple[slice, slice], NDArray[np.intp], NDArray[np.bool_]] | None:
    """Where :func:`resample_block` reads: the world block, the flat source index of each block cell and coverage.

    ``values.reshape(-1).take(flat, mode="clip")`` are a source grid's values in the block
    (meaningful where ``inside``); one index serves every grid laid in the same source frame.
    None when the source grid misses the world grid.
    """
    px, py, heading = source_pose
    c, s = math.cos(heading), math.sin(heading)
    # World bounding box of the source grid: its centre plus the rotated half extents.
    x0, x1, y0, y1 = source.extent_m
    hx, hy = (x1 - x0) / 2.0, (y1 - y0) / 2.0
    mx, my = (x0 + x1) / 2.0, (y0 + y1) / 2.0
    cx, cy = px + c * mx - s * my, py + s * mx + c * my
    rx, ry = abs(c) * hx + abs(s) * hy, abs(s) * hx + abs(c) * hy
    res = world.resolution_m
    wx0, wy0 = world.origin_xy_m
    rows, cols = world.shape
    j0 = max(math.floor((cx - rx - wx0) / res), 0)
    j1 = min(math.ceil((cx + rx - wx0) / res), cols)
    i0 = max(math.floor((cy - ry - wy0) / res), 0)
    i1 = min(math.ceil((cy + ry - wy0) / res), rows)
    if i0 >= i1 or j0 >= j1:
        return None
    # Source-grid column and row (in cells, fractional) of each block cell centre: each is a
    # sum of a row term and a column term, so only two 2-D additions are needed.
    inv = 1.0 / source.resolution_m
    sx0, sy0 = source.origin_xy_m
    centres = _cell_centres(max(rows, cols), res)  # (k + 0.5) res
    ex = wx0 + centres[j0:j1] - px
    ey = wy0 + centres[i0:i1] - py
    srows, scols = source.shape
    if heading == 0.0:
        # c = 1 and s = 0: the column depends on the block column only and the row on the block
        # row only (the other term is a zero, which changes neither the comparisons nor the
        # truncation), so both are worked out along one axis.
        col_j = (c * ex - sx0) * inv
        row_i = (c * ey - sy0) * inv
        in_j = (col_j >= 0) & (col_j < scols)
        in_i = (row_i >= 0) & (row_i < srows)
        flat = (row_i.astype(np.intp) * scols)[:, None] + col_j.astype(np.intp)[None, :]
        return (slice(i0, i1), slice(j0, j1)), flat, in_i[:, None] & in_j[None, :]
    col = ((c * ex - sx0) * inv)[None, :] + (s * ey * inv)[:, None]
    row = (-s * ex * inv)[None, :] + ((c * ey - sy0) * inv)[:, None]
    inside = (col >= 0) & (col < scols) & (row >= 0) & (row < srows)
    flat = row.astype(np.intp) * scols + col.astype(np.intp)  # truncation = floor where inside
    return (slice(i0, i1), slice(j0, j1)), flat, inside


_CENTRES: dict[tuple[int, float], NDArray[np.float64]] = {}


def _cell_centres(n: int, resolution_m: float) -> NDArray[np.float64]:
    """``(k + 0.5) * resolution_m`` for k < n, kept per grid size (read-only)."""
    key = (n, resolution_m)
    found = _CENTRES.get(key)
    if found is None:
        if len(_CENTRES) >= 16:
            _CENTRES.clear()
        found = np.asarray((np.arange(n) + 0.5) * resolution_m, dtype=np.float64)
        found.flags.writeable = False
        _CENTRES[key] = found
    return found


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
    found = resample_block(values, source, source_pose, world)
    if found is not None:
        where, block, inside = found
        out[where] = np.where(inside, block, fill)
        covered[where] = inside
    return out, covered


def sample_world(
    world_values: NDArray[np.float64], world: GridGeometry, points_xy_m: NDArray[np.float64], fill: float = np.nan
) -> NDArray[np.float64]:
    """Values of the world cells that contain ``points_xy_m`` (..., 2) [m]; ``fill`` outside."""
    ij, inside = world.ij_from_xy(points_xy_m)
    out = np.full(inside.shape, fill, dtype=float)
    out[inside] = world_values[ij[inside, 0], ij[inside, 1]]
    return out
