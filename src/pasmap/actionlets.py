"""Actionlets (paper Sec. II-C-1): window features of an observed driver and their k-means clusters.

Features at time t: the distance to the crosswalk and ten evenly spaced samples each of speed and
of acceleration over the last 0.5 s (21 values). The clusters of these vectors are the discrete
actions the driver sensor model is defined over.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from sklearn.cluster import KMeans
from sklearn.preprocessing import StandardScaler

from pasmap.threads import one_openmp_thread

__all__ = ["ActionletEncoder", "WindowSpec", "acceleration_mps2", "window_features"]


GROUP_WEIGHTINGS = ("none", "equal")


@dataclass(frozen=True)
class WindowSpec:
    """The history window behind each feature vector (paper: 10 samples over the last 0.5 s)."""

    window_s: float = 0.5
    n_samples: int = 10

    def __post_init__(self) -> None:
        if not self.window_s > 0:
            raise ValueError(f"window_s must be positive, got {self.window_s}")
        if self.n_samples < 2:
            raise ValueError(f"n_samples must be at least 2, got {self.n_samples}")

    @property
    def n_features(self) -> int:
        """1 distance + n_samples speeds + n_samples accelerations."""
        return 1 + 2 * self.n_samples


def acceleration_mps2(time_s: ArrayLike, speed_mps: ArrayLike) -> NDArray[np.float64]:
    """Causal (backward-difference) acceleration from a speed series; the first sample is 0.

    Only past samples are used, so a feature at time t never looks into the future.
    """
    t = np.asarray(time_s, dtype=float)
    v = np.asarray(speed_mps, dtype=float)
    accel = np.zeros_like(v)
    accel[1:] = np.diff(v) / np.diff(t)
    return accel


def window_features(
    time_s: ArrayLike,
    distance_m: ArrayLike,
    speed_mps: ArrayLike,
    accel_mps2: ArrayLike,
    spec: WindowSpec | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Feature vectors for every time step of one track.

    Parameters
    ----------
    time_s : array_like of shape (T,)
        Strictly increasing time stamps [s].
    distance_m, speed_mps, accel_mps2 : array_like of shape (T,)
        Distance to the crosswalk [m], speed [m/s] and acceleration [m/s^2].
    spec : WindowSpec, optional

    Returns
    -------
    features : ndarray of shape (T, 1 + 2 n_samples)
        ``[distance, speed samples (oldest first), acceleration samples (oldest first)]``;
        samples at ``t - window_s + k window_s / (n_samples - 1)`` are linearly interpolated.
    valid : ndarray of shape (T,), bool
        True where the whole window lies within the track (t >= t_0 + window_s).
    """
    spec = spec or WindowSpec()
    t = np.asarray(time_s, dtype=float)
    offsets = np.linspace(-spec.window_s, 0.0, spec.n_samples)
    sample_t = t[:, None] + offsets[None, :]
    speeds = np.interp(sample_t, t, np.asarray(speed_mps, dtype=float))
    accels = np.interp(sample_t, t, np.asarray(accel_mps2, dtype=float))
    features = np.concatenate([np.asarray(distance_m, dtype=float)[:, None], speeds, accels], axis=1)
    valid = t >= t[0] + spec.window_s - 1e-9
    return features, valid


class ActionletEncoder:
    """Standardise window features and cluster them into ``n_actions`` actionlets (k-means).

    Parameters
    ----------
    n_actions : int, default 10
        Number of clusters k (the paper's grid search found 10).
    group_weighting : {"none", "equal"}, default "none"
        "none" standardises each feature (the paper's recipe as far as it is stated); "equal" also
        scales the groups (distance, speeds, accelerations) so each contributes equally to
        squared distances, i.e. the single distance feature is weighted by sqrt(n_samples)
        (applies to the full layout of 1 + 2 n features; other layouts are left unweighted).
    n_init : int, default 4
        k-means restarts.
    random_state : int, default 0

    Attributes
    ----------
    scaler_ : StandardScaler
    kmeans_ : KMeans
        The fitted k-means, without its ``labels_``: an encoder keeps nothing per training row,
        so that its size does not grow with its data (:meth:`predict` gives the labels).
    """

    def __init__(
        self, n_actions: int = 10, group_weighting: str = "none", n_init: int = 4, random_state: int = 0
    ) -> None:
        self.n_actions = n_actions
        self.group_weighting = group_weighting
        self.n_init = n_init
        self.random_state = random_state

    def _weights(self, n_features: int) -> NDArray[np.float64]:
        weights = np.ones(n_features)
        # Only the full layout [distance, n speeds, n accelerations] has an unequal group.
        if self.group_weighting == "equal" and n_features >= 3 and n_features % 2 == 1:
            weights[0] = np.sqrt((n_features - 1) / 2.0)
        return weights

    def fit(self, features: ArrayLike) -> ActionletEncoder:
        """Fit the scaler and k-means on features of shape (N, n_features); returns self.

        k-means runs on one OpenMP thread (:func:`one_openmp_thread`), so the same data and seed
        give the same centres, to the last bit, on any machine.
        """
        if self.group_weighting not in GROUP_WEIGHTINGS:
            raise ValueError(f"group_weighting must be one of {GROUP_WEIGHTINGS}, got {self.group_weighting!r}")
        if int(self.n_actions) != self.n_actions or self.n_actions < 1:
            raise ValueError(f"n_actions must be a positive integer, got {self.n_actions}")
        x = np.asarray(features, dtype=float)
        if x.ndim != 2 or x.shape[0] < self.n_actions:
            raise ValueError(f"need a 2-D feature array with at least n_actions rows, got {x.shape}")
        self.scaler_ = StandardScaler().fit(x)
        z = self.scaler_.transform(x)
        z *= self._weights(x.shape[1])
        # copy_x=False: k-means centres z in place (z is this fit's own), one copy of the data fewer;
        # the centres are the same floats, the data it works on being the same.
        self.kmeans_ = KMeans(
            n_clusters=self.n_actions, n_init=self.n_init, random_state=self.random_state, copy_x=False
        )
        with one_openmp_thread():
            self.kmeans_.fit(z)
        del self.kmeans_.labels_  # one integer per training row, read by nothing here
        self.centers_ = np.asarray(self.kmeans_.cluster_centers_, dtype=float)
        return self

    def transform(self, features: ArrayLike) -> NDArray[np.float64]:
        """Standardised, weighted features (the space k-means works in)."""
        x = np.asarray(features, dtype=float)
        return self.scaler_.transform(x) * self._weights(x.shape[1])

    def predict(self, features: ArrayLike) -> NDArray[np.int64]:
        """Actionlet index of each feature vector (its nearest centre), shape (N,).

        The same assignment as ``KMeans.predict`` without its per-call validation overhead, which
        dominates when one frame is encoded at a time (tested to agree).
        """
        x = np.asarray(features, dtype=float)
        if x.ndim != 2 or x.shape[1] != self.centers_.shape[1]:
            raise ValueError(f"features must have shape (N, {self.centers_.shape[1]}), got {x.shape}")
        mean, scale, weights = self.scaler_.mean_, self.scaler_.scale_, self._weights(x.shape[1])
        labels = np.empty(x.shape[0], dtype=np.int64)
        chunk = 1024  # bounds the standardised block and the (chunk, k, n_features) temporary (cache-sized)
        for start in range(0, x.shape[0], chunk):
            block = (x[start : start + chunk] - mean) / scale * weights  # elementwise: as all rows at once
            d2 = ((block[:, None, :] - self.centers_[None, :, :]) ** 2).sum(axis=2)
            labels[start : start + chunk] = np.argmin(d2, axis=1)
        return labels

    def centroids(self) -> NDArray[np.float64]:
        """Cluster centres in original feature units, shape (n_actions, n_features)."""
        x = self.centers_
        return self.scaler_.inverse_transform(x / self._weights(x.shape[1]))

    # --- plain-array state (npz + JSON, no pickle; see pasmap.model_io) -----------------------

    def state_arrays(self) -> dict[str, NDArray[Any]]:
        """Fitted state as plain arrays: scaler mean and scale, k-means centres (weighted space)."""
        return {"mean": self.scaler_.mean_, "scale": self.scaler_.scale_, "centers": self.centers_}

    def state_meta(self) -> dict[str, Any]:
        """Hyperparameters as JSON-able values."""
        return {
            "n_actions": int(self.n_actions),
            "group_weighting": str(self.group_weighting),
            "n_init": int(self.n_init),
            "random_state": int(self.random_state),
        }

    @classmethod
    def from_state(cls, arrays: dict[str, NDArray[Any]], meta: dict[str, Any]) -> ActionletEncoder:
        """Rebuild a fitted encoder from :meth:`state_arrays` and :meth:`state_meta`.

        The rebuilt encoder predicts, transforms and reports centroids exactly as the fitted one
        (it has no ``kmeans_``: k-means is not refitted).
        """
        encoder = cls(
            int(meta["n_actions"]), str(meta["group_weighting"]), int(meta["n_init"]), int(meta["random_state"])
        )
        mean = np.asarray(arrays["mean"], dtype=float)
        scale = np.asarray(arrays["scale"], dtype=float)
        centers = np.asarray(arrays["centers"], dtype=float)
        if mean.ndim != 1 or scale.shape != mean.shape or centers.shape != (encoder.n_actions, mean.size):
            raise ValueError(
                f"encoder state: mean {mean.shape}, scale {scale.shape}, centers {centers.shape} "
                f"do not fit {encoder.n_actions} actionlets"
            )
        scaler = StandardScaler()
        scaler.mean_, scaler.scale_, scaler.var_ = mean, scale, scale**2
        scaler.n_features_in_ = int(mean.size)
        scaler.n_samples_seen_ = 0
        encoder.scaler_ = scaler
        encoder.centers_ = centers
        return encoder
