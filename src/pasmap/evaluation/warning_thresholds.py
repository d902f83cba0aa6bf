"""Warning thresholds whose false-warning budget holds on new trials (Clopper-Pearson).

A warning threshold is fixed on calibration scores (never on test trials, never on trials the
scoring model was fitted on): the maximum frame score of each calibration trial without a hidden
pedestrian, or, where every calibration trial has one (real interactions), the score of each
frame without one. A threshold ``t`` makes the ``k`` of those ``n`` negatives whose score reaches
``t`` warn. The point estimate ``k / n`` of the false-warning share is optimistic on a few dozen
negatives; the rule here asks instead that the one-sided upper confidence bound of the share,

    p_upper(k, n) = Beta^{-1}(confidence; k + 1, n - k)   (1 when k = n),

the exact (Clopper-Pearson) bound, lies at or below the target. The threshold is the lowest value
meeting that: the next float above the ``(k* + 1)``-th largest negative score, ``k*`` the largest
``k`` whose bound is within the target. With so few negatives that even ``k = 0`` misses the target
(``n < log(1 - confidence) / log(1 - target)``, 29 negatives for 10% at 95%), the threshold lies
above every negative (no calibration negative warns) and ``bound_met`` is False.

Pure functions on arrays; :func:`clopper_pearson_interval` also gives the two-sided interval that
the reports print beside a test false-warning share.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from scipy.stats import beta

__all__ = [
    "DEFAULT_CONFIDENCE",
    "ThresholdChoice",
    "allowed_false_warnings",
    "clopper_pearson_interval",
    "clopper_pearson_upper",
    "threshold_with_upper_bound",
]

#: One-sided confidence of the bound on the false-warning share.
DEFAULT_CONFIDENCE = 0.95


def _check_counts(k: int, n: int) -> None:
    if n < 0 or k < 0 or k > n:
        raise ValueError(f"need 0 <= k <= n, got k = {k}, n = {n}")


def clopper_pearson_upper(k: int, n: int, confidence: float = DEFAULT_CONFIDENCE) -> float:
    """One-sided upper confidence bound of a binomial share after ``k`` successes in ``n`` trials.

    The ``p`` with ``P(Binomial(n, p) <= k) = 1 - confidence``; 1 when ``k = n`` (also for
    ``n = 0``: nothing is known).
    """
    _check_counts(k, n)
    if not 0 < confidence < 1:
        raise ValueError(f"confidence must lie in (0, 1), got {confidence}")
    if k >= n:
        return 1.0
    return float(beta.ppf(confidence, k + 1, n - k))


def clopper_pearson_interval(k: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Two-sided exact interval of a binomial share (each tail ``(1 - confidence) / 2``).

    ``(nan, nan)`` for ``n = 0``.
    """
    _check_counts(k, n)
    if not 0 < confidence < 1:
        raise ValueError(f"confidence must lie in (0, 1), got {confidence}")
    if n == 0:
        return float("nan"), float("nan")
    tail = (1.0 - confidence) / 2.0
    low = 0.0 if k == 0 else float(beta.ppf(tail, k, n - k + 1))
    high = 1.0 if k == n else float(beta.ppf(1.0 - tail, k + 1, n - k))
    return low, high


def allowed_false_warnings(n: int, target: float, confidence: float = DEFAULT_CONFIDENCE) -> int:
    """Largest ``k`` whose :func:`clopper_pearson_upper` bound is at most ``target``; -1 if none.

    The bound grows with ``k``, so this is a search from 0 upwards (at most ``target * n + 1`` steps).
    """
    if not 0 < target < 1:
        raise ValueError(f"target must lie in (0, 1), got {target}")
    k = -1
    while k + 1 < n and clopper_pearson_upper(k + 1, n, confidence) <= target:
        k += 1
    return k


@dataclass(frozen=True)
class ThresholdChoice:
    """A warning threshold and what it promises on its calibration negatives.

    Attributes
    ----------
    threshold : float
        Scores at or above warn.
    n_negatives : int
        Calibration negatives (trials or frames without a hidden pedestrian).
    n_warned : int
        Of them, how many reach the threshold.
    upper_bound : float
        :func:`clopper_pearson_upper` of ``n_warned`` in ``n_negatives`` (1 without negatives).
    bound_met : bool
        ``upper_bound <= target``: False when there are too few negatives for any threshold to
        promise the target (the threshold then lies above every negative).
    """

    threshold: float
    n_negatives: int
    n_warned: int
    upper_bound: float
    bound_met: bool

    def __post_init__(self) -> None:
        _check_counts(self.n_warned, self.n_negatives)


def threshold_with_upper_bound(
    negative_scores: ArrayLike, target: float = 0.1, confidence: float = DEFAULT_CONFIDENCE
) -> ThresholdChoice:
    """Lowest threshold whose false-warning share's upper confidence bound is within ``target``.

    Parameters
    ----------
    negative_scores : array_like of shape (n,)
        One score per calibration negative (a trial's largest frame score, or a frame's score).
    target : float
        Largest false-warning share the threshold may promise, in (0, 1).
    confidence : float
        One-sided confidence of the bound.

    Returns
    -------
    ThresholdChoice
        Without negatives the threshold is 0 (every frame warns: nothing bounds false warnings)
        and ``bound_met`` is False.
    """
    scores = np.sort(np.asarray(negative_scores, dtype=float).ravel())[::-1]
    n = int(scores.size)
    if n == 0:
        allowed_false_warnings(1, target, confidence)  # checks target and confidence
        return ThresholdChoice(0.0, 0, 0, 1.0, False)
    if not np.isfinite(scores).all():
        raise ValueError("negative scores must be finite")
    allowed = allowed_false_warnings(n, target, confidence)
    # The (allowed + 1)-th largest score stays silent (with allowed = -1: the largest).
    threshold = float(np.nextafter(scores[max(allowed, 0)], np.inf))
    warned = int(np.count_nonzero(scores >= threshold))
    upper = clopper_pearson_upper(warned, n, confidence)
    return ThresholdChoice(threshold, n, warned, upper, bool(upper <= target))
