"""Bayesian fusion of driver evidence into occupancy beliefs (paper eq. for p(m_i | x_t, z_t, a_t)).

p(m_i | x, z, a) = p(a | m_i) p(m_i | x, z) / p(a), with p(a) = sum over m_i of the numerator.
In log-odds this is the prior log-odds plus the log-likelihood ratio, which never divides by a
small p(a) and keeps every result in [0, 1].
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pasmap.logodds import log_odds_from_probability, probability_from_log_odds

__all__ = ["fuse_log_likelihood_ratio", "fuse_probability"]


def fuse_log_likelihood_ratio(prior_log_odds: ArrayLike, log_lik_ratio: ArrayLike) -> NDArray[np.float64]:
    """Posterior log-odds: prior log-odds + log p(a | m=1) - log p(a | m=0) (shapes broadcast)."""
    return np.asarray(prior_log_odds, dtype=float) + np.asarray(log_lik_ratio, dtype=float)


def fuse_probability(prior_probability: ArrayLike, log_lik_ratio: ArrayLike) -> NDArray[np.float64]:
    """Posterior occupancy probability of each cell after one driver observation.

    Parameters
    ----------
    prior_probability : array_like
        p(m_i = 1 | x_t, z_t), e.g. the standard grid; checked to lie in [0, 1].
    log_lik_ratio : array_like
        log p(a_t | m_i = 1) - log p(a_t | m_i = 0); broadcast against the prior.

    Returns
    -------
    ndarray
        p(m_i = 1 | x_t, z_t, a_t) in [0, 1].
    """
    prior = log_odds_from_probability(prior_probability, "prior occupancy probability")
    return probability_from_log_odds(fuse_log_likelihood_ratio(prior, log_lik_ratio))
