"""Speed checks of Case 1, printed as ratios against plain references measured in the same run.

    python benchmarks/bench_occupancy.py [--full]

1. Batch image similarity vs a per-pair metric built on scipy's ``distance_transform_cdt``
   (taxicab), on 20 x 30 maps (goal: >= 10x per pair). Also printed: the bit-packed batch
   against the full separable distance transform it replaced (still used for maps wider than
   64 cells on both sides).
2. Standard grid + fusion for one frame vs a per-beam Python ray-stepping loop on the same scene
   (goal: >= 30x).
3. The whole per-frame update (standard grid, features, fusion) on the default scene
   (goal: >= 2,000 frames per second; the sensor runs at 30 Hz).
4. With --full: the 1,440-trial ``pasmap reproduce occupancy`` wall time (goal: < 5 minutes).

Absolute times depend on what else the machine runs, so the load average is printed first; the
ratios are measured in the same run and move much less.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time

import numpy as np
from scipy.ndimage import distance_transform_cdt

from pasmap.actionlets import WindowSpec, acceleration_mps2, window_features
from pasmap.grid import GridGeometry
from pasmap.imputation import ImputationConfig, PeopleAsSensors
from pasmap.lidar import CellState, InverseSensorModel, scan_cell_states
from pasmap.metrics import _image_similarity_batch_transform, image_similarity_batch
from pasmap.pipeline import MappingConfig, driver_grid, map_episode
from pasmap.raycast import ray_step_reference, segments_from_rectangles
from pasmap.sim import StudyConfig, simulate_study


def _best_of(func, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        func()
        best = min(best, time.perf_counter() - start)
    return best


def psi_scipy_pair(a: np.ndarray, b: np.ndarray) -> float:
    """The plain reference: one pair at a time, scipy taxicab distance transforms."""
    rows, cols = a.shape
    total = 0.0
    for value in (False, True):
        in_a, in_b = a == value, b == value
        na, nb = in_a.sum(), in_b.sum()
        if na == 0 and nb == 0:
            continue
        if na == 0 or nb == 0:
            total += 2 * (rows + cols)
            continue
        to_b = distance_transform_cdt(~in_b, metric="taxicab")
        to_a = distance_transform_cdt(~in_a, metric="taxicab")
        total += to_b[in_a].mean() + to_a[in_b].mean()
    return total


def bench_metric() -> float:
    rng = np.random.default_rng(0)
    n = 2000
    a = rng.random((n, 20, 30)) < 0.05
    b = rng.random((n, 20, 30)) < 0.05
    batch = _best_of(lambda: image_similarity_batch(a, b), 3) / n
    m = 200
    ref = _best_of(lambda: [psi_scipy_pair(a[i], b[i]) for i in range(m)], 3) / m
    check = np.array([psi_scipy_pair(a[i], b[i]) for i in range(50)])
    np.testing.assert_allclose(image_similarity_batch(a[:50], b[:50]), check, rtol=1e-12)
    transform = _best_of(lambda: _image_similarity_batch_transform(a, b, None), 3) / n
    np.testing.assert_array_equal(_image_similarity_batch_transform(a, b, None), image_similarity_batch(a, b))
    ratio = ref / batch
    print(
        f"metric: batch {batch * 1e6:.1f} us/pair, scipy per pair {ref * 1e6:.1f} us/pair -> {ratio:.1f}x (goal >= 10x); "
        f"bit-packed vs full distance transform batch ({transform * 1e6:.1f} us/pair): {transform / batch:.1f}x"
    )
    return ratio


def _scene():
    episodes = simulate_study(StudyConfig(n_trials=10), seed=1)
    episode = next(e for e in episodes if e.pedestrians)
    step = int(np.flatnonzero(episode.pedestrians[0].present)[0]) + 10
    return episode, step


def bench_frame() -> tuple[float, float]:
    episode, step = _scene()
    config = MappingConfig()
    frames = map_episode(episode, config)
    model = PeopleAsSensors(ImputationConfig(n_actions=10)).fit(
        frames.features[frames.valid_step], frames.truth[frames.valid_step]
    )
    ism = InverseSensorModel()
    driver, ego = episode.observed, episode.ego
    geometry = driver_grid(config.grid, driver.length_m)
    pose = (float(driver.xy_m[step, 0]), float(driver.xy_m[step, 1]), float(driver.heading_rad[step]))
    rects = [r.corners_xy_m() for r in episode.static_obstacles] + [driver.footprint(step).corners_xy_m()]
    segs = segments_from_rectangles(np.array(rects))
    ped = episode.pedestrians[0]
    discs = np.array([[ped.xy_m[step, 0], ped.xy_m[step, 1], ped.width_m / 2]])
    lidar = config.lidar
    window = WindowSpec()
    history = slice(max(0, step - 20), step + 1)
    t_hist = episode.time_s[history]
    v_hist = driver.speed_mps[history]

    def update():
        states = scan_cell_states(ego.xy_m[step], geometry, pose, segs, discs, lidar)
        dist = episode.crosswalk.signed_distance_m(driver.xy_m[step], driver.heading_rad[step])
        feats, _ = window_features(
            t_hist, np.full(t_hist.size, dist), v_hist, acceleration_mps2(t_hist, v_hist), window
        )
        return model.posterior(feats[-1:], states[None], ism)

    def reference():
        ranges, hit = ray_step_reference(
            ego.xy_m[step],
            lidar.angles_rad(),
            lidar.max_range_m,
            np.array(rects),
            discs,
            step_m=geometry.resolution_m / 4,
        )
        states = _reference_states(ego.xy_m[step], ranges, hit, lidar, geometry, pose)
        return model.posterior(frames.features[step : step + 1], states[None], ism)

    fast = _best_of(update, 200)
    slow = _best_of(reference, 2)
    ratio = slow / fast
    print(
        f"frame: vectorised update {fast * 1e6:.0f} us ({1 / fast:.0f} frames/s, goal >= 2000), "
        f"per-beam stepping loop {slow * 1e3:.0f} ms -> {ratio:.0f}x (goal >= 30x)"
    )
    return ratio, 1 / fast


def _reference_states(origin, ranges, hit, lidar, geometry: GridGeometry, pose) -> np.ndarray:
    """Plain per-beam marking: step along each beam, free until its end, occupied at a hit."""
    from pasmap.geometry import body_from_world_points

    states = np.full(geometry.shape, CellState.UNKNOWN, dtype=np.int8)
    for angle, r, h in zip(lidar.angles_rad(), ranges, hit, strict=True):
        for dist in np.arange(0.0, r, geometry.resolution_m / 4):
            point = origin + dist * np.array([np.cos(angle), np.sin(angle)])
            ij, inside = geometry.ij_from_xy(body_from_world_points(point, *pose))
            if inside and states[ij[0], ij[1]] == CellState.UNKNOWN:
                states[ij[0], ij[1]] = CellState.FREE
        if h:
            end = origin + r * np.array([np.cos(angle), np.sin(angle)])
            ij, inside = geometry.ij_from_xy(body_from_world_points(end, *pose))
            if inside:
                states[ij[0], ij[1]] = CellState.OCCUPIED
    return states


def bench_full() -> float:
    with tempfile.TemporaryDirectory() as out:
        start = time.perf_counter()
        subprocess.run(
            [sys.executable, "-m", "pasmap", "reproduce", "occupancy", "--out", out, "--no-progress"],
            check=True,
            stdout=subprocess.DEVNULL,
        )
        wall = time.perf_counter() - start
    print(f"full reproduce occupancy (1,440 trials): {wall:.0f} s = {wall / 300:.2f} of the 5-minute budget")
    return wall


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--full", action="store_true", help="also time the full 1,440-trial run")
    args = parser.parse_args()
    load = ", ".join(f"{v:.2f}" for v in os.getloadavg())
    print(f"machine: {os.cpu_count()} CPUs, load average (1, 5, 15 min) {load}")
    metric_ratio = bench_metric()
    frame_ratio, fps = bench_frame()
    ok = metric_ratio >= 10 and frame_ratio >= 30 and fps >= 2000
    if args.full:
        ok &= bench_full() < 300
    print("all goals met" if ok else "SOME GOALS MISSED")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
