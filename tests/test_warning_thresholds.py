"""Clopper-Pearson bounds and the warning-threshold rule, against closed forms and brute force."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pasmap.evaluation.warning_thresholds import (
    allowed_false_warnings,
    clopper_pearson_interval,
    clopper_pearson_upper,
    threshold_with_upper_bound,
)


def _binomial_cdf(k: int, n: int, p: float) -> float:
    return sum(math.comb(n, j) * p**j * (1 - p) ** (n - j) for j in range(k + 1))


def _upper_by_bisection(k: int, n: int, confidence: float) -> float:
    """The p with P(Binomial(n, p) <= k) = 1 - confidence, by bisection on the exact sum."""
    lo, hi = 0.0, 1.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if _binomial_cdf(k, n, mid) > 1 - confidence:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def test_zero_successes_has_the_closed_form_bound() -> None:
    # P(X <= 0) = (1 - p)^n = 0.05  =>  p = 1 - 0.05^(1/n)
    for n in (1, 5, 29, 30, 100):
        assert clopper_pearson_upper(0, n) == pytest.approx(1 - 0.05 ** (1 / n), abs=1e-12)


def test_all_successes_and_no_trials_give_one() -> None:
    assert clopper_pearson_upper(7, 7) == 1.0
    assert clopper_pearson_upper(0, 0) == 1.0
    assert np.isnan(clopper_pearson_interval(0, 0)).all()


@settings(max_examples=60, deadline=None)
@given(n=st.integers(1, 60), data=st.data(), confidence=st.sampled_from([0.9, 0.95, 0.99]))
def test_upper_bound_matches_brute_force_binomial(n: int, data: st.DataObject, confidence: float) -> None:
    k = data.draw(st.integers(0, n - 1))
    assert clopper_pearson_upper(k, n, confidence) == pytest.approx(_upper_by_bisection(k, n, confidence), abs=1e-9)


def test_two_sided_interval_tails_are_exact() -> None:
    k, n = 3, 40
    low, high = clopper_pearson_interval(k, n)
    assert 1 - _binomial_cdf(k - 1, n, low) == pytest.approx(0.025, abs=1e-9)  # P(X >= k | low)
    assert _binomial_cdf(k, n, high) == pytest.approx(0.025, abs=1e-9)  # P(X <= k | high)
    assert clopper_pearson_interval(0, n)[0] == 0.0 and clopper_pearson_interval(n, n)[1] == 1.0


def test_allowed_false_warnings_is_the_largest_k_within_target() -> None:
    for n in (10, 28, 29, 50, 200):
        k = allowed_false_warnings(n, 0.1)
        brute = max([j for j in range(n // 10 + 1) if _upper_by_bisection(j, n, 0.95) <= 0.1], default=-1)
        assert k == brute
    assert allowed_false_warnings(28, 0.1) == -1  # 1 - 0.05^(1/28) = 0.101 > 0.1
    assert allowed_false_warnings(29, 0.1) == 0  # 0.0982


def test_threshold_rule_on_hand_made_scores() -> None:
    scores = np.linspace(0.01, 0.99, 200)
    choice = threshold_with_upper_bound(scores, 0.1)
    k = allowed_false_warnings(200, 0.1)
    assert choice.n_warned == int((scores >= choice.threshold).sum()) == k
    assert choice.threshold == np.nextafter(np.sort(scores)[::-1][k], np.inf)  # the lowest such threshold
    assert choice.bound_met and choice.upper_bound <= 0.1
    # Fewer than the point-estimate rule allows (floor(0.1 * 200) = 20).
    assert k < 20


def test_too_few_negatives_silences_every_one_and_says_so() -> None:
    choice = threshold_with_upper_bound([0.2, 0.5, 0.3], 0.1)
    assert choice.threshold > 0.5 and choice.n_warned == 0 and not choice.bound_met
    empty = threshold_with_upper_bound([], 0.1)
    assert empty.threshold == 0.0 and not empty.bound_met and empty.n_negatives == 0


def test_ties_stay_silent_together() -> None:
    scores = [0.9] * 5 + [0.1] * 95
    choice = threshold_with_upper_bound(scores, 0.1)
    allowed = allowed_false_warnings(100, 0.1)
    # The tied 0.9s warn together or not at all; fewer than five may warn here, so none does.
    assert allowed < 5 and choice.n_warned == 0 and choice.threshold == np.nextafter(0.9, 1.0)


@pytest.mark.parametrize("bad", [0.0, 1.0, -0.1])
def test_bad_target_is_refused(bad: float) -> None:
    with pytest.raises(ValueError, match="target"):
        threshold_with_upper_bound([0.1, 0.2], bad)
