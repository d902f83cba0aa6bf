"""The ego policies of the driving study: a mapper and the speed planner wired to the simulator.

Every policy drives through the same :class:`pasmap.planning.SpeedPlanner`; they differ only in
where a pedestrian may be:

- ``oracle``: the true pedestrian (the only policy that reads :class:`pasmap.sim.closed_loop.GroundTruth`);
- ``ignore_occlusions``: the lidar's returns, hidden cells free;
- ``phantom``: the standard grid, hidden cells at 0.5 (the literature's worst-case baseline);
- ``map_prior``, ``people_as_sensors``, ``best``: the online mapper's fused map with a fitted model
  (distance only; all features; the sensor model chosen on validation).

The map policies see :class:`pasmap.sim.closed_loop.EgoSensors` only, turned into the
:class:`pasmap.online.SensorFrame` an on-board mapper takes (ranges, pose, tracked cars).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from pasmap.imputation import PeopleAsSensors
from pasmap.online import MapEstimate, MapperConfig, OcclusionMapper, SensorFrame, TrackedAgent
from pasmap.planning import PlannerConfig, SpeedPlan, SpeedPlanner
from pasmap.sim.closed_loop import EgoSensors, GroundTruth
from pasmap.trajectory import AgentKind

__all__ = ["MapPolicy", "OraclePolicy", "frame_from_sensors"]


def frame_from_sensors(sensors: EgoSensors) -> SensorFrame:
    """The mapper's frame for one step of the ego's sensors (tracked cars with speed, acceleration and its deviation)."""
    agents = tuple(
        TrackedAgent(
            v.track_id,
            AgentKind.VEHICLE,
            v.x_m,
            v.y_m,
            v.heading_rad,
            v.length_m,
            v.width_m,
            v.speed_mps,
            v.accel_mps2,
            v.speed_sigma_mps,
        )
        for v in sensors.vehicles
    )
    return SensorFrame(
        sensors.time_s, sensors.x_m, sensors.y_m, sensors.heading_rad, sensors.ranges_m, agents, sensors.crosswalk
    )


@dataclass
class StepRecord:
    """What a policy decided at one step (for replays): the plan, and the map estimate if any."""

    plan: SpeedPlan
    estimate: MapEstimate | None
    sources_xy_m: np.ndarray


class MapPolicy:
    """Mapper + planner: the ego's own sensors in, an acceleration out.

    Parameters
    ----------
    model : PeopleAsSensors
        The fitted model of the mapper (unused by the ``free`` and ``phantom`` rules, which keep
        only the standard grid: the mapper then runs without drivers).
    mapper_config : MapperConfig
    planner_config : PlannerConfig
    record : bool
        Keep every step's :class:`StepRecord` in ``records`` (replays).
    """

    def __init__(
        self, model: PeopleAsSensors, mapper_config: MapperConfig, planner_config: PlannerConfig, record: bool = False
    ) -> None:
        if planner_config.hidden_rule != "map":
            mapper_config = replace(mapper_config, max_drivers=0)
        self.mapper = OcclusionMapper(model, mapper_config)
        self.planner = SpeedPlanner(planner_config)
        self.record = record
        self.records: list[StepRecord] = []

    def reset(self) -> None:
        """Forget the map, the tracks and the records."""
        self.mapper.reset()
        self.records = []

    def acceleration(self, sensors: EgoSensors, truth: GroundTruth) -> float:
        """Map the frame, plan on the estimate; ``truth`` is never read."""
        estimate = self.mapper.update(frame_from_sensors(sensors))
        boxes = [(v.x_m, v.y_m, v.heading_rad, v.length_m, v.width_m) for v in sensors.vehicles]
        seen = [(p.x_m, p.y_m) for p in sensors.pedestrians]
        plan = self.planner.plan(estimate, sensors.speed_mps, sensors.cruise_speed_mps, boxes, seen)
        if self.record:
            from pasmap.planning.risk import risk_sources_from_estimate

            cfg = self.planner.config
            sources = risk_sources_from_estimate(
                estimate, cfg.hidden_rule, cfg.risk_threshold, boxes, cfg.vehicle_margin_m
            )
            self.records.append(StepRecord(plan, estimate, np.concatenate([sources, np.reshape(seen, (-1, 2))])))
        return plan.accel_mps2


class OraclePolicy:
    """The planner on the truth: the pedestrian where it really is (nothing hidden).

    Parameters
    ----------
    planner_config : PlannerConfig
    record : bool
    """

    def __init__(self, planner_config: PlannerConfig, record: bool = False) -> None:
        self.planner = SpeedPlanner(planner_config)
        self.record = record
        self.records: list[StepRecord] = []

    def reset(self) -> None:
        """Forget the records."""
        self.records = []

    def acceleration(self, sensors: EgoSensors, truth: GroundTruth) -> float:
        """Plan on the true pedestrian, hidden or not."""
        if truth.pedestrian_xy_m is None:
            sources = np.zeros((0, 2))
        else:
            sources = np.array([truth.pedestrian_xy_m], dtype=float)
        plan = self.planner.plan_sources(
            sources, 0.0, (sensors.x_m, sensors.y_m, sensors.heading_rad), sensors.speed_mps, sensors.cruise_speed_mps
        )
        if self.record:
            self.records.append(StepRecord(plan, None, sources))
        return plan.accel_mps2
