"""The Birk-Carpin image similarity against a brute-force reference written from its definition."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from pasmap.metrics import (
    image_similarity,
    image_similarity_batch,
    manhattan_distance_transform,
    occupancy_from_probability,
)


def psi_reference(a: np.ndarray, b: np.ndarray) -> float:
    """psi(A,B) = sum_c d(A,B,c) + d(B,A,c), with the empty-class convention of the issue."""
    rows, cols = a.shape
    cells = [(i, j) for i in range(rows) for j in range(cols)]

    def d(x, y, c):
        src = [p for p in cells if x[p] == c]
        dst = [p for p in cells if y[p] == c]
        if not src and not dst:
            return 0.0
        if not src or not dst:
            return float(rows + cols)
        total = 0
        for p in src:
            total += min(abs(p[0] - q[0]) + abs(p[1] - q[1]) for q in dst)
        return total / len(src)

    return sum(d(a, b, c) + d(b, a, c) for c in (False, True))


maps = st.integers(1, 7).flatmap(
    lambda r: st.integers(1, 7).flatmap(lambda c: st.tuples(arrays(np.bool_, (r, c)), arrays(np.bool_, (r, c))))
)


@settings(max_examples=150, deadline=None)
@given(maps)
def test_matches_brute_force(pair):
    a, b = pair
    assert image_similarity(a, b) == pytest.approx(psi_reference(a, b), abs=1e-12)


@settings(max_examples=100, deadline=None)
@given(maps)
def test_symmetric_and_zero_on_identical(pair):
    a, b = pair
    assert image_similarity(a, b) == pytest.approx(image_similarity(b, a), abs=1e-12)
    assert image_similarity(a, a) == 0.0
    assert image_similarity(a, b) >= 0.0


def test_random_20x30_batch_against_reference():
    rng = np.random.default_rng(3)
    a = rng.random((12, 20, 30)) < rng.uniform(0, 0.3, (12, 1, 1))
    b = rng.random((12, 20, 30)) < rng.uniform(0, 0.3, (12, 1, 1))
    a[0] = False  # empty vs something
    b[1] = True  # full
    a[2] = b[2] = False  # both empty of occupied cells
    batch = image_similarity_batch(a, b)
    assert batch.shape == (12,)
    for k in range(12):
        assert batch[k] == pytest.approx(psi_reference(a[k], b[k]), abs=1e-9)


def test_hand_computed_case():
    a = np.zeros((3, 4), bool)
    b = np.zeros((3, 4), bool)
    a[0, 0] = True
    b[2, 3] = True
    # occupied: 5 + 5; free: one cell of each map is 1 away from the other's free cells.
    assert image_similarity(a, b) == pytest.approx(10 + 2 / 11)


def test_empty_class_conventions():
    empty = np.zeros((2, 3), bool)
    one = empty.copy()
    one[1, 2] = True
    # class 1 missing in one map: both directional terms are rows + cols = 5.
    free_terms = 1 / 6  # of the 6 free cells of `empty`, one is occupied in `one`, 1 cell from a free one
    assert image_similarity(empty, one) == pytest.approx(2 * 5 + free_terms)
    assert image_similarity(empty, empty) == 0.0
    full = np.ones((2, 3), bool)
    assert image_similarity(full, full) == 0.0
    assert image_similarity(full, empty) == pytest.approx(4 * 5)


def test_valid_mask_excludes_cells():
    a = np.zeros((1, 3, 3), bool)
    b = np.zeros((1, 3, 3), bool)
    a[0, 0, 0] = True
    valid = np.ones((3, 3), bool)
    valid[0, 0] = False
    assert image_similarity_batch(a, b, valid)[0] == 0.0


def test_distance_transform_matches_brute_force():
    rng = np.random.default_rng(0)
    targets = rng.random((3, 6, 9)) < 0.1
    targets[0, 2, 4] = True
    dist = manhattan_distance_transform(targets)
    for n in range(3):
        pts = np.argwhere(targets[n])
        for i in range(6):
            for j in range(9):
                expected = np.abs(pts - [i, j]).sum(axis=1).min() if len(pts) else 15
                assert dist[n, i, j] == expected


@pytest.mark.parametrize(
    ("a", "b", "message"),
    [
        (np.zeros((3, 3)), np.zeros((3, 3), bool), "boolean"),
        (np.zeros((3, 3), bool), np.zeros((3, 4), bool), "same shape"),
        (np.zeros((2, 3, 3), bool), np.zeros((2, 3, 3), bool), "shape"),
    ],
)
def test_bad_input_raises(a, b, message):
    with pytest.raises(ValueError, match=message):
        image_similarity(a, b)


def test_threshold():
    p = np.array([0.0, 0.59, 0.6, 1.0])
    assert occupancy_from_probability(p).tolist() == [False, False, True, True]
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        occupancy_from_probability(np.array([0.5, 1.2]))
