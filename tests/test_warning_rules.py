"""Rules and ceilings, and how the driver-evidence block scores them: hand-made trials."""

from __future__ import annotations

import numpy as np
import pytest

from pasmap.evaluation.driver_evidence import TrialEvidence, calibrate_threshold_choices
from pasmap.evaluation.evidence_block import driver_evidence_block
from pasmap.evaluation.warning_rules import (
    extra_frame_scores,
    mean_deceleration_mps2,
    onset_scores,
    score_from_rule,
    speed_drop_mps,
)
from pasmap.evaluation.warning_thresholds import clopper_pearson_interval


def test_speed_drop_is_the_running_maximum_since_the_window_minus_the_speed() -> None:
    v = np.array([9.0, 5.0, 6.0, 8.0, 7.0, 4.0, 8.5])
    valid = np.array([False, False, True, True, True, True, True])
    # since step 2: max 6, 8, 8, 8, 8.5 ; minus v
    assert speed_drop_mps(v, valid).tolist() == [0.0, 0.0, 0.0, 0.0, 1.0, 4.0, 0.0]
    assert speed_drop_mps(v, np.zeros(7, dtype=bool)).tolist() == [0.0] * 7


def test_mean_deceleration_over_one_second() -> None:
    t = np.arange(0, 3.0, 0.5)  # 0, 0.5, ..., 2.5
    a = np.array([0.0, -1.0, -2.0, -3.0, 1.0, 1.0])
    # window (t - 1, t]: two samples once available
    expected = [0.0, 0.5, 1.5, 2.5, 1.0, -1.0]
    assert mean_deceleration_mps2(t, a) == pytest.approx(expected)


def test_scores_are_monotone_and_onsets_fill_from_the_step() -> None:
    r = np.array([-3.0, 0.0, 0.5, 4.0])
    assert np.all(np.diff(score_from_rule(r)) > 0) and score_from_rule(0.0) == 0.5
    assert onset_scores(5, 2).tolist() == [0, 0, 1, 1, 1]
    assert onset_scores(3, None).tolist() == [0, 0, 0]
    extra = extra_frame_scores(
        np.arange(5) * 0.1,
        np.full(5, 5.0),
        np.zeros(5),
        np.ones(5, dtype=bool),
        np.array([1, 3]),
        oracle=True,
        onset_step=2,
    )
    assert extra["driver_reaction_oracle"].tolist() == [0.0, 1.0] and extra["always_warn"].tolist() == [1.0, 1.0]


def _trial(name: str, positive, hidden, seen, scores, group="g") -> TrialEvidence:
    n = len(positive)
    return TrialEvidence(
        name,
        group,
        np.arange(n) * 0.5,
        np.array(positive, bool),
        np.array(hidden, bool),
        np.array(seen, bool),
        {k: np.asarray(v, float) for k, v in scores.items()},
        {},
    )


def test_block_scores_rules_and_ceilings_like_methods() -> None:
    # Trial a: hidden from step 1, lidar at step 4. Trial b: seen at step 0, hidden at 1, re-seen at 3.
    a = _trial(
        "a",
        [0, 1, 1, 1, 1],
        [0, 1, 1, 1, 0],
        [0, 0, 0, 0, 1],
        {
            "always_warn": [1, 1, 1, 1, 1],
            "driver_reaction_oracle": [0, 0, 1, 1, 1],
            "rule_speed_drop": [0.5, 0.5, 0.9, 0.9, 0.9],
            "ref": [0.2, 0.2, 0.2, 0.2, 0.2],
        },
    )
    b = _trial(
        "b",
        [1, 1, 1, 1],
        [0, 1, 1, 0],
        [1, 0, 0, 1],
        {
            "always_warn": [1, 1, 1, 1],
            "driver_reaction_oracle": [0, 0, 0, 0],
            "rule_speed_drop": [0.5, 0.5, 0.5, 0.5],
            "ref": [0.2, 0.2, 0.2, 0.2],
        },
    )
    c = _trial(
        "c",
        [0, 0, 0],
        [0, 0, 0],
        [0, 0, 0],
        {
            "always_warn": [0, 1, 1],
            "driver_reaction_oracle": [0, 0, 0],
            "rule_speed_drop": [0.5, 0.95, 0.5],
            "ref": [0.2, 0.2, 0.2],
        },
    )
    block = driver_evidence_block(
        [a, b, c],
        ["ref", "rule_speed_drop", "always_warn", "driver_reaction_oracle"],
        "ref",
        {"ref": 0.5, "rule_speed_drop": 0.8},
        n_boot=50,
    )
    m = block["methods"]
    # always_warn: a warns at step 1 (lead 1.5 s), b at step 1 (lead 1.0 s)
    assert m["always_warn"]["lead_time_s_mean"] == pytest.approx(1.25)
    assert m["driver_reaction_oracle"]["lead_time_s_mean"] == pytest.approx(0.5)  # a: step 2 -> 4
    assert m["rule_speed_drop"]["lead_time_s_mean"] == pytest.approx(0.5)
    assert m["rule_speed_drop"]["lead_share_of_oracle"] == pytest.approx(1.0)
    assert m["always_warn"]["lead_share_of_oracle"] == pytest.approx(2.5)
    # b was seen before it was hidden: counted, and left out of the other mean
    assert block["n_lead_time_trials_seen_before_hidden"] == 1
    assert m["always_warn"]["lead_time_s_mean_not_seen_before_hidden"] == pytest.approx(1.5)
    # c is the only negative: always_warn and the rule warn there, the oracle does not
    assert m["always_warn"]["false_warning_share"] == 1.0 and m["driver_reaction_oracle"]["false_warning_share"] == 0
    assert m["rule_speed_drop"]["false_warning_share_ci95"] == pytest.approx(list(clopper_pearson_interval(1, 1)))
    assert np.isnan(m["rule_speed_drop"]["pedestrian_cell_ap"])  # no map, no cell scores
    assert block["paired_vs_best_rule"]["rule"] == "rule_speed_drop"
    assert set(block["paired_vs_best_rule"]["methods"]) == {"ref"}


def test_frame_rule_when_every_trial_has_a_hidden_pedestrian() -> None:
    a = _trial("a", [0, 0, 1, 1], [0, 0, 1, 0], [0, 0, 0, 1], {"m": [0.1, 0.7, 0.9, 0.9]})
    b = _trial("b", [0, 1, 1], [0, 1, 0], [0, 0, 1], {"m": [0.3, 0.9, 0.9]})
    block = driver_evidence_block([a, b], ["m"], "m", {"m": 0.5}, n_boot=20)
    assert block["false_warning_rule"] == "frames"
    assert block["methods"]["m"]["false_warning_share"] == pytest.approx(1 / 3)  # 0.7 of frames 0.1, 0.7, 0.3
    assert np.isnan(block["methods"]["m"]["false_warning_trial_share"])
    choice = calibrate_threshold_choices([a, b], ["m"])["m"]
    assert choice.n_negatives == 3 and not choice.bound_met and choice.threshold > 0.7
