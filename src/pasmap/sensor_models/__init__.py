"""Driver sensor models p(action | map): the per-cell empirical table (Case 1) and more."""

from pasmap.sensor_models.base import CellSensorModel
from pasmap.sensor_models.empirical import EmpiricalCellModel

__all__ = ["CellSensorModel", "EmpiricalCellModel"]
