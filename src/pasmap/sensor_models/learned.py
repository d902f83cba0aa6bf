"""A learned per-cell driver sensor model: p(m_i = 1 | behaviour, cell position) as a likelihood ratio.

A small multilayer perceptron (scikit-learn's ``MLPClassifier``) reads the standardised behaviour
features together with the cell's position in the driver-frame grid and predicts whether the cell
is occupied. Bayes' rule turns that discriminative posterior into the likelihood ratio the fusion
needs::

    p(b | m_i = 1) / p(b | m_i = 0) = [p(m_i = 1 | b) / p(m_i = 0 | b)] / [p(m_i = 1) / p(m_i = 0)],

with ``p(m_i = 1)`` the prior the model was trained under: the mean of its own (sampling-
corrected) posterior at cell ``i`` over the training behaviours, which is ``p(m_i = 1)`` by the law
of total probability when the model is calibrated. A model that learns nothing from behaviour
predicts its prior everywhere and so gives ratios of exactly one.

Training pairs (map, cell) are many (frames x cells), so all occupied pairs are kept (up to
``max_pairs / 2``) and free pairs are subsampled at rate ``q``; the posterior log-odds are then
corrected by ``log q`` (the standard case-control correction). The forward pass is re-implemented
in numpy from ``coefs_`` / ``intercepts_``, so the state is plain arrays.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from sklearn.neural_network import MLPClassifier

from pasmap.sensor_models.base import check_fit_inputs, occupancy_rate

__all__ = ["MLPCellModel"]

FORMAT = "pasmap.MLPCellModel/1"
_EPS = 1e-6


class MLPCellModel:
    """Per-cell occupancy classifier on (behaviour, cell position), used as a likelihood ratio.

    Parameters
    ----------
    grid_shape : tuple of int, optional
        ``(rows, cols)`` of the flattened cells (the position inputs are row and column scaled to
        [-1, 1]); None treats the cells as one row.
    hidden_layer_sizes : tuple of int, default (64, 64)
    l2 : float, default 1e-4
        L2 penalty (``MLPClassifier.alpha``).
    max_pairs : int, default 200_000
        Training (map, cell) pairs after subsampling free pairs.
    max_iter : int, default 60
        Adam epochs (early stopping on a 10% split of the pairs).
    prior_maps : int, default 2000
        Training maps over which the model's own prior per cell is averaged.
    random_state : int, default 0

    Attributes
    ----------
    mean_, scale_ : ndarray of shape (n_features,)
        Behaviour standardisation.
    coefs_, intercepts_ : list of ndarray
        Network weights (as in ``MLPClassifier``; ReLU hidden units, logistic output).
    free_rate_ : float
        Sampling rate q of free pairs (the log-odds correction is ``log q``).
    prior_log_odds_ : ndarray of shape (n_cells,)
        log-odds of the model's mean posterior per cell over training maps.
    occupancy_rate_ : ndarray of shape (n_cells,)
    grid_shape_ : tuple of int
        The grid the positions were laid on.
    n_cells_ : int
    """

    def __init__(
        self,
        grid_shape: tuple[int, int] | None = None,
        hidden_layer_sizes: tuple[int, ...] = (64, 64),
        l2: float = 1e-4,
        max_pairs: int = 200_000,
        max_iter: int = 60,
        prior_maps: int = 2000,
        random_state: int = 0,
    ) -> None:
        self.grid_shape = grid_shape
        self.hidden_layer_sizes = hidden_layer_sizes
        self.l2 = l2
        self.max_pairs = max_pairs
        self.max_iter = max_iter
        self.prior_maps = prior_maps
        self.random_state = random_state

    def _positions(self) -> NDArray[np.float64]:
        rows, cols = self.grid_shape_
        r, c = np.meshgrid(np.arange(rows), np.arange(cols), indexing="ij")
        scale = np.array([max(rows - 1, 1), max(cols - 1, 1)], dtype=float)
        return (np.column_stack([r.ravel(), c.ravel()]) / scale) * 2.0 - 1.0  # (n_cells, 2)

    def _inputs(self, z: NDArray[np.float64], maps: NDArray[np.int64], cells: NDArray[np.int64]) -> NDArray[np.float64]:
        return np.hstack([z[maps], self._positions()[cells]])

    def fit(self, features: ArrayLike, occupied: ArrayLike, valid: ArrayLike | None = None) -> MLPCellModel:
        """Fit the classifier on subsampled (map, cell) pairs and its per-cell prior.

        Parameters
        ----------
        features : array_like of shape (N, n_features)
        occupied : array_like of shape (N, n_cells), bool
        valid : array_like of shape (N, n_cells), bool, optional
            Pairs to learn from (others carry no ground truth or are never fused).

        Returns
        -------
        self
        """
        x, occ, mask = check_fit_inputs(features, occupied, valid)
        shape = (1, occ.shape[1]) if self.grid_shape is None else self.grid_shape
        self.grid_shape_ = (int(shape[0]), int(shape[1]))
        n_cells = self.grid_shape_[0] * self.grid_shape_[1]
        if occ.shape[1] != n_cells:
            raise ValueError(f"occupied has {occ.shape[1]} cells, grid_shape {self.grid_shape} has {n_cells}")
        rng = np.random.default_rng(self.random_state)
        self.mean_ = x.mean(axis=0)
        scale = x.std(axis=0)
        self.scale_ = np.where(scale > 0, scale, 1.0)
        z = (x - self.mean_) / self.scale_
        pos_maps, pos_cells = np.nonzero(occ & mask)
        neg_maps, neg_cells = np.nonzero(~occ & mask)
        if pos_maps.size == 0 or neg_maps.size == 0:
            raise ValueError("MLPCellModel.fit needs both occupied and free (map, cell) pairs")
        n_pos = min(pos_maps.size, self.max_pairs // 2)
        keep = rng.choice(pos_maps.size, n_pos, replace=False) if n_pos < pos_maps.size else np.arange(pos_maps.size)
        pos_maps, pos_cells = pos_maps[keep], pos_cells[keep]
        n_neg = min(neg_maps.size, self.max_pairs - n_pos)
        # Occupied pairs may be subsampled too; the correction uses the ratio of both rates.
        pos_rate = n_pos / int((occ & mask).sum())
        neg_rate = n_neg / neg_maps.size
        keep = rng.choice(neg_maps.size, n_neg, replace=False)
        neg_maps, neg_cells = neg_maps[keep], neg_cells[keep]
        maps = np.concatenate([pos_maps, neg_maps])
        cells = np.concatenate([pos_cells, neg_cells])
        labels = np.concatenate([np.ones(n_pos, dtype=int), np.zeros(n_neg, dtype=int)])
        order = rng.permutation(labels.size)
        classifier = MLPClassifier(
            hidden_layer_sizes=tuple(self.hidden_layer_sizes),
            alpha=self.l2,
            batch_size=512,
            learning_rate_init=1e-3,
            max_iter=self.max_iter,
            early_stopping=True,
            n_iter_no_change=5,
            random_state=self.random_state,
        )
        classifier.fit(self._inputs(z, maps[order], cells[order]), labels[order])
        self.coefs_ = [np.asarray(w, dtype=float) for w in classifier.coefs_]
        self.intercepts_ = [np.asarray(b, dtype=float) for b in classifier.intercepts_]
        self.free_rate_ = float(neg_rate / pos_rate)
        self.n_cells_ = n_cells
        self.occupancy_rate_ = occupancy_rate(occ, mask)
        # The prior the model was trained under: its mean corrected posterior per cell.
        sample = np.sort(rng.choice(x.shape[0], min(x.shape[0], self.prior_maps), replace=False))
        prob = np.clip(1.0 / (1.0 + np.exp(-self.posterior_log_odds(x[sample]))), _EPS, 1 - _EPS)
        weight = mask[sample]
        mean = np.where(
            weight.sum(axis=0) > 0, (prob * weight).sum(axis=0) / np.maximum(weight.sum(axis=0), 1), prob.mean(axis=0)
        )
        mean = np.clip(mean, _EPS, 1 - _EPS)
        self.prior_log_odds_ = np.log(mean) - np.log1p(-mean)
        return self

    def posterior_log_odds(self, features: ArrayLike) -> NDArray[np.float64]:
        """log-odds of p(m_i = 1 | b) (sampling-corrected) for every map and cell, shape (N, n_cells)."""
        x = np.asarray(features, dtype=float)
        if x.ndim != 2 or x.shape[1] != self.mean_.shape[0]:
            raise ValueError(f"features must have shape (N, {self.mean_.shape[0]}), got {x.shape}")
        z = (x - self.mean_) / self.scale_
        # float32 forward pass (the network was trained to float32-level precision anyway);
        # the first layer is split into the behaviour part (per map) and the position part (per
        # cell), so the (N * n_cells) input matrix is never built.
        first_w = self.coefs_[0].astype(np.float32)
        n_feat = z.shape[1]
        h_map = z.astype(np.float32) @ first_w[:n_feat]  # (N, H)
        h_cell = self._positions().astype(np.float32) @ first_w[n_feat:] + self.intercepts_[0].astype(np.float32)
        layers = [
            (w.astype(np.float32), b.astype(np.float32))
            for w, b in zip(self.coefs_[1:], self.intercepts_[1:], strict=True)
        ]
        out = np.empty((x.shape[0], self.n_cells_))
        chunk = max(1, 65536 // self.n_cells_)
        for start in range(0, x.shape[0], chunk):
            h = np.maximum(h_map[start : start + chunk, None, :] + h_cell[None, :, :], 0.0)
            for w, b in layers[:-1]:
                h = np.maximum(h @ w + b, 0.0)
            w, b = layers[-1]
            out[start : start + chunk] = (h @ w + b)[..., 0]
        return out + np.log(self.free_rate_)

    def log_likelihood_ratio(self, features: ArrayLike) -> NDArray[np.float64]:
        """Posterior log-odds minus the training prior log-odds, shape (N, n_cells)."""
        log_odds = np.clip(self.posterior_log_odds(features), np.log(_EPS), -np.log(_EPS))
        return log_odds - self.prior_log_odds_[None, :]

    # --- plain-array state (npz + JSON, no pickle) -------------------------------------------

    def state_arrays(self) -> dict[str, NDArray[Any]]:
        """Learned state as arrays (``coef_0``, ``intercept_0``, ... per layer)."""
        arrays: dict[str, NDArray[Any]] = {
            "mean": self.mean_,
            "scale": self.scale_,
            "prior_log_odds": self.prior_log_odds_,
            "occupancy_rate": self.occupancy_rate_,
            "free_rate": np.array(self.free_rate_),
        }
        for i, (w, b) in enumerate(zip(self.coefs_, self.intercepts_, strict=True)):
            arrays[f"coef_{i}"] = w
            arrays[f"intercept_{i}"] = b
        return arrays

    def state_meta(self) -> dict[str, Any]:
        """Hyperparameters and the format tag."""
        return {
            "format": FORMAT,
            "grid_shape": [int(v) for v in self.grid_shape_],
            "hidden_layer_sizes": [int(v) for v in self.hidden_layer_sizes],
            "l2": float(self.l2),
            "max_pairs": int(self.max_pairs),
            "max_iter": int(self.max_iter),
            "prior_maps": int(self.prior_maps),
            "random_state": int(self.random_state),
            "n_layers": len(self.coefs_),
        }

    @classmethod
    def from_state(cls, arrays: dict[str, NDArray[Any]], meta: dict[str, Any]) -> MLPCellModel:
        """Rebuild a fitted model from :meth:`state_arrays` and :meth:`state_meta`."""
        if meta.get("format") != FORMAT:
            raise ValueError(f"not a {FORMAT} state: {meta.get('format')!r}")
        model = cls(
            tuple(meta["grid_shape"]),
            tuple(meta["hidden_layer_sizes"]),
            meta["l2"],
            meta["max_pairs"],  # type: ignore[arg-type]
            meta["max_iter"],
            meta["prior_maps"],
            meta["random_state"],
        )
        model.mean_ = np.asarray(arrays["mean"], dtype=float)
        model.scale_ = np.asarray(arrays["scale"], dtype=float)
        model.prior_log_odds_ = np.asarray(arrays["prior_log_odds"], dtype=float)
        model.occupancy_rate_ = np.asarray(arrays["occupancy_rate"], dtype=float)
        model.free_rate_ = float(arrays["free_rate"])
        model.coefs_ = [np.asarray(arrays[f"coef_{i}"], dtype=float) for i in range(int(meta["n_layers"]))]
        model.intercepts_ = [np.asarray(arrays[f"intercept_{i}"], dtype=float) for i in range(int(meta["n_layers"]))]
        model.grid_shape_ = (int(meta["grid_shape"][0]), int(meta["grid_shape"][1]))
        model.n_cells_ = model.grid_shape_[0] * model.grid_shape_[1]
        return model
