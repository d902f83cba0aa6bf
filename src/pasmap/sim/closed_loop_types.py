"""What a closed-loop ego policy is given and what a closed-loop trial records.

The protocol of :mod:`pasmap.sim.closed_loop`: :class:`EgoSensors` (the ego's own measurements),
:class:`GroundTruth` (for the oracle only), the :class:`EgoPolicy` that turns them into an
acceleration, the trial's :class:`ClosedLoopConfig` and its record, :class:`ClosedLoopTrial`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from pasmap.lidar import Lidar
from pasmap.tracking import TrackerConfig
from pasmap.trajectory import Crosswalk

__all__ = [
    "ClosedLoopConfig",
    "ClosedLoopTrial",
    "DetectedPedestrian",
    "EgoPolicy",
    "EgoSensors",
    "GroundTruth",
    "TrackedVehicle",
]


@dataclass(frozen=True)
class TrackedVehicle:
    """One other car as the ego's tracker reports it (world frame; noise included).

    Attributes
    ----------
    track_id : str
    x_m, y_m, heading_rad : float
        Filtered position [m] and heading [rad].
    length_m, width_m : float
        Footprint [m].
    speed_mps, accel_mps2 : float
        Filtered speed [m/s] and acceleration along the direction of travel [m/s^2].
    speed_sigma_mps : float
        Standard deviation of the speed estimate [m/s] (the online mapper reads a car as a
        sensor only once it has settled).
    """

    track_id: str
    x_m: float
    y_m: float
    heading_rad: float
    length_m: float
    width_m: float
    speed_mps: float
    accel_mps2: float
    speed_sigma_mps: float = math.inf


@dataclass(frozen=True)
class DetectedPedestrian:
    """A pedestrian the ego's lidar sees: its measured centre (position noise included) and radius [m]."""

    track_id: str
    x_m: float
    y_m: float
    radius_m: float


@dataclass(frozen=True)
class EgoSensors:
    """What the ego has at one step: its own state, a lidar sweep and its tracker's cars.

    Attributes
    ----------
    time_s : float
    x_m, y_m, heading_rad : float
        Ego (and lidar) pose [m, m, rad]; the ego drives along +x.
    speed_mps : float
        Ego speed [m/s] (its own odometry).
    cruise_speed_mps : float
        The speed the ego is set to cruise at [m/s] (the open-loop ego's constant speed).
    ranges_m : ndarray of shape (n_beams,)
        Range per beam [m], beam ``k`` at ``heading - pi + k 2 pi / n_beams``; ``inf`` = no return.
    vehicles : tuple of TrackedVehicle
        The tracker's other cars (none at a car's first sighting: a track needs two measurements).
    pedestrians : tuple of DetectedPedestrian
        Pedestrians the lidar sees this step (some beam ends on them).
    crosswalk : Crosswalk
        Map context: the crossing ahead.
    """

    time_s: float
    x_m: float
    y_m: float
    heading_rad: float
    speed_mps: float
    cruise_speed_mps: float
    ranges_m: NDArray[np.float64]
    vehicles: tuple[TrackedVehicle, ...]
    pedestrians: tuple[DetectedPedestrian, ...]
    crosswalk: Crosswalk


@dataclass(frozen=True)
class GroundTruth:
    """The true world at one step (for the oracle policy and for scoring only).

    Attributes
    ----------
    pedestrian_xy_m : (float, float) or None
        The pedestrian's centre, None when no pedestrian is present.
    pedestrian_radius_m : float
    vehicle_boxes_m : tuple of (x_min, x_max, y_min, y_max)
        The other cars' true footprints (axis-aligned: every car heads along +x).
    """

    pedestrian_xy_m: tuple[float, float] | None
    pedestrian_radius_m: float
    vehicle_boxes_m: tuple[tuple[float, float, float, float], ...]


class EgoPolicy(Protocol):
    """The ego's driver: sensors in, an acceleration out.

    ``reset`` is called once before a trial's first step; ``acceleration`` once per step, in
    time order. Only an oracle may read ``truth``.
    """

    def reset(self) -> None:
        """Forget everything from a previous trial."""

    def acceleration(self, sensors: EgoSensors, truth: GroundTruth) -> float:
        """Commanded acceleration [m/s^2] from this step to the next."""
        ...


@dataclass(frozen=True)
class ClosedLoopConfig:
    """Settings of a closed-loop trial (on top of the study's :class:`StudyConfig`).

    The timeout is the study's ``max_duration_s``: a trial whose ego has not passed the crosswalk
    by then ends there (the drivers' plans are drawn for that long).

    Attributes
    ----------
    max_accel_mps2 : float
        Bound on the ego's commanded acceleration [m/s^2].
    max_brake_mps2 : float
        Bound on the ego's braking (dry-pavement emergency braking, about 7-8 m/s^2) [m/s^2].
    actuation_delay_s : float
        The ego's system latency: a command takes effect this much later [s] (0.5 s, the upper
        end of the 0.2-0.5 s automated systems take from a perception change to braking,
        docs/human_factors.md; the planner's reaction time assumes the same).
    lidar : Lidar
        The ego's lidar.
    tracker : TrackerConfig
        How the ego's tracker perceives the other cars.
    """

    max_accel_mps2: float = 2.5
    max_brake_mps2: float = 8.0
    actuation_delay_s: float = 0.5
    lidar: Lidar = field(default_factory=Lidar)
    tracker: TrackerConfig = field(default_factory=TrackerConfig)

    def __post_init__(self) -> None:
        for name in ("max_accel_mps2", "max_brake_mps2"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ValueError(f"ClosedLoopConfig.{name} must be a positive number, got {value!r}")
        if not (isinstance(self.actuation_delay_s, int | float) and 0.0 <= self.actuation_delay_s <= 2.0):
            raise ValueError(f"ClosedLoopConfig.actuation_delay_s must lie in [0, 2] s, got {self.actuation_delay_s!r}")
        if self.max_brake_mps2 > 10.0:
            raise ValueError(f"ClosedLoopConfig.max_brake_mps2 must be <= 10 m/s^2, got {self.max_brake_mps2}")


@dataclass(frozen=True)
class ClosedLoopTrial:
    """One closed-loop trial, step by step (``n`` steps at the study's time step).

    Attributes
    ----------
    episode_id, group, behaviour : str
        Trial id (as the open-loop trial's), subject group, pedestrian behaviour.
    time_s : ndarray of shape (n,)
    ego_x_m, ego_speed_mps, ego_accel_mps2 : ndarray of shape (n,)
        Ego centre x [m], speed [m/s] and the acceleration applied from each step [m/s^2].
    ego_y_m, ego_length_m, ego_width_m : float
    desired_speed_mps : float
        The ego's cruising speed (the open-loop ego's constant speed).
    pedestrian_xy_m : ndarray of shape (n, 2)
        Pedestrian centre (its start point before it appears).
    pedestrian_present : ndarray of shape (n,), bool
    pedestrian_radius_m : float
    car_x_m : dict of str to ndarray of shape (n,)
        Centre x of every other car; ``car_y_m`` their (constant) y.
    car_y_m : dict of str to float
    passed_time_s : float
        When the ego's rear passed the crosswalk's far edge (NaN: not by the timeout) [s].
    crosswalk_near_x_m, crosswalk_far_x_m : float
    scene_json : str
        The trial's street (:meth:`SceneConfig.to_json`).
    """

    episode_id: str
    group: str
    behaviour: str
    time_s: NDArray[np.float64]
    ego_x_m: NDArray[np.float64]
    ego_speed_mps: NDArray[np.float64]
    ego_accel_mps2: NDArray[np.float64]
    ego_y_m: float
    ego_length_m: float
    ego_width_m: float
    desired_speed_mps: float
    pedestrian_xy_m: NDArray[np.float64]
    pedestrian_present: NDArray[np.bool_]
    pedestrian_radius_m: float
    car_x_m: dict[str, NDArray[np.float64]]
    car_y_m: dict[str, float]
    passed_time_s: float
    crosswalk_near_x_m: float
    crosswalk_far_x_m: float
    scene_json: str
