"""Scores for maps: the Birk-Carpin image similarity and occupancy thresholding (paper Sec. III-B).

Pure functions on arrays; no grids, no I/O.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pasmap.logodds import check_probability

__all__ = [
    "OCCUPANCY_THRESHOLD",
    "image_similarity",
    "image_similarity_batch",
    "manhattan_distance_transform",
    "occupancy_from_probability",
]

#: Probability at or above which a cell counts as occupied when maps are scored (Sec. III-B).
OCCUPANCY_THRESHOLD = 0.6


def occupancy_from_probability(
    probability: ArrayLike, threshold: float = OCCUPANCY_THRESHOLD
) -> NDArray[np.bool_]:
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


def manhattan_distance_transform(targets: NDArray[np.bool_]) -> NDArray[np.int16]:
    """Manhattan (L1) distance of every cell to the nearest True cell, for a batch of maps.

    The L1 transform is separable and its 1-D form with unit slope is exact with one forward and
    one backward pass, so the whole batch is done with ``2 (rows + cols)`` vectorised steps. The
    scanned axis is moved to the front so that every step works on one contiguous block.

    Parameters
    ----------
    targets : ndarray of shape (n, rows, cols), bool

    Returns
    -------
    ndarray of shape (n, rows, cols), int16
        Distances in cells; ``rows + cols`` (larger than any real distance) where a map has no
        target at all.
    """
    _, rows, cols = targets.shape
    far = rows + cols
    if far >= np.iinfo(np.int16).max // 2:
        raise ValueError(f"maps of shape {targets.shape[1:]} are too large for the distance transform")
    dist = np.where(targets, 0, far).astype(np.int16).transpose(1, 0, 2).copy()  # (rows, n, cols)
    for i in range(1, rows):
        np.minimum(dist[i], dist[i - 1] + 1, out=dist[i])
    for i in range(rows - 2, -1, -1):
        np.minimum(dist[i], dist[i + 1] + 1, out=dist[i])
    dist = dist.transpose(2, 1, 0).copy()  # (cols, n, rows)
    for j in range(1, cols):
        np.minimum(dist[j], dist[j - 1] + 1, out=dist[j])
    for j in range(cols - 2, -1, -1):
        np.minimum(dist[j], dist[j + 1] + 1, out=dist[j])
    return np.minimum(dist.transpose(1, 2, 0), far)


def image_similarity_batch(
    a: ArrayLike, b: ArrayLike, valid: ArrayLike | None = None
) -> NDArray[np.float64]:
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
    if valid is None:
        mask = np.ones((1, rows, cols), dtype=bool)
    else:
        mask = np.asarray(valid)
        if mask.dtype != np.bool_ or mask.shape not in ((rows, cols), (n, rows, cols)):
            raise ValueError(f"valid must be a boolean array of shape {(rows, cols)} or {(n, rows, cols)}")
        mask = mask.reshape((-1, rows, cols))
    empty_penalty = float(rows + cols)
    total = np.zeros(n)
    for value in (False, True):
        in_a = (arr_a == value) & mask
        in_b = (arr_b == value) & mask
        count_a = in_a.sum(axis=(1, 2))
        count_b = in_b.sum(axis=(1, 2))
        dist_to_b = manhattan_distance_transform(in_b)
        dist_to_a = manhattan_distance_transform(in_a)
        sum_ab = (dist_to_b * in_a).sum(axis=(1, 2), dtype=np.float64)
        sum_ba = (dist_to_a * in_b).sum(axis=(1, 2), dtype=np.float64)
        both = (count_a > 0) & (count_b > 0)
        one = (count_a > 0) ^ (count_b > 0)
        with np.errstate(invalid="ignore", divide="ignore"):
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
