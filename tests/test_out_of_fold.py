"""Out-of-fold warning thresholds: folds by trial within group, assembly, the Clopper-Pearson choice."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import beta

from pasmap.evaluation.driver_evidence import TrialEvidence, calibrate_threshold_choices
from pasmap.evaluation.out_of_fold import assemble_out_of_fold, calibration_block, fold_tasks, merge_methods
from pasmap.splits import trial_folds


def _record(name: str, group: str, scores: list[float], positive: bool = False, key: str = "m") -> TrialEvidence:
    n = len(scores)
    frame_positive = np.zeros(n, dtype=bool)
    frame_positive[-1] = positive
    return TrialEvidence(
        name, group, np.arange(n) / 30.0, frame_positive, frame_positive.copy(), np.zeros(n, dtype=bool),
        {key: np.asarray(scores, dtype=float)},
    )  # fmt: skip


def test_folds_are_by_trial_within_group_and_score_each_trial_once():
    groups = [f"s{i % 4}" for i in range(4 * 7)]  # 4 subjects, 7 trials each
    tasks = fold_tasks(trial_folds(groups, 5, seed_value=3))
    assert [t.fold for t in tasks] == [0, 1, 2, 3, 4]
    scored = sorted(i for t in tasks for i in t.score)
    assert scored == list(range(len(groups)))  # every pool trial exactly once
    for t in tasks:
        assert set(t.fit) == set(range(len(groups))) - set(t.score)  # the others, never its own
        # by trial, not by subject: every subject is on both sides of every fold
        assert {groups[i] for i in t.score} == {groups[i] for i in t.fit} == {"s0", "s1", "s2", "s3"}
    for g in {"s0", "s1", "s2", "s3"}:
        sizes = [sum(groups[i] == g for i in t.score) for t in tasks]
        assert max(sizes) - min(sizes) <= 1 and sum(sizes) == 7


def test_empty_folds_are_left_out():
    # 3 trials per subject, 5 folds asked: only folds 0-2 hold trials.
    groups = [f"s{i % 2}" for i in range(6)]
    tasks = fold_tasks(trial_folds(groups, 5, seed_value=0))
    assert [t.fold for t in tasks] == [0, 1, 2]
    assert all(len(t.score) == 2 and len(t.fit) == 4 for t in tasks)


def test_assembly_restores_pool_order_and_refuses_gaps():
    tasks = fold_tasks(np.array([1, 0, 1, 0, 2]))
    results = [[f"t{i}" for i in t.score] for t in tasks]
    assert assemble_out_of_fold(tasks, results) == ["t0", "t1", "t2", "t3", "t4"]
    with pytest.raises(ValueError, match="returned"):
        assemble_out_of_fold(tasks, [r[:1] for r in results])
    with pytest.raises(ValueError, match="folds"):
        assemble_out_of_fold(tasks, results[:2])


def test_merge_refuses_records_of_other_trials():
    a = [_record("e1", "s0", [0.1]), _record("e2", "s1", [0.2])]
    b = [_record("e2", "s1", [0.3]), _record("e1", "s0", [0.4])]
    with pytest.raises(ValueError, match="same trials"):
        merge_methods({"a": a, "b": b})
    merged = merge_methods({"a": a, "b": list(reversed(b))})
    assert [float(r.frame_score["b"][0]) for r in merged] == [0.4, 0.3]
    assert [float(r.frame_score["a"][0]) for r in merged] == [0.1, 0.2]


def test_chosen_threshold_meets_the_clopper_pearson_bound_in_closed_form():
    # 60 negative trials with distinct maxima (and 20 positives, which never count).
    rng = np.random.default_rng(5)
    maxima = rng.permutation(np.linspace(0.05, 0.95, 60))
    records = [_record(f"n{i}", f"s{i % 5}", [0.0, float(m), 0.01]) for i, m in enumerate(maxima)]
    records += [_record(f"p{i}", f"s{i % 5}", [0.0, 0.99], positive=True) for i in range(20)]
    target, confidence = 0.1, 0.95
    choice = calibrate_threshold_choices(records, ["m"], target, confidence)["m"]

    def bound(k: int, n: int) -> float:  # closed form: Beta^-1(confidence; k + 1, n - k)
        return float(beta.ppf(confidence, k + 1, n - k))

    k_star = max(k for k in range(60) if bound(k, 60) <= target)
    assert k_star == 1  # 0.0766 for 1 of 60; 2 of 60 gives 0.1012
    ordered = np.sort(maxima)[::-1]
    assert ordered[k_star] < choice.threshold <= ordered[k_star - 1]  # exactly k* negatives warn
    assert choice.n_negatives == 60 and choice.n_warned == k_star == int(np.sum(maxima >= choice.threshold))
    assert choice.upper_bound == pytest.approx(bound(k_star, 60), rel=1e-12)
    assert choice.upper_bound <= target and choice.bound_met
    assert bound(k_star + 1, 60) > target  # the next lower threshold would break the bound

    test = {"m": {"false_warning_share": 0.05, "false_warning_share_ci95": (0.01, 0.14)}}
    block = calibration_block(
        {"m": choice}, test, rule="trials", n_folds=5, n_folds_used=5, target=target, confidence=confidence
    )
    entry = block["methods"]["m"]
    assert entry["out_of_fold_false_warning_share"] == pytest.approx(1 / 60)
    assert entry["upper_bound"] <= entry["target"] == target and entry["bound_met"] is True
    assert entry["test_false_warning_share"] == 0.05 and entry["test_false_warning_share_ci95"] == [0.01, 0.14]
    assert block["n_folds"] == 5 and block["confidence"] == confidence


def test_too_few_out_of_fold_negatives_say_the_bound_is_not_met():
    records = [_record(f"n{i}", "s0", [float(i) / 20]) for i in range(20)]
    choice = calibrate_threshold_choices(records, ["m"], 0.1, 0.95)["m"]
    assert choice.n_warned == 0 and not choice.bound_met
    assert choice.upper_bound == pytest.approx(1 - 0.05 ** (1 / 20))  # closed form of k = 0
