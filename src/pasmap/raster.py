"""Which grid cells shapes cover: discs (pedestrians) and oriented rectangles (vehicles, shelters).

Exact tests in the grid frame: a disc covers a cell when its centre is within its radius of the
cell square; a rectangle covers a cell when the separating-axis test finds no separating axis.
Touching counts as covering. The ``*_batch`` forms do many maps (time steps) at once.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pasmap.grid import GridGeometry

__all__ = [
    "cells_covered_by_discs",
    "cells_covered_by_discs_batch",
    "cells_covered_by_rectangles",
    "cells_covered_by_rectangles_batch",
]


def cells_covered_by_discs_batch(
    geometry: GridGeometry, centers_xy_m: ArrayLike, radii_m: ArrayLike, present: ArrayLike | None = None
) -> NDArray[np.bool_]:
    """Cells that intersect any disc, for T maps at once.

    Parameters
    ----------
    geometry : GridGeometry
    centers_xy_m : array_like of shape (T, D, 2)
        Disc centres in the grid frame [m].
    radii_m : array_like broadcastable to (T, D)
        Radii [m].
    present : array_like of shape (T, D), bool, optional
        Which discs exist in each map (all if None).

    Returns
    -------
    ndarray of shape (T, rows, cols), bool
    """
    centers = np.asarray(centers_xy_m, dtype=float)
    n_maps, n_discs = centers.shape[:2]
    covered = np.zeros((n_maps, *geometry.shape), dtype=bool)
    if n_discs == 0 or n_maps == 0:
        return covered
    radii = np.broadcast_to(np.asarray(radii_m, dtype=float), (n_maps, n_discs))
    alive = np.ones((n_maps, n_discs), bool) if present is None else np.asarray(present, dtype=bool)
    half = geometry.resolution_m / 2.0
    cells = geometry.cell_centers_xy_m()
    for d in range(n_discs):
        cx = centers[:, d, 0, None, None]
        cy = centers[:, d, 1, None, None]
        gap_x = np.maximum(np.abs(cells[None, ..., 0] - cx) - half, 0.0)
        gap_y = np.maximum(np.abs(cells[None, ..., 1] - cy) - half, 0.0)
        hit = gap_x * gap_x + gap_y * gap_y <= (radii[:, d, None, None] ** 2)
        covered |= hit & alive[:, d, None, None]
    return covered


def cells_covered_by_rectangles_batch(
    geometry: GridGeometry,
    centers_xy_m: ArrayLike,
    headings_rad: ArrayLike,
    lengths_m: ArrayLike,
    widths_m: ArrayLike,
    present: ArrayLike | None = None,
) -> NDArray[np.bool_]:
    """Cells that intersect any oriented rectangle (separating-axis theorem), for T maps at once.

    Parameters
    ----------
    geometry : GridGeometry
    centers_xy_m : array_like of shape (T, R, 2)
        Rectangle centres in the grid frame [m].
    headings_rad : array_like of shape (T, R)
        Orientation of each rectangle's length axis in the grid frame [rad].
    lengths_m, widths_m : array_like broadcastable to (T, R)
        Extents along and across the heading [m].
    present : array_like of shape (T, R), bool, optional

    Returns
    -------
    ndarray of shape (T, rows, cols), bool
    """
    centers = np.asarray(centers_xy_m, dtype=float)
    n_maps, n_rects = centers.shape[:2]
    covered = np.zeros((n_maps, *geometry.shape), dtype=bool)
    if n_rects == 0 or n_maps == 0:
        return covered
    shape = (n_maps, n_rects)
    headings = np.broadcast_to(np.asarray(headings_rad, dtype=float), shape)
    half_len = np.broadcast_to(np.asarray(lengths_m, dtype=float), shape) / 2.0
    half_wid = np.broadcast_to(np.asarray(widths_m, dtype=float), shape) / 2.0
    alive = np.ones(shape, bool) if present is None else np.asarray(present, dtype=bool)
    half = geometry.resolution_m / 2.0
    cells = geometry.cell_centers_xy_m()
    x0, x1, y0, y1 = geometry.extent_m
    for r in range(n_rects):
        # Skip rectangles whose bounding circle misses the grid in every map.
        reach = np.hypot(half_len[:, r], half_wid[:, r])
        near = (
            alive[:, r]
            & (centers[:, r, 0] + reach >= x0)
            & (centers[:, r, 0] - reach <= x1)
            & (centers[:, r, 1] + reach >= y0)
            & (centers[:, r, 1] - reach <= y1)
        )
        if not near.any():
            continue
        idx = np.flatnonzero(near)
        theta = headings[idx, r, None, None]
        cos_t, sin_t = np.cos(theta), np.sin(theta)
        c, s = np.abs(cos_t), np.abs(sin_t)
        hl, hw = half_len[idx, r, None, None], half_wid[idx, r, None, None]
        dx = cells[None, ..., 0] - centers[idx, r, 0, None, None]
        dy = cells[None, ..., 1] - centers[idx, r, 1, None, None]
        overlap = (np.abs(dx) <= half + hl * c + hw * s) & (np.abs(dy) <= half + hl * s + hw * c)
        overlap &= np.abs(dx * cos_t + dy * sin_t) <= hl + half * (c + s)
        overlap &= np.abs(-dx * sin_t + dy * cos_t) <= hw + half * (c + s)
        covered[idx] |= overlap
    return covered


def cells_covered_by_discs(geometry: GridGeometry, centers_xy_m: ArrayLike, radii_m: ArrayLike) -> NDArray[np.bool_]:
    """Cells that intersect any disc; centres (D, 2) in the grid frame, radii (D,) or scalar [m].

    Returns an array of shape (rows, cols), bool.
    """
    centers = np.asarray(centers_xy_m, dtype=float).reshape(1, -1, 2)
    radii = np.broadcast_to(np.asarray(radii_m, dtype=float), (centers.shape[1],))[None]
    return cells_covered_by_discs_batch(geometry, centers, radii)[0]


def cells_covered_by_rectangles(
    geometry: GridGeometry,
    centers_xy_m: ArrayLike,
    headings_rad: ArrayLike,
    lengths_m: ArrayLike,
    widths_m: ArrayLike,
) -> NDArray[np.bool_]:
    """Cells that intersect any oriented rectangle; centres (R, 2), headings, lengths, widths (R,).

    Returns an array of shape (rows, cols), bool.
    """
    centers = np.asarray(centers_xy_m, dtype=float).reshape(1, -1, 2)
    n = centers.shape[1]
    return cells_covered_by_rectangles_batch(
        geometry,
        centers,
        np.broadcast_to(np.asarray(headings_rad, dtype=float), (n,))[None],
        np.broadcast_to(np.asarray(lengths_m, dtype=float), (n,))[None],
        np.broadcast_to(np.asarray(widths_m, dtype=float), (n,))[None],
    )[0]
