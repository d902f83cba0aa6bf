"""Log-odds helpers: probability <-> log-odds with checked, clamped inputs.

As in OctoMap's ``octomap_utils.h``: parameters are given as probabilities, stored as log-odds.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["check_probability", "log_odds_from_probability", "probability_from_log_odds"]

#: Probabilities are clamped to [EPS, 1 - EPS] before taking log-odds so 0 and 1 stay finite.
EPS = 1e-9


def check_probability(p: ArrayLike, name: str = "probability") -> NDArray[np.float64]:
    """Return ``p`` as a float array, raising ``ValueError`` if any value is outside [0, 1] or NaN."""
    arr = np.asarray(p, dtype=float)
    if arr.size and (np.isnan(arr).any() or arr.min() < 0.0 or arr.max() > 1.0):
        bad = arr[np.isnan(arr) | (arr < 0) | (arr > 1)].ravel()[0]
        raise ValueError(f"{name} must lie in [0, 1], got {bad!r}")
    return arr


def log_odds_from_probability(p: ArrayLike, name: str = "probability") -> NDArray[np.float64]:
    """log(p / (1 - p)), with p checked to be in [0, 1] and clamped to [EPS, 1 - EPS]."""
    arr = np.clip(check_probability(p, name), EPS, 1.0 - EPS)
    return np.log(arr) - np.log1p(-arr)


def probability_from_log_odds(log_odds: ArrayLike) -> NDArray[np.float64]:
    """The logistic function 1 / (1 + exp(-l)), overflow-free for any finite or infinite l."""
    from scipy.special import expit

    return np.asarray(expit(np.asarray(log_odds, dtype=float)), dtype=float)
