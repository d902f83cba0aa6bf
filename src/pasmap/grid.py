"""Occupancy-grid geometry: cells <-> metric coordinates in the grid's own frame.

Rows index ``y`` and columns index ``x`` (image convention with the origin at the lower left):
cell ``(i, j)`` covers ``x in [x0 + j r, x0 + (j + 1) r)`` and ``y in [y0 + i r, y0 + (i + 1) r)``
where ``(x0, y0) = origin_xy_m`` and ``r = resolution_m``. For a driver-frame grid the frame is the
vehicle's body frame (x forward, y left), so columns run ahead of the car and rows across it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pasmap.logodds import log_odds_from_probability, probability_from_log_odds

__all__ = ["GridGeometry", "OccupancyGrid"]


@dataclass(frozen=True)
class GridGeometry:
    """A regular 2-D grid.

    Attributes
    ----------
    origin_xy_m : tuple of float
        Lower-left corner of cell (0, 0) in the grid frame [m].
    resolution_m : float
        Cell side [m].
    shape : tuple of int
        ``(rows, cols)``: rows along y, columns along x.
    """

    origin_xy_m: tuple[float, float]
    resolution_m: float
    shape: tuple[int, int]

    def __post_init__(self) -> None:
        if not self.resolution_m > 0:
            raise ValueError(f"resolution_m must be positive, got {self.resolution_m}")
        rows, cols = self.shape
        if int(rows) != rows or int(cols) != cols or rows < 1 or cols < 1:
            raise ValueError(f"shape must be two positive integers, got {self.shape}")

    @classmethod
    def ahead_of_vehicle(
        cls,
        ahead_m: float,
        half_width_m: float,
        resolution_m: float,
        front_offset_m: float,
    ) -> GridGeometry:
        """A grid in a vehicle's body frame starting at its front bumper.

        Parameters
        ----------
        ahead_m : float
            Extent ahead of the front bumper [m].
        half_width_m : float
            Extent to each side of the vehicle's centre line [m].
        resolution_m : float
            Cell side [m].
        front_offset_m : float
            Distance from the body-frame origin (vehicle centre) to the front bumper [m].
        """
        if ahead_m <= 0 or half_width_m <= 0:
            raise ValueError("grid extents ahead_m and half_width_m must be positive")
        cols = round(ahead_m / resolution_m)
        rows = round(2.0 * half_width_m / resolution_m)
        return cls((float(front_offset_m), -float(half_width_m)), float(resolution_m), (rows, cols))

    @property
    def n_cells(self) -> int:
        """Number of cells, rows * cols."""
        return int(self.shape[0] * self.shape[1])

    @property
    def extent_m(self) -> tuple[float, float, float, float]:
        """``(x_min, x_max, y_min, y_max)`` of the grid [m] (matplotlib's ``extent`` order)."""
        x0, y0 = self.origin_xy_m
        rows, cols = self.shape
        return (x0, x0 + cols * self.resolution_m, y0, y0 + rows * self.resolution_m)

    def cell_centers_xy_m(self) -> NDArray[np.float64]:
        """Centres of all cells, shape (rows, cols, 2) [m]."""
        rows, cols = self.shape
        x = self.origin_xy_m[0] + (np.arange(cols) + 0.5) * self.resolution_m
        y = self.origin_xy_m[1] + (np.arange(rows) + 0.5) * self.resolution_m
        xx, yy = np.meshgrid(x, y)
        return np.stack([xx, yy], axis=-1)

    def ij_from_xy(self, xy_m: ArrayLike) -> tuple[NDArray[np.int64], NDArray[np.bool_]]:
        """Cell indices of points, and whether each point lies inside the grid.

        Parameters
        ----------
        xy_m : array_like of shape (..., 2)
            Points in the grid frame [m].

        Returns
        -------
        ij : ndarray of shape (..., 2), int
            ``(row, col)``; meaningful only where ``inside`` is True.
        inside : ndarray of shape (...), bool
            True where the point is within the grid (lower/left edges inclusive).
        """
        p = np.asarray(xy_m, dtype=float)
        col = np.floor((p[..., 0] - self.origin_xy_m[0]) / self.resolution_m)
        row = np.floor((p[..., 1] - self.origin_xy_m[1]) / self.resolution_m)
        rows, cols = self.shape
        finite = np.isfinite(col) & np.isfinite(row)
        inside = finite & (row >= 0) & (row < rows) & (col >= 0) & (col < cols)
        ij = np.stack([np.where(finite, row, -1), np.where(finite, col, -1)], axis=-1)
        return ij.astype(np.int64), inside

    def xy_from_ij(self, ij: ArrayLike) -> NDArray[np.float64]:
        """Centres of cells ``(row, col)``, shape (..., 2) [m]; raises for indices outside the grid."""
        idx = np.asarray(ij)
        rows, cols = self.shape
        if idx.size and (
            idx[..., 0].min() < 0 or idx[..., 0].max() >= rows or idx[..., 1].min() < 0 or idx[..., 1].max() >= cols
        ):
            raise ValueError(f"cell index outside grid of shape {self.shape}")
        x = self.origin_xy_m[0] + (idx[..., 1] + 0.5) * self.resolution_m
        y = self.origin_xy_m[1] + (idx[..., 0] + 0.5) * self.resolution_m
        return np.stack([x, y], axis=-1).astype(float)


@dataclass(frozen=True)
class OccupancyGrid:
    """A grid geometry with per-cell occupancy log-odds; updates return new grids."""

    geometry: GridGeometry
    log_odds: NDArray[np.float64]

    def __post_init__(self) -> None:
        if self.log_odds.shape != self.geometry.shape:
            raise ValueError(f"log_odds shape {self.log_odds.shape} != grid shape {self.geometry.shape}")

    @classmethod
    def from_probability(cls, geometry: GridGeometry, probability: ArrayLike) -> OccupancyGrid:
        """Build a grid from occupancy probabilities (checked to be in [0, 1])."""
        return cls(geometry, log_odds_from_probability(probability, "occupancy probability"))

    @property
    def probability(self) -> NDArray[np.float64]:
        """Occupancy probability of each cell, shape (rows, cols)."""
        return probability_from_log_odds(self.log_odds)
