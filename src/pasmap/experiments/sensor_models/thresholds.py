"""Warning thresholds of ``reproduce sensor-models``, fixed on out-of-fold scores.

The calibration pool is the training and validation trials together, dealt into
``threshold_folds`` folds by trial within each subject (:func:`pasmap.splits.trial_folds`). For
every fold and every reported model, :func:`out_of_fold_task` (an engine task) refits the model's
chosen grid point with :func:`~pasmap.experiments.sensor_models.fitting.fit_spec`, the code that
fits the final models, on every ``fit_stride``-th valid step of the other folds' trials, and
scores each of the fold's trials on all its valid steps, as a test trial is scored. A test trial
never reaches these fits. The thresholds are then the lowest whose one-sided Clopper-Pearson
bound of the out-of-fold false-warning share is within the target
(:func:`~pasmap.evaluation.driver_evidence.calibrate_threshold_choices`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from pasmap.evaluation.driver_evidence import (
    ThresholdChoice,
    TrialEvidence,
    calibrate_threshold_choices,
    threshold_rule,
)
from pasmap.evaluation.out_of_fold import FoldTask, assemble_out_of_fold, fold_tasks, merge_methods
from pasmap.experiments.engine import run_tasks
from pasmap.experiments.sensor_models.fitting import fit_spec
from pasmap.experiments.sensor_models.trials import TrialData, evidence, features, thinned
from pasmap.imputation import PeopleAsSensors
from pasmap.pipeline import MappingConfig
from pasmap.splits import trial_folds
from pasmap.variants import ModelSpec

__all__ = ["OutOfFoldResult", "OutOfFoldShared", "out_of_fold_task", "out_of_fold_thresholds", "score_trial"]


@dataclass(frozen=True)
class OutOfFoldShared:
    """What every out-of-fold task shares: the pool (every valid step) and the chosen grid points."""

    pool: list[TrialData]
    specs: dict[str, ModelSpec]
    fit_stride: int
    n_window_samples: int
    mapping: MappingConfig
    target: str


@dataclass(frozen=True)
class OutOfFoldResult:
    """The out-of-fold thresholds and what stands behind them.

    Attributes
    ----------
    thresholds : dict of str to float
        Per model, its warning threshold.
    choices : dict of str to ThresholdChoice
        Per model, the counts and the bound behind its threshold.
    rule : {"trials", "frames"}
        What a calibration negative was (:func:`~pasmap.evaluation.driver_evidence.threshold_rule`).
    n_folds_used : int
        Folds that held pool trials.
    records : list of TrialEvidence
        Every pool trial's out-of-fold scores, by model name, in pool order.
    """

    thresholds: dict[str, float]
    choices: dict[str, ThresholdChoice]
    rule: str
    n_folds_used: int
    records: list[TrialEvidence]


def score_trial(model: PeopleAsSensors, history_s: float, trial: TrialData, shared: OutOfFoldShared) -> TrialEvidence:
    """The driver-evidence record of ``trial`` under ``model`` (scores under ``"m"``).

    Parameters
    ----------
    model : PeopleAsSensors
        A model fitted without ``trial``.
    history_s : float
        Its feature window [s].
    trial : TrialData
        A pool trial with every valid step.
    shared : OutOfFoldShared

    Returns
    -------
    TrialEvidence
    """
    x = features(trial, history_s, shared.n_window_samples, model.config.feature_set)
    return evidence(trial, {"m": model.posterior(x, trial.cell_states, shared.mapping.inverse_sensor_model)})


def out_of_fold_task(task: tuple[FoldTask, str], shared: OutOfFoldShared) -> list[TrialEvidence]:
    """Task: refit one model on the other folds' trials and score the fold's own trials.

    Parameters
    ----------
    task : (FoldTask, str)
        The fold and the model's name (a key of ``shared.specs``).
    shared : OutOfFoldShared

    Returns
    -------
    list of TrialEvidence
        One record per index of ``fold.score``, in that order.
    """
    fold, name = task
    spec = shared.specs[name]
    train = [thinned(shared.pool[i], shared.fit_stride) for i in fold.fit]
    model = fit_spec(spec, train, shared.n_window_samples, shared.target)
    return [score_trial(model, spec.history_s, shared.pool[i], shared) for i in fold.score]


def out_of_fold_thresholds(
    shared: OutOfFoldShared,
    n_folds: int,
    seed: int,
    target: float,
    confidence: float,
    engine: dict[str, Any],
) -> OutOfFoldResult:
    """Per model in ``shared.specs``: its warning threshold on out-of-fold scores of the pool.

    Parameters
    ----------
    shared : OutOfFoldShared
        The pool (training and validation trials, never a test trial) and the models' grid points.
    n_folds : int
        Folds by trial within subject.
    seed : int
        Seed of the fold assignment.
    target, confidence : float
        The false-warning target and the one-sided confidence of its Clopper-Pearson bound.
    engine : dict
        Keyword arguments of :func:`pasmap.experiments.engine.run_tasks` (scheduler, workers, progress).

    Returns
    -------
    OutOfFoldResult
    """
    folds = fold_tasks(trial_folds([t.group for t in shared.pool], n_folds, seed))
    names = list(shared.specs)
    tasks = [(fold, name) for name in names for fold in folds]
    results = run_tasks(out_of_fold_task, tasks, shared, desc="out-of-fold thresholds", **engine)  # type: ignore[arg-type]
    by_name = {
        name: assemble_out_of_fold(folds, results[i * len(folds) : (i + 1) * len(folds)])
        for i, name in enumerate(names)
    }
    records = merge_methods(by_name)
    choices = calibrate_threshold_choices(records, names, target, confidence)
    return OutOfFoldResult(
        {n: c.threshold for n, c in choices.items()}, choices, threshold_rule(records), len(folds), records
    )
