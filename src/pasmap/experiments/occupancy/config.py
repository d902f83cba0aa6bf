"""Parameters of ``pasmap reproduce occupancy``: the config, the quick config and the study's names."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

from pasmap.errors import PasmapError
from pasmap.imputation import ImputationConfig
from pasmap.pipeline import MappingConfig
from pasmap.selection import PRIOR_CLAMP_CANDIDATES
from pasmap.sim import StudyConfig
from pasmap.variants import VARIANTS

__all__ = [
    "LOSO_VARIANTS",
    "PAPER_TABLE1",
    "PEDESTRIAN_REFERENCE",
    "REFERENCE",
    "TUNED_VARIANTS",
    "OccupancyExperimentConfig",
    "config_dict",
    "quick_config",
    "study_of",
]

#: Table I of the paper (image similarity, lower is better).
PAPER_TABLE1 = {
    "standard_grid": {"avg": 1.085, "t0": 1.863, "t_half": 1.071, "t_end": 0.377},
    "people_as_sensors": {"avg": 0.169, "t0": 0.218, "t_half": 0.068, "t_end": 0.289},
}

#: Variants whose pooling strength and decision threshold are chosen by grouped cross-validation
#: over the training subjects (the same procedure as the DUT study, ``tune_by_grouped_cv``).
TUNED_VARIANTS = ("people_as_sensors_calibrated", "people_as_sensors_calibrated_distance_only")


@dataclass(frozen=True)
class OccupancyExperimentConfig:
    """Every parameter of ``pasmap reproduce occupancy`` (written to ``config.json``).

    Attributes
    ----------
    n_trials : int
        Simulated trials (paper: 1,440).
    seed : int
        Seeds the simulator, the split and k-means.
    train_fraction : float
        Share of trials that train the sensor model (paper: 20%).
    validation_fraction : float
        Share of trials used to choose k; the rest are test trials.
    k_candidates : tuple of int
        Grid of k searched on validation trials (ignored when ``n_actions`` is set).
    n_actions : int or None
        Fix k instead of searching.
    imputation : ImputationConfig
        Options of the estimator (its ``n_actions`` is replaced by the chosen k).
    mapping : MappingConfig
        Grid, lidar, inverse sensor model, feature window.
    threshold : float
        Occupancy threshold before psi (paper: 0.6).
    validation_stride : int
        Score every n-th validation step during the k search (speed).
    workers : int
        Local processes that map and score trials (results do not depend on it).
    scheduler : str or None
        A Dask scheduler address to run those tasks on instead, or ``"synchronous"``
        (:mod:`pasmap.experiments.engine`; results do not depend on it).
    max_false_warning_share : float
        Target false-warning share: a warning threshold is the lowest whose one-sided
        Clopper-Pearson upper bound (``warning_confidence``) of the share of calibration trials
        without a hidden pedestrian that warn is at most this.
    warning_confidence : float
        Confidence of that bound.
    threshold_folds : int
        Folds (by trial, within each subject) of the training and validation trials whose
        out-of-fold scores fix the warning thresholds; each fold's models are refitted on the
        others.
    threshold_fit_stride : int
        Those refits cluster every n-th scored step (speed; neighbouring steps are
        near-duplicates) and count every step.
    prior_clamp_candidates : tuple of float
        Lower bounds of the base-rate prior searched on validation trials (held-out log-loss of
        hidden cells) for every variant with ``hidden_prior = "base_rate"``.
    n_bootstrap : int
        Resamples of test trials for the paired intervals.
    """

    n_trials: int = 1440
    seed: int = 0
    train_fraction: float = 0.2
    validation_fraction: float = 0.1
    k_candidates: tuple[int, ...] = (2, 4, 6, 8, 10, 12, 15, 20, 30)
    n_actions: int | None = None
    imputation: ImputationConfig = field(default_factory=ImputationConfig)
    mapping: MappingConfig = field(default_factory=MappingConfig)
    threshold: float = 0.6
    validation_stride: int = 3
    workers: int = 2
    scheduler: str | None = None
    max_false_warning_share: float = 0.1
    warning_confidence: float = 0.95
    threshold_folds: int = 5
    threshold_fit_stride: int = 3
    prior_clamp_candidates: tuple[float, ...] = PRIOR_CLAMP_CANDIDATES
    n_bootstrap: int = 1000

    def __post_init__(self) -> None:
        if self.n_trials < 10:
            raise PasmapError(f"--trials must be at least 10 (every split needs trials), got {self.n_trials}")
        if not (0 < self.train_fraction < 1 and 0 < self.validation_fraction < 1):
            raise PasmapError("train and validation fractions must lie in (0, 1)")
        if self.train_fraction + self.validation_fraction >= 1:
            raise PasmapError("train + validation fractions must leave test trials")
        if self.n_actions is not None and self.n_actions < 1:
            raise PasmapError(f"--k must be at least 1, got {self.n_actions}")
        if not self.k_candidates or min(self.k_candidates) < 1:
            raise PasmapError("k_candidates must be positive integers")
        if not 0 <= self.threshold <= 1:
            raise PasmapError(f"threshold must lie in [0, 1], got {self.threshold}")
        if self.workers < 1 or self.validation_stride < 1 or self.threshold_fit_stride < 1:
            raise PasmapError("workers, validation_stride and threshold_fit_stride must be at least 1")
        if self.threshold_folds < 2:
            raise PasmapError(f"threshold_folds must be at least 2, got {self.threshold_folds}")
        if not 0 < self.max_false_warning_share < 1 or not 0 < self.warning_confidence < 1:
            raise PasmapError("max_false_warning_share and warning_confidence must lie in (0, 1)")
        if not self.prior_clamp_candidates or not all(0 < c < 0.97 for c in self.prior_clamp_candidates):
            raise PasmapError("prior_clamp_candidates must be bounds in (0, 0.97)")


def quick_config(seed: int = 0) -> OccupancyExperimentConfig:
    """A small configuration for smoke tests (well under a minute)."""
    return OccupancyExperimentConfig(n_trials=60, seed=seed, k_candidates=(4, 10), validation_stride=4)


#: The driver-evidence reference: where the car is, not how it moves (the map prior).
REFERENCE = "people_as_sensors_calibrated_distance_only"
#: The pedestrian layer's own distance-only reference (paired differences reported beside).
PEDESTRIAN_REFERENCE = "pedestrian_layer_calibrated_distance_only"
#: Variants refitted for the leave-one-subject-out evaluation (with the references).
LOSO_VARIANTS = (
    "people_as_sensors",
    "people_as_sensors_calibrated",
    REFERENCE,
    "pedestrian_layer_calibrated",
    PEDESTRIAN_REFERENCE,
)


def study_of(config: OccupancyExperimentConfig) -> StudyConfig:
    """The simulated study a run of ``config`` simulates (and simulates again, trial by trial)."""
    return StudyConfig(n_trials=config.n_trials)


def config_dict(config: OccupancyExperimentConfig, k: int | None = None) -> dict[str, Any]:
    """Every parameter of the run; with ``k``, the number of actionlets actually used.

    ``imputation.n_actions`` is the k every model was fitted with (the dataclass default of 10 is
    replaced by the search's choice or ``--k``); ``k_source`` says which.
    """
    payload = asdict(config)
    payload["study"] = asdict(study_of(config))
    payload["variants"] = VARIANTS
    payload["driver_evidence_reference"] = REFERENCE
    payload["leave_one_subject_out_variants"] = list(LOSO_VARIANTS)
    if k is not None:
        payload["k"] = int(k)
        payload["imputation"]["n_actions"] = int(k)
        payload["k_source"] = "fixed (n_actions)" if config.n_actions is not None else "search on validation trials"
    return payload
