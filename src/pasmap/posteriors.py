"""Posteriors of several people-as-sensors estimators of the same maps, with their shared work done once.

Scoring a trial under many variants (the occupancy study fits eight, most sharing a k-means
encoder per feature set) repeats the standard grid's log-odds, its unknown cells and the
actionlets of each shared encoder for every variant. :func:`posteriors` computes them once and
gives each estimator's :meth:`~pasmap.imputation.PeopleAsSensors.posterior`, bit for bit.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pasmap import imputation
from pasmap.actionlets import ActionletEncoder
from pasmap.imputation import PeopleAsSensors
from pasmap.lidar import CellState, InverseSensorModel
from pasmap.sensor_models.empirical import EmpiricalCellModel

__all__ = ["MapTerms", "posteriors"]


class MapTerms:
    """What the posteriors of several estimators of the same maps compute alike, computed once:
    the standard grid's log-odds, its unknown cells, and the hard actionlets of each k-means
    encoder (estimators fitted together share one per feature set)."""

    def __init__(self, cell_states: NDArray[Any], model: InverseSensorModel) -> None:
        codes = np.asarray(cell_states, dtype=np.int64)
        self.standard = model.log_odds[codes]
        self.unknown = codes == CellState.UNKNOWN
        self._actions: dict[tuple[int, str], tuple[ActionletEncoder, NDArray[np.int64]]] = {}

    def actions(self, estimator: PeopleAsSensors, features: ArrayLike) -> NDArray[np.int64]:
        """``estimator.actions(features)``, computed once per k-means encoder and feature set."""
        encoder = estimator.encoder_
        key = (id(encoder), estimator.config.feature_set)
        if key not in self._actions:  # the encoder is kept beside its labels, so its id stays its own
            self._actions[key] = (encoder, estimator.actions(features))
        return self._actions[key][1]

    def log_likelihood_ratio(self, estimator: PeopleAsSensors, features: ArrayLike) -> NDArray[np.float64]:
        if getattr(estimator, "encoder_", None) is None or not isinstance(estimator.sensor_model_, EmpiricalCellModel):
            return estimator.log_likelihood_ratio(features)
        return estimator.sensor_model_.log_likelihood_ratio(self.actions(estimator, features))


def posteriors(
    estimators: Mapping[str, PeopleAsSensors],
    features: Callable[[str], ArrayLike],
    cell_states: ArrayLike,
    model: InverseSensorModel,
) -> dict[str, NDArray[np.float64]]:
    """Each estimator's :meth:`PeopleAsSensors.posterior` of the same maps, bit for bit.

    What they compute alike is computed once (the standard grid's log-odds, its unknown cells,
    the actionlets of a shared k-means encoder): scoring many variants of one trial costs less.

    Parameters
    ----------
    estimators : mapping of str to PeopleAsSensors
        Fitted estimators by name.
    features : callable
        The feature rows an estimator of a given ``feature_set`` reads, shape (N, n_features)
        (for example :meth:`pasmap.pipeline.EpisodeFrames.model_features` of the maps' steps).
    cell_states : array_like of shape (N, rows, cols), int
    model : InverseSensorModel

    Returns
    -------
    dict of str to ndarray of shape (N, rows, cols)
    """
    states = np.asarray(cell_states)
    if states.shape[0] > imputation._POSTERIOR_BLOCK_ROWS:
        return {name: e.posterior(features(e.config.feature_set), states, model) for name, e in estimators.items()}
    terms = MapTerms(states, model)
    out = {}
    for name, estimator in estimators.items():
        rows = features(estimator.config.feature_set)
        if type(estimator).posterior is not PeopleAsSensors.posterior:  # a subclass's own posterior
            out[name] = estimator.posterior(rows, states, model)
            continue
        estimator._check_fitted("posterior")
        out[name] = estimator._posterior_block(rows, states, model, terms)
    return out
