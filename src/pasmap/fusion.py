"""Bayesian fusion of driver evidence into occupancy beliefs (paper eq. for p(m_i | x_t, z_t, a_t)).

p(m_i | x, z, a) = p(a | m_i) p(m_i | x, z) / p(a), with p(a) = sum over m_i of the numerator.
In log-odds this is the prior log-odds plus the log-likelihood ratio, which never divides by a
small p(a) and keeps every result in [0, 1].
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pasmap.logodds import log_odds_from_probability, probability_from_log_odds

__all__ = ["fuse_log_likelihood_ratio", "fuse_probability", "look_up_posteriors", "posterior_table"]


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


def posterior_table(prior_log_odds: ArrayLike, log_lik_ratio: ArrayLike) -> NDArray[np.float64]:
    """Every posterior a cell can take when the evidence comes from a finite set of actions.

    Parameters
    ----------
    prior_log_odds : array_like of shape (S, C)
        Prior log-odds of each cell (C) for each of S prior states (for example the
        :class:`pasmap.lidar.CellState` codes of the ego's scan).
    log_lik_ratio : array_like of shape (S, A, C)
        log p(a | m_i = 1) - log p(a | m_i = 0) of each action (A) at each cell, per prior
        state (0 where a state takes no evidence).

    Returns
    -------
    ndarray of shape (S, A, C)
        ``probability_from_log_odds(fuse_log_likelihood_ratio(prior[s], llr[s, a]))``: the same
        floats as fusing one map at a time, since both steps are elementwise.
    """
    prior = np.asarray(prior_log_odds, dtype=float)
    return probability_from_log_odds(fuse_log_likelihood_ratio(prior[:, None, :], log_lik_ratio))


def look_up_posteriors(table: NDArray[np.float64], states: ArrayLike, actions: ArrayLike) -> NDArray[np.float64]:
    """Posteriors of N maps from a :func:`posterior_table`: ``table[states[n, c], actions[n], c]``.

    Parameters
    ----------
    table : ndarray of shape (S, A, C)
    states : array_like of shape (N, C), int
        Prior state of each cell of each map, in ``[0, S)``.
    actions : array_like of shape (N,), int
        Action observed with each map, in ``[0, A)``.

    Returns
    -------
    ndarray of shape (N, C)
    """
    n_states, n_actions, n_cells = table.shape
    codes, a = np.asarray(states), np.asarray(actions).astype(np.intp)
    if codes.ndim != 2 or codes.shape[1] != n_cells or a.shape != (codes.shape[0],):
        raise ValueError(f"need states (N, {n_cells}) and actions (N,), got {codes.shape} and {a.shape}")
    # Checked in the states' own (narrow) type, before they are widened to indices.
    if codes.size and (codes.min() < 0 or codes.max() >= n_states):
        raise ValueError(f"states must lie in [0, {n_states}), got {codes.min()}..{codes.max()}")
    if a.size and (a.min() < 0 or a.max() >= n_actions):
        raise ValueError(f"actions must lie in [0, {n_actions}), got {a.min()}..{a.max()}")
    s = codes.astype(np.intp)
    s *= n_actions
    s += a[:, None]
    s *= n_cells
    s += np.arange(n_cells)
    return np.take(table.reshape(-1), s)
