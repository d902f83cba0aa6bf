"""Named model recipes: the occupancy-grid variants and the sensor-model families.

A study names what it fits (``"people_as_sensors_calibrated"``, ``"gmm"``) and this module turns
the name into estimator options, so the simulator studies, the real-data study, the online
mapper and ``pasmap fit`` fit the very same models under the same names.
"""

from __future__ import annotations

from dataclasses import dataclass

from pasmap.errors import PasmapError
from pasmap.imputation import ImputationConfig

__all__ = ["FAMILIES", "PAPER", "VARIANTS", "ModelSpec", "estimator_config", "target_of"]

#: Imputation variants scored besides the paper's recipe (name -> options).
VARIANTS: dict[str, dict[str, str]] = {
    "people_as_sensors": {"fuse_cells": "all", "hidden_prior": "unknown"},
    "people_as_sensors_hidden_only": {"fuse_cells": "hidden", "hidden_prior": "unknown"},
    "people_as_sensors_calibrated": {"fuse_cells": "hidden", "hidden_prior": "base_rate"},
    # Ablations: actionlets from the distance to the crosswalk alone (where the car is, not how
    # it moves). What these reach is map knowledge; what the full model adds is the driver.
    "people_as_sensors_distance_only": {"fuse_cells": "all", "hidden_prior": "unknown", "feature_set": "distance_only"},
    "people_as_sensors_calibrated_distance_only": {
        "fuse_cells": "hidden",
        "hidden_prior": "base_rate",
        "feature_set": "distance_only",
    },
    # The pedestrian layer: the same calibrated model fitted on where pedestrians are (static
    # obstacles removed from the truth), so that its posterior over pedestrian cells is about
    # pedestrians, not about a facade that may or may not stand there in this trial's street.
    "pedestrian_layer_calibrated": {"fuse_cells": "hidden", "hidden_prior": "base_rate", "target": "pedestrians"},
    "pedestrian_layer_calibrated_distance_only": {
        "fuse_cells": "hidden",
        "hidden_prior": "base_rate",
        "feature_set": "distance_only",
        "target": "pedestrians",
    },
}

#: Families compared; ``distance_only`` is the reference, ``kmeans_paper`` the paper's recipe.
FAMILIES = ("distance_only", "kmeans", "gmm", "mlp", "approach", "approach_mlp")
PAPER = "kmeans_paper"


@dataclass(frozen=True)
class ModelSpec:
    """One point of the grid: a family, its history [s], its k (0 when it has none) and a seed."""

    family: str
    history_s: float
    k: int
    seed: int

    @property
    def name(self) -> str:
        """A readable key, e.g. ``gmm_h1.0_k20_s0``."""
        return f"{self.family}_h{self.history_s:g}_k{self.k}_s{self.seed}"


def estimator_config(spec: ModelSpec) -> ImputationConfig:
    """The estimator options of a grid point (calibrated; the paper's recipe for ``kmeans_paper``)."""
    if spec.family == PAPER:
        return ImputationConfig(n_actions=spec.k, random_state=spec.seed)
    calibrated = {"fuse_cells": "hidden", "hidden_prior": "base_rate", "random_state": spec.seed}
    if spec.family == "distance_only":
        return ImputationConfig(n_actions=spec.k, feature_set="distance_only", **calibrated)  # type: ignore[arg-type]
    if spec.family == "kmeans":
        return ImputationConfig(n_actions=spec.k, **calibrated)  # type: ignore[arg-type]
    if spec.family == "gmm":
        return ImputationConfig(n_actions=spec.k, sensor_model="gmm", **calibrated)  # type: ignore[arg-type]
    if spec.family == "mlp":
        return ImputationConfig(sensor_model="mlp", **calibrated)  # type: ignore[arg-type]
    if spec.family == "approach":
        return ImputationConfig(n_actions=spec.k, feature_set="approach", **calibrated)  # type: ignore[arg-type]
    if spec.family == "approach_mlp":
        return ImputationConfig(sensor_model="mlp", feature_set="approach", **calibrated)  # type: ignore[arg-type]
    raise PasmapError(f"unknown sensor-model family {spec.family!r}")


def target_of(variant: str) -> str:
    """What variant ``variant`` learns: ``"pedestrians"`` (the pedestrian layer) or ``"occupancy"``."""
    return str(VARIANTS[variant].get("target", "occupancy"))
