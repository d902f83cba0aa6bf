"""Driver sensor models p(behaviour | map): the per-cell empirical table (Case 1) and more."""

from pasmap.sensor_models.base import BehaviourSensorModel, CellSensorModel
from pasmap.sensor_models.empirical import EmpiricalCellModel
from pasmap.sensor_models.gmm import GaussianActionletModel
from pasmap.sensor_models.learned import MLPCellModel

__all__ = ["BehaviourSensorModel", "CellSensorModel", "EmpiricalCellModel", "GaussianActionletModel", "MLPCellModel"]
