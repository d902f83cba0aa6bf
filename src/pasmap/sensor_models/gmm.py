"""Soft actionlets: a Gaussian mixture over behaviour features and per-cell mixing weights.

MAVOI (Itkina et al., ICRA 2022) replaced the paper's hard k-means actionlets with a Gaussian
mixture. Here the behaviour space is modelled by ``k`` diagonal Gaussian components (fitted with
scikit-learn's ``GaussianMixture`` on standardised features) and each cell state has its own
mixing weights over the same components::

    p(b | m_i = s) = sum_j N(b; mu_j, Sigma_j) w_{s,i,j},
    w_{s,i,j} = (sum_n r_nj [m_i^n = s] + alpha) / (sum_n [m_i^n = s] + k alpha),

where ``r_nj`` are the responsibilities of training behaviour ``n``. Each ``p(b | m_i = s)`` is a
proper density over the behaviour space (a mixture of normalised Gaussians with weights summing
to one); with one-hot responsibilities it is exactly the paper's counted table times the
component density. The log-likelihood ratio needs only ``N(b; mu_j, Sigma_j)`` up to a common
factor, so it is computed as two matrix products of shifted component densities.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.special import logsumexp
from sklearn.mixture import GaussianMixture

from pasmap.sensor_models.base import check_fit_inputs, occupancy_rate
from pasmap.threads import one_openmp_thread

__all__ = ["GaussianActionletModel"]

FORMAT = "pasmap.GaussianActionletModel/1"


class GaussianActionletModel:
    """Soft (Gaussian-mixture) actionlets with per-cell mixing weights for free and occupied.

    Parameters
    ----------
    n_components : int, default 10
        Number of mixture components k (MAVOI searched up to 100).
    alpha : float, default 1.0
        Additive smoothing of the soft counts per component, > 0.
    reg_covar : float, default 1e-3
        Variance floor added to every diagonal (in standardised units).
    max_iter : int, default 100
        EM iterations.
    random_state : int, default 0

    Attributes
    ----------
    mean_, scale_ : ndarray of shape (n_features,)
        Standardisation of the features.
    weights_ : ndarray of shape (k,)
        Mixture weights of the behaviour density.
    means_, variances_ : ndarray of shape (k, n_features)
        Components in standardised units (diagonal covariances).
    log_mixing_ : ndarray of shape (2, n_cells, k)
        log w_{s,i,j}: [s = free, s = occupied]; each row sums to one in probability.
    occupancy_rate_ : ndarray of shape (n_cells,)
    n_cells_ : int
    """

    def __init__(
        self,
        n_components: int = 10,
        alpha: float = 1.0,
        reg_covar: float = 1e-3,
        max_iter: int = 100,
        random_state: int = 0,
    ) -> None:
        self.n_components = n_components
        self.alpha = alpha
        self.reg_covar = reg_covar
        self.max_iter = max_iter
        self.random_state = random_state

    def fit(self, features: ArrayLike, occupied: ArrayLike, valid: ArrayLike | None = None) -> GaussianActionletModel:
        """Fit the mixture on behaviour features, then the soft counts per cell state.

        Parameters
        ----------
        features : array_like of shape (N, n_features)
        occupied : array_like of shape (N, n_cells), bool
        valid : array_like of shape (N, n_cells), bool, optional
            (map, cell) pairs with ground truth; others are not counted.

        Returns
        -------
        self
        """
        if int(self.n_components) != self.n_components or self.n_components < 1:
            raise ValueError(f"n_components must be a positive integer, got {self.n_components}")
        if not self.alpha > 0:
            raise ValueError(f"alpha must be positive, got {self.alpha}")
        x, occ, mask = check_fit_inputs(features, occupied, valid)
        if x.shape[0] < self.n_components:
            raise ValueError(f"need at least n_components = {self.n_components} maps, got {x.shape[0]}")
        self.mean_ = x.mean(axis=0)
        scale = x.std(axis=0)
        self.scale_ = np.where(scale > 0, scale, 1.0)
        z = (x - self.mean_) / self.scale_
        mixture = GaussianMixture(
            n_components=int(self.n_components),
            covariance_type="diag",
            reg_covar=self.reg_covar,
            max_iter=self.max_iter,
            random_state=self.random_state,
        )
        with one_openmp_thread():  # its k-means start: the same bits on any machine
            mixture.fit(z)
        self.weights_ = np.asarray(mixture.weights_, dtype=float)
        self.means_ = np.asarray(mixture.means_, dtype=float)
        self.variances_ = np.asarray(mixture.covariances_, dtype=float)
        resp = self.responsibilities(x)
        k = int(self.n_components)
        occupied_counts = (occ & mask).T.astype(float) @ resp  # (n_cells, k)
        free_counts = (~occ & mask).T.astype(float) @ resp
        counts = np.stack([free_counts, occupied_counts]) + self.alpha
        totals = np.stack([(~occ & mask).sum(axis=0), (occ & mask).sum(axis=0)]).astype(float) + k * self.alpha
        self.log_mixing_ = np.log(counts) - np.log(totals)[:, :, None]
        self.occupancy_rate_ = occupancy_rate(occ, mask)
        self.n_cells_ = int(occ.shape[1])
        return self

    def _log_component_density(self, features: ArrayLike) -> NDArray[np.float64]:
        """log N(b; mu_j, Sigma_j) in *original* feature units, shape (N, k)."""
        x = np.asarray(features, dtype=float)
        if x.ndim != 2 or x.shape[1] != self.means_.shape[1]:
            raise ValueError(f"features must have shape (N, {self.means_.shape[1]}), got {x.shape}")
        z = (x - self.mean_) / self.scale_
        precision = 1.0 / self.variances_  # (k, F)
        quad = (z**2) @ precision.T - 2.0 * z @ (self.means_ * precision).T + np.sum(self.means_**2 * precision, axis=1)
        log_det = np.sum(np.log(self.variances_), axis=1) + 2.0 * np.sum(np.log(self.scale_))
        return -0.5 * (quad + log_det[None, :] + x.shape[1] * np.log(2.0 * np.pi))

    def responsibilities(self, features: ArrayLike) -> NDArray[np.float64]:
        """p(component j | b), shape (N, k); rows sum to one."""
        log_joint = self._log_component_density(features) + np.log(self.weights_)[None, :]
        return np.exp(log_joint - logsumexp(log_joint, axis=1, keepdims=True))

    def log_likelihood(self, features: ArrayLike) -> NDArray[np.float64]:
        """log p(b | m_i = s) as a density over behaviour [per feature unit], shape (2, N, n_cells)."""
        log_dens = self._log_component_density(features)  # (N, k)
        return np.stack([logsumexp(log_dens[:, None, :] + self.log_mixing_[s][None, :, :], axis=2) for s in (0, 1)])

    def log_likelihood_ratio(self, features: ArrayLike) -> NDArray[np.float64]:
        """log p(b_t | m_i = 1) - log p(b_t | m_i = 0), shape (N, n_cells)."""
        log_dens = self._log_component_density(features)
        shifted = np.exp(log_dens - log_dens.max(axis=1, keepdims=True))  # (N, k), max 1 per row
        mixing = np.exp(self.log_mixing_)  # (2, n_cells, k), every entry > 0
        return np.log(shifted @ mixing[1].T) - np.log(shifted @ mixing[0].T)

    # --- plain-array state (npz + JSON, no pickle) -------------------------------------------

    def state_arrays(self) -> dict[str, NDArray[Any]]:
        """Learned state as arrays."""
        return {
            "mean": self.mean_,
            "scale": self.scale_,
            "weights": self.weights_,
            "means": self.means_,
            "variances": self.variances_,
            "log_mixing": self.log_mixing_,
            "occupancy_rate": self.occupancy_rate_,
        }

    def state_meta(self) -> dict[str, Any]:
        """Hyperparameters and the format tag."""
        return {
            "format": FORMAT,
            "n_components": int(self.n_components),
            "alpha": float(self.alpha),
            "reg_covar": float(self.reg_covar),
            "max_iter": int(self.max_iter),
            "random_state": int(self.random_state),
            "n_cells": int(self.n_cells_),
        }

    @classmethod
    def from_state(cls, arrays: dict[str, NDArray[Any]], meta: dict[str, Any]) -> GaussianActionletModel:
        """Rebuild a fitted model from :meth:`state_arrays` and :meth:`state_meta`."""
        if meta.get("format") != FORMAT:
            raise ValueError(f"not a {FORMAT} state: {meta.get('format')!r}")
        model = cls(meta["n_components"], meta["alpha"], meta["reg_covar"], meta["max_iter"], meta["random_state"])
        model.mean_ = np.asarray(arrays["mean"], dtype=float)
        model.scale_ = np.asarray(arrays["scale"], dtype=float)
        model.weights_ = np.asarray(arrays["weights"], dtype=float)
        model.means_ = np.asarray(arrays["means"], dtype=float)
        model.variances_ = np.asarray(arrays["variances"], dtype=float)
        model.log_mixing_ = np.asarray(arrays["log_mixing"], dtype=float)
        model.occupancy_rate_ = np.asarray(arrays["occupancy_rate"], dtype=float)
        model.n_cells_ = int(meta["n_cells"])
        if model.log_mixing_.shape != (2, model.n_cells_, model.n_components):
            raise ValueError(f"log_mixing has shape {model.log_mixing_.shape}, meta says {model.n_cells_} cells")
        return model
