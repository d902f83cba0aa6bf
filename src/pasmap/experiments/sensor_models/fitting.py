"""Fitting a grid point on training trials, scoring it on validation trials, choosing per family.

:func:`validate` is the sweep's task (:func:`pasmap.experiments.engine.run_tasks`): one grid
point fitted on the training trials and scored on the validation trials, with its cost.
:func:`select_per_family` keeps, per family, the (history, k) with the best validation frame AP.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pasmap.evaluation.driver_evidence import (
    TrialEvidence,
    average_precision_from_histograms,
    dense_histogram,
    pedestrian_cells,
    score_histograms,
)
from pasmap.experiments.sensor_models.config import N_RELIABILITY_BINS
from pasmap.experiments.sensor_models.trials import TrialData, evidence, features
from pasmap.imputation import PeopleAsSensors
from pasmap.lidar import CellState
from pasmap.metrics import image_similarity_batch
from pasmap.pipeline import MappingConfig
from pasmap.variants import FAMILIES, PAPER, ModelSpec, estimator_config

__all__ = [
    "SweepShared",
    "ValidationResult",
    "fit_spec",
    "reliability_counts",
    "select_per_family",
    "validate",
]


@dataclass(frozen=True)
class SweepShared:
    """What every sweep task shares: the training and validation trials and the scoring options."""

    train: list[TrialData]
    validation: list[TrialData]
    mapping: MappingConfig
    n_window_samples: int
    threshold: float
    target: str = "occupancy"


def reliability_counts(prob: NDArray[np.float64], label: NDArray[np.bool_]) -> NDArray[np.float64]:
    """Per probability bin: count, positives, sum of probabilities.

    Parameters
    ----------
    prob : ndarray of float, shape (n,)
        Predicted probabilities in [0, 1].
    label : ndarray of bool, shape (n,)
        Whether each cell was occupied.

    Returns
    -------
    ndarray of float, shape (3, N_RELIABILITY_BINS)
    """
    bins = np.minimum((prob * N_RELIABILITY_BINS).astype(np.int64), N_RELIABILITY_BINS - 1)
    return np.stack(
        [
            np.bincount(bins, minlength=N_RELIABILITY_BINS).astype(float),
            np.bincount(bins, weights=label.astype(float), minlength=N_RELIABILITY_BINS),
            np.bincount(bins, weights=prob, minlength=N_RELIABILITY_BINS),
        ]
    )


@dataclass(frozen=True)
class ValidationResult:
    """A grid point's scores on the validation trials (and its cost)."""

    spec: ModelSpec
    trials: list[TrialEvidence]
    reliability: NDArray[np.float64]
    psi_mean: float
    n_fit_frames: int
    fit_s: float
    predict_s_per_frame: float

    @property
    def frame_ap(self) -> float:
        """Validation frame AP (pooled frames)."""
        hist = np.sum([score_histograms(t.frame_score["m"], t.frame_positive) for t in self.trials], axis=0)
        return float(average_precision_from_histograms(hist))

    @property
    def cell_ap(self) -> float:
        """Validation pedestrian-cell AP."""
        hist = np.sum([dense_histogram(t.cell_histograms["m"]) for t in self.trials], axis=0)
        return float(average_precision_from_histograms(hist))


def fit_spec(
    spec: ModelSpec, train: list[TrialData], n_window_samples: int, target: str = "occupancy"
) -> PeopleAsSensors:
    """Fit one grid point on training trials.

    Parameters
    ----------
    spec : ModelSpec
        Family, history, k and seed.
    train : list of TrialData
        Training trials.
    n_window_samples : int
        Speed and acceleration samples per window.
    target : {"occupancy", "pedestrians"}
        What the model learns (see :class:`~pasmap.experiments.sensor_models.config.SensorModelsConfig`);
        the paper's recipe always learns occupancy.

    Returns
    -------
    PeopleAsSensors
    """
    feature_set = estimator_config(spec).feature_set
    x = np.concatenate([features(t, spec.history_s, n_window_samples, feature_set) for t in train])
    if target == "pedestrians" and spec.family != PAPER:
        y = np.concatenate([t.truth & ~t.covered for t in train])
    else:
        y = np.concatenate([t.truth for t in train])
    states = np.concatenate([t.cell_states for t in train])
    return PeopleAsSensors(estimator_config(spec)).fit(x, y, cell_states=states)


def validate(spec: ModelSpec, shared: SweepShared) -> ValidationResult:
    """Task: fit ``spec`` on the training trials and score it on the validation trials.

    Parameters
    ----------
    spec : ModelSpec
    shared : SweepShared

    Returns
    -------
    ValidationResult
    """
    start = time.perf_counter()
    model = fit_spec(spec, shared.train, shared.n_window_samples, shared.target)
    fit_s = time.perf_counter() - start
    isd = shared.mapping.inverse_sensor_model
    trials, psi, reliability, n_frames = [], [], np.zeros((3, N_RELIABILITY_BINS)), 0
    start = time.perf_counter()
    for trial in shared.validation:
        x = features(trial, spec.history_s, shared.n_window_samples, model.config.feature_set)
        prob = model.posterior(x, trial.cell_states, isd)
        trials.append(evidence(trial, {"m": prob}))
        cells = pedestrian_cells(trial.cell_states == CellState.UNKNOWN, trial.covered)
        reliability += reliability_counts(prob[cells], trial.truth[cells])
        psi.append(image_similarity_batch(prob >= shared.threshold, trial.truth))
        n_frames += trial.steps.size
    predict_s = (time.perf_counter() - start) / max(n_frames, 1)
    n_fit = sum(t.steps.size for t in shared.train)
    return ValidationResult(spec, trials, reliability, float(np.concatenate(psi).mean()), n_fit, fit_s, predict_s)


def select_per_family(results: list[ValidationResult]) -> tuple[dict[str, ModelSpec], list[dict[str, Any]]]:
    """Per family the (history, k) with the best validation frame AP averaged over seeds.

    Ties go to the shorter history, then the smaller k; the chosen spec carries the smallest seed.

    Parameters
    ----------
    results : list of ValidationResult
        Every grid point's validation scores.

    Returns
    -------
    dict of str to ModelSpec
        The choice per family, in the order of :data:`pasmap.variants.FAMILIES`.
    list of dict
        The grid table: one row per (family, history, k), scores averaged over seeds.
    """
    rows: dict[tuple[str, float, int], list[ValidationResult]] = {}
    for r in results:
        rows.setdefault((r.spec.family, r.spec.history_s, r.spec.k), []).append(r)
    table: list[dict[str, Any]] = []
    for (family, h, k), rs in rows.items():
        table.append(
            {
                "family": family,
                "history_s": h,
                "k": k,
                "validation_frame_ap": float(np.mean([r.frame_ap for r in rs])),
                "validation_pedestrian_cell_ap": float(np.mean([r.cell_ap for r in rs])),
                "validation_psi_avg": float(np.mean([r.psi_mean for r in rs])),
                "fit_s_per_frame": float(np.mean([r.fit_s / max(r.n_fit_frames, 1) for r in rs])),
                "predict_s_per_frame": float(np.mean([r.predict_s_per_frame for r in rs])),
            }
        )
    chosen: dict[str, ModelSpec] = {}
    for family in FAMILIES:
        candidates = [row for row in table if row["family"] == family]
        if not candidates:
            continue
        best = max(candidates, key=lambda row: (round(row["validation_frame_ap"], 12), -row["history_s"], -row["k"]))
        seed0 = min(r.spec.seed for r in rows[(family, best["history_s"], best["k"])])
        chosen[family] = ModelSpec(family, best["history_s"], best["k"], seed0)
    return chosen, table
