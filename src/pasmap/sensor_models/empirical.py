"""The empirical driver sensor model of Case 1: a smoothed table of p(action | m_i) per cell.

Like scikit-learn's ``CategoricalNB``: counts of (cell state, action) pairs over training maps,
additive ``alpha`` smoothing so no probability is 0, and the table kept in log space.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["EmpiricalCellModel"]


class EmpiricalCellModel:
    """Empirical p(a | m_i = occupied) and p(a | m_i = free) for every cell i.

    Parameters
    ----------
    alpha : float, default 1.0
        Additive (Laplace) smoothing count per action, > 0.

    Attributes
    ----------
    counts_ : ndarray of shape (2, n_cells, n_actions)
        Training counts of (state, cell, action); state 0 = free, 1 = occupied.
    log_lik_ : ndarray of shape (2, n_cells, n_actions)
        log p(a | m_i = state), each row summing to one over actions in probability.
    occupancy_rate_ : ndarray of shape (n_cells,)
        Fraction of training maps in which each cell was occupied.
    n_cells_, n_actions_ : int
    """

    def __init__(self, alpha: float = 1.0) -> None:
        self.alpha = alpha

    def fit(self, occupied: ArrayLike, actions: ArrayLike, n_actions: int) -> EmpiricalCellModel:
        """Count (cell state, action) pairs.

        Parameters
        ----------
        occupied : array_like of shape (N, n_cells), bool
            Ground-truth occupancy of each training map (flattened).
        actions : array_like of shape (N,), int
            Actionlet observed with each map, in [0, n_actions).
        n_actions : int

        Returns
        -------
        self
        """
        if not self.alpha > 0:
            raise ValueError(f"alpha must be positive, got {self.alpha}")
        occ = np.asarray(occupied)
        act = np.asarray(actions)
        if occ.dtype != np.bool_ or occ.ndim != 2:
            raise ValueError(f"occupied must be a boolean array of shape (N, n_cells), got {occ.dtype} {occ.shape}")
        if act.shape != (occ.shape[0],):
            raise ValueError(f"actions must have shape ({occ.shape[0]},), got {act.shape}")
        if act.size and (act.min() < 0 or act.max() >= n_actions):
            raise ValueError(f"actions must lie in [0, {n_actions}), got range [{act.min()}, {act.max()}]")
        onehot = np.zeros((act.size, n_actions))
        onehot[np.arange(act.size), act] = 1.0
        occupied_counts = occ.T.astype(float) @ onehot
        per_action = onehot.sum(axis=0)
        free_counts = per_action[None, :] - occupied_counts
        self.counts_ = np.stack([free_counts, occupied_counts])
        smoothed = self.counts_ + self.alpha
        self.log_lik_ = np.log(smoothed) - np.log(smoothed.sum(axis=2, keepdims=True))
        self.occupancy_rate_ = occ.mean(axis=0) if occ.shape[0] else np.zeros(occ.shape[1])
        self.n_cells_ = int(occ.shape[1])
        self.n_actions_ = int(n_actions)
        return self

    def log_likelihood(self) -> NDArray[np.float64]:
        """log p(a | m_i = s), shape (2, n_cells, n_actions)."""
        return self.log_lik_

    def log_likelihood_ratio(self, actions: ArrayLike) -> NDArray[np.float64]:
        """log p(a_t | m_i = 1) - log p(a_t | m_i = 0) for each observed action, shape (N, n_cells)."""
        act = np.asarray(actions, dtype=np.int64)
        table = (self.log_lik_[1] - self.log_lik_[0]).T  # (n_actions, n_cells)
        return table[act]
