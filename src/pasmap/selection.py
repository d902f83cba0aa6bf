"""Choosing on training data only: grouped inner folds, held-out scores and the threshold rule.

The one place where a study's free settings are chosen, so that every study chooses the same
way and none ever looks at a test trial:

* :func:`tune_by_grouped_cv`: the strength sharing (``spatial_sigma_cells``), the base-rate
  prior's lower bound and the decision threshold of one estimator;
* :func:`select_sensor_model_by_grouped_cv`: one sensor model among named candidates;
* both with folds by group (:func:`pasmap.splits.grouped_folds`) and the same threshold rule
  (:func:`pasmap.metrics.psi_by_threshold` of the held-out maps, then :func:`lowest_psi_threshold`);
* :func:`tune_prior_clamp`: the base-rate prior's lower bound of a fitted estimator, by held-out
  log-loss of hidden cells (the estimator is not refitted: the bound only moves its prior);
* :class:`StackedFits`: fits on subsets of a list of episodes, stacked once and cached, shared by
  a selection and whatever else needs the same inner fits.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pasmap import packed
from pasmap.actionlets import ActionletEncoder
from pasmap.errors import PasmapError
from pasmap.imputation import (
    ImputationConfig,
    PeopleAsSensors,
    select_features,
    with_prior_clamp,
)
from pasmap.lidar import CellState, InverseSensorModel
from pasmap.logodds import log_odds_from_probability
from pasmap.metrics import psi_by_threshold
from pasmap.packed import PackedCellStates, PackedMasks
from pasmap.refits import SharedFits
from pasmap.splits import grouped_folds

__all__ = [
    "DEFAULT_THRESHOLDS",
    "PRIOR_CLAMP_CANDIDATES",
    "FitModel",
    "SensorModelChoice",
    "StackedFits",
    "TuningResult",
    "lowest_psi_threshold",
    "hidden_log_loss_by_clamp",
    "psi_by_threshold",
    "select_sensor_model_by_grouped_cv",
    "tune_by_grouped_cv",
    "tune_prior_clamp",
]

#: Lower bounds of the ``base_rate`` prior searched by :func:`tune_prior_clamp` (from OctoMap's
#: 0.12, a bound on repeated sensor updates, down to 1e-4, below a pedestrian cell's base rate).
PRIOR_CLAMP_CANDIDATES = (1e-4, 3e-4, 1e-3, 3e-3, 0.01, 0.03, 0.12)


def hidden_log_loss_by_clamp(
    estimator: PeopleAsSensors,
    features: Sequence[NDArray[np.float64]],
    truth: Sequence[NDArray[np.bool_]],
    cell_states: Sequence[NDArray[Any]],
    valid: Sequence[NDArray[np.bool_]] | None,
    model: InverseSensorModel,
    candidates: Sequence[float] = PRIOR_CLAMP_CANDIDATES,
) -> tuple[dict[float, float], int]:
    """Summed log-loss [nats] of hidden (valid) cells for each lower prior bound, and the cell count.

    The clamp only moves the prior of hidden cells, so the fitted ``estimator`` is not refitted:
    its posterior log-odds on a hidden cell are ``logit(clip(rate, low, high)) + llr``.
    """
    if estimator.config.hidden_prior != "base_rate":
        raise ValueError("the prior clamp applies to hidden_prior = 'base_rate' only")
    high = estimator.config.prior_clamp[1]
    sums = dict.fromkeys((float(c) for c in candidates), 0.0)
    count = 0
    for index, x in enumerate(features):
        states = np.asarray(cell_states[index])
        hidden = states == CellState.UNKNOWN
        if valid is not None:
            hidden &= np.asarray(valid[index], dtype=bool)
        if not hidden.any():
            continue
        n = states.shape[0]
        llr = estimator.log_likelihood_ratio(x).reshape(n, *estimator.grid_shape_)[hidden]
        rate = np.broadcast_to(estimator.hidden_rate_.reshape(estimator.grid_shape_), states.shape)[hidden]
        y = np.asarray(truth[index], dtype=bool)[hidden]
        for low in sums:
            if not 0 < low < high:
                raise ValueError(f"prior clamp candidate {low} must lie in (0, {high})")
            logit = log_odds_from_probability(np.clip(rate, low, high)) + llr
            # -log p(y) = log(1 + exp(-logit)) for y = 1, log(1 + exp(logit)) for y = 0
            sums[low] += float(np.logaddexp(0.0, np.where(y, -logit, logit)).sum())
        count += int(hidden.sum())
    return sums, count


def tune_prior_clamp(
    estimator: PeopleAsSensors,
    features: Sequence[NDArray[np.float64]],
    truth: Sequence[NDArray[np.bool_]],
    cell_states: Sequence[NDArray[Any]],
    valid: Sequence[NDArray[np.bool_]] | None,
    model: InverseSensorModel,
    candidates: Sequence[float] = PRIOR_CLAMP_CANDIDATES,
) -> tuple[float, dict[float, float]]:
    """The lower prior bound with the lowest mean log-loss of held-out hidden cells.

    ``features`` ... are episodes the estimator was **not** fitted on (validation trials). Ties go
    to the larger bound. Returns the bound and the mean log-loss of each candidate (NaN without
    any hidden cell: the estimator's own bound is then kept).
    """
    sums, count = hidden_log_loss_by_clamp(estimator, features, truth, cell_states, valid, model, candidates)
    if count == 0:
        return float(estimator.config.prior_clamp[0]), dict.fromkeys(sums, float("nan"))
    mean = {low: total / count for low, total in sums.items()}
    return float(min(mean, key=lambda low: (round(mean[low], 12), -low))), mean


#: Decision thresholds searched by :func:`tune_by_grouped_cv` (above the standard grid's 0.1 for
#: seen-free cells and below its 0.9 for hits, so only imputed cells can change class).
DEFAULT_THRESHOLDS = tuple(round(0.15 + 0.05 * i, 2) for i in range(15))


@dataclass(frozen=True)
class TuningResult:
    """Options chosen on training episodes by :func:`tune_by_grouped_cv`.

    Attributes
    ----------
    spatial_sigma_cells : float
        Chosen strength sharing (lowest held-out Brier score of hidden cells).
    threshold : float
        Chosen decision threshold (lowest held-out mean psi over frames).
    brier_by_sigma : dict of float to float
    psi_by_threshold : dict of float to float
    n_folds : int
        Inner folds used (0 when there were too few groups and the defaults were kept).
    prior_clamp_low : float or None
        Chosen lower bound of the base-rate prior (lowest held-out log-loss of hidden cells at
        the chosen sigma); None when no candidates were searched.
    log_loss_by_clamp : dict of float to float
        Held-out mean log-loss of hidden cells per candidate bound, at the chosen sigma.
    """

    spatial_sigma_cells: float
    threshold: float
    brier_by_sigma: dict[float, float] = field(default_factory=dict)
    psi_by_threshold: dict[float, float] = field(default_factory=dict)
    n_folds: int = 0
    prior_clamp_low: float | None = None
    log_loss_by_clamp: dict[float, float] = field(default_factory=dict)


def tune_by_grouped_cv(
    features: Sequence[NDArray[np.float64]],
    truth: Sequence[NDArray[np.bool_] | PackedMasks],
    cell_states: Sequence[NDArray[np.int8] | PackedCellStates],
    valid: Sequence[NDArray[np.bool_]],
    groups: Sequence[str],
    config: ImputationConfig,
    model: InverseSensorModel,
    sigmas: Sequence[float] = (0.0, 1.0, 2.0),
    thresholds: Sequence[float] = DEFAULT_THRESHOLDS,
    n_folds: int = 4,
    encoder_cache: dict[tuple[int, ...], ActionletEncoder] | None = None,
    prior_clamps: Sequence[float] = (),
) -> TuningResult:
    """Choose ``spatial_sigma_cells``, the prior clamp and the decision threshold on training episodes only.

    Inner cross-validation grouped by ``groups`` (clip, session or subject; never by frame):
    groups are sorted and dealt round-robin into ``n_folds`` folds; each fold is predicted by an
    estimator fitted on the others. With ``prior_clamps`` (and ``hidden_prior = "base_rate"``),
    each sigma first takes the lower prior bound with the lowest held-out log-loss of hidden valid
    cells (ties to the larger bound). The sigma with the lowest held-out Brier score of hidden
    valid cells (at its bound) is kept, then the threshold with the lowest held-out psi (mean over
    frames, valid cells only) of that sigma's maps. Ties go to the smaller sigma and the threshold
    nearest 0.6.

    Parameters
    ----------
    features, truth, cell_states, valid : sequence over training episodes
        Per episode (scored steps only): features (n, n_features), truth (n, rows, cols) bool,
        :class:`~pasmap.lidar.CellState` codes (n, rows, cols), cells with ground truth
        (n, rows, cols) bool. Truth and codes may be packed (:mod:`pasmap.packed`): the folds'
        fits then read them a block at a time, and a held-out episode is unpacked alone. Where
        every ``valid`` cell is True the fits count without a mask (the same counts).
    groups : sequence of str
        Group of each episode.
    config : ImputationConfig
        The estimator's other options (its ``spatial_sigma_cells`` is replaced).
    model : InverseSensorModel
        Standard-grid probabilities.
    sigmas, thresholds : sequence of float
        Candidates.
    n_folds : int
        Inner folds (fewer when there are fewer groups).
    encoder_cache : dict, optional
        Fitted encoders keyed by the sorted tuple of training-episode indices; reused across
        calls that pass the *same* feature sequence (for example several ego placements).
    prior_clamps : sequence of float
        Candidate lower bounds of the base-rate prior; empty: ``config``'s bound is kept.

    Returns
    -------
    TuningResult
        With ``n_folds = 0`` (and ``config``'s sigma, threshold 0.6) when fewer than 2 groups.
    """
    fold, folds = grouped_folds(groups, n_folds)
    if folds < 2:
        return TuningResult(config.spatial_sigma_cells, 0.6)
    clamps = tuple(float(c) for c in prior_clamps) if config.hidden_prior == "base_rate" else ()
    options = clamps or (None,)
    brier_sum = {s: dict.fromkeys(options, 0.0) for s in sigmas}
    loss_sum = {s: dict.fromkeys(clamps, 0.0) for s in sigmas}
    brier_count = 0
    fitted: dict[tuple[int, float], PeopleAsSensors] = {}  # (fold, sigma) -> estimator (small tables)
    # Where every cell has ground truth, the fits count without a mask (the same counts, and
    # packed maps are then read a block at a time instead of unpacked whole).
    every_cell_valid = all(bool(np.all(v)) for v in valid)
    for k in range(folds):
        train = tuple(int(i) for i in np.flatnonzero(fold != k))
        test = np.flatnonzero(fold == k)
        x = np.concatenate([features[i] for i in train])
        y = packed.concatenate([truth[i] for i in train])
        m = None if every_cell_valid else np.concatenate([valid[i] for i in train])
        s = packed.concatenate([cell_states[i] for i in train])
        encoder = encoder_cache.get(train) if encoder_cache is not None else None
        if encoder is None:
            encoder = ActionletEncoder(
                n_actions=config.n_actions, group_weighting=config.group_weighting, random_state=config.random_state
            ).fit(select_features(x, config.feature_set))
            if encoder_cache is not None:
                encoder_cache[train] = encoder
        fits = SharedFits()  # the candidate poolings share the fold's counts
        for sigma in sigmas:
            estimator = fits.fit(
                k, replace(config, spatial_sigma_cells=float(sigma)), x, y, m, encoder=encoder, cell_states=s
            )
            fitted[(k, sigma)] = estimator
            for i in test.tolist():
                states_i, truth_i = np.asarray(cell_states[i]), np.asarray(truth[i])
                hidden = (states_i == CellState.UNKNOWN) & valid[i]
                for low in options:
                    post = with_prior_clamp(estimator, low).posterior(features[i], states_i, model)
                    brier_sum[sigma][low] += float(np.sum((post[hidden] - truth_i[hidden]) ** 2))
                if clamps:
                    sums, _ = hidden_log_loss_by_clamp(
                        estimator, [features[i]], [truth_i], [states_i], [valid[i]], model, clamps
                    )
                    for low, value in sums.items():
                        loss_sum[sigma][low] += value
                if sigma == sigmas[0]:
                    brier_count += int(hidden.sum())
    count = max(brier_count, 1)
    chosen_low: dict[float, float | None] = {}
    for sigma in sigmas:
        if clamps:
            loss = {low: loss_sum[sigma][low] / count for low in clamps}
            chosen_low[sigma] = min(loss, key=lambda low: (round(loss[low], 12), -low))
        else:
            chosen_low[sigma] = None
    brier = {float(s): brier_sum[s][chosen_low[s]] / count for s in sigmas}
    best_sigma = min(sigmas, key=lambda s: (round(brier[float(s)], 12), s))
    best_low = chosen_low[best_sigma]
    # psi per threshold of the chosen (sigma, bound), from the same held-out fits.
    held_out = (
        (
            with_prior_clamp(fitted[(k, best_sigma)], best_low).posterior(
                features[i], np.asarray(cell_states[i]), model
            ),
            np.asarray(truth[i]),
            valid[i],
        )
        for k in range(folds)
        for i in np.flatnonzero(fold == k).tolist()
    )
    psi = psi_by_threshold(held_out, thresholds)
    log_loss = {low: loss_sum[best_sigma][low] / count for low in clamps}
    return TuningResult(float(best_sigma), lowest_psi_threshold(psi), brier, psi, folds, best_low, log_loss)


def lowest_psi_threshold(psi_by_threshold: Mapping[float, float]) -> float:
    """The decision threshold with the lowest held-out mean psi; ties go to the one nearest 0.6."""
    return float(min(psi_by_threshold, key=lambda t: (round(psi_by_threshold[t], 12), abs(t - 0.6))))


@dataclass(frozen=True)
class SensorModelChoice:
    """A sensor model chosen on training episodes by :func:`select_sensor_model_by_grouped_cv`.

    Attributes
    ----------
    best : str
        The candidate with the lowest held-out log-loss.
    log_loss : dict of str to float
        Held-out mean log-loss of hidden valid cells per candidate (infinite for a candidate that
        could not be fitted on some inner fold, for example without occupied training cells).
    threshold : float
        Decision threshold of ``best`` with the lowest held-out mean psi (0.6 without thresholds).
    psi_by_threshold : dict of float to float
        Held-out mean psi of ``best`` per threshold.
    n_folds : int
        Inner folds used.
    """

    best: str
    log_loss: dict[str, float]
    threshold: float = 0.6
    psi_by_threshold: dict[float, float] = field(default_factory=dict)
    n_folds: int = 0


def select_sensor_model_by_grouped_cv(
    features: list[NDArray[np.float64]],
    truth: list[NDArray[np.bool_]],
    cell_states: list[NDArray[np.int8]],
    valid: list[NDArray[np.bool_]],
    groups: list[str],
    candidates: dict[str, ImputationConfig],
    inverse_sensor_model: Any,
    n_folds: int = 4,
    thresholds: Sequence[float] = (),
    fit: FitModel | None = None,
) -> SensorModelChoice:
    """Choose a sensor model on training episodes only: held-out log-loss of hidden valid cells.

    For real data (``pasmap reproduce dut`` calls it in each leave-one-clip-out fold on that
    fold's training clips): groups (clips or sessions) are sorted and dealt round-robin into
    ``n_folds`` inner folds, as :func:`pasmap.imputation.tune_by_grouped_cv` does; each candidate
    is fitted on the other folds and scored by the mean log-loss (a proper scoring rule: it
    rewards calibration as well as ranking) of its posterior on the held-out hidden cells with
    ground truth. The winner's decision threshold is then the one with the lowest held-out mean
    psi (ties: nearest 0.6), from the same held-out posteriors.

    Parameters
    ----------
    features, truth, cell_states, valid : list over training episodes
        Per episode: features (n, n_features), truth (n, rows, cols) bool, cell states, valid mask.
    groups : list of str
        Group of each episode.
    candidates : dict of str to ImputationConfig
        Named estimator options (for example ``{"kmeans": ..., "gmm": ..., "mlp": ...}``).
    inverse_sensor_model : InverseSensorModel
    n_folds : int
    thresholds : sequence of float, optional
        Decision thresholds for the winner's psi; none: ``threshold`` is 0.6.
    fit : callable, optional
        ``fit(options, train)`` returns the estimator fitted on the episodes ``train`` (sorted
        indices into the lists above); by default it is fitted here. A caller passes its own to
        share the fits (``pasmap reproduce dut`` reuses them for its warning thresholds).

    Returns
    -------
    SensorModelChoice

    Raises
    ------
    PasmapError
        With fewer than two groups, or when no candidate could be fitted on every inner fold.
    """
    fold, folds = grouped_folds(groups, n_folds)
    if folds < 2:
        raise PasmapError("select_sensor_model_by_grouped_cv needs at least two groups")
    fit_model = fit if fit is not None else StackedFits(features, truth, cell_states, valid)
    loss = dict.fromkeys(candidates, 0.0)
    held_out: dict[str, dict[int, NDArray[np.float64]]] = {name: {} for name in candidates}
    count = 0
    for k in range(folds):
        train = tuple(int(i) for i in np.flatnonzero(fold != k))
        fitted = {}
        for name, options in candidates.items():
            try:
                fitted[name] = fit_model(options, train)
            except (ValueError, PasmapError):  # e.g. no occupied training cell: not a candidate here
                loss[name] = float("inf")
        for i in np.flatnonzero(fold == k).tolist():
            hidden = (cell_states[i] == CellState.UNKNOWN) & valid[i]
            count += int(hidden.sum())
            label = truth[i][hidden]
            for name, model in fitted.items():
                post = model.posterior(features[i], cell_states[i], inverse_sensor_model)
                p = np.clip(post[hidden], 1e-9, 1 - 1e-9)
                loss[name] += float(-np.sum(np.where(label, np.log(p), np.log1p(-p))))
                if thresholds:
                    held_out[name][i] = post
    scores = {name: value / max(count, 1) for name, value in loss.items()}
    if all(np.isinf(v) for v in scores.values()):
        raise PasmapError(f"no sensor model among {list(candidates)} could be fitted on every inner fold")
    best = min(candidates, key=lambda name: scores[name])
    if not thresholds:
        return SensorModelChoice(best, scores, n_folds=folds)
    psi = psi_by_threshold(((post, truth[i], valid[i]) for i, post in held_out[best].items()), thresholds)
    return SensorModelChoice(best, scores, lowest_psi_threshold(psi), psi, folds)


class StackedFits:
    """Estimators fitted on subsets of a list of episodes, stacked once per subset and cached.

    ``fits(options, indices)`` is ``PeopleAsSensors(options).fit`` on the episodes ``indices``
    (their arrays concatenated in that order). The last subset's stack is kept, so every option
    fitted on one inner fold shares it, and each (options, indices) fit is made once: a fit is
    deterministic, so a cached one is the very model a new fit would give. Usable as the ``fit``
    of :func:`select_sensor_model_by_grouped_cv`.
    """

    def __init__(
        self,
        features: Sequence[NDArray[np.float64]],
        truth: Sequence[NDArray[np.bool_]],
        cell_states: Sequence[NDArray[np.int8]],
        valid: Sequence[NDArray[np.bool_]],
    ) -> None:
        self._arrays = (features, truth, valid, cell_states)
        self._stack: tuple[tuple[int, ...], tuple[NDArray[Any], ...]] | None = None
        self._models: dict[tuple[ImputationConfig, tuple[int, ...]], PeopleAsSensors] = {}

    def __call__(self, options: ImputationConfig, indices: tuple[int, ...]) -> PeopleAsSensors:
        key = (options, indices)
        if key not in self._models:
            if self._stack is None or self._stack[0] != indices:
                self._stack = (indices, tuple(np.concatenate([arrays[i] for i in indices]) for arrays in self._arrays))
            self._models[key] = self._fit(options, indices, *self._stack[1])
        return self._models[key]

    def _fit(self, options: ImputationConfig, indices: tuple[int, ...], *stack: NDArray[Any]) -> PeopleAsSensors:
        """A new fit on ``indices``' stacked features, truth, valid cells and cell states (a subclass may share parts)."""
        x, y, m, s = stack
        return PeopleAsSensors(options).fit(x, y, m, cell_states=s)

    def __len__(self) -> int:
        """Fits made so far (each (options, indices) once)."""
        return len(self._models)


#: Fits one candidate on the training episodes with the given indices (into the lists passed to
#: :func:`select_sensor_model_by_grouped_cv`); a caller may cache the fits.
FitModel = Callable[[ImputationConfig, tuple[int, ...]], PeopleAsSensors]
