"""Landmark geometry and beliefs against hand-computed cases and brute-force references."""

from __future__ import annotations

import math
from itertools import pairwise

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from pasmap.errors import PasmapError
from pasmap.landmarks import (
    CameraModel,
    LandmarkGrid,
    cell_likelihoods,
    gaussian_cell_masses,
    hard_cell_masses,
    position_covariance,
    position_from_box,
    posterior_over_cells,
    posterior_scores,
    prior_scores,
)

GRID = LandmarkGrid()


# ---------------------------------------------------------------------------------------------
# Position from a box.


def test_position_hand_computed_1080p() -> None:
    # centred box 100 px tall: Z = 900 * 1.7 / 100 = 15.3 m, X = 0
    # box centred 100 px right of centre, 100 px tall: X = 100 * 1.7 / 100 = 1.7 m
    # box 170 px tall centred 200 px left: Z = 900 * 1.7 / 170 = 9 m, X = -200 * 0.01 = -2 m
    boxes = [[940, 500, 980, 600], [1040, 500, 1080, 600], [740, 400, 780, 570]]
    np.testing.assert_allclose(position_from_box(boxes, 1920), [[0.0, 15.3], [1.7, 15.3], [-2.0, 9.0]], atol=1e-12)


def test_position_hand_computed_720p_scales_focal_length() -> None:
    # 1280 px wide: f = 900 * 1280 / 1920 = 600 px, c_x = 640; h = 60 px -> Z = 17 m; u = 700 -> X = 1.7
    np.testing.assert_allclose(position_from_box([[690, 100, 710, 160]], 1280), [[1.7, 17.0]])


def test_position_camera_assumptions() -> None:
    camera = CameraModel(focal_px=1000.0, pedestrian_height_m=2.0)
    np.testing.assert_allclose(position_from_box([[950, 0, 970, 200]], 1920, camera), [[0.0, 10.0]])
    with pytest.raises(PasmapError, match="positive height"):
        position_from_box([[0, 10, 5, 10]], 1920)
    with pytest.raises(PasmapError, match="focal_px"):
        CameraModel(focal_px=0.0)


def test_position_per_box_widths() -> None:
    out = position_from_box([[940, 500, 980, 600], [630, 500, 650, 600]], [1920, 1280])
    np.testing.assert_allclose(out, [[0.0, 15.3], [0.0, 10.2]])


def test_covariance_hand_computed() -> None:
    # p = (3, 4): 0.01 p p^T + 0.09 I = [[0.18, 0.12], [0.12, 0.25]]
    np.testing.assert_allclose(position_covariance([[3.0, 4.0]]), [[[0.18, 0.12], [0.12, 0.25]]])


# ---------------------------------------------------------------------------------------------
# Grid.


def test_grid_shape_and_edges() -> None:
    assert (GRID.n_x, GRID.n_z, GRID.n_cells) == (5, 3, 15)
    points = [
        [-12.5, 0.0],  # first cell, lower edges inclusive
        [12.5, 30.0],  # outermost upper edges belong to the last cell
        [2.5, 10.0],  # row 1, column 3
        [2.4999, 9.9999],  # row 0, column 2
        [-12.5001, 5.0],
        [0.0, -0.001],
        [0.0, 30.0001],
        [np.nan, 5.0],
    ]
    assert GRID.cell_of(points).tolist() == [0, 14, 8, 2, -1, -1, -1, -1]
    bounds = GRID.cell_bounds_m()
    assert bounds[0].tolist() == [-12.5, -7.5, 0.0, 10.0]
    assert bounds[14].tolist() == [7.5, 12.5, 20.0, 30.0]
    with pytest.raises(PasmapError, match="increasing"):
        LandmarkGrid(x_edges_m=(0.0, 0.0))


def test_subcell_points() -> None:
    pts = GRID.subcell_points_m(5)
    assert pts.shape == (15, 25, 2)
    # cell 0 spans x -12.5..-7.5 (1 m steps, centres -12, -11, ..., -8) and z 0..10 (2 m steps)
    assert sorted(set(pts[0, :, 0].round(9))) == [-12.0, -11.0, -10.0, -9.0, -8.0]
    assert sorted(set(pts[0, :, 1].round(9))) == [1.0, 3.0, 5.0, 7.0, 9.0]
    assert (GRID.cell_of(pts.reshape(-1, 2)) == np.repeat(np.arange(15), 25)).all()


# ---------------------------------------------------------------------------------------------
# Gaussian cell masses.


def _phi(x: float) -> float:
    return 0.5 * (1.0 + math.erf(x / math.sqrt(2.0)))


def test_masses_axis_aligned_match_a_product_of_1d_normals() -> None:
    # mean (0, 15): p = (0, 15) so cov = diag(0.09, 0.01 * 225 + 0.09) = diag(0.09, 2.34)
    mean = np.array([[0.0, 15.0]])
    w = gaussian_cell_masses(mean, position_covariance(mean), GRID)[0].reshape(3, 5)
    sx, sz = 0.3, math.sqrt(2.34)
    px = [_phi((b - 0) / sx) - _phi((a - 0) / sx) for a, b in pairwise(GRID.x_edges_m)]
    pz = [_phi((b - 15) / sz) - _phi((a - 15) / sz) for a, b in pairwise(GRID.z_edges_m)]
    np.testing.assert_allclose(w, np.outer(pz, px), atol=1e-12)
    assert w[1, 2] == pytest.approx(0.9986, abs=1e-3)


def test_masses_tilted_against_monte_carlo() -> None:
    rng = np.random.default_rng(0)
    means = np.array([[2.4, 9.7], [-7.0, 28.0], [11.0, 21.0]])
    covs = position_covariance(means) * np.array([1.0, 4.0, 9.0])[:, None, None]
    w = gaussian_cell_masses(means, covs, GRID)
    n = 400_000
    for i in range(len(means)):
        draws = rng.multivariate_normal(means[i], covs[i], size=n)
        ref = np.bincount(GRID.cell_of(draws) + 1, minlength=16)[1:] / n
        tol = 4 * np.sqrt(ref * (1 - ref) / n) + 1e-4
        assert (np.abs(w[i] - ref) <= tol).all(), (i, w[i], ref)


def test_masses_outside_the_grid_are_dropped() -> None:
    mean = np.array([[0.0, 30.0]])  # on the far edge: half the mass is beyond it
    w = gaussian_cell_masses(mean, position_covariance(mean), GRID)
    assert w.sum() == pytest.approx(0.5, abs=1e-9)
    far = np.array([[100.0, 100.0]])
    assert gaussian_cell_masses(far, position_covariance(far), GRID).sum() < 1e-80  # ~12 sigma away


@settings(max_examples=40, deadline=None)
@given(
    x=st.floats(-15, 15),
    z=st.floats(-3, 33),
    rel=st.floats(0.0, 0.3),
    iso=st.floats(0.05, 3.0),
)
def test_masses_are_a_sub_probability(x: float, z: float, rel: float, iso: float) -> None:
    mean = np.array([[x, z]])
    w = gaussian_cell_masses(mean, position_covariance(mean, rel, iso), GRID)
    # 24-node Gauss-Legendre quadrature per row: sums may exceed 1 by quadrature error (seen: 1.9e-8)
    assert (w >= 0).all() and w.sum() <= 1 + 1e-6


def test_hard_masses() -> None:
    w = hard_cell_masses([[0.0, 15.0], [20.0, 5.0]], GRID)
    assert w[0].tolist() == [0.0] * 7 + [1.0] + [0.0] * 7
    assert w[1].sum() == 0.0
    assert prior_scores(w[:1])[0] == pytest.approx(1 / 15)


# ---------------------------------------------------------------------------------------------
# Posterior and scores.

likelihoods = arrays(np.float64, (4, 15), elements=st.floats(0.0, 1.0))


@settings(max_examples=60, deadline=None)
@given(lik=likelihoods)
def test_posterior_sums_to_one_and_matches_bayes(lik: np.ndarray) -> None:
    post = posterior_over_cells(lik)
    np.testing.assert_allclose(post.sum(axis=1), 1.0)
    for row, p in zip(lik, post, strict=True):
        if row.sum() > 0:
            np.testing.assert_allclose(p, row / row.sum(), atol=1e-12)  # uniform prior: Bayes by hand
        else:
            np.testing.assert_allclose(p, 1 / 15)


@settings(max_examples=40, deadline=None)
@given(value=st.floats(1e-6, 1.0), prior=arrays(np.float64, 15, elements=st.floats(0.01, 1.0)))
def test_uninformative_likelihood_returns_the_prior(value: float, prior: np.ndarray) -> None:
    post = posterior_over_cells(np.full(15, value), prior)
    np.testing.assert_allclose(post, prior / prior.sum())


def test_posterior_with_prior_brute_force() -> None:
    rng = np.random.default_rng(1)
    lik, prior = rng.random((3, 15)), rng.random(15)
    post = posterior_over_cells(lik, prior)
    for i in range(3):
        joint = [lik[i, c] * prior[c] for c in range(15)]
        np.testing.assert_allclose(post[i], np.array(joint) / sum(joint))
    with pytest.raises(PasmapError):
        posterior_over_cells(-lik)


def test_scores_brute_force() -> None:
    rng = np.random.default_rng(2)
    post = posterior_over_cells(rng.random((5, 15)))
    w = rng.random((5, 15)) / 15
    expected = [sum(post[i, c] * w[i, c] for c in range(15)) for i in range(5)]
    np.testing.assert_allclose(posterior_scores(post, w), expected)
    np.testing.assert_allclose(prior_scores(w), w.sum(axis=1) / 15)
    # with an uninformative model the score equals the prior score
    flat = posterior_over_cells(np.ones((5, 15)))
    np.testing.assert_allclose(posterior_scores(flat, w), prior_scores(w))


def test_cell_likelihoods_average_the_sub_grid() -> None:
    # a model linear in x: the average over a symmetric sub-grid is the value at the cell centre
    def proba(points: np.ndarray) -> np.ndarray:
        p = 0.5 + points[:, 0] / 50.0
        return np.stack([p, 1 - p], axis=1)

    lik = cell_likelihoods(proba, GRID, per_axis=5)
    centres = GRID.cell_bounds_m()[:, :2].mean(axis=1)
    np.testing.assert_allclose(lik[:, 0], 0.5 + centres / 50.0)
    np.testing.assert_allclose(lik.sum(axis=1), 1.0)
    # a step inside a cell is averaged: p = 1 where x > -10 in cell 0 (x in -12.5..-7.5)
    step = cell_likelihoods(lambda q: np.stack([(q[:, 0] > -10.0) * 1.0, (q[:, 0] <= -10.0) * 1.0], 1), GRID)
    assert step[0, 0] == pytest.approx(2 / 5)  # sub-grid x = -12, -11, -10, -9, -8
