"""Scoring imputed maps over episodes: psi at t = 0, T/2, T and over all frames, hidden-cell AUROC.

Shared by the simulated and the real-data studies. Pure functions on arrays.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from pasmap.evaluation.histograms import auroc_from_histograms

__all__ = [
    "HistogramAuroc",
    "TrialScores",
    "key_step_indices",
    "normalised_time_curve",
    "summarise_psi",
]


def key_step_indices(valid_step: NDArray[np.bool_]) -> tuple[int, int, int]:
    """Indices of t = 0 (first step with a full feature window), T/2 and T (last step)."""
    steps = np.flatnonzero(valid_step)
    if steps.size == 0:
        raise ValueError("episode has no step with a full feature window")
    first, last = int(steps[0]), int(steps[-1])
    return first, (first + last) // 2, last


@dataclass(frozen=True)
class TrialScores:
    """psi of one method on the valid steps of one episode, with normalised times in [0, 1]."""

    episode_id: str
    psi: NDArray[np.float64]
    tau: NDArray[np.float64]

    @property
    def key_values(self) -> tuple[float, float, float]:
        """psi at t = 0, T/2, T."""
        n = self.psi.size
        return float(self.psi[0]), float(self.psi[(n - 1) // 2]), float(self.psi[-1])


def summarise_psi(trials: list[TrialScores]) -> dict[str, float]:
    """Mean psi over all frames ("avg") and over trials at t = 0, T/2 and T."""
    if not trials:
        raise ValueError("no trials to summarise")
    keys = np.array([t.key_values for t in trials])
    return {
        "avg": float(np.concatenate([t.psi for t in trials]).mean()),
        "t0": float(keys[:, 0].mean()),
        "t_half": float(keys[:, 1].mean()),
        "t_end": float(keys[:, 2].mean()),
    }


def normalised_time_curve(
    trials: list[TrialScores], n_bins: int = 20
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Mean and standard error over trials of per-trial mean psi in bins of normalised time.

    Standard errors are across trials (frames within a trial are strongly autocorrelated).

    Returns
    -------
    centres, mean, sem : ndarrays of shape (n_bins,)
    """
    edges = np.linspace(0.0, 1.0, n_bins + 1)
    per_trial = np.full((len(trials), n_bins), np.nan)
    for row, trial in enumerate(trials):
        bins = np.clip(np.digitize(trial.tau, edges) - 1, 0, n_bins - 1)
        sums = np.bincount(bins, weights=trial.psi, minlength=n_bins)
        counts = np.bincount(bins, minlength=n_bins)
        with np.errstate(invalid="ignore", divide="ignore"):
            per_trial[row] = np.where(counts > 0, sums / np.maximum(counts, 1), np.nan)
    counts = np.sum(~np.isnan(per_trial), axis=0)
    mean = np.nanmean(per_trial, axis=0)
    std = np.nanstd(per_trial, axis=0, ddof=1) if len(trials) > 1 else np.zeros(n_bins)
    sem = std / np.sqrt(np.maximum(counts, 1))
    return (edges[:-1] + edges[1:]) / 2.0, mean, sem


class HistogramAuroc:
    """Streaming AUROC and Brier score of occupancy probabilities for labelled cells.

    Probabilities are binned (``n_bins`` equal bins on [0, 1]); scores in one bin count as ties.
    With the default 10,000 bins this differs from the exact AUROC only by ties closer than 1e-4.
    """

    def __init__(self, n_bins: int = 10_000) -> None:
        self.n_bins = n_bins
        self.positive = np.zeros(n_bins, dtype=np.int64)
        self.negative = np.zeros(n_bins, dtype=np.int64)
        self.brier_sum = 0.0
        self.count = 0

    def update(self, probability: NDArray[np.float64], label: NDArray[np.bool_]) -> None:
        """Add cells with predicted occupancy ``probability`` and true occupancy ``label``."""
        p = np.asarray(probability, dtype=float).ravel()
        y = np.asarray(label, dtype=bool).ravel()
        bins = np.minimum((p * self.n_bins).astype(np.int64), self.n_bins - 1)
        self.positive += np.bincount(bins[y], minlength=self.n_bins)
        self.negative += np.bincount(bins[~y], minlength=self.n_bins)
        self.brier_sum += float(np.sum((p - y) ** 2))
        self.count += p.size

    @property
    def auroc(self) -> float:
        """Probability that a random occupied cell scores above a random free one (ties count 1/2)."""
        return float(auroc_from_histograms(np.stack([self.negative, self.positive])))

    @property
    def brier(self) -> float:
        """Mean squared error of the probabilities."""
        return self.brier_sum / self.count if self.count else float("nan")
