"""``pasmap.splits.split_by_group``: a random split of whole groups (JAAD videos) into train and test."""

from __future__ import annotations

import numpy as np
import pytest

from pasmap.errors import PasmapError
from pasmap.splits import split_by_group


@pytest.mark.parametrize(("n_groups", "fraction", "n_train"), [(220, 0.2, 44), (10, 0.5, 5), (7, 0.01, 1), (3, 0.5, 2)])
def test_sizes_and_a_partition_of_the_groups(n_groups: int, fraction: float, n_train: int) -> None:
    train, test = split_by_group(n_groups, fraction, seed=0)
    assert train.size == n_train and test.size == n_groups - n_train  # round(f * n), at least one
    assert sorted(np.concatenate([train, test]).tolist()) == list(range(n_groups))
    assert np.all(np.diff(train) > 0) and np.all(np.diff(test) > 0)  # sorted, no repeat


def test_the_draw_is_the_seed_s_shuffle() -> None:
    # The first round(0.2 * 220) groups of default_rng(seed)'s permutation train, for every seed.
    for seed in (0, 3, 11):
        order = np.random.default_rng(seed).permutation(220)
        train, test = split_by_group(220, 0.2, seed)
        assert set(train.tolist()) == set(order[:44].tolist())
        assert set(test.tolist()) == set(order[44:].tolist())
    assert not np.array_equal(split_by_group(220, 0.2, 0)[0], split_by_group(220, 0.2, 1)[0])


@pytest.mark.parametrize(("n_groups", "fraction"), [(1, 0.5), (2, 0.9), (10, 0.99)])
def test_a_split_that_leaves_nothing_to_score_is_refused(n_groups: int, fraction: float) -> None:
    with pytest.raises(PasmapError, match="leaves none to score"):
        split_by_group(n_groups, fraction, seed=0)
