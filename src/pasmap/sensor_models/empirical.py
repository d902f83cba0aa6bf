"""The empirical driver sensor model of Case 1: a smoothed table of p(action | m_i) per cell.

Like scikit-learn's ``CategoricalNB``: counts of (cell state, action) pairs over training maps,
additive ``alpha`` smoothing so no probability is 0, and the table kept in log space.

Two options for real data, both off by default (the paper's recipe): a ``valid`` mask so that
cells without ground truth (outside a tracked area) are not counted as free, and spatial strength
sharing (``spatial_sigma_cells``), which pools each cell's counts with its neighbours' through a
Gaussian kernel before normalising, so that sparsely observed cells borrow evidence from nearby ones.
"""

from __future__ import annotations

import copy
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pasmap.packed import count_true, is_packed

__all__ = ["EmpiricalCellModel"]


class EmpiricalCellModel:
    """Empirical p(a | m_i = occupied) and p(a | m_i = free) for every cell i.

    Parameters
    ----------
    alpha : float, default 1.0
        Additive (Laplace) smoothing count per action, > 0.
    spatial_sigma_cells : float, default 0.0
        Standard deviation [cells] of the Gaussian kernel that pools counts between neighbouring
        cells before normalisation (0 = independent cells, the paper). Needs ``grid_shape``.
    grid_shape : tuple of int, optional
        ``(rows, cols)`` of the flattened cells, for ``spatial_sigma_cells > 0``.

    Attributes
    ----------
    counts_ : ndarray of shape (2, n_cells, n_actions)
        Training counts of (state, cell, action); state 0 = free, 1 = occupied.
    log_lik_ : ndarray of shape (2, n_cells, n_actions)
        log p(a | m_i = state), each row summing to one over actions in probability.
    occupancy_rate_ : ndarray of shape (n_cells,)
        Fraction of training maps in which each cell was occupied (among the maps where it was
        valid; 0 for a cell never valid). Never spatially pooled.
    n_cells_, n_actions_ : int
    """

    def __init__(
        self, alpha: float = 1.0, spatial_sigma_cells: float = 0.0, grid_shape: tuple[int, int] | None = None
    ) -> None:
        self.alpha = alpha
        self.spatial_sigma_cells = spatial_sigma_cells
        self.grid_shape = grid_shape

    def fit(
        self, occupied: ArrayLike, actions: ArrayLike, n_actions: int, valid: ArrayLike | None = None
    ) -> EmpiricalCellModel:
        """Count (cell state, action) pairs.

        Parameters
        ----------
        occupied : array_like of shape (N, n_cells), bool
            Ground-truth occupancy of each training map (flattened).
        actions : array_like of shape (N,), int
            Actionlet observed with each map, in [0, n_actions).
        n_actions : int
        valid : array_like of shape (N, n_cells), bool, optional
            Which (map, cell) pairs have ground truth; others are not counted. All if None.

        Returns
        -------
        self
        """
        if not self.alpha > 0:
            raise ValueError(f"alpha must be positive, got {self.alpha}")
        if not self.spatial_sigma_cells >= 0:
            raise ValueError(f"spatial_sigma_cells must be >= 0, got {self.spatial_sigma_cells}")
        occ: Any = occupied if is_packed(occupied) and valid is None else np.asarray(occupied)
        act = np.asarray(actions)
        if occ.dtype != np.bool_ or occ.ndim != 2:
            raise ValueError(f"occupied must be a boolean array of shape (N, n_cells), got {occ.dtype} {occ.shape}")
        if act.shape != (occ.shape[0],):
            raise ValueError(f"actions must have shape ({occ.shape[0]},), got {act.shape}")
        if act.size and (act.min() < 0 or act.max() >= n_actions):
            raise ValueError(f"actions must lie in [0, {n_actions}), got range [{act.min()}, {act.max()}]")
        act = act.astype(np.int64, copy=False)
        if valid is None:
            occupied_counts = _count_by_action(occ, act, n_actions)
            free_counts = np.bincount(act, minlength=n_actions).astype(float)[None, :] - occupied_counts
            self.occupancy_rate_ = _mean_by_block(occ) if occ.shape[0] else np.zeros(occ.shape[1])
        else:
            mask = np.asarray(valid)
            if mask.dtype != np.bool_ or mask.shape != occ.shape:
                raise ValueError(f"valid must be a boolean array of shape {occ.shape}, got {mask.dtype} {mask.shape}")
            occupied_counts = _count_by_action(occ, act, n_actions, mask)
            free_counts = _count_by_action(mask, act, n_actions) - occupied_counts  # integers: exact
            n_valid = count_true(mask)
            self.occupancy_rate_ = np.where(n_valid > 0, count_true(occ & mask) / np.maximum(n_valid, 1), 0.0)
        self.counts_ = np.stack([free_counts, occupied_counts])
        self.log_lik_ = self._log_likelihood_of(self.counts_)
        self.n_cells_ = int(occ.shape[1])
        self.n_actions_ = int(n_actions)
        return self

    def _log_likelihood_of(self, counts: NDArray[np.float64]) -> NDArray[np.float64]:
        """log p(a | m_i = s) from the (state, cell, action) counts: pooled, smoothed, normalised."""
        pooled = self._pool(counts) if self.spatial_sigma_cells > 0 else counts
        smoothed = pooled + self.alpha
        log_lik: NDArray[np.float64] = np.log(smoothed) - np.log(smoothed.sum(axis=2, keepdims=True))
        return log_lik

    def with_spatial_sigma(self, spatial_sigma_cells: float) -> EmpiricalCellModel:
        """This fitted model with its counts pooled over ``spatial_sigma_cells`` instead: the same
        model, to the last bit, as one fitted with that pooling on the same maps and actions (the
        counts do not depend on the pooling), without counting them again."""
        if not hasattr(self, "counts_"):
            raise ValueError("EmpiricalCellModel: call fit before with_spatial_sigma")
        if not spatial_sigma_cells >= 0:
            raise ValueError(f"spatial_sigma_cells must be >= 0, got {spatial_sigma_cells}")
        other = copy.copy(self)
        other.spatial_sigma_cells = spatial_sigma_cells
        if other.spatial_sigma_cells != self.spatial_sigma_cells:
            other.log_lik_ = other._log_likelihood_of(self.counts_)
        return other

    def _pool(self, counts: NDArray[np.float64]) -> NDArray[np.float64]:
        """Gaussian pooling of (state, cell, action) counts over the cell grid."""
        from scipy.ndimage import gaussian_filter

        if self.grid_shape is None or int(np.prod(self.grid_shape)) != counts.shape[1]:
            raise ValueError(
                f"spatial_sigma_cells > 0 needs grid_shape with {counts.shape[1]} cells, got {self.grid_shape}"
            )
        grid = counts.reshape(2, *self.grid_shape, counts.shape[2])
        sigma = (0.0, self.spatial_sigma_cells, self.spatial_sigma_cells, 0.0)
        return gaussian_filter(grid, sigma=sigma, mode="nearest").reshape(counts.shape)

    def log_likelihood(self) -> NDArray[np.float64]:
        """log p(a | m_i = s), shape (2, n_cells, n_actions)."""
        return self.log_lik_

    def log_likelihood_ratio(self, actions: ArrayLike) -> NDArray[np.float64]:
        """log p(a_t | m_i = 1) - log p(a_t | m_i = 0) for each observed action, shape (N, n_cells)."""
        act = np.asarray(actions, dtype=np.int64)
        table = (self.log_lik_[1] - self.log_lik_[0]).T  # (n_actions, n_cells)
        return table[act]

    # --- plain-array state (npz + JSON, no pickle; see pasmap.model_io) -----------------------

    def state_arrays(self) -> dict[str, NDArray[Any]]:
        """Fitted state as plain arrays."""
        return {"counts": self.counts_, "log_lik": self.log_lik_, "occupancy_rate": self.occupancy_rate_}

    def state_meta(self) -> dict[str, Any]:
        """Hyperparameters and sizes as JSON-able values."""
        return {
            "alpha": float(self.alpha),
            "spatial_sigma_cells": float(self.spatial_sigma_cells),
            "grid_shape": None if self.grid_shape is None else [int(v) for v in self.grid_shape],
            "n_cells": int(self.n_cells_),
            "n_actions": int(self.n_actions_),
        }

    @classmethod
    def from_state(cls, arrays: dict[str, NDArray[Any]], meta: dict[str, Any]) -> EmpiricalCellModel:
        """Rebuild a fitted model from :meth:`state_arrays` and :meth:`state_meta`."""
        shape = meta["grid_shape"]
        model = cls(
            float(meta["alpha"]),
            float(meta["spatial_sigma_cells"]),
            None if shape is None else (int(shape[0]), int(shape[1])),
        )
        model.n_cells_, model.n_actions_ = int(meta["n_cells"]), int(meta["n_actions"])
        model.counts_ = np.asarray(arrays["counts"], dtype=float)
        model.log_lik_ = np.asarray(arrays["log_lik"], dtype=float)
        model.occupancy_rate_ = np.asarray(arrays["occupancy_rate"], dtype=float)
        expected = (2, model.n_cells_, model.n_actions_)
        if model.log_lik_.shape != expected or model.counts_.shape != expected:
            raise ValueError(f"sensor model state: tables of shape {model.log_lik_.shape}, meta says {expected}")
        if model.occupancy_rate_.shape != (model.n_cells_,):
            raise ValueError(f"sensor model state: occupancy rate of shape {model.occupancy_rate_.shape}")
        return model


def _mean_by_block(cells: Any) -> NDArray[np.float64]:
    """``cells.mean(axis=0)`` of boolean maps (N, n_cells), packed ones a block of rows at a time
    (the count is an exact integer either way, so the mean is the same float)."""
    if not is_packed(cells):
        return np.asarray(cells.mean(axis=0), dtype=float)
    total = np.zeros(cells.shape[1], dtype=np.int64)
    for start in range(0, cells.shape[0], _COUNT_BLOCK_ROWS):
        total += count_true(np.asarray(cells[start : start + _COUNT_BLOCK_ROWS], dtype=bool))
    return np.asarray(total / cells.shape[0], dtype=float)


#: Maps counted per block in :func:`_count_by_action`: bounds the float copy of the maps.
_COUNT_BLOCK_ROWS = 4096


def _count_by_action(
    cells: NDArray[np.bool_], actions: NDArray[np.int64], n_actions: int, mask: NDArray[np.bool_] | None = None
) -> NDArray[np.float64]:
    """Counts of True (and, with ``mask``, counted) cells per action, shape (n_cells, n_actions).

    Summed block by block of maps: the counts are integers, so they are exact (and identical)
    whatever the blocks, while the float copies of the maps and of the one-hot actions never
    exceed one block. A block's counts are at most its row count (< 2**24), so single precision
    holds them exactly: the products run in float32 (half the memory traffic) and are summed in
    float64.
    """
    counts = np.zeros((cells.shape[1], n_actions))
    for start in range(0, cells.shape[0], _COUNT_BLOCK_ROWS):
        rows = slice(start, start + _COUNT_BLOCK_ROWS)
        block = cells[rows]
        if mask is not None:
            block = block & mask[rows]
        onehot = np.zeros((block.shape[0], n_actions), dtype=np.float32)
        onehot[np.arange(block.shape[0]), actions[rows]] = 1.0
        counts += block.T.astype(np.float32) @ onehot
    return counts
