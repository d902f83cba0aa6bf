"""Scores of the DUT study per interaction, and bootstrap intervals over interactions.

Frames of one interaction are strongly autocorrelated, so every interval resamples whole
interactions (with replacement) and recomputes each statistic from the resampled interactions'
pooled frames and cells; frames are never resampled.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from pasmap.evaluation import HistogramAuroc
from pasmap.evaluation.bootstrap import counts_from_indices, percentile_interval, resample_indices
from pasmap.evaluation.histograms import auroc_from_histograms
from pasmap.lidar import CellState
from pasmap.metrics import image_similarity_batch

__all__ = ["InteractionScores", "bootstrap_summary", "score_interaction", "summary"]

#: Random stream of the interaction bootstrap (:mod:`pasmap.evaluation.bootstrap`).
_BOOTSTRAP_STREAM = 4
PSI_KEYS = ("avg", "t0", "t_half", "t_end")


@dataclass(frozen=True)
class InteractionScores:
    """One method on one interaction (its scored steps only).

    Attributes
    ----------
    psi : ndarray of shape (n_steps,)
        Image similarity of each scored step (valid cells only).
    positive, negative : ndarray of shape (n_bins,), int
        Histograms of the probabilities of hidden valid cells that are occupied / free.
    brier_sum : float
        Sum of squared errors over hidden valid cells.
    n_hidden : int
    """

    psi: NDArray[np.float64]
    positive: NDArray[np.int64]
    negative: NDArray[np.int64]
    brier_sum: float
    n_hidden: int

    @property
    def key_psi(self) -> tuple[float, float, float]:
        """psi at t = 0, T/2 and T (as :class:`pasmap.evaluation.TrialScores`)."""
        n = self.psi.size
        return float(self.psi[0]), float(self.psi[(n - 1) // 2]), float(self.psi[-1])


def score_interaction(
    probability: NDArray[np.float64],
    truth: NDArray[np.bool_],
    cell_states: NDArray[np.int8],
    valid: NDArray[np.bool_],
    threshold: float,
) -> InteractionScores:
    """Score one method's maps of one interaction.

    Parameters
    ----------
    probability : ndarray of shape (n, rows, cols)
        p(occupied) of each scored step.
    truth, cell_states, valid : ndarray of shape (n, rows, cols)
        Ground truth, the ego's cell states, and cells that are scored (tracked, not a vehicle).
    threshold : float
        Occupied where ``probability >= threshold`` (psi only).
    """
    psi = image_similarity_batch(probability >= threshold, truth, valid)
    hidden = (cell_states == CellState.UNKNOWN) & valid
    auroc = HistogramAuroc()
    auroc.update(probability[hidden], truth[hidden])
    return InteractionScores(psi, auroc.positive, auroc.negative, auroc.brier_sum, int(hidden.sum()))


def _statistics(scores: Sequence[InteractionScores], weights: NDArray[np.float64]) -> dict[str, NDArray[np.float64]]:
    """Every statistic for each row of interaction ``weights`` (resample counts), shape (B,)."""
    psi_sum = np.array([s.psi.sum() for s in scores])
    psi_n = np.array([s.psi.size for s in scores], dtype=float)
    keys = np.array([s.key_psi for s in scores])
    total = weights.sum(axis=1)
    out = {
        "avg": (weights @ psi_sum) / (weights @ psi_n),
        "t0": (weights @ keys[:, 0]) / total,
        "t_half": (weights @ keys[:, 1]) / total,
        "t_end": (weights @ keys[:, 2]) / total,
    }
    brier = np.array([s.brier_sum for s in scores])
    n_hidden = np.array([s.n_hidden for s in scores], dtype=float)
    with np.errstate(invalid="ignore", divide="ignore"):
        out["brier_hidden"] = (weights @ brier) / (weights @ n_hidden)
    # histograms are large (n_bins): fold them in chunks of resamples
    positive = np.stack([s.positive for s in scores]).astype(float)
    negative = np.stack([s.negative for s in scores]).astype(float)
    auroc = np.empty(weights.shape[0])
    for start in range(0, weights.shape[0], 100):
        w = weights[start : start + 100]
        auroc[start : start + 100] = auroc_from_histograms(np.stack([w @ negative, w @ positive], axis=-2))
    out["auroc_hidden"] = auroc
    return out


def summary(scores: Sequence[InteractionScores]) -> dict[str, float]:
    """Point estimates over all interactions: psi avg (over frames), t0, t_half, t_end, AUROC, Brier."""
    stats = _statistics(scores, np.ones((1, len(scores))))
    return {name: float(values[0]) for name, values in stats.items()}


def bootstrap_summary(
    by_method: Mapping[str, Sequence[InteractionScores]],
    n_bootstrap: int,
    seed: int,
    references: Sequence[str] = ("standard_grid",),
) -> dict[str, dict[str, object]]:
    """Point estimates and 95% percentile intervals over interactions for every method.

    The same resamples serve every method, so the paired difference to each of ``references``
    gets its own interval too (``delta_vs_<reference>``: method minus reference).

    Returns
    -------
    dict
        Per method: ``{"psi": {...}, "psi_ci95": {...}, "auroc_hidden": x, "auroc_hidden_ci95":
        [lo, hi], "brier_hidden": x, "brier_hidden_ci95": [lo, hi], "delta_vs_...": {...}}``.
    """
    names = list(by_method)
    n = len(by_method[names[0]])
    weights = counts_from_indices(resample_indices(n, n_bootstrap, seed, _BOOTSTRAP_STREAM), n)
    point = {name: summary(by_method[name]) for name in names}
    boot = {name: _statistics(by_method[name], weights) for name in names}

    def interval(values: NDArray[np.float64]) -> list[float]:
        return list(percentile_interval(values))

    result: dict[str, dict[str, object]] = {}
    for name in names:
        entry: dict[str, object] = {
            "psi": {k: point[name][k] for k in PSI_KEYS},
            "psi_ci95": {k: interval(boot[name][k]) for k in PSI_KEYS},
            "auroc_hidden": point[name]["auroc_hidden"],
            "auroc_hidden_ci95": interval(boot[name]["auroc_hidden"]),
            "brier_hidden": point[name]["brier_hidden"],
            "brier_hidden_ci95": interval(boot[name]["brier_hidden"]),
        }
        for reference in references:
            if reference not in boot or name == reference:
                continue
            delta = {}
            for key in (*PSI_KEYS, "auroc_hidden", "brier_hidden"):
                diff = boot[name][key] - boot[reference][key]
                delta[key] = {"value": point[name][key] - point[reference][key], "ci95": interval(diff)}
            entry[f"delta_vs_{reference}"] = delta
        result[name] = entry
    return result
