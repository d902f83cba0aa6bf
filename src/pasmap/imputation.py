"""People as sensors for occupancy grids: actionlets + per-cell sensor model + Bayes fusion.

One estimator that the simulated study and the real-data study share. Its options keep the
paper's recipe by default (every cell fused, hidden cells at the standard grid's unknown prior,
threshold 0.6) and expose the documented alternatives.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pasmap.actionlets import ActionletEncoder
from pasmap.fusion import fuse_log_likelihood_ratio
from pasmap.lidar import CellState, InverseSensorModel
from pasmap.logodds import log_odds_from_probability, probability_from_log_odds
from pasmap.sensor_models.empirical import EmpiricalCellModel

__all__ = ["ImputationConfig", "PeopleAsSensors"]

FUSE_CELLS = ("all", "hidden")
HIDDEN_PRIORS = ("unknown", "base_rate")


@dataclass(frozen=True)
class ImputationConfig:
    """Options of the people-as-sensors estimator.

    Attributes
    ----------
    n_actions : int
        Number of actionlets k (paper: 10).
    group_weighting : {"none", "equal"}
        Feature-group weighting in k-means (see :class:`pasmap.actionlets.ActionletEncoder`).
    alpha : float
        Additive smoothing of the sensor model.
    fuse_cells : {"all", "hidden"}
        "all" fuses driver evidence into every cell (the paper's equation); "hidden" only into
        cells the ego could not observe, leaving lidar-observed cells as measured.
    hidden_prior : {"unknown", "base_rate"}
        Prior of hidden cells before fusion: the inverse sensor model's unknown probability (0.5,
        the paper) or each cell's occupancy rate on the training maps (a calibrated prior).
    random_state : int
        Seed for k-means.
    """

    n_actions: int = 10
    group_weighting: str = "none"
    alpha: float = 1.0
    fuse_cells: str = "all"
    hidden_prior: str = "unknown"
    random_state: int = 0

    def __post_init__(self) -> None:
        if self.n_actions < 1:
            raise ValueError(f"n_actions must be at least 1, got {self.n_actions}")
        if not self.alpha > 0:
            raise ValueError(f"alpha must be positive, got {self.alpha}")
        if self.fuse_cells not in FUSE_CELLS:
            raise ValueError(f"fuse_cells must be one of {FUSE_CELLS}, got {self.fuse_cells!r}")
        if self.hidden_prior not in HIDDEN_PRIORS:
            raise ValueError(f"hidden_prior must be one of {HIDDEN_PRIORS}, got {self.hidden_prior!r}")


class PeopleAsSensors:
    """Impute occupancy from an observed driver's actions (paper Sec. II-B, II-C-1).

    Parameters
    ----------
    config : ImputationConfig

    Attributes
    ----------
    encoder_ : ActionletEncoder
    sensor_model_ : EmpiricalCellModel
    grid_shape_ : tuple of int
    """

    def __init__(self, config: ImputationConfig | None = None) -> None:
        self.config = config or ImputationConfig()

    def fit(self, features: ArrayLike, truth: ArrayLike) -> PeopleAsSensors:
        """Learn actionlets and p(a | m_i) from training maps.

        Parameters
        ----------
        features : array_like of shape (N, n_features)
            Driver window features of each training map.
        truth : array_like of shape (N, rows, cols), bool
            Ground-truth occupancy of each training map.

        Returns
        -------
        self
        """
        occ = np.asarray(truth)
        if occ.ndim != 3 or occ.dtype != np.bool_:
            raise ValueError(f"truth must be a boolean array of shape (N, rows, cols), got {occ.dtype} {occ.shape}")
        cfg = self.config
        self.encoder_ = ActionletEncoder(
            n_actions=cfg.n_actions, group_weighting=cfg.group_weighting, random_state=cfg.random_state
        ).fit(features)
        actions = self.encoder_.predict(features)
        self.sensor_model_ = EmpiricalCellModel(alpha=cfg.alpha).fit(
            occ.reshape(occ.shape[0], -1), actions, cfg.n_actions
        )
        self.grid_shape_ = (int(occ.shape[1]), int(occ.shape[2]))
        return self

    def actions(self, features: ArrayLike) -> NDArray[np.int64]:
        """Actionlet of each feature vector, shape (N,)."""
        return self.encoder_.predict(features)

    def prior_log_odds(self, cell_states: ArrayLike, model: InverseSensorModel) -> NDArray[np.float64]:
        """Log-odds before fusion: the standard grid, with hidden cells set by ``hidden_prior``."""
        states = np.asarray(cell_states, dtype=np.int64)
        prior = model.log_odds[states]
        if self.config.hidden_prior == "base_rate":
            rate = self.sensor_model_.occupancy_rate_.reshape(self.grid_shape_)
            base = log_odds_from_probability(rate)
            prior = np.where(states == CellState.UNKNOWN, base, prior)
        return prior

    def posterior(
        self, features: ArrayLike, cell_states: ArrayLike, model: InverseSensorModel
    ) -> NDArray[np.float64]:
        """p(m_i = 1 | x_t, z_t, a_t) for each map.

        Parameters
        ----------
        features : array_like of shape (N, n_features)
        cell_states : array_like of shape (N, rows, cols), int
            :class:`pasmap.lidar.CellState` codes of the ego's scan.
        model : InverseSensorModel
            Probabilities of the standard grid.

        Returns
        -------
        ndarray of shape (N, rows, cols)
        """
        states = np.asarray(cell_states)
        n = states.shape[0]
        llr = self.sensor_model_.log_likelihood_ratio(self.actions(features)).reshape(n, *self.grid_shape_)
        if self.config.fuse_cells == "hidden":
            llr = np.where(states == CellState.UNKNOWN, llr, 0.0)
        return probability_from_log_odds(fuse_log_likelihood_ratio(self.prior_log_odds(states, model), llr))
