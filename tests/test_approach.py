"""Approach summaries: closed forms, strict causality, and the model that reads them."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pasmap.approach import APPROACH_FEATURES, approach_features, model_inputs
from pasmap.imputation import ImputationConfig, PeopleAsSensors, select_features


def test_closed_forms_of_a_car_that_cruises_then_brakes():
    t = np.arange(0, 6.0, 0.1)
    v = np.where(t < 3.0, 8.0, 8.0 - 1.5 * (t - 3.0))  # 8 m/s, braking at 1.5 m/s^2 from 3 s
    start = np.full(t.size, 0.5)
    start[:5] = np.inf  # settled from 0.5 s
    out = approach_features(t, v, start)
    assert out.shape == (t.size, len(APPROACH_FEATURES))
    assert (out[:5] == 0).all()
    k = int(np.argmin(np.abs(t - 5.0)))  # 2 s into the braking
    drop, accel_1s, accel_2s, since = out[k]
    assert drop == pytest.approx(1.5 * 2.0)
    assert accel_1s == pytest.approx(-1.5)
    assert accel_2s == pytest.approx(-1.5)
    assert since == pytest.approx(5.0 - 0.5)  # the first time the top speed was reached
    k = int(np.argmin(np.abs(t - 3.5)))  # half a second in: the 2 s mean still holds cruising
    assert out[k, 2] == pytest.approx(-1.5 * 0.5 / 2.0)
    k = int(np.argmin(np.abs(t - 1.0)))  # only 0.5 s of history: means over what there is
    assert out[k, 1] == pytest.approx(0.0) and out[k, 0] == pytest.approx(0.0)


def test_a_restarted_history_forgets_the_old_peak():
    t = np.arange(10.0)
    v = np.array([9.0, 9, 9, 9, 9, 5, 5, 5, 5, 5])
    start = np.where(t < 5, 0.0, 5.0)
    out = approach_features(t, v, start)
    assert out[4, 0] == 0.0 and out[5, 0] == 0.0  # new history at 5 s: its peak is 5 m/s
    assert out[9, 3] == pytest.approx(4.0)


@settings(max_examples=25, deadline=None)
@given(cut=st.integers(min_value=1, max_value=79), seed=st.integers(0, 2**16))
def test_changing_the_future_does_not_change_a_step(cut, seed):
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.uniform(0.02, 0.1, 80))
    v = 6.0 + np.cumsum(rng.normal(0, 0.2, 80))
    start = np.where(np.arange(80) < 5, np.inf, t[5])
    base = approach_features(t, v, start)
    v2, start2 = v.copy(), start.copy()
    v2[cut:] = rng.normal(0, 5, 80 - cut)
    start2[cut:] = np.where(rng.random(80 - cut) < 0.3, np.inf, t[cut])
    changed = approach_features(t, v2, start2)
    np.testing.assert_array_equal(changed[:cut], base[:cut])


def test_model_inputs_and_the_summary_columns():
    window = np.arange(42.0).reshape(2, 21)
    summaries = np.arange(8.0).reshape(2, 4) + 100
    assert model_inputs(window, summaries, "all") is not None and model_inputs(window, summaries, "all").shape == (
        2,
        21,
    )
    full = model_inputs(window, summaries, "approach")
    assert full.shape == (2, 25)
    picked = select_features(full, "approach_summary")
    np.testing.assert_array_equal(picked[0], [0.0, 10.0, 20.0, 100.0, 101.0, 102.0, 103.0])
    with pytest.raises(ValueError, match="approach summaries"):
        model_inputs(window, summaries[:1], "approach")
    with pytest.raises(ValueError, match="approach_summary"):
        select_features(np.zeros((2, 6)), "approach_summary")


def test_a_model_of_the_approach_fits_and_predicts():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(200, 25))
    truth = np.zeros((200, 3, 4), dtype=bool)
    truth[:, 1, 2] = x[:, 21] > 0.5  # occupancy follows the speed drop alone
    model = PeopleAsSensors(ImputationConfig(n_actions=6, feature_set="approach_summary")).fit(x, truth)
    llr = model.log_likelihood_ratio(x).reshape(200, 3, 4)[:, 1, 2]
    assert llr[x[:, 21] > 1.0].mean() > llr[x[:, 21] < 0.0].mean() + 1.0
