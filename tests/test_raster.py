"""Ground-truth rasterisation of discs and rectangles against point-sampling references."""

from __future__ import annotations

import numpy as np

from pasmap.grid import GridGeometry
from pasmap.raster import cells_covered_by_discs, cells_covered_by_rectangles


def test_disc_cells_hand_made():
    grid = GridGeometry((0.0, 0.0), 1.0, (5, 5))
    covered = cells_covered_by_discs(grid, [[2.5, 2.5]], 0.3)
    assert covered.sum() == 1 and covered[2, 2]
    covered = cells_covered_by_discs(grid, [[2.0, 2.0]], 0.3)  # on a corner: four cells
    assert covered.sum() == 4 and covered[1:3, 1:3].all()


def _sampled_rectangle(grid, cx, cy, theta, length, width, n=40):
    covered = np.zeros(grid.shape, bool)
    u = np.linspace(-length / 2, length / 2, n)
    v = np.linspace(-width / 2, width / 2, n)
    uu, vv = np.meshgrid(u, v)
    x = cx + uu * np.cos(theta) - vv * np.sin(theta)
    y = cy + uu * np.sin(theta) + vv * np.cos(theta)
    ij, inside = grid.ij_from_xy(np.stack([x.ravel(), y.ravel()], -1))
    covered[ij[inside, 0], ij[inside, 1]] = True
    return covered


def test_rectangles_against_sampling():
    grid = GridGeometry((0.0, 0.0), 1.0, (12, 12))
    rng = np.random.default_rng(5)
    for _ in range(30):
        cx, cy = rng.uniform(3, 9, 2)
        theta = rng.uniform(-np.pi, np.pi)
        length, width = rng.uniform(1, 5), rng.uniform(0.5, 2)
        exact = cells_covered_by_rectangles(grid, [[cx, cy]], [theta], [length], [width])
        sampled = _sampled_rectangle(grid, cx, cy, theta, length, width)
        # Every sampled cell is covered; exact may add cells the samples only graze.
        assert (exact | ~sampled).all()
        extra = exact & ~sampled
        assert extra.sum() <= 4
