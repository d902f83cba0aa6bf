"""Settings of the speed planner (one frozen dataclass; every constant with its source)."""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["HIDDEN_RULES", "PlannerConfig"]

#: What a cell the ego cannot see is worth to the planner: the map's probability ("map"), the
#: standard grid's unknown prior 0.5 ("phantom"), or nothing ("free": occlusions ignored).
HIDDEN_RULES = ("map", "phantom", "free")


@dataclass(frozen=True)
class PlannerConfig:
    """The stopping-distance rule and the IDM it falls back on.

    Attributes
    ----------
    comfort_decel_mps2 : float
        Deceleration the stop must be possible with [m/s^2]: 3.4 m/s^2, AASHTO's design value
        for comfortable braking (docs/human_factors.md: planning uses 2-3.4 m/s^2).
    reaction_time_s : float
        System latency between a perception change and braking [s]: 0.5 s, the upper end of the
        0.2-0.5 s planners commonly assume for an automated ego (docs/human_factors.md).
    max_brake_mps2 : float
        Strongest braking the planner commands [m/s^2]: 8 m/s^2, dry-pavement emergency braking
        (docs/human_factors.md: 6-8 m/s^2).
    pedestrian_speed_mps : float
        How fast a pedestrian in a risk cell may walk towards the path [m/s]: 2 m/s, jogging
        (walking 1.2-1.4 m/s, a hurried crossing 2-3 m/s).
    pedestrian_radius_m : float
        Half the width of a pedestrian [m] (the simulator's 0.3 m disc).
    lateral_margin_m : float
        Clearance kept beside the ego's body [m] (stated assumption).
    stop_margin_m : float
        The ego stops this far before the first point a pedestrian could reach [m] (stated
        assumption).
    risk_threshold : float
        tau: a cell counts as possibly holding a pedestrian when its probability is >= tau.
    hidden_rule : {"map", "phantom", "free"}
        See :data:`HIDDEN_RULES`.
    horizon_m : float
        Only path points this far ahead of the front bumper are checked [m].
    detection_margin_m : float
        How far a detected pedestrian may be from where the tracker puts it [m] (twice the
        tracker's 0.2 m position noise).
    vehicle_margin_m : float
        Cells within a tracked car's footprint grown by this much are the car, not a pedestrian
        [m] (the tracker's 0.2 m position noise, twice, plus a little).
    ego_length_m, ego_width_m : float
        The ego's footprint [m] (the simulator's 4.5 m x 1.8 m car).
    idm_max_accel_mps2 : float
        IDM maximum acceleration [m/s^2] (docs/human_factors.md: 1-2.5 m/s^2 after yielding).
    idm_exponent : float
        IDM acceleration exponent (Treiber, Hennecke, Helbing 2000: 4).
    speed_time_constant_s : float
        How fast the speed is brought down to the rule's limit [s]; at most a quarter of the
        reaction time, so that the approach to a stop point does not overshoot it.
    """

    comfort_decel_mps2: float = 3.4
    reaction_time_s: float = 0.5
    max_brake_mps2: float = 8.0
    pedestrian_speed_mps: float = 2.0
    pedestrian_radius_m: float = 0.3
    lateral_margin_m: float = 0.2
    stop_margin_m: float = 1.0
    risk_threshold: float = 0.5
    hidden_rule: str = "phantom"
    horizon_m: float = 35.0
    detection_margin_m: float = 0.4
    vehicle_margin_m: float = 0.5
    ego_length_m: float = 4.5
    ego_width_m: float = 1.8
    idm_max_accel_mps2: float = 1.5
    idm_exponent: float = 4.0
    speed_time_constant_s: float = 0.1

    def __post_init__(self) -> None:
        for name in (
            "comfort_decel_mps2",
            "reaction_time_s",
            "max_brake_mps2",
            "pedestrian_speed_mps",
            "horizon_m",
            "ego_length_m",
            "ego_width_m",
            "idm_max_accel_mps2",
            "idm_exponent",
            "speed_time_constant_s",
        ):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ValueError(f"PlannerConfig.{name} must be a positive number, got {value!r}")
        for name in (
            "pedestrian_radius_m",
            "lateral_margin_m",
            "stop_margin_m",
            "detection_margin_m",
            "vehicle_margin_m",
        ):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0):
                raise ValueError(f"PlannerConfig.{name} must be a number >= 0, got {value!r}")
        if self.comfort_decel_mps2 > self.max_brake_mps2:
            raise ValueError("PlannerConfig: comfort_decel_mps2 must not exceed max_brake_mps2")
        if not 0.0 < self.risk_threshold <= 1.0:
            raise ValueError(f"PlannerConfig.risk_threshold must lie in (0, 1], got {self.risk_threshold!r}")
        if self.hidden_rule not in HIDDEN_RULES:
            raise ValueError(f"PlannerConfig.hidden_rule must be one of {HIDDEN_RULES}, got {self.hidden_rule!r}")
        if self.speed_time_constant_s > self.reaction_time_s / 4:
            raise ValueError("PlannerConfig.speed_time_constant_s must be at most reaction_time_s / 4")
