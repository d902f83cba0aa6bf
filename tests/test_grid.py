"""Grid geometry: index round trips at the edges, outside points, driver-frame factory."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from pasmap.grid import GridGeometry, OccupancyGrid


@pytest.fixture
def grid() -> GridGeometry:
    return GridGeometry((2.0, -10.0), 1.0, (20, 30))


def test_round_trip_every_cell_including_edges(grid):
    rows, cols = grid.shape
    ij = np.stack(np.meshgrid(np.arange(rows), np.arange(cols), indexing="ij"), -1).reshape(-1, 2)
    back, inside = grid.ij_from_xy(grid.xy_from_ij(ij))
    assert inside.all()
    np.testing.assert_array_equal(back, ij)
    assert grid.xy_from_ij([0, 0]).tolist() == [2.5, -9.5]
    assert grid.xy_from_ij([19, 29]).tolist() == [31.5, 9.5]


def test_edges_are_half_open(grid):
    # Lower/left edges belong to the grid; upper/right edges do not.
    ij, inside = grid.ij_from_xy(np.array([[2.0, -10.0], [32.0, 0.0], [5.0, 10.0], [1.999, 0.0]]))
    assert inside.tolist() == [True, False, False, False]
    assert ij[0].tolist() == [0, 0]
    ij, inside = grid.ij_from_xy(np.array([[31.999, 9.999]]))
    assert inside[0] and ij[0].tolist() == [19, 29]


def test_nan_points_are_outside(grid):
    _, inside = grid.ij_from_xy(np.array([[np.nan, 0.0]]))
    assert not inside[0]


def test_xy_from_ij_rejects_outside(grid):
    with pytest.raises(ValueError, match="outside"):
        grid.xy_from_ij([20, 0])
    with pytest.raises(ValueError, match="outside"):
        grid.xy_from_ij([0, -1])


@given(st.floats(-50, 50), st.floats(-50, 50))
def test_point_lies_in_its_cell(x, y):
    grid = GridGeometry((-20.0, -20.0), 0.5, (80, 80))
    ij, inside = grid.ij_from_xy(np.array([x, y]))
    if inside:
        centre = grid.xy_from_ij(ij)
        assert abs(centre[0] - x) <= 0.25 + 1e-9 and abs(centre[1] - y) <= 0.25 + 1e-9


def test_ahead_of_vehicle():
    g = GridGeometry.ahead_of_vehicle(30.0, 10.0, 1.0, 2.25)
    assert g.shape == (20, 30)
    assert g.extent_m == (2.25, 32.25, -10.0, 10.0)


@pytest.mark.parametrize("kwargs", [dict(resolution_m=0.0), dict(shape=(0, 3)), dict(shape=(2.5, 3))])
def test_invalid_geometry(kwargs):
    args = dict(origin_xy_m=(0.0, 0.0), resolution_m=1.0, shape=(2, 3)) | kwargs
    with pytest.raises(ValueError):
        GridGeometry(**args)


def test_occupancy_grid_probability_round_trip(grid):
    p = np.full(grid.shape, 0.25)
    og = OccupancyGrid.from_probability(grid, p)
    np.testing.assert_allclose(og.probability, p)
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        OccupancyGrid.from_probability(grid, np.full(grid.shape, 1.5))
