"""Parameters of ``pasmap reproduce online``: the configuration and the mapper variants compared."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from pasmap.errors import PasmapError
from pasmap.pipeline import MappingConfig
from pasmap.variants import VARIANTS

__all__ = ["MAX_CARS", "METHODS", "REFERENCE", "OnlineExperimentConfig"]

#: Online mapper variants compared (name -> MapperConfig options); the first is the reference.
METHODS: dict[str, dict[str, Any]] = {
    "one_shot_one_driver": {"mode": "one_shot", "max_drivers": 1},
    "filtered_one_driver": {"mode": "filtered", "max_drivers": 1},
    "one_shot_all_drivers": {"mode": "one_shot"},
    "filtered_all_drivers": {"mode": "filtered"},
    "filtered_all_drivers_dempster_shafer": {"mode": "filtered", "fusion": "dempster_shafer"},
}
#: The reference method of the paired differences.
REFERENCE = "one_shot_one_driver"
#: Most extra cars of one kind (queued ahead, left lane) a scene takes (:class:`pasmap.sim.TrafficConfig`).
MAX_CARS = 5


@dataclass(frozen=True)
class OnlineExperimentConfig:
    """Every parameter of ``pasmap reproduce online`` (written to ``config.json``).

    Attributes
    ----------
    n_trials : int
        Simulated trials (split by trial within each subject).
    seed : int
    train_fraction, validation_fraction : float
        Shares of trials that fit the model and fix the warning thresholds; the rest are tests.
    variant : str
        Imputation options (a name of :data:`pasmap.variants.VARIANTS`).
    n_actions : int
        Actionlets k.
    lead_cars, left_lane_cars : int
        Extra human-driven cars per trial (a queue ahead of the observed car, cars in the left
        lane), when the simulator offers traffic; 0 and 0 gives the paper's one-driver scenes.
    mapping : MappingConfig
        Grid, lidar, tracker, feature window (the batch pipeline's; truth comes from it).
    n_boot : int
        Bootstrap resamples.
    """

    n_trials: int = 150
    seed: int = 0
    train_fraction: float = 0.3
    validation_fraction: float = 0.2
    variant: str = "people_as_sensors_calibrated"
    n_actions: int = 10
    lead_cars: int = 1
    left_lane_cars: int = 1
    mapping: MappingConfig = field(default_factory=MappingConfig)
    n_boot: int = 1000

    def __post_init__(self) -> None:
        if self.n_trials < 10:
            raise PasmapError(f"--trials must be at least 10, got {self.n_trials}")
        if not (
            0 < self.train_fraction < 1
            and 0 < self.validation_fraction < 1
            and self.train_fraction + self.validation_fraction < 1
        ):
            raise PasmapError("train and validation fractions must lie in (0, 1) and leave test trials")
        for option, value in (("--lead-cars", self.lead_cars), ("--left-lane-cars", self.left_lane_cars)):
            if not 0 <= value <= MAX_CARS:
                raise PasmapError(f"{option} must lie in [0, {MAX_CARS}], got {value}")
        if self.variant not in VARIANTS:
            raise PasmapError(f"unknown variant {self.variant!r}; one of {sorted(VARIANTS)}")
