"""Warning thresholds fixed on out-of-fold scores: folds by trial within group, a refit per fold.

The calibration pool is every trial that may fix a threshold (training and validation trials,
never a test trial). :func:`fold_tasks` turns a fold assignment of the pool (folds by trial
within each group: :func:`pasmap.splits.trial_folds`) into one task per fold; each fold's trials are scored by a model refitted on the
other folds' trials only, so no pool trial is scored by a model that saw it. A study runs one
fit per (fold, model) (an engine task), :func:`assemble_out_of_fold` puts the scores back in pool
order and :func:`merge_methods` joins the models' scores per trial; the thresholds are then
:func:`~pasmap.evaluation.driver_evidence.calibrate_threshold_choices` on those records (the
lowest threshold whose one-sided Clopper-Pearson bound of the out-of-fold false-warning share is
within the target). :func:`calibration_block` writes what each threshold promises beside what the
test trials gave.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, TypeVar

import numpy as np
from numpy.typing import ArrayLike

from pasmap.evaluation.driver_evidence import ThresholdChoice, TrialEvidence

__all__ = [
    "FoldTask",
    "assemble_out_of_fold",
    "calibration_block",
    "fold_tasks",
    "merge_methods",
]

T = TypeVar("T")

#: How the thresholds are fixed, in words (``warning_threshold_calibration.rule``).
RULE = (
    "lowest threshold whose one-sided Clopper-Pearson upper bound of the out-of-fold false-warning share is "
    "within the target"
)


@dataclass(frozen=True)
class FoldTask:
    """One fold of the calibration pool.

    Attributes
    ----------
    fold : int
        Fold number, in ``[0, n_folds)``.
    fit : tuple of int
        Pool indices the fold's model is fitted on (every other fold's trials).
    score : tuple of int
        Pool indices it scores (the fold's own trials), never among ``fit``.
    """

    fold: int
    fit: tuple[int, ...]
    score: tuple[int, ...]

    def __post_init__(self) -> None:
        if set(self.fit) & set(self.score):
            raise ValueError(f"fold {self.fold} would score trials its model was fitted on")


def fold_tasks(fold: ArrayLike) -> list[FoldTask]:
    """One task per fold of a calibration pool; empty folds are left out.

    Parameters
    ----------
    fold : array_like of int, shape (n_trials,)
        Fold of each pool trial (:func:`pasmap.splits.trial_folds`: by trial within each group).
        A group with fewer trials than folds fills only its first folds, so a fold may be empty;
        it is then left out (no model to fit, nothing to score).

    Returns
    -------
    list of FoldTask
        In fold order; together their ``score`` indices are every pool trial exactly once, and
        each task's ``fit`` is every pool trial of the other folds.
    """
    fold = np.asarray(fold, dtype=np.int64)
    if fold.ndim != 1 or (fold.size and fold.min() < 0):
        raise ValueError("fold must be a 1-D array of non-negative fold numbers")
    tasks = []
    for f in np.unique(fold).tolist():
        tasks.append(
            FoldTask(int(f), tuple(np.flatnonzero(fold != f).tolist()), tuple(np.flatnonzero(fold == f).tolist()))
        )
    return tasks


def assemble_out_of_fold(tasks: Sequence[FoldTask], results: Sequence[Sequence[T]]) -> list[T]:
    """Per-fold results (one per scored trial, in the task's ``score`` order) back in pool order.

    Parameters
    ----------
    tasks : sequence of FoldTask
        The folds, as :func:`fold_tasks` gave them.
    results : sequence of sequences
        Per task, one item per index of its ``score``.

    Returns
    -------
    list
        One item per pool trial.
    """
    if len(tasks) != len(results):
        raise ValueError(f"{len(tasks)} folds but {len(results)} results")
    n = sum(len(t.score) for t in tasks)
    out: list[Any] = [None] * n
    for task, items in zip(tasks, results, strict=True):
        if len(items) != len(task.score):
            raise ValueError(f"fold {task.fold} scores {len(task.score)} trials but returned {len(items)} results")
        for index, item in zip(task.score, items, strict=True):
            out[index] = item
    if any(item is None for item in out):
        raise ValueError("the folds do not cover every pool trial")
    return out


def merge_methods(by_method: Mapping[str, Sequence[TrialEvidence]], key: str = "m") -> list[TrialEvidence]:
    """One record per trial holding every method's scores, from one record list per method.

    Parameters
    ----------
    by_method : mapping of str to sequence of TrialEvidence
        Per method, its records of the same trials in the same order, each scored under ``key``.
    key : str
        The name under which each record holds its method's scores.

    Returns
    -------
    list of TrialEvidence
        Per trial, the scores and cell histograms of every method, by method name.
    """
    lists = list(by_method.values())
    if not lists:
        return []
    first = lists[0]
    for name, records in by_method.items():
        if [r.episode_id for r in records] != [r.episode_id for r in first]:
            raise ValueError(f"the records of {name!r} are not of the same trials in the same order")
    return [
        TrialEvidence(
            t0.episode_id,
            t0.group,
            t0.time_s,
            t0.frame_positive,
            t0.pedestrian_hidden,
            t0.pedestrian_seen,
            {name: records[i].frame_score[key] for name, records in by_method.items()},
            {
                name: records[i].cell_histograms[key]
                for name, records in by_method.items()
                if key in records[i].cell_histograms
            },
        )
        for i, t0 in enumerate(first)
    ]


def calibration_block(
    choices: Mapping[str, ThresholdChoice],
    test_methods: Mapping[str, Mapping[str, Any]],
    *,
    rule: str,
    n_folds: int,
    n_folds_used: int,
    target: float,
    confidence: float,
    calibration_trials: str = "out-of-fold: training and validation trials",
    **extra: Any,
) -> dict[str, Any]:
    """How each threshold was fixed, what it promised out of fold and what the test trials gave.

    Parameters
    ----------
    choices : mapping of str to ThresholdChoice
        Per method, its threshold on the out-of-fold records.
    test_methods : mapping of str to mapping
        The test block's ``methods`` (:func:`~pasmap.evaluation.evidence_block.driver_evidence_block`):
        its ``false_warning_share`` and ``false_warning_share_ci95`` go beside the target.
    rule : {"trials", "frames"}
        What a calibration negative is (:func:`~pasmap.evaluation.driver_evidence.threshold_rule`).
    n_folds, n_folds_used : int
        Folds asked for and folds that held trials.
    target, confidence : float
        The false-warning target and the one-sided confidence of its bound.
    calibration_trials : str
        Which trials the out-of-fold scores are of, in words.
    **extra
        Further entries of the block (for example the fit stride of the refits).

    Returns
    -------
    dict
        ``{"rule", "negatives", "calibration_trials", "n_folds", "n_folds_used", "folds",
        "confidence", "target", ..., "methods": {m: {"threshold", "n_negatives", "n_warned",
        "out_of_fold_false_warning_share", "upper_bound", "bound_met", "test_false_warning_share",
        "test_false_warning_share_ci95", "target"}}}``; the out-of-fold share is NaN without
        negatives.
    """
    methods = {}
    for name, c in choices.items():
        test = test_methods[name]
        methods[name] = {
            "threshold": c.threshold,
            "n_negatives": c.n_negatives,
            "n_warned": c.n_warned,
            "out_of_fold_false_warning_share": c.n_warned / c.n_negatives if c.n_negatives else float("nan"),
            "upper_bound": c.upper_bound,
            "bound_met": c.bound_met,
            "test_false_warning_share": test["false_warning_share"],
            "test_false_warning_share_ci95": list(test["false_warning_share_ci95"]),
            "target": float(target),
        }
    return {
        "rule": RULE,
        "negatives": rule,
        "calibration_trials": calibration_trials,
        "folds": "by trial within subject; each fold's models refitted on the other folds' trials",
        "n_folds": int(n_folds),
        "n_folds_used": int(n_folds_used),
        "confidence": float(confidence),
        "target": float(target),
        **extra,
        "methods": methods,
    }
