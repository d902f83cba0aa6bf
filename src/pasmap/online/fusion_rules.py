"""Pure rules that combine several observed drivers' evidence about the same cells.

Each driver d brings its posterior log-odds ``L_d`` and the prior ``l_d`` its model started from
(its own map prior: the unknown 0.5 or the calibrated base rate of that cell in its frame). Its
*evidence* is ``L_d - l_d``; the map prior enters once, as the mean of the covering drivers'
priors ``l`` (one driver: its own prior, so the fused map is its posterior).

* :func:`log_odds_sum` -- independent evidence: ``L = l + sum_d (L_d - l_d)``. Drivers that add
  no evidence leave the prior unchanged.
* :func:`dempster_shafer` -- the evidential rule of MAVOI (Itkina et al.), with the prior entered
  once: the prior is the Bayesian mass ``(p, 1 - p, 0)`` of ``p = sigmoid(l)``; each driver's
  evidence ``e`` is a simple support function ``m(O) = (1 - u) tanh(e / 2)`` for ``e > 0`` (or
  ``m(F) = (1 - u) tanh(-e / 2)`` for ``e < 0``), ``m(Omega)`` the rest, ``u = 0.05`` (no evidence
  is the vacuous mass, the rule's neutral element); the masses are combined with Dempster's rule
  and read out as the pignistic probability ``BetP(O) = m(O) + m(Omega) / 2``.
  :func:`masses_from_probability` is MAVOI's assignment of a posterior ``p``
  (``m(O) = (1 - u) p``, ``m(F) = (1 - u) (1 - p)``, ``m(Omega) = u``), kept for reference: on
  posteriors it would count the prior once per driver.

Both are commutative and associative (the order of drivers does not matter; tested).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "dempster_combine",
    "dempster_shafer",
    "log_odds_sum",
    "map_prior_log_odds",
    "masses_from_evidence",
    "masses_from_probability",
    "pignistic_probability",
]


def _covered(
    posterior_log_odds: ArrayLike, prior_log_odds: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
    post = np.asarray(posterior_log_odds, dtype=float)
    prior = np.asarray(prior_log_odds, dtype=float)
    if post.shape != prior.shape or post.ndim < 1:
        raise ValueError(
            f"posterior and prior log-odds must have the same shape (n_drivers, ...), got {post.shape}, {prior.shape}"
        )
    return post, prior, ~(np.isnan(post) | np.isnan(prior))


def map_prior_log_odds(prior_log_odds: ArrayLike) -> NDArray[np.float64]:
    """The map prior of each cell: the mean over drivers (axis 0) of their priors; NaN where none covers."""
    prior = np.asarray(prior_log_odds, dtype=float)
    known = ~np.isnan(prior)
    count = known.sum(axis=0)
    total = np.where(known, prior, 0.0).sum(axis=0)
    return np.where(count > 0, total / np.maximum(count, 1), np.nan)


def log_odds_sum(posterior_log_odds: ArrayLike, prior_log_odds: ArrayLike) -> NDArray[np.float64]:
    """``L = l + sum_d (L_d - l_d)`` over drivers (axis 0); NaN where no driver covers a cell.

    Parameters
    ----------
    posterior_log_odds, prior_log_odds : array_like of shape (n_drivers, ...)
        Each driver's posterior and the prior it started from; NaN where it does not cover a cell.

    Returns
    -------
    ndarray of shape (...)
    """
    post, prior, known = _covered(posterior_log_odds, prior_log_odds)
    evidence = np.where(known, post - np.where(known, prior, 0.0), 0.0).sum(axis=0)
    return np.asarray(map_prior_log_odds(np.where(known, prior, np.nan)) + evidence, dtype=float)


def masses_from_evidence(evidence_log_odds: ArrayLike, ignorance: float = 0.05) -> NDArray[np.float64]:
    """Simple support masses (m(O), m(F), m(Omega)) of log-odds evidence; 0 or NaN gives the vacuous mass."""
    e = np.asarray(evidence_log_odds, dtype=float)
    support = (1.0 - ignorance) * np.tanh(np.abs(np.where(np.isnan(e), 0.0, e)) / 2.0)
    occupied = np.where(e > 0, support, 0.0)
    free = np.where(e < 0, support, 0.0)
    return np.stack([occupied, free, 1.0 - occupied - free], axis=-1)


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
    return np.stack(
        [(o1 * o2 + o1 * u2 + u1 * o2) / norm, (f1 * f2 + f1 * u2 + u1 * f2) / norm, u1 * u2 / norm], axis=-1
    )


def pignistic_probability(masses: NDArray[np.float64]) -> NDArray[np.float64]:
    """BetP(O) = m(O) + m(Omega) / 2."""
    return np.asarray(masses[..., 0] + 0.5 * masses[..., 2], dtype=float)


def dempster_shafer(
    posterior_log_odds: ArrayLike, prior_log_odds: ArrayLike, ignorance: float = 0.05
) -> NDArray[np.float64]:
    """Pignistic occupancy probability: the map prior once, each driver's evidence by Dempster's rule.

    Parameters
    ----------
    posterior_log_odds, prior_log_odds : array_like of shape (n_drivers, ...)
        Each driver's posterior and the prior it started from; NaN where it does not cover a cell.
    ignorance : float
        The least m(Omega) of a driver's evidence (MAVOI: 0.05).

    Returns
    -------
    ndarray of shape (...)
        NaN where no driver covers a cell.
    """
    post, prior, known = _covered(posterior_log_odds, prior_log_odds)
    map_prior = map_prior_log_odds(np.where(known, prior, np.nan))
    p = 1.0 / (1.0 + np.exp(-np.where(np.isnan(map_prior), 0.0, map_prior)))
    combined = np.stack([p, 1.0 - p, np.zeros_like(p)], axis=-1)
    for k in range(post.shape[0]):
        evidence = np.where(known[k], post[k] - np.where(known[k], prior[k], 0.0), 0.0)
        combined = dempster_combine(combined, masses_from_evidence(evidence, ignorance))
    return np.where(np.isnan(map_prior), np.nan, pignistic_probability(combined))
