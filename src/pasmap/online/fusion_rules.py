"""Pure rules that combine several observed drivers' evidence about the same cells.

* :func:`log_odds_sum` -- independent evidence: posterior log-odds = prior + sum of each
  driver's (posterior - prior) log-odds.
* :func:`dempster_shafer` -- MAVOI's evidential rule (Itkina et al.): each driver's posterior
  ``p`` becomes masses ``m(O) = (1 - u) p``, ``m(F) = (1 - u) (1 - p)``, ``m(Omega) = u``
  (``u = 0.05``), the masses are combined with Dempster's rule and read out as the pignistic
  probability ``BetP(O) = m(O) + m(Omega) / 2``. A driver that does not cover a cell gives the
  vacuous mass ``m(Omega) = 1``, the rule's neutral element.

Both are commutative and associative (the order of drivers does not matter; tested).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["dempster_combine", "dempster_shafer", "log_odds_sum", "masses_from_probability", "pignistic_probability"]


def log_odds_sum(evidence_log_odds: ArrayLike) -> NDArray[np.float64]:
    """Sum over drivers (axis 0) of log-odds evidence; NaN (not covered) counts as 0."""
    e = np.asarray(evidence_log_odds, dtype=float)
    return np.asarray(np.nansum(e, axis=0), dtype=float)


def masses_from_probability(p: ArrayLike, ignorance: float = 0.05) -> NDArray[np.float64]:
    """Masses (m(O), m(F), m(Omega)) stacked on a new last axis; NaN gives the vacuous mass."""
    prob = np.asarray(p, dtype=float)
    known = ~np.isnan(prob)
    q = np.where(known, prob, 0.0)
    belief = 1.0 - ignorance
    return np.stack(
        [np.where(known, belief * q, 0.0), np.where(known, belief * (1.0 - q), 0.0), np.where(known, ignorance, 1.0)],
        axis=-1,
    )


def dempster_combine(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """Dempster's rule for the frame {O, F}: masses (..., 3) as (m(O), m(F), m(Omega))."""
    o1, f1, u1 = a[..., 0], a[..., 1], a[..., 2]
    o2, f2, u2 = b[..., 0], b[..., 1], b[..., 2]
    norm = 1.0 - (o1 * f2 + f1 * o2)
    return np.stack([(o1 * o2 + o1 * u2 + u1 * o2) / norm, (f1 * f2 + f1 * u2 + u1 * f2) / norm, u1 * u2 / norm], axis=-1)


def pignistic_probability(masses: NDArray[np.float64]) -> NDArray[np.float64]:
    """BetP(O) = m(O) + m(Omega) / 2."""
    return np.asarray(masses[..., 0] + 0.5 * masses[..., 2], dtype=float)


def dempster_shafer(probabilities: ArrayLike, ignorance: float = 0.05) -> NDArray[np.float64]:
    """Pignistic occupancy probability after combining the drivers (axis 0) by Dempster's rule.

    Parameters
    ----------
    probabilities : array_like of shape (n_drivers, ...)
        Each driver's posterior occupancy probability; NaN where it says nothing.
    ignorance : float
        m(Omega) of every driver (MAVOI: 0.05).

    Returns
    -------
    ndarray of shape (...)
        0.5 where no driver covers a cell.
    """
    p = np.asarray(probabilities, dtype=float)
    masses = masses_from_probability(p, ignorance)
    combined = masses[0] if p.shape[0] else masses_from_probability(np.full(p.shape[1:], np.nan), ignorance)
    for k in range(1, p.shape[0]):
        combined = dempster_combine(combined, masses[k])
    return pignistic_probability(combined)
