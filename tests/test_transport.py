"""Handing ``shared`` to local workers through one memory-mapped file: the same object comes back,
a worker's writes stay its own, and the worker processes are kept between engine calls."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from pasmap.experiments import engine
from pasmap.experiments.engine import run_tasks
from pasmap.experiments.transport import load_shared, write_shared


def _example() -> dict[str, object]:
    rng = np.random.default_rng(5)
    stacked = rng.integers(0, 3, size=(40, 6, 7)).astype(np.int8)
    return {
        "features": rng.normal(size=(40, 5)),
        "rows": stacked[10:25],  # a view of consecutive rows (contiguous)
        "strided": stacked[::3, :, 1],  # not contiguous: pickled in band
        "mask": rng.random((9, 4)) < 0.5,
        "empty": np.zeros((0, 3)),
        "name": "subject_3",
        "nested": [(1, 2.5), {"k": np.arange(4, dtype=np.int64)}],
    }


def _assert_same(a: object, b: object) -> None:
    if isinstance(a, np.ndarray):
        assert isinstance(b, np.ndarray) and a.dtype == b.dtype and a.shape == b.shape
        assert a.tobytes() == b.tobytes()
    elif isinstance(a, dict):
        assert isinstance(b, dict) and a.keys() == b.keys()
        for key in a:
            _assert_same(a[key], b[key])
    elif isinstance(a, list | tuple):
        assert type(a) is type(b) and len(a) == len(b)
        for x, y in zip(a, b, strict=True):
            _assert_same(x, y)
    else:
        assert a == b


def test_round_trip_gives_back_the_same_arrays_and_objects(tmp_path: Path) -> None:
    original = _example()
    ref = write_shared(original, tmp_path)
    assert Path(ref.path).parent == tmp_path
    _assert_same(original, load_shared(ref))
    # buffers start on aligned offsets, after the pickle
    assert all(offset % 64 == 0 and offset >= ref.pickle_range[1] for offset, _ in ref.buffer_ranges)
    assert sum(n for _, n in ref.buffer_ranges) >= original["features"].nbytes  # type: ignore[union-attr]


def test_a_write_into_a_loaded_array_changes_neither_the_file_nor_another_load(tmp_path: Path) -> None:
    ref = write_shared(_example(), tmp_path)
    on_disk = Path(ref.path).read_bytes()
    first, second = load_shared(ref), load_shared(ref)
    first["features"][:] = 0.0
    first["rows"][0, 0, 0] = 99
    _assert_same(_example(), second)
    assert Path(ref.path).read_bytes() == on_disk


def _pid_and_name(task: int, shared: dict[str, object]) -> tuple[int, object, float]:
    return os.getpid(), shared["name"], float(np.sum(shared["features"]))  # type: ignore[arg-type]


def test_workers_are_kept_between_calls_and_read_each_calls_own_shared() -> None:
    tasks = list(range(2 * engine.INLINE_BELOW))
    first = run_tasks(_pid_and_name, tasks, _example(), workers=2, progress=False)
    other = {**_example(), "name": "subject_4", "features": np.ones((3, 5))}
    second = run_tasks(_pid_and_name, tasks, other, workers=2, progress=False)
    assert {name for _, name, _ in first} == {"subject_3"} and {name for _, name, _ in second} == {"subject_4"}
    assert {total for _, _, total in second} == {15.0}
    pids = {pid for pid, _, _ in first}
    assert os.getpid() not in pids
    assert {pid for pid, _, _ in second} <= pids  # the same processes, not new ones
    engine.shutdown_local_pools()
    third = run_tasks(_pid_and_name, tasks, other, workers=2, progress=False)
    assert not {pid for pid, _, _ in third} & pids  # started anew after a shutdown
