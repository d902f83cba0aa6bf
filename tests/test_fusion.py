"""Bayes fusion: probabilities stay in [0, 1], uninformative evidence changes nothing, order is free."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pasmap.fusion import fuse_log_likelihood_ratio, fuse_probability, look_up_posteriors, posterior_table
from pasmap.logodds import log_odds_from_probability, probability_from_log_odds

probs = st.floats(0.0, 1.0)
likelihoods = st.floats(1e-6, 1.0)


@given(probs, likelihoods, likelihoods)
def test_matches_bayes_rule_and_stays_in_unit_interval(prior, lik_occ, lik_free):
    posterior = float(fuse_probability(prior, np.log(lik_occ) - np.log(lik_free)))
    assert 0.0 <= posterior <= 1.0
    if 1e-6 < prior < 1 - 1e-6:
        expected = lik_occ * prior / (lik_occ * prior + lik_free * (1 - prior))
        assert posterior == pytest.approx(expected, rel=1e-6, abs=1e-9)


@given(probs, likelihoods)
def test_equal_likelihoods_leave_the_cell_unchanged(prior, lik):
    posterior = float(fuse_probability(prior, np.log(lik) - np.log(lik)))
    assert posterior == pytest.approx(prior, abs=1e-8)


@given(probs, st.lists(st.floats(-8, 8), min_size=2, max_size=6), st.randoms())
def test_fusion_order_does_not_matter(prior, ratios, random):
    shuffled = list(ratios)
    random.shuffle(shuffled)

    def fuse_all(seq):
        log_odds = log_odds_from_probability(prior)
        for r in seq:
            log_odds = fuse_log_likelihood_ratio(log_odds, r)
        return float(probability_from_log_odds(log_odds))

    assert fuse_all(ratios) == pytest.approx(fuse_all(shuffled), abs=1e-9)


def test_extreme_evidence_is_finite():
    out = fuse_probability(np.array([0.0, 0.5, 1.0]), np.array([1e3, -1e3, 0.0]))
    assert np.isfinite(out).all() and (out >= 0).all() and (out <= 1).all()


def test_rejects_probabilities_outside_unit_interval():
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        fuse_probability(np.array([0.2, 1.5]), 0.0)
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        fuse_probability(np.array([np.nan]), 0.0)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_a_posterior_table_gives_each_maps_fusion_to_the_bit(seed):
    """Looking a map up in the table of every (state, action) is fusing that map on its own."""
    rng = np.random.default_rng(seed)
    n_states, n_actions, n_cells, n = (int(v) for v in rng.integers(1, 6, size=4))
    prior = rng.normal(0.0, 3.0, (n_states, n_cells))
    llr = rng.normal(0.0, 5.0, (n_states, n_actions, n_cells))
    states = rng.integers(0, n_states, (n, n_cells))
    actions = rng.integers(0, n_actions, n)
    got = look_up_posteriors(posterior_table(prior, llr), states, actions)
    cells = np.arange(n_cells)
    for row in range(n):
        one = probability_from_log_odds(
            fuse_log_likelihood_ratio(prior[states[row], cells], llr[states[row], actions[row], cells])
        )
        assert np.array_equal(got[row].view(np.uint64), one.view(np.uint64))
    assert ((got >= 0.0) & (got <= 1.0)).all()


def test_a_lookup_outside_the_table_is_refused():
    table = posterior_table(np.zeros((3, 4)), np.zeros((3, 2, 4)))
    with pytest.raises(ValueError, match="states must lie in"):
        look_up_posteriors(table, np.full((1, 4), 3), np.zeros(1, dtype=int))
    with pytest.raises(ValueError, match="actions must lie in"):
        look_up_posteriors(table, np.zeros((1, 4), dtype=int), np.array([-1]))
    with pytest.raises(ValueError, match="need states"):
        look_up_posteriors(table, np.zeros((1, 5), dtype=int), np.zeros(1, dtype=int))
