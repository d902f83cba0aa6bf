"""The evaluation protocol's splits: by trial within group, folds by group, leave one group out.

Every study splits the same way, so every split lives here, with the checks that refuse a split
before any work is done. A *group* is whatever must not straddle training and scoring when the
claim is about new drivers (a simulated subject, a DUT clip, a JAAD video); a *trial* is one
episode. Nothing here splits by frame.

Random draws use ``np.random.SeedSequence([seed, stream])`` with a fixed ``stream`` per kind of
split, so the trial split and the fold assignment of one seed are independent.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence

import numpy as np
from numpy.typing import NDArray

from pasmap.errors import PasmapError

__all__ = [
    "check_k",
    "check_split",
    "grouped_folds",
    "leave_one_group_out",
    "split_by_group",
    "split_by_trial",
    "trial_folds",
]

#: Random stream of :func:`split_by_trial`.
_SPLIT_STREAM = 2024
#: Random stream of :func:`trial_folds`.
_FOLD_STREAM = 2031


def split_by_trial(
    groups: Sequence[str], train_fraction: float, validation_fraction: float, seed: int
) -> dict[str, list[int]]:
    """Split trial indices into train / validation / test, separately within each group.

    Each group's trials are shuffled; the first ``round(train_fraction * n)`` (at least one) go to
    training, the next ``round(validation_fraction * n)`` (at least one) to validation, the rest
    to test. Every group is in every split whenever it has at least three trials.

    Parameters
    ----------
    groups : sequence of str
        Group (subject) of each trial.
    train_fraction, validation_fraction : float
        Shares of each group's trials.
    seed : int
        Seed of the shuffles.

    Returns
    -------
    dict
        ``{"train": [...], "validation": [...], "test": [...]}``, sorted trial indices.
    """
    rng = np.random.default_rng(np.random.SeedSequence([seed, _SPLIT_STREAM]))
    split: dict[str, list[int]] = {"train": [], "validation": [], "test": []}
    for group in sorted(set(groups)):
        members = np.array([i for i, g in enumerate(groups) if g == group])
        members = members[rng.permutation(members.size)]
        n_train = max(1, round(train_fraction * members.size))
        n_val = max(1, round(validation_fraction * members.size))
        split["train"] += members[:n_train].tolist()
        split["validation"] += members[n_train : n_train + n_val].tolist()
        split["test"] += members[n_train + n_val :].tolist()
    return {name: sorted(indices) for name, indices in split.items()}


def split_by_group(n_groups: int, train_fraction: float, seed: int) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Split groups ``0 .. n_groups - 1`` at random: ``round(train_fraction * n_groups)`` (at least one) train.

    The groups are shuffled by ``np.random.default_rng(seed)`` (the seed itself, without a stream
    of its own: ``reproduce landmarks`` draws split ``k`` with seed ``seed + k``); the first of
    them train, the rest are scored. Every trial of a group goes where its group goes.

    Parameters
    ----------
    n_groups : int
        Groups (e.g. JAAD videos), numbered from 0.
    train_fraction : float
        Share of the groups that train.
    seed : int
        Seed of the shuffle.

    Returns
    -------
    train, test : ndarray of int64
        Sorted group numbers of each side.

    Raises
    ------
    PasmapError
        When no group is left to score.
    """
    order = np.random.default_rng(seed).permutation(n_groups)
    n_train = max(1, int(round(train_fraction * n_groups)))
    if n_train >= n_groups:
        raise PasmapError(
            f"train_fraction {train_fraction} of {n_groups} groups leaves none to score; "
            "a split into train and test needs at least two groups"
        )
    return np.sort(order[:n_train]).astype(np.int64), np.sort(order[n_train:]).astype(np.int64)


def check_split(
    n_trials: int, train_fraction: float, validation_fraction: float, seed_value: int = 0, *, n_subjects: int
) -> dict[str, int]:
    """Split sizes of ``n_trials`` trials dealt round robin to ``n_subjects``; raises if a part is empty.

    Trial ``i`` belongs to subject ``i % n_subjects`` (how the simulator assigns drivers), so the
    sizes of :func:`split_by_trial` are known before anything is simulated.

    Returns
    -------
    dict of str to int
        Trials per part.

    Raises
    ------
    PasmapError
        Starting with ``--trials``, with the least trial count that would do.
    """

    def sizes(count: int) -> dict[str, int]:
        groups = [str(i % n_subjects) for i in range(count)]
        split = split_by_trial(groups, train_fraction, validation_fraction, seed_value)
        return {name: len(indices) for name, indices in split.items()}

    found = sizes(n_trials)
    if min(found.values()) < 1:
        least = next(n for n in range(n_trials, n_trials + 10 * n_subjects) if min(sizes(n).values()) > 0)
        raise PasmapError(
            f"--trials {n_trials}: too few trials for a train / validation / test split "
            f"({found['train']} / {found['validation']} / {found['test']} trials over {n_subjects} subjects); "
            f"use at least {least}"
        )
    return found


def check_k(n_actions: int | None, n_train_trials: int, max_maps_per_trial: int) -> None:
    """Refuse a fixed k that cannot fit: more actionlets than the training trials can have maps.

    Parameters
    ----------
    n_actions : int or None
        The fixed k (None: chosen by search, nothing to check).
    n_train_trials : int
    max_maps_per_trial : int
        Most scored maps one trial can have (its longest run, in steps).

    Raises
    ------
    PasmapError
        Starting with ``--k``.
    """
    most_maps = n_train_trials * max_maps_per_trial
    if n_actions is not None and n_actions > most_maps:
        raise PasmapError(
            f"--k {n_actions}: more actionlets than training maps; the {n_train_trials} training "
            f"trials have at most {most_maps:,} maps"
        )


def grouped_folds(groups: Sequence[str], n_folds: int) -> tuple[NDArray[np.int64], int]:
    """Folds by group: the distinct groups, sorted, dealt round robin into at most ``n_folds`` folds.

    Parameters
    ----------
    groups : sequence of str
        Group of each trial.
    n_folds : int
        Folds wanted; fewer when there are fewer groups.

    Returns
    -------
    fold : ndarray of shape (n_trials,), int64
        Fold of each trial (all trials of a group share one).
    n_folds : int
        Folds used: ``min(n_folds, number of groups)``.
    """
    unique = sorted(set(groups))
    folds = min(n_folds, len(unique))
    fold_of = {g: i % max(folds, 1) for i, g in enumerate(unique)}
    return np.array([fold_of[g] for g in groups], dtype=np.int64), folds


def trial_folds(groups: Sequence[str], n_folds: int, seed_value: int) -> NDArray[np.int64]:
    """Folds by trial within group: each group's trials shuffled and dealt round robin.

    Every group has trials in every fold (when it has at least ``n_folds``), so each fold's
    out-of-fold scores come from models that have seen every group, but never that trial.

    Returns
    -------
    ndarray of shape (n_trials,), int64
        Fold of each trial, in ``[0, n_folds)``.
    """
    rng = np.random.default_rng(np.random.SeedSequence([seed_value, _FOLD_STREAM]))
    fold = np.zeros(len(groups), dtype=np.int64)
    for group in sorted(set(groups)):
        members = np.array([i for i, g in enumerate(groups) if g == group])
        fold[members[rng.permutation(members.size)]] = np.arange(members.size) % n_folds
    return fold


def leave_one_group_out(groups: Sequence[str]) -> Iterator[tuple[str, NDArray[np.bool_]]]:
    """Each group, sorted, with the mask of the trials that are *not* in it (the fold's training side).

    Yields
    ------
    group : str
        The held-out group.
    keep : ndarray of shape (n_trials,), bool
        True for the trials of every other group.
    """
    labels = np.asarray(list(groups), dtype=object)
    for group in sorted(set(groups)):
        yield group, labels != group
