"""Which grid cells shapes cover: discs (pedestrians) and oriented rectangles (vehicles, shelters).

Exact tests in the grid frame: a disc covers a cell when its centre is within its radius of the
cell square; a rectangle covers a cell when the separating-axis test finds no separating axis.
Touching counts as covering.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pasmap.grid import GridGeometry

__all__ = ["cells_covered_by_discs", "cells_covered_by_rectangles"]


def cells_covered_by_discs(
    geometry: GridGeometry, centers_xy_m: ArrayLike, radii_m: ArrayLike
) -> NDArray[np.bool_]:
    """Cells that intersect any disc.

    Parameters
    ----------
    geometry : GridGeometry
    centers_xy_m : array_like of shape (D, 2)
        Disc centres in the grid frame [m].
    radii_m : array_like of shape (D,) or scalar
        Radii [m].

    Returns
    -------
    ndarray of shape (rows, cols), bool
    """
    centers = np.asarray(centers_xy_m, dtype=float).reshape(-1, 2)
    radii = np.broadcast_to(np.asarray(radii_m, dtype=float), (centers.shape[0],))
    covered = np.zeros(geometry.shape, dtype=bool)
    if centers.shape[0] == 0:
        return covered
    half = geometry.resolution_m / 2.0
    cells = geometry.cell_centers_xy_m()
    for (cx, cy), radius in zip(centers, radii, strict=True):
        gap_x = np.maximum(np.abs(cells[..., 0] - cx) - half, 0.0)
        gap_y = np.maximum(np.abs(cells[..., 1] - cy) - half, 0.0)
        covered |= gap_x * gap_x + gap_y * gap_y <= radius * radius
    return covered


def cells_covered_by_rectangles(
    geometry: GridGeometry,
    centers_xy_m: ArrayLike,
    headings_rad: ArrayLike,
    lengths_m: ArrayLike,
    widths_m: ArrayLike,
) -> NDArray[np.bool_]:
    """Cells that intersect any oriented rectangle (separating-axis theorem).

    Parameters
    ----------
    geometry : GridGeometry
    centers_xy_m : array_like of shape (R, 2)
        Rectangle centres in the grid frame [m].
    headings_rad : array_like of shape (R,)
        Orientation of each rectangle's length axis in the grid frame [rad].
    lengths_m, widths_m : array_like of shape (R,)
        Extents along and across the heading [m].

    Returns
    -------
    ndarray of shape (rows, cols), bool
    """
    centers = np.asarray(centers_xy_m, dtype=float).reshape(-1, 2)
    n = centers.shape[0]
    headings = np.broadcast_to(np.asarray(headings_rad, dtype=float), (n,))
    lengths = np.broadcast_to(np.asarray(lengths_m, dtype=float), (n,))
    widths = np.broadcast_to(np.asarray(widths_m, dtype=float), (n,))
    covered = np.zeros(geometry.shape, dtype=bool)
    half = geometry.resolution_m / 2.0
    cells = geometry.cell_centers_xy_m()
    for (cx, cy), theta, length, width in zip(centers, headings, lengths, widths, strict=True):
        c, s = abs(np.cos(theta)), abs(np.sin(theta))
        hl, hw = length / 2.0, width / 2.0
        dx = cells[..., 0] - cx
        dy = cells[..., 1] - cy
        along = dx * np.cos(theta) + dy * np.sin(theta)
        across = -dx * np.sin(theta) + dy * np.cos(theta)
        overlap = (
            (np.abs(dx) <= half + hl * c + hw * s)
            & (np.abs(dy) <= half + hl * s + hw * c)
            & (np.abs(along) <= hl + half * (c + s))
            & (np.abs(across) <= hw + half * (c + s))
        )
        covered |= overlap
    return covered
