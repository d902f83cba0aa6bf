"""Parameters of ``pasmap reproduce dut``: the config, the ego placements, the methods and their options."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

from pasmap.datasets.dut_interactions import DutInteractionConfig
from pasmap.errors import PasmapError
from pasmap.imputation import ImputationConfig
from pasmap.pipeline import GridSpec, MappingConfig
from pasmap.selection import DEFAULT_THRESHOLDS, PRIOR_CLAMP_CANDIDATES

__all__ = [
    "BEST",
    "BEST_CANDIDATES",
    "BEST_DISTANCE_ONLY",
    "CALIBRATED_OPTIONS",
    "CALIBRATED_VARIANTS",
    "EVIDENCE_REFERENCE",
    "FEATURE_ABLATIONS",
    "MAX_BOOTSTRAP",
    "METHODS",
    "PAPER_OPTIONS",
    "REFERENCES",
    "DutExperimentConfig",
    "Placement",
    "config_dict",
    "default_placements",
]

METHODS = (
    "standard_grid",
    "people_as_sensors",
    "people_as_sensors_calibrated",
    "people_as_sensors_hidden_only",
    "calibrated_prior_only",
)
REFERENCES = ("standard_grid", "calibrated_prior_only")
#: The driver-evidence reference: the calibrated model on the distance feature alone (the map prior).
EVIDENCE_REFERENCE = "calibrated_distance_only"
#: Calibrated methods whose threshold (and sigma) are tuned on training clips: name -> options.
CALIBRATED_VARIANTS: dict[str, dict[str, Any]] = {
    "people_as_sensors_calibrated": {},
    "calibrated_prior_only": {"n_actions": 1},  # one actionlet: p(a | m) = 1, the base rate alone
}
#: Main-placement ablations: which driver features carry the information.
FEATURE_ABLATIONS: dict[str, dict[str, Any]] = {
    "calibrated_distance_only": {"feature_set": "distance_only"},  # where the car is
    "calibrated_motion_only": {"feature_set": "motion_only"},  # how the driver moves
}
#: The paper's recipe: every cell fused, hidden cells start at the unknown 0.5, threshold 0.6.
PAPER_OPTIONS: dict[str, Any] = {"fuse_cells": "all", "hidden_prior": "unknown"}
#: The calibrated variant (same options as the simulator's ``people_as_sensors_calibrated``).
CALIBRATED_OPTIONS: dict[str, Any] = {"fuse_cells": "hidden", "hidden_prior": "base_rate"}

#: The best sensor model, chosen per leave-one-clip-out fold on its training clips (main placement).
BEST = "best_sensor_model"
#: The same family fitted on the distance feature only: do speed and acceleration add?
BEST_DISTANCE_ONLY = "best_sensor_model_distance_only"
#: Candidates of the selection: name -> options on top of the calibrated ones. ``kmeans`` takes the
#: strength sharing its fold chose for ``people_as_sensors_calibrated``; ``mlp`` the run's
#: ``mlp_max_pairs``.
BEST_CANDIDATES: dict[str, dict[str, Any]] = {
    "kmeans": {},  # the paper's hard actionlets, counted per cell
    "gmm": {"sensor_model": "gmm"},  # soft actionlets: Gaussian-mixture responsibilities
    "mlp": {"sensor_model": "mlp"},  # a learned per-cell classifier as a likelihood ratio
}

#: Largest --bootstrap the command accepts (the intervals are stable to 0.01 long before).
MAX_BOOTSTRAP = 100_000


@dataclass(frozen=True)
class Placement:
    """Where the virtual ego sits: ``behind_m`` along the observed car's path, ``left_m`` to its left."""

    name: str
    behind_m: float
    left_m: float = 0.0

    def __post_init__(self) -> None:
        if not self.name or not self.behind_m >= 0:
            raise PasmapError(f"placement needs a name and behind_m >= 0, got {self.name!r}, {self.behind_m}")


def default_placements() -> tuple[Placement, ...]:
    """The study's ego placements; the first is the main one."""
    return (
        Placement("behind_10m", 10.0),
        Placement("behind_8m", 8.0),
        Placement("behind_12m", 12.0),
        Placement("adjacent_lane", 3.0, 3.5),
    )


def _default_mapping() -> MappingConfig:
    # DUT protocol: +-10 m sideways, 20 m ahead of the front bumper, 1 m cells; 0.4 m truth discs
    return MappingConfig(
        grid=GridSpec(ahead_m=20.0, half_width_m=10.0, resolution_m=1.0), pedestrian_truth_radius_m=0.2
    )


@dataclass(frozen=True)
class DutExperimentConfig:
    """Every parameter of ``pasmap reproduce dut`` (written to ``config.json``).

    Attributes
    ----------
    seed : int
        Seeds k-means and the bootstrap.
    clips : tuple of str or None
        Crosswalk clips to use (all ``intersection_*`` clips if None).
    mapping : MappingConfig
        Grid, lidar, inverse sensor model, feature window, ground-truth disc.
    interactions : DutInteractionConfig
        Observed drivers, footprints, t = 0 / T rules (its ego placement is set per placement).
    placements : tuple of Placement
        Ego placements; the first is the main one, the others form the per-placement study.
    tracked_margin_m : float
        Cells whose centre lies within this of the crop edge (or outside it) are not scored [m].
    imputation : ImputationConfig
        Shared estimator options (k, group weighting, smoothing); the methods set the rest.
    paper_threshold : float
        Decision threshold of the standard grid and the paper's recipe (Sec. III-B).
    sigma_candidates, threshold_candidates : tuple of float
        What the calibrated method may choose from, on training clips only.
    inner_folds : int
        Folds of the inner, grouped cross-validation on the training clips.
    tuning_stride : int
        The inner cross-validation uses every n-th frame (speed; frames 42 ms apart are nearly
        identical). The final models are fitted on every training frame.
    n_bootstrap : int
        Bootstrap resamples of interactions for the 95% intervals.
    max_false_warning_share : float
        Target false-warning share: each warning threshold is the lowest whose one-sided
        Clopper-Pearson upper bound (``warning_confidence``) of the share of out-of-fold training
        frames without a hidden pedestrian that warn is at most this (every interaction has a
        hidden pedestrian at some frame, so frames, not interactions, are the negatives).
    warning_confidence : float
        Confidence of that bound.
    prior_clamp_candidates : tuple of float
        Lower bounds of the base-rate prior the calibrated methods choose from (lowest held-out
        log-loss of hidden cells in the inner folds of each fold's training clips).
    best_candidates : tuple of str
        Sensor models the best-model selection chooses from (keys of :data:`BEST_CANDIDATES`),
        in each leave-one-clip-out fold of the main placement, on its training clips only;
        empty: no selection.
    mlp_max_pairs : int
        Training (frame, cell) pairs of the MLP candidate (10,000: the lowest inner log-loss of
        5k/10k/20k/40k on the training clips of two folds, and about 1 s per fit).
    """

    seed: int = 0
    clips: tuple[str, ...] | None = None
    mapping: MappingConfig = field(default_factory=_default_mapping)
    interactions: DutInteractionConfig = field(default_factory=DutInteractionConfig)
    placements: tuple[Placement, ...] = field(default_factory=default_placements)
    tracked_margin_m: float = 1.0
    imputation: ImputationConfig = field(
        default_factory=lambda: ImputationConfig(n_actions=10, group_weighting="equal")
    )
    paper_threshold: float = 0.6
    sigma_candidates: tuple[float, ...] = (0.0, 1.0, 2.0)
    threshold_candidates: tuple[float, ...] = DEFAULT_THRESHOLDS
    inner_folds: int = 4
    tuning_stride: int = 3
    n_bootstrap: int = 2000
    max_false_warning_share: float = 0.1
    warning_confidence: float = 0.95
    prior_clamp_candidates: tuple[float, ...] = PRIOR_CLAMP_CANDIDATES
    best_candidates: tuple[str, ...] = ("kmeans", "gmm", "mlp")
    mlp_max_pairs: int = 10_000

    def __post_init__(self) -> None:
        if not self.placements:
            raise PasmapError("need at least one ego placement")
        if self.tracked_margin_m < 0:
            raise PasmapError(f"tracked_margin_m must be >= 0, got {self.tracked_margin_m}")
        if not 0 < self.paper_threshold < 1:
            raise PasmapError(f"paper_threshold must lie in (0, 1), got {self.paper_threshold}")
        if self.inner_folds < 2 or self.n_bootstrap < 10 or self.tuning_stride < 1:
            raise PasmapError("inner_folds must be >= 2, n_bootstrap >= 10 and tuning_stride >= 1")
        if not self.sigma_candidates or not self.threshold_candidates:
            raise PasmapError("sigma and threshold candidates must not be empty")
        unknown = sorted(set(self.best_candidates) - set(BEST_CANDIDATES))
        if unknown or len(set(self.best_candidates)) != len(self.best_candidates):
            raise PasmapError(
                f"best_candidates must be distinct names among {list(BEST_CANDIDATES)}, got {self.best_candidates}"
            )
        if self.mlp_max_pairs < 2:
            raise PasmapError(f"mlp_max_pairs must be at least 2, got {self.mlp_max_pairs}")


def config_dict(config: DutExperimentConfig) -> dict[str, Any]:
    """The config as written to ``config.json``, with every method's options."""
    payload = asdict(config)
    payload["methods"] = {
        "standard_grid": {"threshold": config.paper_threshold},
        "people_as_sensors": {**PAPER_OPTIONS, "threshold": config.paper_threshold},
        "people_as_sensors_calibrated": {
            **CALIBRATED_OPTIONS,
            "spatial_sigma_cells": "chosen on training clips",
            "prior_clamp": "lower bound chosen on training clips",
            "threshold": "chosen on training clips",
        },
        "people_as_sensors_hidden_only": {
            "fuse_cells": "hidden",
            "hidden_prior": "unknown",
            "threshold": config.paper_threshold,
        },
        "calibrated_prior_only": {**CALIBRATED_OPTIONS, "n_actions": 1, "threshold": "chosen on training clips"},
        **{
            name: {
                **CALIBRATED_OPTIONS,
                **options,
                "spatial_sigma_cells": "chosen on training clips",
                "threshold": "chosen on training clips",
            }
            for name, options in FEATURE_ABLATIONS.items()
        },
    }
    if config.best_candidates:
        candidates = {
            name: {**BEST_CANDIDATES[name], **({"mlp_max_pairs": config.mlp_max_pairs} if name == "mlp" else {})}
            for name in config.best_candidates
        }
        payload["methods"][BEST] = {
            **CALIBRATED_OPTIONS,
            "candidates": candidates,
            "sensor_model": "chosen on training clips (held-out log-loss)",
            "threshold": "chosen on training clips",
        }
        payload["methods"][BEST_DISTANCE_ONLY] = {
            **CALIBRATED_OPTIONS,
            "feature_set": "distance_only",
            "sensor_model": f"as {BEST} in the same fold",
            "threshold": "chosen on training clips",
        }
    return payload
