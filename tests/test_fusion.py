"""Bayes fusion: probabilities stay in [0, 1], uninformative evidence changes nothing, order is free."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from pasmap.fusion import fuse_log_likelihood_ratio, fuse_probability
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
