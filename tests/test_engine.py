"""The task engine: local processes and a Dask cluster return exactly the serial results, in task order."""

from __future__ import annotations

import weakref
from typing import Any

import numpy as np
import pytest

from pasmap.evaluation.driver_evidence import dense_histogram
from pasmap.experiments import engine
from pasmap.experiments.engine import SYNCHRONOUS, run_tasks
from pasmap.experiments.sensor_models import config as sm_config
from pasmap.experiments.sensor_models import fitting, trials
from pasmap.pipeline import MappingConfig
from pasmap.sim import StudyConfig, simulate_study
from pasmap.variants import ModelSpec


@pytest.fixture(scope="module")
def shared():
    episodes = simulate_study(StudyConfig(n_trials=8), seed=3)
    mapping = MappingConfig()
    frames = trials.map_chunk(episodes, mapping)
    return fitting.SweepShared(
        train=[trials.trial_data(f, 6) for f in frames[:5]],
        validation=[trials.trial_data(f, 4) for f in frames[5:]],
        mapping=mapping,
        n_window_samples=10,
        threshold=0.6,
    )


SPECS = [
    ModelSpec("distance_only", 0.5, 2, 0),
    ModelSpec("kmeans", 1.0, 3, 0),
    ModelSpec("gmm", 2.0, 3, 1),
    ModelSpec("kmeans", 0.5, 2, 1),
]


def _power(task: int, shared: dict[str, int]) -> tuple[int, int]:
    """A cheap task whose result names its input, so that order and sharing are visible."""
    return task, task ** shared["exponent"]


def _summary(result: fitting.ValidationResult):
    return (
        result.spec,
        [t.frame_score["m"].tolist() for t in result.trials],
        [dense_histogram(t.cell_histograms["m"]).tolist() for t in result.trials],
        result.reliability.tolist(),
        result.psi_mean,
    )


def test_local_cluster_with_two_workers_equals_serial(shared):
    distributed = pytest.importorskip("distributed")
    serial = run_tasks(fitting.validate, SPECS, shared, scheduler=SYNCHRONOUS, progress=False)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        remote = run_tasks(fitting.validate, SPECS, shared, scheduler=cluster.scheduler_address, progress=False)
    assert [_summary(r) for r in remote] == [_summary(r) for r in serial]


def test_local_processes_equal_serial(shared):
    assert len(SPECS) >= engine.INLINE_BELOW  # so the process pool, not the inline loop, runs them
    serial = run_tasks(fitting.validate, SPECS, shared, scheduler=SYNCHRONOUS, progress=False)
    local = run_tasks(fitting.validate, SPECS, shared, workers=2, progress=False)
    assert [_summary(r) for r in local] == [_summary(r) for r in serial]


def test_iter_tasks_yields_in_task_order_on_every_engine():
    distributed = pytest.importorskip("distributed")
    tasks = list(range(9, -1, -1))
    expected = [(t, t**3) for t in tasks]
    shared = {"exponent": 3}
    assert list(engine.iter_tasks(_power, tasks, shared, scheduler=SYNCHRONOUS, progress=False)) == expected
    assert list(engine.iter_tasks(_power, tasks, shared, workers=2, progress=False)) == expected
    assert list(engine.iter_tasks(_power, tasks, shared, workers=1, progress=False)) == expected
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        remote = engine.iter_tasks(_power, tasks, shared, scheduler=cluster.scheduler_address, progress=False)
        assert list(remote) == expected


def _array(task: int, shared: dict[str, int]) -> np.ndarray:
    return np.full(shared["size"], task, dtype=np.int64)


def test_local_results_are_let_go_once_handed_over():
    """A caller that reduces results as they come holds no more than it keeps: the engine keeps
    no reference to a result it has yielded (each chunk of the occupancy scoring carries
    megabytes of histograms, which would pile up over the run)."""
    tasks = list(range(2 * engine.INLINE_BELOW))
    gone = []
    previous = None
    for result in engine.iter_tasks(_array, tasks, {"size": 1000}, workers=2, progress=False):
        if previous is not None:
            gone.append(previous() is None)
        previous = weakref.ref(result)
        del result
    assert gone == [True] * (len(tasks) - 1)


def test_workers_below_one_is_refused():
    with pytest.raises(ValueError, match="workers must be at least 1"):
        run_tasks(_power, [1], {"exponent": 2}, workers=0, progress=False)


def test_results_come_back_in_task_order_and_are_deterministic(shared):
    once = run_tasks(fitting.validate, SPECS[::-1], shared, scheduler=SYNCHRONOUS, progress=False)
    again = run_tasks(fitting.validate, SPECS[::-1], shared, scheduler=SYNCHRONOUS, progress=False)
    assert [r.spec for r in once] == SPECS[::-1]
    assert [_summary(r) for r in once] == [_summary(r) for r in again]


def test_history_changes_the_features_but_not_the_scored_steps(shared):
    trial = shared.train[0]
    short = trials.features(trial, 0.5, 10)
    long = trials.features(trial, 3.0, 10)
    assert short.shape == long.shape
    np.testing.assert_array_equal(short[:, 0], long[:, 0])  # same distance column
    assert not np.array_equal(short[:, 1:], long[:, 1:])


def test_grid_covers_model_history_k_and_seed():
    config = sm_config.SensorModelsConfig(histories_s=(0.5, 1.0), kmeans_k=(2, 5), gmm_k=(3,), model_seeds=(0, 1))
    grid = config.grid()
    assert {s.family for s in grid} == {"distance_only", "kmeans", "gmm", "mlp", "approach", "approach_mlp"}
    assert len(grid) == 2 * (2 + 2 * (2 + 1 + 1 + 2 + 1))
    assert len({s.name for s in grid}) == len(grid)


def _pool_threads() -> dict[str, int]:
    """Threads of each BLAS/OpenMP library loaded here (k-means' OpenMP and NumPy's BLAS loaded first)."""
    import sklearn.cluster  # noqa: F401  (loads OpenMP)
    from threadpoolctl import threadpool_info

    return {pool["internal_api"]: pool["num_threads"] for pool in threadpool_info()}


def _blas_threads(task: int, shared: None) -> dict[str, int]:
    return _pool_threads()


def test_tasks_run_single_threaded_unless_asked_for_the_libraries_own_pools(monkeypatch):
    # A Dask cluster started earlier in this process leaves these set for the processes it spawns.
    for name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        monkeypatch.delenv(name, raising=False)
    default = _pool_threads()
    tasks = list(range(engine.INLINE_BELOW))
    for kwargs in ({"scheduler": SYNCHRONOUS}, {"workers": 2}, {"workers": 1}):
        limited = run_tasks(_blas_threads, tasks, None, progress=False, **kwargs)
        assert all(set(t.values()) == {1} for t in limited), (kwargs, limited)
        own = run_tasks(_blas_threads, tasks, None, progress=False, threads=None, **kwargs)
        for seen in own:
            common = set(seen) & set(default)
            assert common and all(seen[api] == default[api] for api in common), (kwargs, seen, default)


def _rows_sum(task: int, shared: dict[str, Any]) -> int:
    """The count of set cells in maps ``task::4`` of the shared stack (read wherever it lives)."""
    return int(shared["maps"][task::4].sum())


def test_maps_in_files_reach_every_engine_and_count_alike():
    """Packed maps kept in a file travel by path to local workers and by value to a Dask cluster:
    each engine reads the same maps."""
    distributed = pytest.importorskip("distributed")
    from pasmap.packed import PackedMasks
    from pasmap.row_file import RowFileWriter

    maps = np.random.default_rng(8).random((300, 6, 5)) < 0.3
    writer = RowFileWriter(PackedMasks.pack(maps).bits.shape[1])
    writer.append(PackedMasks.pack(maps).bits)
    shared = {"maps": PackedMasks(writer.finish(), (6, 5))}
    tasks = [0, 1, 2, 3, 0]
    expected = [int(maps[t::4].sum()) for t in tasks]
    assert run_tasks(_rows_sum, tasks, shared, workers=2, progress=False) == expected
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        assert run_tasks(_rows_sum, tasks, shared, scheduler=cluster.scheduler_address, progress=False) == expected


def test_a_worker_gives_back_its_kept_blocks_when_another_call_reaches_it(monkeypatch, tmp_path):
    """Blocks a worker kept for one engine call's tasks leave its heap when the tasks of the next
    call arrive (another step of a run), not between tasks of one call (which reuse them)."""
    from pasmap.experiments import transport

    releases: list[str | None] = []
    monkeypatch.setattr(engine, "release_freed_memory", lambda: releases.append(engine._WORKER_SHARED["path"]))
    monkeypatch.setattr(engine, "keep_freed_memory", lambda: True)
    monkeypatch.setattr(engine, "_WORKER_SHARED", {"path": None, "shared": None, "set_up": False})
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    first = transport.write_shared({"exponent": 2}, tmp_path / "a")
    second = transport.write_shared({"exponent": 3}, tmp_path / "b")
    results = [engine._in_worker((_power, task, 1, ref)) for task, ref in [(2, first), (3, first), (2, second)]]
    assert results == [(2, 4), (3, 9), (2, 8)]
    assert releases == [None, first.path]  # once per call, before the call's object is loaded


def _progress_lock_kind(task: int, shared: None) -> str:
    import tqdm
    from tqdm.std import TqdmDefaultWriteLock

    with tqdm.tqdm(range(1), disable=True):  # as a task's disabled bar does
        pass
    return "multiprocessing" if isinstance(tqdm.tqdm.get_lock(), TqdmDefaultWriteLock) else "threads"


def test_a_local_workers_progress_bars_make_no_semaphore():
    """tqdm's default lock is a named semaphore; a worker terminated by Ctrl-C would leave it for
    the resource tracker to warn about (``tests/test_cli_interrupt.py``): workers get a thread lock."""
    assert set(run_tasks(_progress_lock_kind, list(range(engine.INLINE_BELOW)), None, workers=2, progress=False)) == {
        "threads"
    }
