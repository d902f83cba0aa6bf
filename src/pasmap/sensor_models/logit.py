"""Multinomial logit driver sensor model ``p(action | landmark position, context)`` (paper II-C-2).

The paper fits a multinomial logit ("the logit model from discrete choice theory") from the
pedestrian's position to the camera car's action. Here it is an estimator in the scikit-learn style:
keyword hyperparameters, ``fit`` returns ``self``, learned attributes end in ``_``. The feature map
can be richer than linear: polynomial terms in the scaled position (X, Z), binary context columns
(for example a crosswalk in view) and, optionally, their products with the position terms. The
maximum-likelihood fit with an L2 penalty uses L-BFGS (the paper mentions EM; for a plain multinomial
logit both reach the same optimum of a concave log-likelihood).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray
from sklearn.base import BaseEstimator, ClassifierMixin
from sklearn.linear_model import LogisticRegression
from sklearn.preprocessing import PolynomialFeatures

from pasmap.errors import PasmapError

__all__ = ["LogitDriverModel"]


class LogitDriverModel(ClassifierMixin, BaseEstimator):
    """Multinomial logit ``p(a | x)`` over a polynomial feature map of a 2-D position.

    Parameters
    ----------
    degree : int, default 1
        Degree of the polynomial in the scaled position (1 = the paper's linear logit).
    C : float, default 1.0
        Inverse L2 regularisation strength (as in :class:`sklearn.linear_model.LogisticRegression`).
    position_scale_m : tuple of float, default (12.5, 30.0)
        Lateral and forward scales [m] that bring positions to about [-1, 1] before the polynomial.
    context_interactions : bool, default False
        Also multiply every context column with every position term (the position dependence may
        then change with the context).
    classes : sequence of int, optional
        Every action the model must give a probability for (default: those seen in ``fit``). An
        action absent from the training data gets probability zero.
    max_iter : int, default 2000
    random_state : int, optional
        Kept for the estimator protocol (L-BFGS is deterministic).

    Attributes
    ----------
    classes_ : ndarray of shape (n_classes,)
    n_context_ : int
        Number of context columns seen in ``fit`` (input columns after the first two).
    coef_ : ndarray of shape (n_seen_classes, n_features)
    feature_mean_, feature_scale_ : ndarray of shape (n_features,)
        Standardisation of the expanded features.
    """

    def __init__(
        self,
        *,
        degree: int = 1,
        C: float = 1.0,
        position_scale_m: tuple[float, float] = (12.5, 30.0),
        context_interactions: bool = False,
        classes: Sequence[int] | None = None,
        max_iter: int = 2000,
        random_state: int | None = None,
    ) -> None:
        self.degree = degree
        self.C = C
        self.position_scale_m = position_scale_m
        self.context_interactions = context_interactions
        self.classes = classes
        self.max_iter = max_iter
        self.random_state = random_state

    def _check_params(self) -> None:
        if int(self.degree) != self.degree or self.degree < 1:
            raise PasmapError(f"LogitDriverModel.degree must be a positive integer, got {self.degree}")
        if not self.C > 0:
            raise PasmapError(f"LogitDriverModel.C must be positive, got {self.C}")
        if len(self.position_scale_m) != 2 or min(self.position_scale_m) <= 0:
            raise PasmapError("LogitDriverModel.position_scale_m must be two positive lengths [m]")

    def _expand(self, X: ArrayLike) -> NDArray[np.float64]:
        x = np.asarray(X, dtype=float)
        if x.ndim != 2 or x.shape[1] < 2:
            raise PasmapError(f"LogitDriverModel: X must have shape (n, 2 + n_context), got {x.shape}")
        if not np.isfinite(x).all():
            raise PasmapError("LogitDriverModel: X must be finite")
        position = x[:, :2] / np.asarray(self.position_scale_m, dtype=float)
        poly = PolynomialFeatures(int(self.degree), include_bias=False).fit_transform(position)
        context = x[:, 2:]
        parts = [poly, context]
        if self.context_interactions and context.shape[1]:
            parts.append((context[:, :, None] * poly[:, None, :]).reshape(x.shape[0], -1))
        return np.hstack(parts)

    def fit(self, X: ArrayLike, y: ArrayLike, sample_weight: ArrayLike | None = None) -> LogitDriverModel:
        """Fit the logit.

        Parameters
        ----------
        X : array_like of shape (n, 2 + n_context)
            Positions ``(X, Z)`` [m], then context columns (0/1).
        y : array_like of int, shape (n,)
            Actions.
        sample_weight : array_like of shape (n,), optional
            Non-negative weights (for example ``1 / samples in the video``, so that every video
            counts equally).

        Returns
        -------
        self
        """
        self._check_params()
        features = self._expand(X)
        labels = np.asarray(y).ravel()
        if labels.shape[0] != features.shape[0]:
            raise PasmapError("LogitDriverModel.fit: X and y have different numbers of rows")
        seen = np.unique(labels)
        self.classes_ = np.unique(np.asarray(self.classes)) if self.classes is not None else seen
        if not np.isin(seen, self.classes_).all():
            raise PasmapError("LogitDriverModel.fit: y holds actions outside `classes`")
        if seen.size < 2:
            raise PasmapError("LogitDriverModel.fit: needs at least two different actions")
        self.n_context_ = int(np.asarray(X).shape[1] - 2)
        self.feature_mean_ = features.mean(axis=0)
        scale = features.std(axis=0)
        self.feature_scale_ = np.where(scale > 0, scale, 1.0)
        self._model = LogisticRegression(C=float(self.C), max_iter=int(self.max_iter), random_state=self.random_state)
        weight = None
        if sample_weight is not None:
            weight = np.asarray(sample_weight, dtype=float).ravel()
            if weight.shape != labels.shape or (weight < 0).any() or not np.isfinite(weight).all():
                raise PasmapError("LogitDriverModel.fit: sample_weight must be n finite values >= 0")
        self._model.fit((features - self.feature_mean_) / self.feature_scale_, labels, sample_weight=weight)
        self.coef_ = self._model.coef_
        self._columns = np.searchsorted(self.classes_, self._model.classes_)
        return self

    def predict_proba(self, X: ArrayLike) -> NDArray[np.float64]:
        """Action probabilities, shape (n, n_classes); rows sum to one."""
        if not hasattr(self, "classes_"):
            raise PasmapError("LogitDriverModel: call fit before predict_proba")
        x = np.asarray(X, dtype=float)
        if x.ndim != 2 or x.shape[1] != 2 + self.n_context_:
            raise PasmapError(f"LogitDriverModel: X must have {2 + self.n_context_} columns, got shape {x.shape}")
        features = (self._expand(x) - self.feature_mean_) / self.feature_scale_
        out = np.zeros((x.shape[0], self.classes_.size))
        out[:, self._columns] = self._model.predict_proba(features)
        return out

    def predict(self, X: ArrayLike) -> NDArray[np.int64]:
        """Most probable action, shape (n,)."""
        return self.classes_[np.argmax(self.predict_proba(X), axis=1)]
