"""Fits on subsets of one placement's interactions, shared by an outer fold's selection and warnings.

:class:`FoldFits` is the ``fit`` that :func:`pasmap.selection.select_sensor_model_by_grouped_cv`
and :func:`pasmap.experiments.dut.folds.fold_warning` share: every (options, interactions) pair is
fitted once, the k-means actionlets of one inner fold are clustered once for every method with the
same k and feature set, and a GMM or MLP estimator keeps the posterior of each held-out interaction
it was asked for, so that the warning thresholds read the very maps the selection scored. Each
shortcut returns what a fresh computation would: the fits are deterministic.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pasmap.actionlets import ActionletEncoder
from pasmap.experiments.dut.prepare import PreparedInteraction
from pasmap.imputation import ImputationConfig, PeopleAsSensors, select_features
from pasmap.lidar import InverseSensorModel
from pasmap.selection import StackedFits

__all__ = ["FoldFits"]


class _RememberedPosteriors(PeopleAsSensors):
    """An estimator that keeps each posterior it computed, by the identity of its inputs.

    Only for arrays that stay alive and unchanged while the estimator is used (the prepared
    interactions of a fold); the kept maps are read-only, so no caller can change them in place.
    The key holds the config too: a copy with another prior bound
    (:func:`pasmap.imputation.with_prior_clamp`) computes its own.
    """

    def __init__(self, config: ImputationConfig | None = None) -> None:
        super().__init__(config)
        self._kept: dict[tuple[int, int, int, ImputationConfig], tuple[Any, Any, Any, NDArray[np.float64]]] = {}

    def posterior(self, features: ArrayLike, cell_states: ArrayLike, model: InverseSensorModel) -> NDArray[np.float64]:
        """As :meth:`PeopleAsSensors.posterior`, computed once per (features, cell states, model, config)."""
        key = (id(features), id(cell_states), id(model), self.config)
        kept = self._kept.get(key)
        if kept is None or kept[0] is not features or kept[1] is not cell_states or kept[2] is not model:
            post = super().posterior(features, cell_states, model)
            post.flags.writeable = False
            kept = (features, cell_states, model, post)  # the inputs stay referenced: their ids stay theirs
            self._kept[key] = kept
        return kept[3]


class FoldFits(StackedFits):
    """``fits(options, indices)``: the estimator ``options`` fitted on the interactions ``indices``.

    The same fit as ``PeopleAsSensors(options).fit`` on the stacked arrays of ``indices`` (in that
    order, with their cell states), made once per (options, indices); usable as the ``fit`` of
    :func:`pasmap.selection.select_sensor_model_by_grouped_cv`. k-means encoders are shared by
    every ``kmeans`` estimator with the same k, group weighting, seed and feature set on the same
    interactions; GMM and MLP estimators keep their posteriors (:class:`_RememberedPosteriors`).

    Parameters
    ----------
    data : sequence of PreparedInteraction
        The placement's interactions; ``indices`` point into it.
    """

    def __init__(self, data: Sequence[PreparedInteraction]) -> None:
        super().__init__(
            [d.features for d in data], [d.truth for d in data], [d.cell_states for d in data], [d.valid for d in data]
        )
        self._encoders: dict[tuple[Any, ...], ActionletEncoder] = {}

    def _fit(self, options: ImputationConfig, indices: tuple[int, ...], *stack: NDArray[Any]) -> PeopleAsSensors:
        x, y, m, s = stack
        if options.sensor_model == "kmeans":
            return PeopleAsSensors(options).fit(x, y, m, self._encoder(options, indices, x), cell_states=s)
        return _RememberedPosteriors(options).fit(x, y, m, cell_states=s)

    def _encoder(self, options: ImputationConfig, indices: tuple[int, ...], x: NDArray[Any]) -> ActionletEncoder | None:
        """The shared k-means encoder, or None where the estimator's own checks must run first."""
        if x.shape[0] < options.n_actions or not np.isfinite(x).all():
            return None  # the fit raises as it would without an encoder
        key = (options.n_actions, options.group_weighting, options.random_state, options.feature_set, indices)
        if key not in self._encoders:
            self._encoders[key] = ActionletEncoder(
                n_actions=options.n_actions, group_weighting=options.group_weighting, random_state=options.random_state
            ).fit(select_features(x, options.feature_set))
        return self._encoders[key]
