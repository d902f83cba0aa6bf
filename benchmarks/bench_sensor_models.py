"""Fit and per-frame predict time of every driver sensor model, as ratios to k-means in the same run.

    python benchmarks/bench_sensor_models.py [--trials N]

Simulates and maps ``N`` trials (default 60), fits each model on every 3rd valid step of 80% of
them (one thread, as the sweep runs its tasks) and times ``PeopleAsSensors.posterior`` one frame
at a time (the online case) and in one batch on the rest. Prints seconds and the ratio to the
paper's k-means model (k = 10, 0.5 s).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from threadpoolctl import threadpool_limits

from pasmap.imputation import ImputationConfig, PeopleAsSensors
from pasmap.pipeline import MappingConfig, map_episode
from pasmap.sim import StudyConfig, simulate_study

MODELS = {
    "kmeans k=10": ImputationConfig(n_actions=10, fuse_cells="hidden", hidden_prior="base_rate"),
    "kmeans k=100": ImputationConfig(n_actions=100, fuse_cells="hidden", hidden_prior="base_rate"),
    "gmm k=10": ImputationConfig(n_actions=10, sensor_model="gmm", fuse_cells="hidden", hidden_prior="base_rate"),
    "gmm k=100": ImputationConfig(n_actions=100, sensor_model="gmm", fuse_cells="hidden", hidden_prior="base_rate"),
    "mlp": ImputationConfig(sensor_model="mlp", fuse_cells="hidden", hidden_prior="base_rate"),
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=60)
    args = parser.parse_args()
    mapping = MappingConfig()
    frames = [map_episode(e, mapping) for e in simulate_study(StudyConfig(n_trials=args.trials), seed=11)]
    n_train = int(0.8 * len(frames))

    def stack(fs, stride):
        steps = [np.flatnonzero(f.valid_step)[::stride] for f in fs]
        return (
            np.concatenate([f.features[s] for f, s in zip(fs, steps, strict=True)]),
            np.concatenate([f.truth[s] for f, s in zip(fs, steps, strict=True)]),
            np.concatenate([f.cell_states[s] for f, s in zip(fs, steps, strict=True)]),
        )

    x, y, states = stack(frames[:n_train], 3)
    tx, _, tstates = stack(frames[n_train:], 1)
    isd = mapping.inverse_sensor_model
    rows = []
    with threadpool_limits(limits=1):
        for name, config in MODELS.items():
            start = time.perf_counter()
            model = PeopleAsSensors(config).fit(x, y, cell_states=states)
            fit_s = time.perf_counter() - start
            start = time.perf_counter()
            model.posterior(tx, tstates, isd)
            batch_s = (time.perf_counter() - start) / tx.shape[0]
            n_single = min(300, tx.shape[0])
            start = time.perf_counter()
            for i in range(n_single):
                model.posterior(tx[i : i + 1], tstates[i : i + 1], isd)
            single_s = (time.perf_counter() - start) / n_single
            rows.append((name, fit_s, batch_s, single_s))
    ref = rows[0]
    print(f"{x.shape[0]} training frames, {tx.shape[0]} predicted frames, one thread")
    print(
        f"{'model':14s} {'fit [s]':>9s} {'x k-means':>9s} {'batch [ms/frame]':>17s} {'x':>6s} "
        f"{'single [ms/frame]':>18s} {'x':>6s}"
    )
    for name, fit_s, batch_s, single_s in rows:
        print(
            f"{name:14s} {fit_s:9.2f} {fit_s / ref[1]:9.1f} {batch_s * 1e3:17.3f} {batch_s / ref[2]:6.1f} "
            f"{single_s * 1e3:18.3f} {single_s / ref[3]:6.1f}"
        )


if __name__ == "__main__":
    main()
