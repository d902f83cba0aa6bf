"""The contracts every driver sensor model meets (used by fusion, the sweep and the conformance tests).

Two shapes of model exist:

* :class:`CellSensorModel` -- a table p(action | m_i) over *discrete* actions (the paper's
  k-means actionlets feed one); the estimator encodes behaviour into an action first.
* :class:`BehaviourSensorModel` -- a model that reads the behaviour features themselves (soft
  actionlets, learned per-cell classifiers) and returns per-cell log-likelihood ratios
  ``log p(b | m_i = 1) - log p(b | m_i = 0)`` directly.

Both feed the same Bayes rule (:func:`pasmap.fusion.fuse_log_likelihood_ratio`). Learned state is
exported as plain arrays plus JSON-able metadata (``state_arrays`` / ``state_meta`` /
``from_state``), so a model can be saved as npz without pickle.
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["BehaviourSensorModel", "CellSensorModel", "check_fit_inputs", "occupancy_rate"]


class CellSensorModel(Protocol):
    """p(action | m_i) for every cell i and both cell states."""

    n_actions_: int
    n_cells_: int

    def log_likelihood(self) -> NDArray[np.float64]:
        """log p(a | m_i = s), shape (2, n_cells, n_actions): [s = free, s = occupied]."""
        ...

    def log_likelihood_ratio(self, actions: NDArray[np.int64]) -> NDArray[np.float64]:
        """log p(a_t | m_i = 1) - log p(a_t | m_i = 0), shape (len(actions), n_cells)."""
        ...


class BehaviourSensorModel(Protocol):
    """Per-cell log-likelihood ratios of behaviour feature vectors.

    Attributes
    ----------
    n_cells_ : int
    occupancy_rate_ : ndarray of shape (n_cells,)
        Fraction of training maps in which each cell was occupied (among its valid maps), as
        :class:`pasmap.sensor_models.EmpiricalCellModel` reports it (the calibrated prior).
    """

    n_cells_: int
    occupancy_rate_: NDArray[np.float64]

    def fit(self, features: ArrayLike, occupied: ArrayLike, valid: ArrayLike | None = None) -> BehaviourSensorModel:
        """Learn from behaviour features (N, n_features) and occupancy (N, n_cells) bool."""
        ...

    def log_likelihood_ratio(self, features: ArrayLike) -> NDArray[np.float64]:
        """log p(b_t | m_i = 1) - log p(b_t | m_i = 0), shape (N, n_cells)."""
        ...

    def state_arrays(self) -> dict[str, NDArray[Any]]:
        """Learned state as plain arrays (npz-able without pickle)."""
        ...

    def state_meta(self) -> dict[str, Any]:
        """Hyperparameters and shapes as JSON-able values."""
        ...


def check_fit_inputs(
    features: ArrayLike, occupied: ArrayLike, valid: ArrayLike | None
) -> tuple[NDArray[np.float64], NDArray[np.bool_], NDArray[np.bool_]]:
    """Validate ``fit`` inputs; returns features (N, F), occupancy (N, C) and a valid mask (N, C)."""
    x = np.asarray(features, dtype=float)
    occ = np.asarray(occupied)
    if x.ndim != 2 or not np.isfinite(x).all():
        raise ValueError(f"features must be a finite 2-D array, got shape {x.shape}")
    if occ.dtype != np.bool_ or occ.ndim != 2 or occ.shape[0] != x.shape[0]:
        raise ValueError(
            f"occupied must be a boolean array of shape ({x.shape[0]}, n_cells), got {occ.dtype} {occ.shape}"
        )
    if valid is None:
        mask = np.ones(occ.shape, dtype=bool)
    else:
        mask = np.asarray(valid)
        if mask.dtype != np.bool_ or mask.shape != occ.shape:
            raise ValueError(f"valid must be a boolean array of shape {occ.shape}, got {mask.dtype} {mask.shape}")
    return x, occ, mask


def occupancy_rate(occupied: NDArray[np.bool_], valid: NDArray[np.bool_]) -> NDArray[np.float64]:
    """Per-cell occupied share among valid maps (0 for a cell never valid), shape (n_cells,)."""
    n_valid = valid.sum(axis=0)
    n_occ = (occupied & valid).sum(axis=0)
    return np.where(n_valid > 0, n_occ / np.maximum(n_valid, 1), 0.0)
