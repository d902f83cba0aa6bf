"""The bit-packed psi and distance sums against a brute-force reference, on every word width.

Maps up to 32 cells wide use 32-bit words, up to 64 cells 64-bit words, wider maps are
transposed, and maps wider than 64 on both sides go through the full distance transform; each
path is checked here, with and without a mask of scored cells.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pasmap.metrics import distance_sums, image_similarity_batch


def _min_distances(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """For each cell of ``src`` (True), the Manhattan distance to the nearest True cell of ``dst``."""
    p, q = np.argwhere(src), np.argwhere(dst)
    return np.abs(p[:, None, :] - q[None, :, :]).sum(axis=2).min(axis=1)


def psi_reference(a: np.ndarray, b: np.ndarray, valid: np.ndarray) -> float:
    """psi straight from the definition, scored cells only, rows + cols for an empty class."""
    rows, cols = a.shape
    total = 0.0
    for x, y in ((a, b), (b, a)):
        for c in (False, True):
            src, dst = (x == c) & valid, (y == c) & valid
            if not src.any() and not dst.any():
                continue
            if not src.any() or not dst.any():
                total += rows + cols
                continue
            total += _min_distances(src, dst).mean()
    return total


@st.composite
def batches(draw):
    rows = draw(st.sampled_from([1, 2, 5, 20, 33, 70]))
    cols = draw(st.sampled_from([1, 3, 30, 32, 33, 64, 65, 90]))
    n = draw(st.integers(1, 4))
    seed = draw(st.integers(0, 2**32 - 1))
    density = draw(st.sampled_from([0.0, 0.01, 0.1, 0.5, 0.95, 1.0]))
    rng = np.random.default_rng(seed)
    a = rng.random((n, rows, cols)) < density
    b = rng.random((n, rows, cols)) < rng.uniform(0, 1)
    kind = draw(st.sampled_from(["none", "shared", "per_map"]))
    valid = None
    if kind == "shared":
        valid = rng.random((rows, cols)) < 0.8
    elif kind == "per_map":
        valid = rng.random((n, rows, cols)) < 0.8
    return a, b, valid


@settings(max_examples=80, deadline=None)
@given(batches())
def test_batch_psi_matches_definition_on_every_width(batch):
    a, b, valid = batch
    got = image_similarity_batch(a, b, valid)
    mask = np.ones(a.shape, bool) if valid is None else np.broadcast_to(valid, a.shape)
    expected = [psi_reference(a[k], b[k], mask[k]) for k in range(a.shape[0])]
    np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-12)


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 70), st.integers(1, 70), st.integers(0, 2**32 - 1))
def test_distance_sums_match_definition(rows, cols, seed):
    rng = np.random.default_rng(seed)
    probes = rng.random((3, rows, cols)) < 0.3
    targets = rng.random((3, rows, cols)) < 0.05
    targets[:, rng.integers(rows), rng.integers(cols)] = True  # every target has a cell
    got = distance_sums(probes, targets)
    expected = [_min_distances(probes[k], targets[k]).sum() if probes[k].any() else 0 for k in range(3)]
    assert got.dtype == np.int64
    assert got.tolist() == expected


def test_distance_sums_refuses_an_empty_target():
    probes = np.ones((1, 2, 2), bool)
    with pytest.raises(ValueError, match="infinite"):
        distance_sums(probes, np.zeros((1, 2, 2), bool))
    assert distance_sums(np.zeros((0, 2, 2), bool), np.zeros((0, 2, 2), bool)).shape == (0,)


def test_chunks_do_not_change_results():
    rng = np.random.default_rng(1)
    a = rng.random((9000, 4, 6)) < 0.1  # more pairs than one chunk of the packed loop
    b = rng.random((9000, 4, 6)) < 0.1
    whole = image_similarity_batch(a, b)
    parts = np.concatenate([image_similarity_batch(a[i : i + 1000], b[i : i + 1000]) for i in range(0, 9000, 1000)])
    np.testing.assert_array_equal(whole, parts)
