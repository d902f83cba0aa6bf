"""The Dask sweep engine: a LocalCluster with two workers returns exactly the serial results."""

from __future__ import annotations

import numpy as np
import pytest

from pasmap.evaluation.driver_evidence import dense_histogram
from pasmap.experiments import sensor_models as sm
from pasmap.experiments.sweep import SYNCHRONOUS, run_tasks
from pasmap.pipeline import MappingConfig
from pasmap.sim import StudyConfig, simulate_study


@pytest.fixture(scope="module")
def shared():
    episodes = simulate_study(StudyConfig(n_trials=8), seed=3)
    mapping = MappingConfig()
    frames = sm._map_chunk(episodes, mapping)
    return sm._Shared(
        train=[sm._trial_data(f, 6) for f in frames[:5]],
        validation=[sm._trial_data(f, 4) for f in frames[5:]],
        mapping=mapping,
        n_window_samples=10,
        threshold=0.6,
    )


SPECS = [
    sm.ModelSpec("distance_only", 0.5, 2, 0),
    sm.ModelSpec("kmeans", 1.0, 3, 0),
    sm.ModelSpec("gmm", 2.0, 3, 1),
]


def _summary(result: sm.ValidationResult):
    return (
        result.spec,
        [t.frame_score["m"].tolist() for t in result.trials],
        [dense_histogram(t.cell_histograms["m"]).tolist() for t in result.trials],
        result.reliability.tolist(),
        result.psi_mean,
    )


def test_local_cluster_with_two_workers_equals_serial(shared):
    distributed = pytest.importorskip("distributed")
    serial = run_tasks(sm._validate, SPECS, shared, scheduler=SYNCHRONOUS, progress=False)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        remote = run_tasks(sm._validate, SPECS, shared, scheduler=cluster.scheduler_address, progress=False)
    assert [_summary(r) for r in remote] == [_summary(r) for r in serial]


def test_results_come_back_in_task_order_and_are_deterministic(shared):
    once = run_tasks(sm._validate, SPECS[::-1], shared, scheduler=SYNCHRONOUS, progress=False)
    again = run_tasks(sm._validate, SPECS[::-1], shared, scheduler=SYNCHRONOUS, progress=False)
    assert [r.spec for r in once] == SPECS[::-1]
    assert [_summary(r) for r in once] == [_summary(r) for r in again]


def test_history_changes_the_features_but_not_the_scored_steps(shared):
    trial = shared.train[0]
    short = sm._features(trial, 0.5, 10)
    long = sm._features(trial, 3.0, 10)
    assert short.shape == long.shape
    np.testing.assert_array_equal(short[:, 0], long[:, 0])  # same distance column
    assert not np.array_equal(short[:, 1:], long[:, 1:])


def test_grid_covers_model_history_k_and_seed():
    config = sm.SensorModelsConfig(histories_s=(0.5, 1.0), kmeans_k=(2, 5), gmm_k=(3,), model_seeds=(0, 1))
    grid = config.grid()
    assert {s.family for s in grid} == {"distance_only", "kmeans", "gmm", "mlp", "approach", "approach_mlp"}
    assert len(grid) == 2 * (2 + 2 * (2 + 1 + 1 + 2 + 1))
    assert len({s.name for s in grid}) == len(grid)
