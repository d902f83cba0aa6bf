"""Ray casting the standard grid in blocks of several sizes, measured in one run.

Usage::

    python benchmarks/bench_lidar_blocks.py [--trials 30] [--repeat 3] [--sizes 1000000 400000 100000]

Simulates ``--trials`` trials of the full occupancy study (every 48th of its 1,440, seed 0),
records the arguments of each :func:`pasmap.lidar.scan_cell_states_batch` call that
:func:`pasmap.pipeline.map_episode` makes for them, then casts those calls again with
``_BATCH_ELEMENTS`` (the bound on scans x beams x obstacles per block) set to each size in turn.
The first size is the baseline. Rounds are interleaved, so a busy machine slows every size alike.
The C allocator keeps freed blocks for reuse first, as the ``pasmap`` command and its workers do
(:func:`pasmap.allocator.keep_freed_memory`); ``--default-allocator`` leaves glibc's defaults.

Printed: the median CPU seconds of each size, its ratio to the baseline, and whether the cell
codes equal the baseline's (they must: the block size changes the time, never the codes).
"""

from __future__ import annotations

import argparse
import statistics
import time
from typing import Any

import numpy as np

import pasmap.lidar as lidar
import pasmap.pipeline as pipeline
from pasmap.allocator import keep_freed_memory
from pasmap.experiments.fit_occupancy import study_config
from pasmap.pipeline import MappingConfig, map_episode
from pasmap.sim.simulate import simulate_trials


def _recorded_calls(n_trials: int) -> list[tuple[tuple[Any, ...], dict[str, Any]]]:
    study, _ = study_config(1440)
    step = max(1, 1440 // n_trials)
    episodes = simulate_trials(study, 0, list(range(0, 1440, step))[:n_trials])
    calls: list[tuple[tuple[Any, ...], dict[str, Any]]] = []
    cast = lidar.scan_cell_states_batch

    def recording(*args: Any, **kwargs: Any) -> Any:
        calls.append((args, kwargs))
        return cast(*args, **kwargs)

    pipeline.scan_cell_states_batch = recording  # type: ignore[assignment]
    try:
        mapping = MappingConfig()
        for episode in episodes:
            map_episode(episode, mapping)
    finally:
        pipeline.scan_cell_states_batch = cast  # type: ignore[assignment]
    return calls


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=30)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--sizes", type=int, nargs="+", default=[1_000_000, 400_000, 100_000])
    parser.add_argument("--default-allocator", action="store_true", help="leave glibc's malloc defaults")
    args = parser.parse_args()
    if not args.default_allocator:
        keep_freed_memory()
    calls = _recorded_calls(args.trials)
    scans = sum(np.asarray(a[0]).reshape(-1, 2).shape[0] for a, _ in calls)
    print(f"{len(calls)} trials, {scans} scans; default block: {lidar._BATCH_ELEMENTS:,} elements")
    kept = lidar._BATCH_ELEMENTS
    seconds: dict[int, list[float]] = {size: [] for size in args.sizes}
    codes: dict[int, list[Any]] = {}
    try:
        for _ in range(args.repeat):
            for size in args.sizes:
                lidar._BATCH_ELEMENTS = size
                start = time.process_time()
                out = [lidar.scan_cell_states_batch(*a, **k) for a, k in calls]
                seconds[size].append(time.process_time() - start)
                codes.setdefault(size, out)
    finally:
        lidar._BATCH_ELEMENTS = kept
    base = statistics.median(seconds[args.sizes[0]])
    print(f"{'block (elements)':>17} {'median CPU s':>13} {'ratio':>6}  codes")
    for size in args.sizes:
        median = statistics.median(seconds[size])
        same = all(np.array_equal(x, y) for x, y in zip(codes[size], codes[args.sizes[0]], strict=True))
        print(f"{size:>17,} {median:>13.3f} {median / base:>6.2f}  {'equal' if same else 'DIFFER'}")


if __name__ == "__main__":
    main()
