"""Speed of the closed loop (simulator + ego sensors + mapper + planner), as a ratio to the mapper alone.

    PYTHONPATH=src python benchmarks/bench_driving.py [--repeats 10]

One closed-loop trial with a pedestrian, driven by the ``people_as_sensors`` policy (the online
mapper, filtered, every tracked car a sensor, and the speed planner). The baseline is the mapper
alone over the very frames that trial produced, timed in the same run. Printed: closed-loop
steps per second (goal >= 1,000), mapper-alone frames per second, and their ratio, by wall clock
and by the process's CPU time (on a shared machine the wall clock includes other processes'
turns), best of ``repeats``; then where the fastest repeat's CPU time went: the simulator
(its own step, sensors and tracker), the mapper's frame, the mapper, the planner.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np
from threadpoolctl import threadpool_limits

from pasmap.experiments.driving.policies import MapPolicy, frame_from_sensors, mapper_config_for
from pasmap.imputation import ImputationConfig, PeopleAsSensors
from pasmap.online import OcclusionMapper
from pasmap.pipeline import MappingConfig, map_episode
from pasmap.planning import PlannerConfig
from pasmap.sim import StudyConfig, simulate_study
from pasmap.sim.closed_loop import simulate_closed_loop, trial_setups


class _Recording(MapPolicy):
    """The policy, keeping every frame it mapped (for the baseline) and the CPU time of its parts.

    The same steps as :meth:`MapPolicy.acceleration` (frame, mapper, planner), timed apart.
    """

    def reset(self) -> None:
        super().reset()
        self.frames = []
        self.cpu_s = {"frame": 0.0, "mapper": 0.0, "planner": 0.0}

    def acceleration(self, sensors, truth):  # type: ignore[no-untyped-def]
        c0 = time.process_time()
        frame = frame_from_sensors(sensors)
        c1 = time.process_time()
        estimate = self.mapper.update(frame)
        c2 = time.process_time()
        boxes = [(v.x_m, v.y_m, v.heading_rad, v.length_m, v.width_m) for v in sensors.vehicles]
        seen = [(p.x_m, p.y_m) for p in sensors.pedestrians]
        plan = self.planner.plan(estimate, sensors.speed_mps, sensors.cruise_speed_mps, boxes, seen)
        c3 = time.process_time()
        self.frames.append(frame)
        for part, seconds in zip(self.cpu_s, (c1 - c0, c2 - c1, c3 - c2), strict=True):
            self.cpu_s[part] += seconds
        return plan.accel_mps2


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=10)
    args = parser.parse_args()
    study = StudyConfig(n_trials=20, max_duration_s=20.0)
    mapping = MappingConfig()
    episodes = simulate_study(study, seed=3)
    frames = [map_episode(e, mapping) for e in episodes[:8]]
    x = np.concatenate([f.features[f.valid_step] for f in frames])
    y = np.concatenate([f.truth[f.valid_step] & ~f.vehicle_cells[f.valid_step] for f in frames])
    model = PeopleAsSensors(ImputationConfig(n_actions=10, fuse_cells="hidden", hidden_prior="base_rate")).fit(x, y)
    setup = next(s for s in trial_setups(study, 3)[8:] if s.behaviour == "cross")
    mapper_config = mapper_config_for(mapping)
    planner = PlannerConfig(hidden_rule="map", risk_threshold=0.2)
    with threadpool_limits(limits=1):
        best = {"loop_wall": np.inf, "loop_cpu": np.inf, "map_wall": np.inf, "map_cpu": np.inf}
        parts: dict[str, float] = {}
        for _ in range(args.repeats):
            policy = _Recording(model, mapper_config, planner)
            wall, cpu = time.perf_counter(), time.process_time()
            trial = simulate_closed_loop(study, setup, policy)
            best["loop_wall"] = min(best["loop_wall"], time.perf_counter() - wall)
            loop_cpu = time.process_time() - cpu
            if loop_cpu < best["loop_cpu"]:
                best["loop_cpu"] = loop_cpu
                parts = {"simulator": loop_cpu - sum(policy.cpu_s.values()), **policy.cpu_s}
            mapper = OcclusionMapper(model, mapper_config)
            wall, cpu = time.perf_counter(), time.process_time()
            for frame in policy.frames:
                mapper.update(frame)
            best["map_wall"] = min(best["map_wall"], time.perf_counter() - wall)
            best["map_cpu"] = min(best["map_cpu"], time.process_time() - cpu)
    steps = trial.time_s.size - 1  # the last step ends the trial without a policy call
    load = ", ".join(f"{x:.2f}" for x in os.getloadavg())
    print(
        f"trial {trial.episode_id} ({trial.behaviour}): {steps} closed-loop steps, best of {args.repeats}; load {load}"
    )
    for clock in ("wall", "cpu"):
        loop_rate, map_rate = steps / best[f"loop_{clock}"], steps / best[f"map_{clock}"]
        print(
            f"{clock:4s}: closed loop {loop_rate:7.0f} steps/s (goal >= 1,000) | mapper alone {map_rate:7.0f} "
            f"frames/s | closed loop / mapper alone time {map_rate / loop_rate:.2f}x"
        )
    print(
        "cpu per closed-loop step (fastest repeat): "
        + ", ".join(f"{k} {1e6 * v / steps:.0f} us" for k, v in parts.items())
    )


if __name__ == "__main__":
    main()
