"""Parameters of ``pasmap reproduce sensor-models``: the configuration, its grid, the named constants."""

from __future__ import annotations

from dataclasses import dataclass, field

from pasmap.errors import PasmapError
from pasmap.pipeline import MappingConfig
from pasmap.variants import FAMILIES, ModelSpec

__all__ = [
    "N_RELIABILITY_BINS",
    "REFERENCE",
    "TARGETS",
    "WARNING_TARGET",
    "SensorModelsConfig",
    "quick_config",
]

#: The reference family: where the car is, not how it moves.
REFERENCE = "distance_only"
#: What the models learn: the pedestrian layer or occupancy by anything.
TARGETS = ("pedestrians", "occupancy")
#: Reliability-diagram bins of pedestrian-cell probabilities.
N_RELIABILITY_BINS = 10
#: Target false-warning share of the warning thresholds (their one-sided 95% upper bound out of fold).
WARNING_TARGET = 0.1


@dataclass(frozen=True)
class SensorModelsConfig:
    """Every parameter of ``pasmap reproduce sensor-models`` (written to ``config.json``).

    Attributes
    ----------
    n_trials, seed, train_fraction, validation_fraction
        Simulated trials, their seed and the shares that fit and validate (split by trial
        within each subject, as ``pasmap reproduce occupancy`` splits).
    histories_s : tuple of float
        Feature windows [s] searched for the behaviour families.
    n_window_samples : int
        Speed and acceleration samples per window (10, as the paper's 0.5 s).
    kmeans_k, gmm_k : tuple of int
        Numbers of actionlets / mixture components searched (MAVOI went to 100).
    model_seeds : tuple of int
        Seeds of every grid point (offsets added to ``seed``); validation scores are averaged.
    fit_stride : int
        Every n-th valid training step is used to fit (neighbouring 30 Hz frames are near copies).
    threshold : float
        Occupancy threshold of psi.
    n_bootstrap : int
        Resamples of test trials for the paired intervals.
    workers : int
        Local worker processes of the task engine (:mod:`pasmap.experiments.engine`).
    scheduler : str or None
        None: local processes; "synchronous": in this process; else a Dask scheduler address.
    test_chunk : int
        Trials per mapping or scoring task.
    threshold_folds : int
        Folds (by trial, within each subject) of the training and validation trials whose
        out-of-fold scores fix the warning thresholds; each fold is scored by every reported
        model refitted on the other folds (every ``fit_stride``-th valid step, as the final fits).
    max_false_warning_share : float
        Target false-warning share: a warning threshold is the lowest whose one-sided
        Clopper-Pearson upper bound (``warning_confidence``) of the out-of-fold share of trials
        without a hidden pedestrian that warn is at most this.
    warning_confidence : float
        Confidence of that bound.
    families : tuple of str
        Families compared (the reference among them).
    target : {"pedestrians", "occupancy"}
        What the behaviour families and the reference learn: the pedestrian layer (ground truth
        without static obstacles and vehicles; the scene varies per trial, so static occupancy
        would otherwise swamp the pedestrian signal) or occupancy by anything (the paper).
        ``kmeans_paper`` always learns occupancy.
    mapping : MappingConfig
    """

    n_trials: int = 1440
    seed: int = 0
    train_fraction: float = 0.2
    validation_fraction: float = 0.1
    histories_s: tuple[float, ...] = (0.5, 1.0, 2.0, 3.0)
    n_window_samples: int = 10
    kmeans_k: tuple[int, ...] = (5, 10, 20, 50, 100)
    gmm_k: tuple[int, ...] = (5, 10, 20, 50, 100)
    model_seeds: tuple[int, ...] = (0,)
    fit_stride: int = 3
    threshold: float = 0.6
    n_bootstrap: int = 1000
    workers: int = 2
    scheduler: str | None = None
    test_chunk: int = 8
    threshold_folds: int = 5
    max_false_warning_share: float = WARNING_TARGET
    warning_confidence: float = 0.95
    families: tuple[str, ...] = FAMILIES
    target: str = "pedestrians"
    mapping: MappingConfig = field(default_factory=MappingConfig)

    def __post_init__(self) -> None:
        if self.n_trials < 10:
            raise PasmapError(f"--trials must be at least 10, got {self.n_trials}")
        if not self.histories_s or min(self.histories_s) <= 0:
            raise PasmapError("histories_s must be positive")
        if min(self.kmeans_k + self.gmm_k) < 1:
            raise PasmapError("k candidates must be positive")
        if self.fit_stride < 1 or self.test_chunk < 1 or self.workers < 1:
            raise PasmapError("fit_stride, test_chunk and workers must be at least 1")
        if self.threshold_folds < 2:
            raise PasmapError(f"threshold_folds must be at least 2, got {self.threshold_folds}")
        if not 0 < self.max_false_warning_share < 1 or not 0 < self.warning_confidence < 1:
            raise PasmapError("max_false_warning_share and warning_confidence must lie in (0, 1)")
        if self.target not in TARGETS:
            raise PasmapError(f"target must be one of {TARGETS}, got {self.target!r}")
        if REFERENCE not in self.families or not set(self.families) <= set(FAMILIES) or len(set(self.families)) < 2:
            raise PasmapError(f"families must include {REFERENCE!r} and another of {FAMILIES}, got {self.families}")
        if len(set(self.families)) != len(self.families):
            raise PasmapError(f"families must not name a family twice, got {self.families}")

    def grid(self) -> list[ModelSpec]:
        """Every grid point searched on validation trials.

        Returns
        -------
        list of ModelSpec
            Per model seed: the reference at the shortest history for every k, then per history
            the k-means, GMM, MLP, approach and approach-MLP points; only the chosen families.
        """
        specs = []
        for s in self.model_seeds:
            seed_ = self.seed + s
            specs += [ModelSpec("distance_only", self.histories_s[0], k, seed_) for k in self.kmeans_k]
            for h in self.histories_s:
                specs += [ModelSpec("kmeans", h, k, seed_) for k in self.kmeans_k]
                specs += [ModelSpec("gmm", h, k, seed_) for k in self.gmm_k]
                specs.append(ModelSpec("mlp", h, 0, seed_))
                specs += [ModelSpec("approach", h, k, seed_) for k in self.kmeans_k]
                specs.append(ModelSpec("approach_mlp", h, 0, seed_))
        return [s for s in specs if s.family in self.families]


def quick_config(seed: int = 0) -> SensorModelsConfig:
    """A small configuration for smoke tests (60 trials, a small grid, 3 threshold folds).

    Parameters
    ----------
    seed : int
        Seed of the simulation, the split and the fits.

    Returns
    -------
    SensorModelsConfig
    """
    return SensorModelsConfig(
        n_trials=60,
        seed=seed,
        histories_s=(0.5, 1.0),
        kmeans_k=(2, 5),
        gmm_k=(3,),
        fit_stride=6,
        n_bootstrap=100,
        test_chunk=6,
        threshold_folds=3,
    )
