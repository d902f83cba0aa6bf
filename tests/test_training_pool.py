"""The stacked training pool: per-trial rows and subsets (views where they can be, the same values always)."""

from __future__ import annotations

import numpy as np
import pytest

from pasmap.experiments.occupancy.training import TrainingPool, TrialExtra
from pasmap.packed import PackedCellStates, PackedMasks


def _pool(sizes: list[int]) -> TrainingPool:
    n = sum(sizes)
    rng = np.random.default_rng(0)
    offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
    extras = tuple(
        TrialExtra(f"e{i}", np.arange(s, dtype=float), np.zeros(s, bool), np.zeros(s, bool), {})
        for i, s in enumerate(sizes)
    )
    return TrainingPool(
        rng.normal(size=(n, 3)), PackedMasks.pack(rng.random((n, 2, 2)) < 0.5),
        PackedCellStates.pack(rng.integers(0, 3, (n, 2, 2)).astype(np.int8)),
        PackedMasks.pack(rng.random((n, 2, 2)) < 0.5), offsets, tuple(f"s{i % 2}" for i in range(len(sizes))),
        PackedMasks.pack(rng.random((n, 2, 2)) < 0.5), extras,
    )  # fmt: skip


def _rows_by_hand(pool: TrainingPool, keep: np.ndarray, stride: int) -> np.ndarray:
    out: list[int] = []
    for i, k in enumerate(keep):
        if k:
            out += list(range(int(pool.offsets[i]), int(pool.offsets[i + 1]), stride))
    return np.array(out, dtype=np.int64)


@pytest.mark.parametrize(
    "keep, stride",
    [
        ([True, True, False, False], 1),  # a leading run: views
        ([False, True, True, True], 1),  # a trailing run: views
        ([True, False, True, False], 1),  # not consecutive: a copy
        ([True, True, True, True], 3),  # strided: a copy
        ([False, False, False, False], 1),  # nothing
    ],
)
def test_subset_has_the_rows_of_the_kept_trials(keep: list[bool], stride: int) -> None:
    pool = _pool([3, 5, 2, 4])
    mask = np.array(keep)
    sub = pool.subset(mask, stride)
    rows = _rows_by_hand(pool, mask, stride)
    for name in ("features", "truth", "states", "pedestrian_truth", "covered"):
        np.testing.assert_array_equal(np.asarray(getattr(sub, name)), np.asarray(getattr(pool, name))[rows])
    assert sub.groups == tuple(g for g, k in zip(pool.groups, keep, strict=True) if k)
    sizes = [len(range(int(pool.offsets[i]), int(pool.offsets[i + 1]), stride)) for i in np.flatnonzero(mask)]
    np.testing.assert_array_equal(sub.offsets, np.concatenate([[0], np.cumsum(sizes)]))
    consecutive = stride == 1 and mask.any() and np.all(np.diff(np.flatnonzero(mask)) == 1)
    assert np.shares_memory(sub.features, pool.features) == bool(consecutive)
