"""Speed planning on occupancy maps: a MapEstimate in, the ego's acceleration out.

One rule (:class:`SpeedPlanner`): keep a speed from which the ego can stop, at a comfortable
deceleration after a short reaction time, before the first point of its path that a pedestrian
could reach by then, where a pedestrian may stand in any cell whose probability is at least the
risk threshold tau and walks towards the path at up to 2 m/s (the "phantom pedestrian" of
occlusion-aware planning); otherwise follow the Intelligent Driver Model towards the desired
speed. Constants and their sources: :class:`PlannerConfig` and ``docs/driving.md``.
"""

from pasmap.planning.config import HIDDEN_RULES, PlannerConfig
from pasmap.planning.kinematics import (
    idm_free_acceleration_mps2,
    safe_speed_mps,
    stopping_distance_m,
)
from pasmap.planning.risk import risk_sources_from_estimate
from pasmap.planning.speed_planner import SpeedPlan, SpeedPlanner, first_conflict_distance_m

__all__ = [
    "HIDDEN_RULES",
    "PlannerConfig",
    "SpeedPlan",
    "SpeedPlanner",
    "first_conflict_distance_m",
    "idm_free_acceleration_mps2",
    "risk_sources_from_estimate",
    "safe_speed_mps",
    "stopping_distance_m",
]
