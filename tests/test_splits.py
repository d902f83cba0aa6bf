"""pasmap.splits: every split is by trial within group or by whole group, never by frame."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pasmap.errors import PasmapError
from pasmap.splits import check_k, check_split, grouped_folds, leave_one_group_out, split_by_trial, trial_folds

GROUPS = st.lists(st.sampled_from("abcde"), min_size=1, max_size=60)


@settings(max_examples=60, deadline=None)
@given(groups=GROUPS, seed=st.integers(0, 2**32 - 1))
def test_split_by_trial_is_a_partition_with_each_group_in_every_part(groups, seed):
    split = split_by_trial(groups, 0.2, 0.1, seed)
    every = sorted(split["train"] + split["validation"] + split["test"])
    assert every == list(range(len(groups)))
    for group in set(groups):
        n = groups.count(group)
        if n >= 3:
            for part in (
                ("train", "validation", "test")
                if n - max(1, round(0.2 * n)) - max(1, round(0.1 * n)) > 0
                else ("train", "validation")
            ):
                assert any(groups[i] == group for i in split[part]), (group, part)


def test_split_by_trial_counts_per_group_follow_the_fractions():
    groups = ["a"] * 10 + ["b"] * 20
    split = split_by_trial(groups, 0.2, 0.1, 0)
    count = {part: {g: sum(groups[i] == g for i in split[part]) for g in "ab"} for part in split}
    assert count["train"] == {"a": 2, "b": 4}
    assert count["validation"] == {"a": 1, "b": 2}
    assert count["test"] == {"a": 7, "b": 14}


def test_split_by_trial_is_deterministic_and_seed_dependent():
    groups = [str(i % 4) for i in range(80)]
    assert split_by_trial(groups, 0.2, 0.1, 5) == split_by_trial(groups, 0.2, 0.1, 5)
    assert split_by_trial(groups, 0.2, 0.1, 5) != split_by_trial(groups, 0.2, 0.1, 6)


def test_check_split_refuses_too_few_trials_and_names_the_least_that_would_do():
    with pytest.raises(PasmapError, match=r"^--trials 4: .* use at least \d+"):
        check_split(4, 0.2, 0.1, n_subjects=3)
    assert check_split(30, 0.2, 0.1, n_subjects=3) == {"train": 6, "validation": 3, "test": 21}


def test_check_k_counts_the_maps_the_training_trials_can_have():
    check_k(None, 1, 1)
    check_k(600, 2, 300)
    with pytest.raises(PasmapError, match=r"^--k 601: .*at most 600 maps"):
        check_k(601, 2, 300)


@settings(max_examples=60, deadline=None)
@given(groups=GROUPS, n_folds=st.integers(1, 6))
def test_grouped_folds_keep_each_group_whole_and_deal_sorted_groups_round_robin(groups, n_folds):
    fold, used = grouped_folds(groups, n_folds)
    unique = sorted(set(groups))
    assert used == min(n_folds, len(unique))
    for g, f in zip(groups, fold, strict=True):
        assert f == unique.index(g) % max(used, 1)


@settings(max_examples=60, deadline=None)
@given(groups=GROUPS, n_folds=st.integers(2, 5), seed=st.integers(0, 1000))
def test_trial_folds_balance_each_group_across_folds(groups, n_folds, seed):
    fold = trial_folds(groups, n_folds, seed)
    assert fold.dtype == np.int64 and ((0 <= fold) & (fold < n_folds)).all()
    for group in set(groups):
        counts = np.bincount(fold[[i for i, g in enumerate(groups) if g == group]], minlength=n_folds)
        assert counts.max() - counts.min() <= 1


def test_leave_one_group_out_holds_out_each_group_once_in_sorted_order():
    groups = ["b", "a", "b", "c"]
    folds = list(leave_one_group_out(groups))
    assert [g for g, _ in folds] == ["a", "b", "c"]
    assert [keep.tolist() for _, keep in folds] == [
        [True, False, True, True],
        [False, True, False, True],
        [True, True, True, False],
    ]
