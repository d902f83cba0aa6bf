"""Estimators under other options without fitting again, and fits shared by estimators of the same maps.

Variants of the people-as-sensors estimator that differ only in what they predict with (which
cells take the driver's evidence, the prior of hidden cells and its clamp) or in the pooling of
their counts learn the same tables from the same maps. :func:`with_options` derives one from
another, bit for bit; :class:`SharedFits` fits each distinct one once.
"""

from __future__ import annotations

import copy
from dataclasses import asdict, replace
from typing import Any

from numpy.typing import ArrayLike

from pasmap.actionlets import ActionletEncoder
from pasmap.imputation import ImputationConfig, PeopleAsSensors
from pasmap.sensor_models.empirical import EmpiricalCellModel

__all__ = ["PREDICTION_OPTIONS", "SharedFits", "with_options"]

#: Options an estimator predicts with but does not learn from.
PREDICTION_OPTIONS = ("fuse_cells", "hidden_prior", "prior_clamp")


def with_options(estimator: PeopleAsSensors, config: ImputationConfig) -> PeopleAsSensors:
    """The fitted ``estimator`` under the options ``config``, without fitting again.

    ``config`` may differ from the estimator's options in what it predicts with
    (:data:`PREDICTION_OPTIONS`) and, for the hard-actionlet sensor model, in
    ``spatial_sigma_cells``, whose counts are pooled anew. The result is, to the last bit, what
    fitting ``config`` on the same maps with the same encoder gives: the actionlets, the counts and
    the base rate do not depend on these options. Estimators fitted side by side on the same maps
    (variants, candidate poolings) are fitted once this way.

    Raises
    ------
    ValueError
        When ``config`` differs in an option the fit learns from.
    NotFittedError
        Before :meth:`PeopleAsSensors.fit`.
    """
    estimator._check_fitted("with_options")
    own = estimator.config
    free = PREDICTION_OPTIONS + (("spatial_sigma_cells",) if own.sensor_model == "kmeans" else ())
    learned = {name: value for name, value in asdict(config).items() if name not in free}
    differ = sorted(name for name, value in learned.items() if getattr(own, name) != value)
    if differ:
        raise ValueError(f"with_options cannot change what the fit learns from: {', '.join(differ)} differ")
    other = copy.copy(estimator)
    other.config = config
    sensor = estimator.sensor_model_
    if config.spatial_sigma_cells != own.spatial_sigma_cells and isinstance(sensor, EmpiricalCellModel):
        other.sensor_model_ = sensor.with_spatial_sigma(config.spatial_sigma_cells)
    return other


def _learned(config: ImputationConfig) -> ImputationConfig:
    """``config`` with the options :func:`with_options` may change set to their defaults."""
    defaults = ImputationConfig()
    reset: dict[str, Any] = {name: getattr(defaults, name) for name in PREDICTION_OPTIONS}
    if config.sensor_model == "kmeans":
        reset["spatial_sigma_cells"] = defaults.spatial_sigma_cells
    return replace(config, **reset)


class SharedFits:
    """Estimators of the same maps, each distinct fit done once.

    :meth:`fit` fits ``config`` on the maps named ``maps`` or, when an estimator learning the same
    (every option but :data:`PREDICTION_OPTIONS` and the pooling) was fitted on them here already,
    derives it with :func:`with_options`: the same estimator, to the last bit. The caller names
    the maps: one name, one set of features, truth and cell states.
    """

    def __init__(self) -> None:
        self._fitted: dict[tuple[Any, ImputationConfig], PeopleAsSensors] = {}

    def fit(
        self,
        maps: Any,
        config: ImputationConfig,
        features: ArrayLike,
        truth: Any,
        valid: Any = None,
        *,
        encoder: ActionletEncoder | None = None,
        cell_states: Any = None,
    ) -> PeopleAsSensors:
        """:meth:`PeopleAsSensors.fit` of ``config`` on the maps ``maps`` names (see the class)."""
        key = (maps, _learned(config))
        base = self._fitted.get(key)
        if base is not None and (encoder is None or encoder is getattr(base, "encoder_", None)):
            return with_options(base, config)
        fitted = PeopleAsSensors(config).fit(features, truth, valid, encoder, cell_states=cell_states)
        self._fitted.setdefault(key, fitted)
        return fitted
