"""Percentile bootstrap over trials: resamples, intervals and paired differences.

Every interval a study reports resamples whole trials (or interactions), never frames, and every
method of one study is scored on the *same* resamples, so a paired difference gets its own
interval. Each study draws from its own random stream (``SeedSequence([seed, stream])``), so
adding a study or a method does not move another's intervals.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, DTypeLike, NDArray

__all__ = [
    "counts_from_indices",
    "mean_interval",
    "multinomial_counts",
    "paired_difference",
    "percentile_interval",
    "resample_indices",
    "wilson_interval",
]


def resample_indices(n: int, n_boot: int, seed: int, stream: int) -> NDArray[np.int64]:
    """``n_boot`` resamples of ``n`` trials with replacement, as indices, shape (n_boot, n)."""
    rng = np.random.default_rng(np.random.SeedSequence([seed, stream]))
    return rng.integers(0, n, size=(n_boot, n))


def counts_from_indices(indices: NDArray[np.int64], n: int) -> NDArray[np.float64]:
    """How often each of ``n`` trials is drawn in each resample, shape (n_boot, n)."""
    n_boot = indices.shape[0]
    counts = np.zeros((n_boot, n))
    np.add.at(counts, (np.repeat(np.arange(n_boot), indices.shape[1]), indices.ravel()), 1.0)
    return counts


#: Resamples drawn at once by :func:`multinomial_counts` (bounds its integer draws beside the result).
_DRAWN_AT_ONCE = 100


def multinomial_counts(n: int, n_boot: int, seed: int, stream: int, dtype: DTypeLike = np.float64) -> NDArray[Any]:
    """Resample counts drawn as one multinomial per resample (``n`` draws over ``n`` trials), shape (n_boot, n).

    The resamples are drawn :data:`_DRAWN_AT_ONCE` at a time into the result: the generator
    draws them one after the other either way, so the counts are those of one draw of all.
    ``dtype`` is the result's type: the counts are exact in any integer type that holds ``n``
    (no count exceeds it; a narrower one is refused), a quarter of the memory of ``float64``
    in ``uint16``.
    """
    kind = np.dtype(dtype)
    if kind.kind in "iu" and n > np.iinfo(kind).max:
        raise ValueError(f"counts of {n} draws may not fit {kind}")
    out = np.zeros((n_boot, n), dtype=kind)
    if not n:
        return out
    rng = np.random.default_rng(np.random.SeedSequence([seed, stream]))
    p = np.full(n, 1.0 / n)
    for start in range(0, n_boot, _DRAWN_AT_ONCE):
        stop = min(start + _DRAWN_AT_ONCE, n_boot)
        out[start:stop] = rng.multinomial(n, p, size=stop - start)
    return out


def percentile_interval(samples: ArrayLike) -> tuple[float, float]:
    """The 2.5th and 97.5th percentiles of the finite ``samples``; (nan, nan) when none is finite."""
    values = np.asarray(samples, dtype=float)
    finite = values[np.isfinite(values)]
    if finite.size == 0:
        return math.nan, math.nan
    lo, hi = np.percentile(finite, [2.5, 97.5])
    return float(lo), float(hi)


def mean_interval(values: Sequence[float], n_boot: int, seed: int, stream: int = 17) -> tuple[float, float, float]:
    """Mean of ``values`` and its 95% percentile-bootstrap interval (mean, lo, hi); nan for no values."""
    x = np.asarray(values, dtype=float)
    if x.size == 0:
        return math.nan, math.nan, math.nan
    means = x[resample_indices(x.size, n_boot, seed, stream)].mean(axis=1)
    lo, hi = np.percentile(means, [2.5, 97.5])
    return float(x.mean()), float(lo), float(hi)


def paired_difference(
    a: Sequence[float], b: Sequence[float], n_boot: int, seed: int, stream: int = 17
) -> tuple[float, float, float]:
    """Mean of ``a - b`` over the same trials and its 95% paired-bootstrap interval.

    Raises
    ------
    ValueError
        When ``a`` and ``b`` do not have one value per trial each.
    """
    x, y = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if x.shape != y.shape:
        raise ValueError(f"paired values need the same trials, got {x.shape} and {y.shape}")
    return mean_interval(x - y, n_boot, seed, stream)


def wilson_interval(successes: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (95% by default); (nan, nan) for n = 0."""
    if n == 0:
        return math.nan, math.nan
    p = successes / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)
