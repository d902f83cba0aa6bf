"""People as sensors for occupancy grids: actionlets + per-cell sensor model + Bayes fusion.

One estimator that the simulated study and the real-data study share. Its options keep the
paper's recipe by default (every cell fused, hidden cells at the standard grid's unknown prior,
threshold 0.6) and expose the documented alternatives.
"""

from __future__ import annotations

import copy
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from sklearn.exceptions import NotFittedError as _SklearnNotFittedError

from pasmap.actionlets import ActionletEncoder
from pasmap.approach import APPROACH_FEATURE_SETS, APPROACH_FEATURES
from pasmap.errors import PasmapError
from pasmap.fusion import fuse_log_likelihood_ratio, look_up_posteriors, posterior_table
from pasmap.lidar import CellState, InverseSensorModel
from pasmap.logodds import log_odds_from_probability, probability_from_log_odds
from pasmap.model_io import config_from_json, read_estimator, write_estimator
from pasmap.packed import count_true, is_packed
from pasmap.sensor_models.empirical import EmpiricalCellModel
from pasmap.sensor_models.gmm import GaussianActionletModel
from pasmap.sensor_models.learned import MLPCellModel

__all__ = [
    "ImputationConfig",
    "NotFittedError",
    "PeopleAsSensors",
    "TooFewMapsError",
    "select_features",
    "with_prior_clamp",
]

FUSE_CELLS = ("all", "hidden")
FEATURE_SETS = ("all", "distance_only", "motion_only", *APPROACH_FEATURE_SETS)
HIDDEN_PRIORS = ("unknown", "base_rate")
#: Driver sensor models: the paper's hard k-means actionlets with a counted table, soft (Gaussian
#: mixture) actionlets, and a learned per-cell classifier turned into a likelihood ratio.
SENSOR_MODELS = ("kmeans", "gmm", "mlp")
#: Maps fused per block by :meth:`PeopleAsSensors.posterior` (a multiple of the 256 rows that
#: k-means labels per chunk, so hard actionlets do not depend on the blocks).
_POSTERIOR_BLOCK_ROWS = 2048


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
    spatial_sigma_cells : float
        Strength sharing between neighbouring cells in the sensor model (Gaussian pooling of the
        counts, in cells; 0 = independent cells, the paper). See
        :class:`pasmap.sensor_models.EmpiricalCellModel`; :func:`tune_by_grouped_cv` can choose it.
    feature_set : {"all", "distance_only", "motion_only", "approach", "approach_summary"}
        Which window features define the actionlets: all 21 (the paper), only the distance to the
        crosswalk (an ablation: where the car is, not how it moves), or only speeds and
        accelerations. The approach sets also read the summaries of the approach so far
        (:mod:`pasmap.approach`; their input rows are the window features followed by the
        summaries, see :meth:`pasmap.pipeline.EpisodeFrames.model_features`): "approach" all 25
        columns, "approach_summary" the distance, the newest speed and acceleration and the four
        summaries.
    random_state : int
        Seed for k-means (and the other sensor models).
    base_rate_alpha : float
        Smoothing of the ``base_rate`` prior: (n_occupied + alpha) / (n + 2 alpha) per cell, over
        the training frames in which the cell was hidden from the ego (when ``fit`` is given
        the cell states; over all its frames otherwise).
    prior_clamp : tuple of float
        Probability bounds of the ``base_rate`` prior (OctoMap's clamping defaults 0.12 / 0.97),
        so that no cell starts where the driver's evidence cannot move it.
    sensor_model : {"kmeans", "gmm", "mlp"}
        "kmeans" is the paper's recipe (hard actionlets, counted table); "gmm" uses ``n_actions``
        Gaussian-mixture components as soft actionlets
        (:class:`pasmap.sensor_models.GaussianActionletModel`); "mlp" a learned per-cell
        classifier (:class:`pasmap.sensor_models.MLPCellModel`, trained on the (map, cell) pairs
        hidden from the ego when ``fit`` is given the cell states). ``group_weighting`` and
        ``spatial_sigma_cells`` apply to "kmeans" only.
    mlp_max_pairs : int
        Training (map, cell) pairs of the "mlp" sensor model after subsampling
        (:class:`pasmap.sensor_models.MLPCellModel` ``max_pairs``; fit time grows with it).
    """

    n_actions: int = 10
    group_weighting: str = "none"
    alpha: float = 1.0
    fuse_cells: str = "all"
    hidden_prior: str = "unknown"
    spatial_sigma_cells: float = 0.0
    feature_set: str = "all"
    random_state: int = 0
    base_rate_alpha: float = 1.0
    prior_clamp: tuple[float, float] = (0.12, 0.97)
    sensor_model: str = "kmeans"
    mlp_max_pairs: int = 200_000

    def __post_init__(self) -> None:
        if self.sensor_model not in SENSOR_MODELS:
            raise ValueError(f"sensor_model must be one of {SENSOR_MODELS}, got {self.sensor_model!r}")
        if self.n_actions < 1:
            raise ValueError(f"n_actions must be at least 1, got {self.n_actions}")
        if not self.alpha > 0:
            raise ValueError(f"alpha must be positive, got {self.alpha}")
        if self.fuse_cells not in FUSE_CELLS:
            raise ValueError(f"fuse_cells must be one of {FUSE_CELLS}, got {self.fuse_cells!r}")
        if self.hidden_prior not in HIDDEN_PRIORS:
            raise ValueError(f"hidden_prior must be one of {HIDDEN_PRIORS}, got {self.hidden_prior!r}")
        if self.feature_set not in FEATURE_SETS:
            raise ValueError(f"feature_set must be one of {FEATURE_SETS}, got {self.feature_set!r}")
        if not self.spatial_sigma_cells >= 0:
            raise ValueError(f"spatial_sigma_cells must be >= 0, got {self.spatial_sigma_cells}")
        if not self.base_rate_alpha > 0:
            raise ValueError(f"base_rate_alpha must be positive, got {self.base_rate_alpha}")
        if self.mlp_max_pairs < 2:
            raise ValueError(f"mlp_max_pairs must be at least 2, got {self.mlp_max_pairs}")
        low, high = self.prior_clamp
        if not 0 < low < high < 1:
            raise ValueError(f"prior_clamp must satisfy 0 < low < high < 1, got {self.prior_clamp}")


def select_features(features: ArrayLike, feature_set: str) -> NDArray[np.float64]:
    """Columns of window features (distance, n speeds, n accelerations) used by ``feature_set``.

    For the approach sets the rows are the window features followed by the
    ``len(APPROACH_FEATURES)`` summaries.
    """
    x = np.asarray(features, dtype=float)
    if feature_set in ("all", "approach"):
        return x
    if feature_set == "approach_summary":
        n_window = x.shape[1] - len(APPROACH_FEATURES)
        if x.ndim != 2 or n_window < 3 or n_window % 2 != 1:
            raise ValueError(
                f"feature_set 'approach_summary' needs window features followed by "
                f"{len(APPROACH_FEATURES)} approach summaries, got {x.shape[1]} columns"
            )
        n = (n_window - 1) // 2
        return x[:, [0, n, 2 * n, *range(n_window, x.shape[1])]]
    if feature_set == "distance_only":
        return x[:, :1]
    if feature_set == "motion_only":
        return x[:, 1:]
    raise ValueError(f"feature_set must be one of {FEATURE_SETS}, got {feature_set!r}")


class NotFittedError(PasmapError, _SklearnNotFittedError):
    """An estimator was used before ``fit`` (scikit-learn's convention).

    It is scikit-learn's ``sklearn.exceptions.NotFittedError`` (so also a ``ValueError`` and an
    ``AttributeError``) and a :class:`~pasmap.errors.PasmapError`.
    """


class TooFewMapsError(PasmapError):
    """Fewer training maps (with a full feature window) than actionlets k to cluster them into."""


class PeopleAsSensors:
    """Impute occupancy from an observed driver's actions (paper Sec. II-B, II-C-1).

    Parameters
    ----------
    config : ImputationConfig

    Attributes
    ----------
    encoder_ : ActionletEncoder
        Only for ``sensor_model = "kmeans"``.
    sensor_model_ : EmpiricalCellModel, GaussianActionletModel or MLPCellModel
    grid_shape_ : tuple of int
    hidden_rate_ : ndarray of shape (rows * cols,)
        Smoothed occupancy rate of each cell over the training frames in which it was hidden
        (the ``base_rate`` prior before clamping).
    """

    sensor_model_: EmpiricalCellModel | GaussianActionletModel | MLPCellModel

    def __init__(self, config: ImputationConfig | None = None) -> None:
        self.config = config or ImputationConfig()

    def fit(
        self,
        features: ArrayLike,
        truth: ArrayLike,
        valid: ArrayLike | None = None,
        encoder: ActionletEncoder | None = None,
        cell_states: ArrayLike | None = None,
        *,
        valid_step: ArrayLike | None = None,
    ) -> PeopleAsSensors:
        """Learn actionlets and p(a | m_i) from training maps.

        Steps without a full feature window are **masked**: pass ``valid_step`` (for example
        :attr:`pasmap.pipeline.EpisodeFrames.valid_step`) and only its True rows are clustered and
        counted. Their window features hold the track's first sample in place of the missing
        history, which looks like a real feature vector, so they cannot be recognised from
        ``features`` alone. Rows with a non-finite feature are refused.

        Parameters
        ----------
        features : array_like of shape (N, n_features)
            Driver window features of each training map.
        truth : array_like of shape (N, rows, cols), bool, or PackedMasks
            Ground-truth occupancy of each training map. Packed maps
            (:class:`pasmap.packed.PackedMasks`) are read a block of rows at a time by the
            k-means sensor model (the same estimator, bit for bit); the other sensor models
            unpack them whole.
        valid : array_like of shape (N, rows, cols), bool, optional
            Cells that carry ground truth (real data: inside the tracked area); others are not
            counted by the sensor model nor the base rate. All cells if None.
        encoder : ActionletEncoder, optional
            An encoder already fitted on these ``features`` (restricted to ``feature_set``; reused
            to save k-means time when several estimators share one training set); fitted here if
            None.
        cell_states : array_like of shape (N, rows, cols), int, or PackedCellStates, optional
            The ego's :class:`~pasmap.lidar.CellState` codes of each training map: the base-rate
            prior is then estimated over the frames where each cell was hidden, the condition in
            which it is used (packed codes, :class:`pasmap.packed.PackedCellStates`, as ``truth``).
        valid_step : array_like of shape (N,), bool, optional
            Rows with a full feature window; the others are left out of the fit (features, truth,
            ``valid`` and ``cell_states`` alike). All rows if None.

        Returns
        -------
        self

        Raises
        ------
        ValueError
            For inconsistent shapes, non-boolean truth or non-finite features.
        TooFewMapsError
            When fewer (valid) maps than ``n_actions`` are left to fit the actionlets.
        """
        occ: Any = truth if is_packed(truth) else np.asarray(truth)
        if occ.ndim != 3 or occ.dtype != np.bool_:
            raise ValueError(f"truth must be a boolean array of shape (N, rows, cols), got {occ.dtype} {occ.shape}")
        x = np.asarray(features, dtype=float)
        if x.ndim != 2 or x.shape[0] != occ.shape[0]:
            raise ValueError(f"features must have shape (N, n_features) with N = {occ.shape[0]} maps, got {x.shape}")
        if valid_step is not None:
            keep = np.asarray(valid_step)
            if keep.dtype != np.bool_ or keep.shape != (occ.shape[0],):
                raise ValueError(
                    f"valid_step must be a boolean array of shape ({occ.shape[0]},), got {keep.dtype} {keep.shape}"
                )
            x, occ = x[keep], (occ.take(keep) if is_packed(occ) else occ[keep])
            valid = None if valid is None else np.asarray(valid)[keep]
            if cell_states is not None:
                cell_states = cell_states.take(keep) if is_packed(cell_states) else np.asarray(cell_states)[keep]
        if not np.isfinite(x).all():
            bad = int((~np.isfinite(x).all(axis=1)).sum())
            raise ValueError(f"{bad} feature row(s) hold NaN or inf; leave them out with valid_step")
        cfg = self.config
        self.grid_shape_ = (int(occ.shape[1]), int(occ.shape[2]))
        mask = None if valid is None else np.asarray(valid).reshape(occ.shape[0], -1)
        states: Any = None
        if cell_states is not None:
            states = cell_states if is_packed(cell_states) else np.asarray(cell_states)
            if states.shape != occ.shape:
                raise ValueError(f"cell_states must have shape {occ.shape}, got {states.shape}")
        n_counted, n_occupied = _hidden_counts(occ, None if valid is None else np.asarray(valid, dtype=bool), states)
        alpha = cfg.base_rate_alpha
        self.hidden_rate_ = (n_occupied + alpha) / (n_counted + 2.0 * alpha)
        if cfg.sensor_model != "kmeans":  # these read every map at once
            occ = np.asarray(occ)
            states = None if states is None else np.asarray(states)
        if cfg.sensor_model == "gmm":
            self.sensor_model_ = GaussianActionletModel(cfg.n_actions, alpha=cfg.alpha, random_state=cfg.random_state)
            self.sensor_model_.fit(select_features(x, cfg.feature_set), occ.reshape(occ.shape[0], -1), mask)
            return self
        if cfg.sensor_model == "mlp":
            # Learn from the pairs the evidence is used on: hidden cells when the states are known.
            counted = np.ones(occ.shape, dtype=bool) if valid is None else np.asarray(valid, dtype=bool)
            pairs = (counted & (states == CellState.UNKNOWN)).reshape(occ.shape[0], -1) if states is not None else mask
            self.sensor_model_ = MLPCellModel(
                self.grid_shape_, max_pairs=cfg.mlp_max_pairs, random_state=cfg.random_state
            )
            self.sensor_model_.fit(select_features(x, cfg.feature_set), occ.reshape(occ.shape[0], -1), pairs)
            return self
        if encoder is None and x.shape[0] < cfg.n_actions:
            raise TooFewMapsError(
                f"k = {cfg.n_actions} actionlets need at least {cfg.n_actions} training maps with a full "
                f"feature window, got {x.shape[0]}"
            )
        if encoder is None:
            encoder = ActionletEncoder(
                n_actions=cfg.n_actions, group_weighting=cfg.group_weighting, random_state=cfg.random_state
            ).fit(select_features(x, cfg.feature_set))
        elif encoder.n_actions != cfg.n_actions:
            raise ValueError(f"encoder has {encoder.n_actions} actionlets, config asks for {cfg.n_actions}")
        self.encoder_ = encoder
        actions = self.actions(x)
        self.sensor_model_ = EmpiricalCellModel(
            alpha=cfg.alpha, spatial_sigma_cells=cfg.spatial_sigma_cells, grid_shape=self.grid_shape_
        ).fit(occ.reshape(occ.shape[0], -1), actions, cfg.n_actions, valid=mask)
        return self

    def _check_fitted(self, method: str) -> None:
        if not hasattr(self, "sensor_model_"):
            raise NotFittedError(f"this PeopleAsSensors is not fitted yet: call fit(features, truth) before {method}()")

    def actions(self, features: ArrayLike) -> NDArray[np.int64]:
        """Actionlet of each feature vector, shape (N,) (hard k-means models only).

        Raises
        ------
        NotFittedError
            Before :meth:`fit`.
        ValueError
            For a sensor model without hard actionlets (``sensor_model`` "gmm" or "mlp").
        """
        if not hasattr(self, "encoder_"):
            self._check_fitted("actions")
            raise ValueError(f"sensor_model {self.config.sensor_model!r} has no hard actionlets")
        return self.encoder_.predict(select_features(features, self.config.feature_set))

    def log_likelihood_ratio(self, features: ArrayLike) -> NDArray[np.float64]:
        """Driver evidence log p(b | m_i = 1) - log p(b | m_i = 0) per map and cell, shape (N, n_cells)."""
        self._check_fitted("log_likelihood_ratio")
        if isinstance(self.sensor_model_, EmpiricalCellModel):
            return self.sensor_model_.log_likelihood_ratio(self.actions(features))
        return self.sensor_model_.log_likelihood_ratio(select_features(features, self.config.feature_set))

    def prior_log_odds(self, cell_states: ArrayLike, model: InverseSensorModel) -> NDArray[np.float64]:
        """Log-odds before fusion: the standard grid, with hidden cells set by ``hidden_prior``.

        Raises
        ------
        NotFittedError
            Before :meth:`fit`.
        """
        self._check_fitted("prior_log_odds")
        states = np.asarray(cell_states, dtype=np.int64)
        return self._prior_from_standard(model.log_odds[states], states == CellState.UNKNOWN)

    def _prior_from_standard(self, standard: NDArray[np.float64], unknown: NDArray[np.bool_]) -> NDArray[np.float64]:
        """:meth:`prior_log_odds` from the standard grid's log-odds and its unknown cells."""
        if self.config.hidden_prior != "base_rate":
            return standard
        low, high = self.config.prior_clamp
        rate = np.clip(self.hidden_rate_.reshape(self.grid_shape_), low, high)
        return np.where(unknown, log_odds_from_probability(rate), standard)

    def posterior(self, features: ArrayLike, cell_states: ArrayLike, model: InverseSensorModel) -> NDArray[np.float64]:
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

        Raises
        ------
        NotFittedError
            Before :meth:`fit`.
        """
        self._check_fitted("posterior")
        states = np.asarray(cell_states)
        n = states.shape[0]
        if n <= _POSTERIOR_BLOCK_ROWS:
            return self._posterior_block(features, states, model)
        # Many maps at once (a whole validation set): block by block into one output array, so
        # that the float temporaries of the fusion never exceed one block.
        x = np.asarray(features)
        if x.shape[0] != n:
            raise ValueError(f"features has {x.shape[0]} rows for {n} maps")
        out = np.empty(states.shape, dtype=float)
        for start in range(0, n, _POSTERIOR_BLOCK_ROWS):
            rows = slice(start, start + _POSTERIOR_BLOCK_ROWS)
            out[rows] = self._posterior_block(x[rows], states[rows], model)
        return out

    def _posterior_block(
        self, features: ArrayLike, states: NDArray[Any], model: InverseSensorModel, terms: Any = None
    ) -> NDArray[np.float64]:
        n = states.shape[0]
        if isinstance(self.sensor_model_, EmpiricalCellModel):  # hard actionlets: k posteriors per cell and state
            actions = self.actions(features) if terms is None else terms.actions(self, features)
            table = self._posterior_table(self.sensor_model_, model)
            return look_up_posteriors(table, states.reshape(n, -1), actions).reshape(n, *self.grid_shape_)
        if terms is None:
            llr = self.log_likelihood_ratio(features).reshape(n, *self.grid_shape_)
            prior = self.prior_log_odds(states, model)
        else:  # what several estimators of these maps share (pasmap.posteriors.MapTerms)
            llr = terms.log_likelihood_ratio(self, features).reshape(n, *self.grid_shape_)
            prior = self._prior_from_standard(terms.standard, terms.unknown)
        if self.config.fuse_cells == "hidden":
            unknown = states == CellState.UNKNOWN if terms is None else terms.unknown
            return _fuse_hidden_cells(prior, llr, unknown, states, model)
        return probability_from_log_odds(fuse_log_likelihood_ratio(prior, llr))

    def _posterior_table(self, sensor: EmpiricalCellModel, model: InverseSensorModel) -> NDArray[np.float64]:
        """:func:`pasmap.fusion.posterior_table` of the sensor's evidence and this estimator's prior per
        state code; kept per config and inverse sensor model (a :func:`with_prior_clamp` copy shares the
        cache under its own key), made again when the sensor model or base rate is replaced."""
        key, tables = (self.config, model.log_odds.tobytes()), self.__dict__.setdefault("_posterior_tables", {})
        kept = tables.get(key)
        if kept is None or kept[0] is not sensor or kept[1] is not self.hidden_rate_:
            codes = np.arange(model.log_odds.shape[0])
            standard = np.broadcast_to(model.log_odds[:, None, None], (codes.size, *self.grid_shape_))
            unknown = np.broadcast_to((codes == CellState.UNKNOWN)[:, None, None], standard.shape)
            prior = self._prior_from_standard(standard, unknown).reshape(codes.size, -1)
            fused = codes == CellState.UNKNOWN if self.config.fuse_cells == "hidden" else np.ones(codes.size, bool)
            llr = sensor.log_likelihood_ratio(np.arange(sensor.n_actions_))  # each action's, (k, cells)
            evidence = np.where(fused[:, None, None], llr[None], 0.0)
            kept = tables[key] = (sensor, self.hidden_rate_, posterior_table(prior, evidence))
        return kept[2]

    def save(self, directory: str | Path, extra: dict[str, Any] | None = None) -> Path:
        """Write the fitted estimator to ``directory`` (npz + JSON, see :mod:`pasmap.model_io`).

        Every fitted attribute (ending in ``_``) is saved, components through their
        ``state_arrays`` / ``state_meta``; ``extra`` is free JSON metadata. Returns the directory.
        """
        fitted = {k: v for k, v in vars(self).items() if k.endswith("_")}
        if not fitted:
            raise ValueError("PeopleAsSensors: call fit before save")
        return write_estimator(directory, type(self).__name__, asdict(self.config), fitted, extra)

    @classmethod
    def load(cls, directory: str | Path) -> PeopleAsSensors:
        """Read an estimator written by :meth:`save`; a bad file raises ``PasmapError`` naming it."""
        saved = read_estimator(directory, cls.__name__)
        model = cls(config_from_json(ImputationConfig, saved.config, Path(directory) / "model.json"))
        for name, value in saved.attributes.items():
            setattr(model, name, value)
        return model


def _fuse_hidden_cells(
    prior: NDArray[np.float64],
    llr: NDArray[np.float64],
    unknown: NDArray[np.bool_],
    states: NDArray[Any],
    model: InverseSensorModel,
) -> NDArray[np.float64]:
    """``probability_from_log_odds(fuse_log_likelihood_ratio(prior, where(unknown, llr, 0)))``, the
    same floats, with the (elementwise) logistic taken at the unknown cells only: a known cell's fused
    log-odds is its prior (``x + 0.0`` is ``x``), its state's log-odds, so its probability is looked up."""
    out = np.take(probability_from_log_odds(model.log_odds), states)
    cells = np.flatnonzero(unknown)  # integer indices: cheaper to gather and scatter than a mask
    np.put(out, cells, probability_from_log_odds(fuse_log_likelihood_ratio(np.take(prior, cells), np.take(llr, cells))))
    return out


def _hidden_counts(
    occupied: Any, valid: NDArray[np.bool_] | None, states: Any
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Per cell: maps where it is counted (valid and, given ``states``, hidden), and occupied among them.

    Summed block by block of maps (integer counts: exact whatever the blocks), so the boolean
    temporaries never exceed one block (packed maps, :mod:`pasmap.packed`, are unpacked a block
    at a time).
    """
    n_counted = np.zeros(occupied.shape[1:], dtype=np.int64)
    n_occupied = np.zeros(occupied.shape[1:], dtype=np.int64)
    for start in range(0, occupied.shape[0], _POSTERIOR_BLOCK_ROWS):
        rows = slice(start, start + _POSTERIOR_BLOCK_ROWS)
        block = occupied[rows]
        counted = np.ones(block.shape, dtype=bool) if valid is None else valid[rows].copy()
        if states is not None:
            counted &= states[rows] == CellState.UNKNOWN
        n_counted += count_true(counted)
        n_occupied += count_true(block & counted)
    return n_counted.reshape(-1), n_occupied.reshape(-1)


def with_prior_clamp(estimator: PeopleAsSensors, low: float | None) -> PeopleAsSensors:
    """The fitted ``estimator`` predicting with lower prior bound ``low`` (itself when None)."""
    if low is None:
        return estimator
    other = copy.copy(estimator)
    other.config = replace(estimator.config, prior_clamp=(float(low), estimator.config.prior_clamp[1]))
    return other
