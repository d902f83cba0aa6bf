"""Landmark beliefs over a discretised occluded region (paper Sections II-A-2, II-C-2, IV).

A pedestrian is a landmark: its position in front of the camera car is estimated from its bounding box
(pinhole model, Gaussian uncertainty), the occluded region is a grid of cells, and the belief is a
distribution over those cells. Pure functions on arrays; nothing here knows about files or models.

Camera frame: X lateral (right positive) [m], Z forward [m], both relative to the camera car.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.special import ndtr

from pasmap.errors import PasmapError

__all__ = [
    "CameraModel",
    "LandmarkGrid",
    "cell_likelihoods",
    "gaussian_cell_masses",
    "hard_cell_masses",
    "position_covariance",
    "position_from_box",
    "posterior_over_cells",
    "prior_scores",
    "posterior_scores",
]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class CameraModel:
    """Pinhole camera assumptions used to turn a box into a position (docs/protocols.md, Case 2).

    Attributes
    ----------
    focal_px : float, default 900
        Focal length [px] at ``reference_width_px``; scaled by ``width / reference_width_px`` for
        other resolutions (JAAD's GoPro HERO+ is a fisheye whose centre focal length is about 930 px).
    reference_width_px : float, default 1920
        Image width [px] at which ``focal_px`` holds.
    pedestrian_height_m : float, default 1.7
        Assumed height of every pedestrian [m].
    """

    focal_px: float = 900.0
    reference_width_px: float = 1920.0
    pedestrian_height_m: float = 1.7

    def __post_init__(self) -> None:
        for name in ("focal_px", "reference_width_px", "pedestrian_height_m"):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0:
                raise PasmapError(f"CameraModel.{name} must be positive and finite, got {value}")

    def focal_for_width(self, width_px: ArrayLike) -> FloatArray:
        """Focal length [px] for images of this width [px]."""
        return self.focal_px * np.asarray(width_px, dtype=float) / self.reference_width_px


def position_from_box(ltrb_px: ArrayLike, image_width_px: ArrayLike, camera: CameraModel | None = None) -> FloatArray:
    """Estimate a pedestrian's ground position from its bounding box.

    ``Z = f H / h`` and ``X = (u - c_x) H / h``, with ``h`` the box height, ``u`` its centre column,
    ``c_x`` the image centre column, ``H`` the pedestrian height and ``f`` the focal length.

    Parameters
    ----------
    ltrb_px : array_like of shape (n, 4)
        Boxes ``(x_left, y_top, x_right, y_bottom)`` [px].
    image_width_px : array_like, scalar or shape (n,)
        Image width [px] of each box's clip (the principal point is assumed at the centre).
    camera : CameraModel, optional
        Defaults to :class:`CameraModel()`.

    Returns
    -------
    ndarray of shape (n, 2)
        ``(X, Z)`` [m].

    Raises
    ------
    PasmapError
        If a box has non-positive height.
    """
    camera = camera or CameraModel()
    box = np.asarray(ltrb_px, dtype=float).reshape(-1, 4)
    height_px = box[:, 3] - box[:, 1]
    if (height_px <= 0).any() or not np.isfinite(box).all():
        raise PasmapError("position_from_box: every box needs a finite, positive height")
    width_px = np.broadcast_to(np.asarray(image_width_px, dtype=float), height_px.shape)
    metres_per_px = camera.pedestrian_height_m / height_px
    u_px = 0.5 * (box[:, 0] + box[:, 2])
    x_m = (u_px - 0.5 * width_px) * metres_per_px
    z_m = camera.focal_for_width(width_px) * metres_per_px
    return np.stack([x_m, z_m], axis=1)


def position_covariance(xz_m: ArrayLike, relative_sigma: float = 0.1, isotropic_sigma_m: float = 0.3) -> FloatArray:
    """Covariance of a position estimate: ``relative_sigma^2 p p^T + isotropic_sigma_m^2 I``.

    The first term is a relative height error, which moves the estimate along the viewing ray ``p``.

    Parameters
    ----------
    xz_m : array_like of shape (n, 2)
        Estimated positions [m].
    relative_sigma : float
        Relative error of the range (0.1 = 10 %).
    isotropic_sigma_m : float
        Isotropic standard deviation [m].

    Returns
    -------
    ndarray of shape (n, 2, 2)
        Covariances [m^2].
    """
    p = np.asarray(xz_m, dtype=float).reshape(-1, 2)
    return relative_sigma**2 * p[:, :, None] * p[:, None, :] + isotropic_sigma_m**2 * np.eye(2)


@dataclass(frozen=True)
class LandmarkGrid:
    """Rectangular cells over the occluded region in front of the camera car.

    Cells are numbered row-major with Z rows (nearest first) and X columns (left first):
    ``cell = iz * n_x + ix``.

    Attributes
    ----------
    x_edges_m : tuple of float
        Increasing lateral edges [m] (default five 5 m bins over -12.5..12.5).
    z_edges_m : tuple of float
        Increasing forward edges [m] (default three 10 m bins over 0..30).
    """

    x_edges_m: tuple[float, ...] = (-12.5, -7.5, -2.5, 2.5, 7.5, 12.5)
    z_edges_m: tuple[float, ...] = (0.0, 10.0, 20.0, 30.0)

    def __post_init__(self) -> None:
        for name in ("x_edges_m", "z_edges_m"):
            edges = np.asarray(getattr(self, name), dtype=float)
            if edges.ndim != 1 or edges.size < 2 or not np.all(np.diff(edges) > 0):
                raise PasmapError(f"LandmarkGrid.{name} must be at least two increasing values")
            if not np.isfinite(edges).all():
                raise PasmapError(f"LandmarkGrid.{name} must be finite")

    @property
    def n_x(self) -> int:
        """Number of lateral bins."""
        return len(self.x_edges_m) - 1

    @property
    def n_z(self) -> int:
        """Number of forward bins."""
        return len(self.z_edges_m) - 1

    @property
    def n_cells(self) -> int:
        """Number of cells."""
        return self.n_x * self.n_z

    def cell_of(self, xz_m: ArrayLike) -> NDArray[np.int64]:
        """Index of the cell holding each point, or -1 outside (edges: lower inclusive, upper not,
        except the outermost upper edges, which belong to the grid).

        Parameters
        ----------
        xz_m : array_like of shape (n, 2)

        Returns
        -------
        ndarray of int64, shape (n,)
        """
        p = np.asarray(xz_m, dtype=float).reshape(-1, 2)
        ix = _bin(p[:, 0], np.asarray(self.x_edges_m))
        iz = _bin(p[:, 1], np.asarray(self.z_edges_m))
        inside = (ix >= 0) & (iz >= 0)
        return np.where(inside, iz * self.n_x + ix, -1)

    def contains(self, xz_m: ArrayLike) -> NDArray[np.bool_]:
        """Whether each point lies in the grid, shape (n,)."""
        return self.cell_of(xz_m) >= 0

    def cell_bounds_m(self) -> FloatArray:
        """``(x_low, x_high, z_low, z_high)`` of every cell [m], shape (n_cells, 4)."""
        x, z = np.asarray(self.x_edges_m), np.asarray(self.z_edges_m)
        iz, ix = np.divmod(np.arange(self.n_cells), self.n_x)
        return np.stack([x[ix], x[ix + 1], z[iz], z[iz + 1]], axis=1)

    def subcell_points_m(self, per_axis: int = 5) -> FloatArray:
        """Centres of a ``per_axis x per_axis`` sub-grid of every cell [m], shape (n_cells, k*k, 2)."""
        if per_axis < 1:
            raise PasmapError("per_axis must be at least 1")
        b = self.cell_bounds_m()
        t = (np.arange(per_axis) + 0.5) / per_axis
        xs = b[:, 0:1] + (b[:, 1:2] - b[:, 0:1]) * t  # (n_cells, k)
        zs = b[:, 2:3] + (b[:, 3:4] - b[:, 2:3]) * t
        gx = np.repeat(xs[:, None, :], per_axis, axis=1)  # (n_cells, k_z, k_x)
        gz = np.repeat(zs[:, :, None], per_axis, axis=2)
        return np.stack([gx.reshape(self.n_cells, -1), gz.reshape(self.n_cells, -1)], axis=2)


def _bin(values: FloatArray, edges: FloatArray) -> NDArray[np.int64]:
    index = np.searchsorted(edges, values, side="right") - 1
    index = np.where(values == edges[-1], len(edges) - 2, index)
    valid = (index >= 0) & (index < len(edges) - 1) & np.isfinite(values)
    return np.where(valid, index, -1)


_GL_NODES, _GL_WEIGHTS = np.polynomial.legendre.leggauss(24)


def gaussian_cell_masses(
    mean_xz_m: ArrayLike, covariance: ArrayLike, grid: LandmarkGrid, *, span_sigma: float = 8.0
) -> FloatArray:
    """Probability mass of a 2-D Gaussian in each grid cell (mass outside the grid is dropped).

    ``P(x in [a, b], z in [c, d]) = int_c^d N(z) [Phi((b - m(z)) / s) - Phi((a - m(z)) / s)] dz``, with
    ``m(z), s`` the conditional mean and standard deviation of x given z; the z integral is a 24-node
    Gauss-Legendre rule over each row's overlap with ``mean_z +- span_sigma * sigma_z``.

    Parameters
    ----------
    mean_xz_m : array_like of shape (n, 2)
        Means [m].
    covariance : array_like of shape (n, 2, 2)
        Positive-definite covariances [m^2].
    grid : LandmarkGrid
    span_sigma : float
        Integration range in standard deviations (the mass beyond 8 sigma is below 1e-15).

    Returns
    -------
    ndarray of shape (n, n_cells)
        Cell masses; each row sums to at most 1.
    """
    mean = np.asarray(mean_xz_m, dtype=float).reshape(-1, 2)
    cov = np.asarray(covariance, dtype=float).reshape(-1, 2, 2)
    n = mean.shape[0]
    sxx, sxz, szz = cov[:, 0, 0], cov[:, 0, 1], cov[:, 1, 1]
    if (szz <= 0).any() or (sxx * szz - sxz**2 <= 0).any():
        raise PasmapError("gaussian_cell_masses: covariances must be positive definite")
    sz = np.sqrt(szz)
    slope = sxz / szz  # E[x | z] = mx + slope (z - mz)
    s_cond = np.sqrt(sxx - sxz**2 / szz)
    x_edges = np.asarray(grid.x_edges_m)
    z_edges = np.asarray(grid.z_edges_m)
    out = np.zeros((n, grid.n_z, grid.n_x))
    lo_all = mean[:, 1] - span_sigma * sz
    hi_all = mean[:, 1] + span_sigma * sz
    for iz in range(grid.n_z):
        lo = np.maximum(z_edges[iz], lo_all)
        hi = np.minimum(z_edges[iz + 1], hi_all)
        ok = hi > lo
        if not ok.any():
            continue
        half = 0.5 * (hi - lo)[ok, None]
        z = 0.5 * (hi + lo)[ok, None] + half * _GL_NODES  # (m, q)
        dz = (z - mean[ok, 1:2]) / sz[ok, None]
        density = np.exp(-0.5 * dz**2) / (np.sqrt(2 * np.pi) * sz[ok, None])
        weights = density * half * _GL_WEIGHTS  # (m, q)
        m_x = mean[ok, 0:1] + slope[ok, None] * (z - mean[ok, 1:2])
        cdf = ndtr((x_edges[None, None, :] - m_x[:, :, None]) / s_cond[ok, None, None])  # (m,q,e)
        out[ok, iz, :] = np.einsum("mq,mqe->me", weights, np.diff(cdf, axis=2))
    return np.clip(out.reshape(n, grid.n_cells), 0.0, 1.0)


def hard_cell_masses(xz_m: ArrayLike, grid: LandmarkGrid) -> FloatArray:
    """One-hot ground truth on the cell holding each point (all zero outside), shape (n, n_cells)."""
    cells = grid.cell_of(xz_m)
    out = np.zeros((cells.shape[0], grid.n_cells))
    inside = cells >= 0
    out[np.flatnonzero(inside), cells[inside]] = 1.0
    return out


def cell_likelihoods(
    predict_proba: Callable[[FloatArray], FloatArray], grid: LandmarkGrid, per_axis: int = 5
) -> FloatArray:
    """Action likelihoods per cell: ``p(a | c)`` = mean of ``p(a | x)`` over a sub-grid of cell c.

    Parameters
    ----------
    predict_proba : callable
        Maps positions of shape (m, 2) [m] to action probabilities of shape (m, n_actions).
    grid : LandmarkGrid
    per_axis : int
        Sub-grid points per axis (5 gives 25 points per cell).

    Returns
    -------
    ndarray of shape (n_cells, n_actions)
    """
    points = grid.subcell_points_m(per_axis)
    proba = np.asarray(predict_proba(points.reshape(-1, 2)), dtype=float)
    return proba.reshape(grid.n_cells, points.shape[1], -1).mean(axis=1)


def posterior_over_cells(likelihood: ArrayLike, prior: ArrayLike | None = None) -> FloatArray:
    """Bayes' rule over cells: ``p(c | a) = p(a | c) p(c) / sum_c' p(a | c') p(c')`` (paper Eq. 3).

    Parameters
    ----------
    likelihood : array_like of shape (..., n_cells)
        ``p(a | c)`` of the observed action for each cell (non-negative).
    prior : array_like of shape (n_cells,) or (..., n_cells), optional
        Defaults to uniform.

    Returns
    -------
    ndarray of shape (..., n_cells)
        Each row sums to one. A row whose likelihood is zero everywhere carries no information and
        returns the prior.
    """
    lik = np.asarray(likelihood, dtype=float)
    if (lik < 0).any() or not np.isfinite(lik).all():
        raise PasmapError("posterior_over_cells: likelihoods must be finite and non-negative")
    n_cells = lik.shape[-1]
    p = np.full(n_cells, 1.0 / n_cells) if prior is None else np.asarray(prior, dtype=float)
    p = np.broadcast_to(p / p.sum(axis=-1, keepdims=True), lik.shape)
    # Bayes' rule is invariant to scaling the likelihood: scale each row to a maximum of one so
    # that tiny (even subnormal) likelihoods do not underflow to an all-zero joint.
    peak = lik.max(axis=-1, keepdims=True)
    joint = np.divide(lik, peak, out=np.zeros_like(lik), where=peak > 0) * p
    total = joint.sum(axis=-1, keepdims=True)
    safe = np.where(total > 0, total, 1.0)
    return np.where(total > 0, joint / safe, p)


def posterior_scores(posterior: ArrayLike, masses: ArrayLike) -> FloatArray:
    """Probability of the ground truth under the posterior, ``sum_c p(c | a) w_c``, shape (n,)."""
    return np.einsum("nc,nc->n", np.asarray(posterior, float), np.asarray(masses, float))


def prior_scores(masses: ArrayLike, prior: ArrayLike | None = None) -> FloatArray:
    """The same score under the prior (uniform: ``sum_c w_c / n_cells``), shape (n,)."""
    w = np.asarray(masses, dtype=float)
    p = np.full(w.shape[-1], 1.0 / w.shape[-1]) if prior is None else np.asarray(prior, float)
    return w @ (p / p.sum())
