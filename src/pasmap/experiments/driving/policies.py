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

from pasmap.errors import PasmapError
from pasmap.experiments.driving.config import MAP_POLICIES, PHANTOM_TAU, DrivingConfig
from pasmap.imputation import PeopleAsSensors
from pasmap.online import MapEstimate, MapperConfig, OcclusionMapper, SensorFrame, TrackedAgent
from pasmap.pipeline import MappingConfig
from pasmap.planning import PlannerConfig, SpeedPlan, SpeedPlanner
from pasmap.sim.closed_loop import EgoPolicy, EgoSensors, GroundTruth
from pasmap.trajectory import AgentKind

__all__ = [
    "MapPolicy",
    "OraclePolicy",
    "frame_from_sensors",
    "make_policy",
    "mapper_config_for",
    "policy_settings",
]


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


def mapper_config_for(mapping: MappingConfig) -> MapperConfig:
    """The online mapper: filtered, log-odds sum, every tracked car a sensor (its defaults)."""
    return MapperConfig(
        lidar=mapping.lidar,
        inverse_sensor_model=mapping.inverse_sensor_model,
        driver_grid=mapping.grid,
        window=mapping.window,
    )


def make_policy(
    policy: str,
    tau: float | None,
    models: dict[str, PeopleAsSensors],
    mapper: MapperConfig,
    planner: PlannerConfig,
    record: bool = False,
) -> EgoPolicy:
    """The ego policy ``policy`` at risk threshold ``tau`` (None for the policies without one)."""
    if policy == "oracle":
        return OraclePolicy(planner, record=record)
    if policy == "ignore_occlusions":
        return MapPolicy(models["people_as_sensors"], mapper, replace(planner, hidden_rule="free"), record=record)
    if policy == "phantom":
        return MapPolicy(
            models["people_as_sensors"],
            mapper,
            replace(planner, hidden_rule="phantom", risk_threshold=PHANTOM_TAU),
            record=record,
        )
    if policy in MAP_POLICIES:
        if tau is None:
            raise PasmapError(f"policy {policy} needs a risk threshold")
        return MapPolicy(models[policy], mapper, replace(planner, hidden_rule="map", risk_threshold=tau), record=record)
    raise PasmapError(f"unknown policy {policy!r}")


def policy_settings(config: DrivingConfig, best_is_people_as_sensors: bool) -> list[tuple[str, float | None]]:
    """Every (policy, tau) that drives each closed-loop trial (``best`` is not rerun when it is ``people_as_sensors``)."""
    settings: list[tuple[str, float | None]] = [("oracle", None), ("ignore_occlusions", None), ("phantom", PHANTOM_TAU)]
    for policy in MAP_POLICIES:
        if policy == "best" and best_is_people_as_sensors:
            continue
        settings += [(policy, tau) for tau in config.taus]
    return settings
