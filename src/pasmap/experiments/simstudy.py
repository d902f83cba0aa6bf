"""Checks shared by the studies on the built-in simulator, made before anything is simulated.

The simulator deals trials to subjects round robin, so the split's sizes and the most maps a
trial can have follow from the trial count alone; these wrap :mod:`pasmap.splits`' checks with
that knowledge.
"""

from __future__ import annotations

from pasmap.sim import StudyConfig
from pasmap.splits import check_k, check_split

__all__ = ["check_simulated_k", "check_simulated_split"]


def check_simulated_split(
    n_trials: int, train_fraction: float, validation_fraction: float, seed_value: int = 0
) -> dict[str, int]:
    """Trials per part of the by-trial split of ``n_trials`` simulated trials (see :func:`pasmap.splits.check_split`).

    Raises
    ------
    PasmapError
        Starting with ``--trials`` when a part would be empty.
    """
    n_subjects = StudyConfig(n_trials=n_trials).n_subjects
    return check_split(n_trials, train_fraction, validation_fraction, seed_value, n_subjects=n_subjects)


def check_simulated_k(n_actions: int | None, n_train_trials: int, n_trials: int) -> None:
    """Refuse a fixed k above the maps ``n_train_trials`` simulated trials can have (see :func:`pasmap.splits.check_k`).

    Raises
    ------
    PasmapError
        Starting with ``--k``.
    """
    check_k(n_actions, n_train_trials, StudyConfig(n_trials=n_trials).n_max_steps)
