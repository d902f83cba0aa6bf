"""Scores for maps: the Birk-Carpin image similarity and occupancy thresholding (paper Sec. III-B).

Pure functions on arrays; no grids, no I/O.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pasmap.logodds import check_probability

__all__ = [
    "OCCUPANCY_THRESHOLD",
    "distance_sums",
    "image_similarity",
    "image_similarity_batch",
    "manhattan_distance_transform",
    "occupancy_from_probability",
    "psi_by_threshold",
]

#: Probability at or above which a cell counts as occupied when maps are scored (Sec. III-B).
OCCUPANCY_THRESHOLD = 0.6


def occupancy_from_probability(probability: ArrayLike, threshold: float = OCCUPANCY_THRESHOLD) -> NDArray[np.bool_]:
    """Binary map A[i] = p_i >= threshold (the paper's thresholding before psi).

    Raises
    ------
    ValueError
        If a probability or the threshold is outside [0, 1].
    """
    check_probability(threshold, "threshold")
    return check_probability(probability, "occupancy probability") >= threshold


def _check_maps(a: ArrayLike, b: ArrayLike, ndim: int) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    arr_a, arr_b = np.asarray(a), np.asarray(b)
    for name, arr in (("a", arr_a), ("b", arr_b)):
        if arr.dtype != np.bool_:
            raise ValueError(f"map {name} must be a boolean array (True = occupied), got dtype {arr.dtype}")
        if arr.ndim != ndim:
            shape_text = "(rows, cols)" if ndim == 2 else "(n, rows, cols)"
            raise ValueError(f"map {name} must have shape {shape_text}, got {arr.shape}")
        if arr.shape[-1] < 1 or arr.shape[-2] < 1:
            raise ValueError(f"map {name} has an empty dimension: {arr.shape}")
    if arr_a.shape != arr_b.shape:
        raise ValueError(f"maps a and b must have the same shape, got {arr_a.shape} and {arr_b.shape}")
    return arr_a, arr_b


def manhattan_distance_transform(targets: NDArray[np.bool_], chunk: int = 512) -> NDArray[np.integer]:
    """Manhattan (L1) distance of every cell to the nearest True cell, for a batch of maps.

    The L1 transform is separable and its 1-D form with unit slope is exact with one forward and
    one backward pass, so each map needs ``2 (rows + cols)`` vectorised steps. Maps are processed
    ``chunk`` at a time with the scanned axis in front, in the smallest integer type that holds
    ``rows + cols``, so that every step works on one contiguous block that stays in cache.

    Parameters
    ----------
    targets : ndarray of shape (n, rows, cols), bool
    chunk : int
        Maps per block (speed only; results do not depend on it).

    Returns
    -------
    ndarray of shape (n, rows, cols), int8 or int16
        Distances in cells; ``rows + cols`` (larger than any real distance) where a map has no
        target at all.
    """
    n, rows, cols = targets.shape
    far = rows + cols
    if far >= np.iinfo(np.int16).max:
        raise ValueError(f"maps of shape {targets.shape[1:]} are too large for the distance transform")
    dtype: type[np.signedinteger[Any]] = np.int8 if far < np.iinfo(np.int8).max else np.int16
    out = np.empty((n, rows, cols), dtype=dtype)
    for first in range(0, n, chunk):
        block = targets[first : first + chunk]
        # far where there is no target, 0 on targets; (rows, n, cols) layout.
        dist = (~block.transpose(1, 0, 2)).astype(dtype) * dtype(far)
        for i in range(1, rows):
            np.minimum(dist[i], dist[i - 1] + 1, out=dist[i])
        for i in range(rows - 2, -1, -1):
            np.minimum(dist[i], dist[i + 1] + 1, out=dist[i])
        dist = dist.transpose(2, 1, 0).copy()  # (cols, n, rows)
        for j in range(1, cols):
            np.minimum(dist[j], dist[j - 1] + 1, out=dist[j])
        for j in range(cols - 2, -1, -1):
            np.minimum(dist[j], dist[j + 1] + 1, out=dist[j])
        out[first : first + chunk] = dist.transpose(1, 2, 0)
    return out


_BYTE_POPCOUNT = np.array([bin(i).count("1") for i in range(256)], dtype=np.uint8)

#: Widest map side that fits one machine word per row.
_MAX_WORD_BITS = 64


def _popcount_rows(words: NDArray[np.unsignedinteger[Any]]) -> NDArray[np.int64]:
    """Number of set bits in each row of a 2-D array of unsigned words, shape (n,)."""
    if hasattr(np, "bitwise_count"):  # numpy >= 2.0
        return np.asarray(np.bitwise_count(words).sum(axis=1, dtype=np.int64))
    as_bytes = np.ascontiguousarray(words).view(np.uint8).reshape(words.shape[0], -1)
    return np.asarray(_BYTE_POPCOUNT[as_bytes].sum(axis=1, dtype=np.int64))


def _pack_rows(maps: NDArray[np.bool_]) -> NDArray[np.unsignedinteger[Any]]:
    """Each row of each map as one machine word, bit j = column j; shape (n, rows).

    Rows are padded to the word width first, so one flat ``packbits`` (fast on contiguous
    memory) lines the bits up with the words.
    """
    n, rows, cols = maps.shape
    bits = 32 if cols <= 32 else 64
    padded = np.zeros((n, rows, bits), dtype=np.bool_)
    padded[:, :, :cols] = maps
    packed = np.packbits(padded.reshape(-1), bitorder="little")
    word = np.dtype(np.uint32 if bits == 32 else np.uint64).newbyteorder("<")
    return packed.view(word).astype(word.newbyteorder("="), copy=False).reshape(n, rows)


def _distance_sums_packed(
    probes: NDArray[np.unsignedinteger[Any]],
    targets: NDArray[np.unsignedinteger[Any]],
    cols: int,
    chunk: int = 8192,
) -> NDArray[np.int64]:
    """:func:`distance_sums` on bit-packed rows (see :func:`_pack_rows`), shape (n,)."""
    n = probes.shape[0]
    total = np.zeros(n, dtype=np.int64)
    word = probes.dtype.type
    one, col_mask = word(1), word((1 << cols) - 1)
    for first in range(0, n, chunk):
        grown = targets[first : first + chunk]
        left = probes[first : first + chunk] & ~grown  # probe cells farther than r = 0
        active = np.arange(first, first + grown.shape[0])
        while active.size:
            farther = _popcount_rows(left)
            total[active] += farther
            alive = farther > 0
            if not alive.all():
                active, grown, left = active[alive], grown[alive], left[alive]
                if not active.size:
                    break
            # Cells within r + 1: the cells within r, dilated by the four-neighbour cross.
            step = grown | ((grown << one) & col_mask) | (grown >> one)
            step[:, 1:] |= grown[:, :-1]
            step[:, :-1] |= grown[:, 1:]
            grown = step
            left &= ~grown
    return total


def distance_sums(probes: ArrayLike, targets: ArrayLike) -> NDArray[np.int64]:
    """Sum over each probe map's True cells of the Manhattan distance to the target's nearest True cell.

    This is the numerator of each directed term of psi. It works on bit-packed rows (one machine
    word per row): ``sum_a dist(a) = sum over r >= 0 of the number of probe cells farther than
    r``, and the cells within ``r + 1`` of a target are those within ``r`` dilated by the
    four-neighbour cross, a few word operations per row. A pair leaves the loop as soon as all
    its probe cells are covered, so the work follows the largest distance that occurs, not the
    size of the map.

    Parameters
    ----------
    probes, targets : array_like of shape (n, rows, cols), bool
        Pairs of maps; a target without a True cell needs a probe without one (the sum would be
        infinite). Maps wider than 64 cells on both sides go through
        :func:`manhattan_distance_transform` instead.

    Returns
    -------
    ndarray of shape (n,), int64
        Exact integer sums (0 for a probe without True cells).

    Raises
    ------
    ValueError
        For maps that are not boolean and 3-D of one shape, or a target without True cells
        whose probe has some.
    """
    p, t = _check_maps(probes, targets, ndim=3)
    n, rows, cols = p.shape
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    if (t.reshape(n, -1).any(axis=1) < p.reshape(n, -1).any(axis=1)).any():
        raise ValueError("a probe map has True cells but its target map has none: the distance is infinite")
    if min(rows, cols) > _MAX_WORD_BITS:
        dist = manhattan_distance_transform(t)
        return np.asarray((dist * p).reshape(n, -1).sum(axis=1, dtype=np.int64))
    if cols > _MAX_WORD_BITS:  # L1 distances do not change when both maps are transposed
        p, t = p.transpose(0, 2, 1), t.transpose(0, 2, 1)
        rows, cols = cols, rows
    return _distance_sums_packed(_pack_rows(p), _pack_rows(t), cols)


def image_similarity_batch(a: ArrayLike, b: ArrayLike, valid: ArrayLike | None = None) -> NDArray[np.float64]:
    """Birk-Carpin image similarity psi for a batch of pairs of binary maps (lower is better).

    psi(A, B) = sum over c in {0, 1} of d(A, B, c) + d(B, A, c), where d(A, B, c) is the mean, over
    the cells of A with value c, of the Manhattan distance (in cells) to the nearest cell of B with
    value c. When one map has no cell of class c and the other has some, both directional terms
    for c are ``rows + cols``; when neither has one, both are 0.

    Parameters
    ----------
    a, b : array_like of shape (n, rows, cols), bool
        True = occupied.
    valid : array_like of shape (n, rows, cols) or (rows, cols), bool, optional
        Cells to score; other cells belong to neither class in either map (distances are still
        measured between cell indices).

    Returns
    -------
    ndarray of shape (n,)

    Raises
    ------
    ValueError
        For non-boolean maps, maps of different shapes, or not three-dimensional inputs.
    """
    arr_a, arr_b = _check_maps(a, b, ndim=3)
    n, rows, cols = arr_a.shape
    mask = None
    if valid is not None:
        mask = np.asarray(valid)
        if mask.dtype != np.bool_ or mask.shape not in ((rows, cols), (n, rows, cols)):
            raise ValueError(f"valid must be a boolean array of shape {(rows, cols)} or {(n, rows, cols)}")
        mask = mask.reshape((-1, rows, cols))
    if min(rows, cols) > _MAX_WORD_BITS:
        return _image_similarity_batch_transform(arr_a, arr_b, mask)
    if cols > _MAX_WORD_BITS:  # L1 distances do not change when every map is transposed
        arr_a, arr_b = arr_a.transpose(0, 2, 1), arr_b.transpose(0, 2, 1)
        mask = None if mask is None else mask.transpose(0, 2, 1)
    empty_penalty = float(rows + cols)
    words_a, words_b = _pack_rows(arr_a), _pack_rows(arr_b)
    width = arr_a.shape[2]
    in_grid = words_a.dtype.type((1 << width) - 1)
    scored = in_grid if mask is None else _pack_rows(mask)
    # The four class sets, packed: A free, B free, A occupied, B occupied (scored cells only).
    sets = [~words_a & scored & in_grid, ~words_b & scored & in_grid, words_a & scored, words_b & scored]
    counts = [_popcount_rows(s) for s in sets]
    # Every directed pair (probe, target) in one batch; a pair with an empty class set scores the
    # fixed penalty instead, so it is not measured.
    order = [(0, 1), (1, 0), (2, 3), (3, 2)]
    measured = [np.flatnonzero((counts[p] > 0) & (counts[t] > 0)) for p, t in order]
    sums_all = _distance_sums_packed(
        np.concatenate([sets[p][m] for (p, _), m in zip(order, measured, strict=True)]),
        np.concatenate([sets[t][m] for (_, t), m in zip(order, measured, strict=True)]),
        width,
    )
    sums = np.zeros((4, n), dtype=np.int64)
    offset = 0
    for row, m in enumerate(measured):
        sums[row, m] = sums_all[offset : offset + m.size]
        offset += m.size
    total = np.zeros(n)
    for a_idx, b_idx in ((0, 1), (2, 3)):
        count_a, count_b = counts[a_idx], counts[b_idx]
        sum_ab, sum_ba = sums[a_idx], sums[b_idx]  # A's cells to B's, and B's to A's
        both = (count_a > 0) & (count_b > 0)
        one = (count_a > 0) ^ (count_b > 0)
        terms = np.where(both, sum_ab / np.maximum(count_a, 1) + sum_ba / np.maximum(count_b, 1), 0.0)
        total += terms + np.where(one, 2.0 * empty_penalty, 0.0)
    return total


def _image_similarity_batch_transform(
    arr_a: NDArray[np.bool_], arr_b: NDArray[np.bool_], valid: NDArray[np.bool_] | None
) -> NDArray[np.float64]:
    """psi through full distance transforms: maps wider than 64 cells on both sides."""
    n, rows, cols = arr_a.shape
    empty_penalty = float(rows + cols)
    # The four class sets (A free, B free, A occupied, B occupied) go through one transform.
    if valid is None:
        sets = np.stack([~arr_a, ~arr_b, arr_a, arr_b])  # (4, n, rows, cols)
        occupied = sets[2:].reshape(2, n, -1).sum(axis=2)
        counts = np.concatenate([rows * cols - occupied, occupied])  # (4, n)
    else:
        mask = np.asarray(valid)  # checked by the caller, shape (1 or n, rows, cols)
        sets = np.stack([~arr_a & mask, ~arr_b & mask, arr_a & mask, arr_b & mask])
        counts = sets.reshape(4, n, -1).sum(axis=2)
    dist = manhattan_distance_transform(sets.reshape(4 * n, rows, cols)).reshape(4, n, rows, cols)
    total = np.zeros(n)
    for a_idx, b_idx in ((0, 1), (2, 3)):
        count_a, count_b = counts[a_idx], counts[b_idx]
        sum_ab = (dist[b_idx] * sets[a_idx]).reshape(n, -1).sum(axis=1, dtype=np.int64)
        sum_ba = (dist[a_idx] * sets[b_idx]).reshape(n, -1).sum(axis=1, dtype=np.int64)
        both = (count_a > 0) & (count_b > 0)
        one = (count_a > 0) ^ (count_b > 0)
        terms = np.where(both, sum_ab / np.maximum(count_a, 1) + sum_ba / np.maximum(count_b, 1), 0.0)
        total += terms + np.where(one, 2.0 * empty_penalty, 0.0)
    return total


def image_similarity(a: ArrayLike, b: ArrayLike) -> float:
    """Birk-Carpin image similarity psi of two binary maps of the same 2-D shape (see the batch form).

    Parameters
    ----------
    a, b : array_like of shape (rows, cols), bool
        True = occupied.

    Returns
    -------
    float
        psi(a, b) >= 0; 0 for identical maps; symmetric.
    """
    arr_a, arr_b = _check_maps(a, b, ndim=2)
    return float(image_similarity_batch(arr_a[None], arr_b[None])[0])


def psi_by_threshold(
    held_out: Iterable[tuple[NDArray[np.float64], NDArray[np.bool_], NDArray[np.bool_] | None]],
    thresholds: Sequence[float],
) -> dict[float, float]:
    """Mean psi over frames of held-out maps for each decision threshold.

    Parameters
    ----------
    held_out : iterable of (posterior, truth, valid)
        Per held-out episode: occupancy probabilities (n, rows, cols), truth (n, rows, cols) bool
        and the cells with ground truth (or None: all). Consumed once, in order (a generator
        keeps one episode's maps in memory at a time).
    thresholds : sequence of float

    Returns
    -------
    dict of float to float
        Threshold -> mean psi over every held-out frame.
    """
    psi_sum = dict.fromkeys(thresholds, 0.0)
    n_frames = 0
    for post, truth, valid in held_out:
        for threshold, psi in zip(thresholds, _psi_each_threshold(post, truth, valid, thresholds), strict=True):
            psi_sum[threshold] += float(psi.sum())
        n_frames += int(post.shape[0])
    return {float(t): psi_sum[t] / max(n_frames, 1) for t in thresholds}


def _psi_each_threshold(
    post: NDArray[np.float64],
    truth: NDArray[np.bool_],
    valid: NDArray[np.bool_] | None,
    thresholds: Sequence[float],
) -> list[NDArray[np.float64]]:
    """psi of every frame of one episode at each threshold, shape (n,) each, in one batch.

    psi is a function of each frame alone and only of its scored cells, so a frame whose scored
    cells are classed as at the previous threshold keeps that threshold's psi; the other maps
    are measured together in one :func:`image_similarity_batch` call.
    """
    n = post.shape[0]
    scored = None if valid is None else np.broadcast_to(np.asarray(valid, dtype=bool), post.shape)
    maps, frames, previous = [], [], None
    for threshold in thresholds:
        occupied = post >= threshold
        key = occupied if scored is None else occupied & scored
        changed = (
            np.arange(n) if previous is None else np.flatnonzero((key != previous).any(axis=tuple(range(1, key.ndim))))
        )
        maps.append(occupied[changed])
        frames.append(changed)
        previous = key
    rows = np.concatenate(frames)
    psi_all = image_similarity_batch(
        np.concatenate(maps), np.asarray(truth)[rows], None if scored is None else scored[rows]
    )
    out, offset, current = [], 0, np.zeros(n)
    for changed in frames:
        current = current.copy()
        current[changed] = psi_all[offset : offset + changed.size]
        offset += changed.size
        out.append(current)
    return out
