"""Ranking scores from binned score histograms: average precision and AUROC.

Scores are binned once per cell or frame (bin = score rank), counts are summed over trials and
bootstrap resamples, and the area under either curve is read off the sums, so no study keeps
every cell's score. Every study's AP and AUROC come from here.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["auroc_from_histograms", "average_precision_from_histograms"]


def average_precision_from_histograms(histograms: ArrayLike) -> NDArray[np.float64]:
    """Average precision from score histograms, scikit-learn's definition with bins as thresholds.

    Parameters
    ----------
    histograms : array_like of shape (..., 2, n_bins)
        Negative and positive counts per bin (higher bin = higher score).

    Returns
    -------
    ndarray of shape (...)
        NaN where there is no positive.
    """
    h = np.asarray(histograms, dtype=float)
    neg = h[..., 0, ::-1]
    pos = h[..., 1, ::-1]
    tp = np.cumsum(pos, axis=-1)
    fp = np.cumsum(neg, axis=-1)
    n_pos = tp[..., -1:]
    with np.errstate(invalid="ignore", divide="ignore"):
        precision = np.where(tp + fp > 0, tp / np.maximum(tp + fp, 1e-300), 0.0)
        ap = np.sum(pos / np.where(n_pos > 0, n_pos, 1.0) * precision, axis=-1)
    return np.where(n_pos[..., 0] > 0, ap, np.nan)


def auroc_from_histograms(histograms: ArrayLike) -> NDArray[np.float64]:
    """AUROC from score histograms (ties within a bin count one half).

    Parameters
    ----------
    histograms : array_like of shape (..., 2, n_bins)
        Negative and positive counts per bin (higher bin = higher score). Integer counts are
        summed exactly in integer arithmetic (as Python integers where int64 could overflow:
        more than about 3e9 positives times negatives); others as float.

    Returns
    -------
    ndarray of shape (...)
        The probability that a random positive scores above a random negative; NaN where
        there is no positive or no negative.
    """
    h = np.asarray(histograms)
    if not np.issubdtype(h.dtype, np.integer):
        h = h.astype(float)
    elif h.size and int(h[..., 1, :].sum(axis=-1).max()) * int(h[..., 0, :].sum(axis=-1).max()) >= 2**62:
        h = h.astype(object)  # exact big integers: the products below would overflow int64
    neg, pos = h[..., 0, :], h[..., 1, :]
    below = np.cumsum(neg, axis=-1) - neg
    wins = np.sum(pos * below, axis=-1) + 0.5 * np.sum(pos * neg, axis=-1)
    n = pos.sum(axis=-1) * neg.sum(axis=-1)
    if h.dtype == object:
        pairs = zip(np.asarray(wins, dtype=object).ravel(), np.asarray(n, dtype=object).ravel(), strict=True)
        ratios = [w / d if d > 0 else np.nan for w, d in pairs]
        return np.asarray(ratios, dtype=float).reshape(np.shape(n))
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0, wins / np.where(n > 0, n, 1), np.nan)
