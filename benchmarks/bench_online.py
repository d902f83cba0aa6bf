"""Speed of the online mapper, printed as rates and as ratios measured in the same run.

    PYTHONPATH=src python benchmarks/bench_online.py [--repeats 5]

On the default world grid (80 m x 80 m, 1 m cells) and the default 1,440-beam lidar:

1. the standard grid alone (``max_drivers=0``): the baseline of the ratios;
2. the fused update with one observed driver (goal: >= 2,000 frames per second);
3. the fused update with five observed drivers (goal: >= 500 frames per second), log-odds sum and
   Dempster-Shafer;
4. ratios fused / standard grid alone (goal: <= 3x with one driver).

Rates are best-of-``repeats`` passes over the same frames, by wall clock and by the process's
CPU time (on a shared machine the wall clock includes time other processes held the core).
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np
from threadpoolctl import threadpool_limits

from pasmap.imputation import ImputationConfig, PeopleAsSensors
from pasmap.online import MapperConfig, OcclusionMapper, frames_from_episode
from pasmap.pipeline import MappingConfig, map_episode
from pasmap.sim import StudyConfig, simulate_study
from pasmap.trajectory import Episode


def _with_cars(episode: Episode, n_extra: int) -> Episode:
    """``n_extra`` more cars copying the observed car's motion, beside and ahead of it."""
    offsets = [(6.0, 3.5), (-4.0, 3.5), (14.0, 0.0), (16.0, 3.5), (24.0, 0.0)]
    cars = [
        dataclasses.replace(episode.observed, agent_id=f"bench{k}", xy_m=episode.observed.xy_m + np.array(offsets[k]))
        for k in range(n_extra)
    ]
    return dataclasses.replace(episode, others=(*episode.others, *cars))


def _rate(model, config, frames, repeats):  # type: ignore[no-untyped-def]
    best_wall, best_cpu, drivers = float("inf"), float("inf"), 0
    for _ in range(repeats):
        mapper = OcclusionMapper(model, config)
        wall, cpu = time.perf_counter(), time.process_time()
        for frame in frames:
            estimate = mapper.update(frame)
        best_wall = min(best_wall, time.perf_counter() - wall)
        best_cpu = min(best_cpu, time.process_time() - cpu)
        drivers = len(estimate.drivers)
    return len(frames) / best_wall, len(frames) / best_cpu, drivers


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    episodes = simulate_study(StudyConfig(n_trials=6), seed=3)
    mapping = MappingConfig()
    fitted = [map_episode(e, mapping) for e in episodes[:5]]
    x = np.concatenate([f.features[f.valid_step] for f in fitted])
    y = np.concatenate([f.truth[f.valid_step] for f in fitted])
    model = PeopleAsSensors(ImputationConfig(n_actions=10, fuse_cells="hidden", hidden_prior="base_rate")).fit(x, y)
    one = list(frames_from_episode(episodes[5], mapping.lidar, tracker=mapping.tracker))
    five = list(frames_from_episode(_with_cars(episodes[5], 4), mapping.lidar, tracker=mapping.tracker))
    # Only the frames with full feature windows (every car a sensor), after 0.6 s.
    one, five = one[18:], five[18:]
    base = MapperConfig()
    rows = [
        ("standard grid alone", dataclasses.replace(base, max_drivers=0), one),
        ("1 driver, filtered, log-odds sum", base, one),
        ("1 driver, one shot", dataclasses.replace(base, mode="one_shot"), one),
        ("5 drivers, standard grid alone", dataclasses.replace(base, max_drivers=0), five),
        ("5 drivers, filtered, log-odds sum", base, five),
        ("5 drivers, filtered, Dempster-Shafer", dataclasses.replace(base, fusion="dempster_shafer"), five),
    ]
    results = {}
    with threadpool_limits(limits=1):
        for name, config, frames in rows:
            results[name] = _rate(model, config, frames, args.repeats)
            wall, cpu, drivers = results[name]
            print(
                f"{name:40s} {wall:7.0f} frames/s wall  {cpu:7.0f} frames/s CPU  ({drivers} drivers, {len(frames)} frames)"
            )
    for fused, alone in (
        ("1 driver, filtered, log-odds sum", "standard grid alone"),
        ("5 drivers, filtered, log-odds sum", "5 drivers, standard grid alone"),
        ("5 drivers, filtered, Dempster-Shafer", "5 drivers, standard grid alone"),
    ):
        print(
            f"cost ratio {fused} / standard grid alone: {results[alone][0] / results[fused][0]:.2f}x wall, "
            f"{results[alone][1] / results[fused][1]:.2f}x CPU"
        )


if __name__ == "__main__":
    main()
