"""Rows kept in a file read back as the array they were written from, whatever the rows asked
for; pickled by value or, for processes on this machine, by path; the folder goes with the last
reader; packed maps over such rows behave as packed maps in memory."""

from __future__ import annotations

import gc
import os
import pickle

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pasmap.experiments.transport import load_shared, write_shared
from pasmap.packed import PackedCellStates, PackedMasks
from pasmap.row_file import MAX_GAP_ROWS, RowFile, RowFileWriter, by_reference


def _written(array: np.ndarray, cuts: list[int], tmp_path=None) -> RowFile:
    writer = RowFileWriter(array.shape[1], directory=tmp_path)
    for start, stop in zip([0, *cuts], [*cuts, array.shape[0]], strict=True):
        writer.append(array[start:stop])
    return writer.finish()


_slices = st.builds(
    slice,
    st.none() | st.integers(-60, 60),
    st.none() | st.integers(-60, 60),
    st.none() | st.integers(-7, 7).filter(lambda s: s != 0),
)


@settings(max_examples=60, deadline=None)
@given(
    n=st.integers(0, 50),
    width=st.integers(1, 9),
    cuts=st.lists(st.integers(0, 50), max_size=4),
    outer=_slices,
    inner=_slices,
    seed=st.integers(0, 2**16),
)
def test_every_way_of_asking_for_rows_gives_the_rows_numpy_gives(n, width, cuts, outer, inner, seed):
    rng = np.random.default_rng(seed)
    array = rng.integers(0, 256, size=(n, width), dtype=np.uint8)
    rows = _written(array, sorted(c for c in cuts if c <= n))
    assert rows.shape == array.shape and len(rows) == n and rows.dtype == np.uint8 and rows.ndim == 2
    np.testing.assert_array_equal(np.asarray(rows), array)
    view, expected = rows[outer][inner], array[outer][inner]  # slices of slices stay unread views
    assert isinstance(view, RowFile) and view.shape == expected.shape
    np.testing.assert_array_equal(np.asarray(view), expected)
    if len(expected):
        index = rng.integers(-len(expected), len(expected), size=rng.integers(0, 3 * len(expected) + 1))
        np.testing.assert_array_equal(view[index], expected[index])  # any order, repeated, negative
        mask = rng.random(len(expected)) < 0.4
        np.testing.assert_array_equal(view[mask], expected[mask])
    np.testing.assert_array_equal(view[np.zeros(0, dtype=np.int64)], expected[:0])


def test_rows_far_apart_and_close_together_are_read_as_numpy_reads_them():
    array = np.arange(400 * 3, dtype=np.uint32).astype(np.uint8).reshape(400, 3)
    rows = _written(array, [100])
    # Just past the gap that is read anyway, and a stride wider than it.
    index = np.array([0, 1, 2, 5, 5 + MAX_GAP_ROWS + 1, 5 + MAX_GAP_ROWS + 3, 399, 398, 0])
    np.testing.assert_array_equal(rows[index], array[index])
    np.testing.assert_array_equal(rows[:: MAX_GAP_ROWS + 5], array[:: MAX_GAP_ROWS + 5])


def test_a_read_leaves_the_files_pages_out_of_the_resident_set():
    """Rows read are copies: no page of the file is left mapped into this process (a 16 MB file
    read whole leaves under 1 MB of it resident)."""
    array = np.random.default_rng(4).integers(0, 256, size=(20_000, 800), dtype=np.uint8)
    rows = _written(array, [])

    def file_pages_kb() -> int:
        with open("/proc/self/smaps") as f:
            text = f.read()
        total, inside = 0, False
        for line in text.splitlines():
            if not line[0].isupper() or ":" not in line.split()[0]:
                inside = rows.path in line
            elif inside and line.startswith("Rss:"):
                total += int(line.split()[1])
        return total

    if not os.path.exists("/proc/self/smaps"):
        pytest.skip("no /proc/self/smaps here to count resident pages")
    np.testing.assert_array_equal(np.asarray(rows), array)
    np.testing.assert_array_equal(rows[np.arange(0, 20_000, 7)], array[::7])
    assert file_pages_kb() < 1024


def test_bad_rows_are_refused_with_what_is_wrong():
    rows = _written(np.zeros((4, 2), dtype=np.uint8), [])
    with pytest.raises(IndexError, match="out of range for 4 rows"):
        rows[np.array([4])]
    with pytest.raises(IndexError, match="mask of shape"):
        rows[np.array([True, False])]
    with pytest.raises(IndexError, match="1-D integer array"):
        rows[np.array([0.5])]
    writer = RowFileWriter(3)
    with pytest.raises(ValueError, match=r"uint8 of shape \(n, 3\)"):
        writer.append(np.zeros((2, 4), dtype=np.uint8))
    with pytest.raises(ValueError, match="positive"):
        RowFileWriter(0)
    writer.finish()
    with pytest.raises(ValueError, match="finished"):
        writer.append(np.zeros((1, 3), dtype=np.uint8))


def test_a_file_gone_under_the_reader_is_named():
    rows = _written(np.ones((3, 2), dtype=np.uint8), [])
    os.remove(rows.path)
    with pytest.raises(OSError, match=rows.path):
        np.asarray(rows)


def test_pickled_rows_carry_their_rows_unless_by_reference():
    array = np.random.default_rng(1).integers(0, 256, size=(30, 4), dtype=np.uint8)
    rows = _written(array, [7])
    by_value = pickle.loads(pickle.dumps(rows[3:20:2]))
    assert isinstance(by_value, np.ndarray)
    np.testing.assert_array_equal(by_value, array[3:20:2])
    with by_reference():
        blob = pickle.dumps(rows[3:20:2])
    assert len(blob) < 300  # the path and the rows' range, not 30 rows
    again = pickle.loads(blob)
    assert isinstance(again, RowFile) and again.path == rows.path
    np.testing.assert_array_equal(np.asarray(again), array[3:20:2])


def test_the_folder_goes_with_the_last_view_and_an_unfinished_writer_leaves_nothing(tmp_path):
    rows = _written(np.ones((5, 2), dtype=np.uint8), [2], tmp_path)
    folder = os.path.dirname(rows.path)
    view = rows[1:3]
    np.asarray(view)  # opened
    del rows
    gc.collect()
    assert os.path.exists(folder)  # a view still reads it
    del view
    gc.collect()
    assert not os.path.exists(folder)
    writer = RowFileWriter(2, directory=tmp_path)
    writer.append(np.ones((1, 2), dtype=np.uint8))
    del writer
    gc.collect()
    assert list(tmp_path.iterdir()) == []


@settings(max_examples=25, deadline=None)
@given(n=st.integers(1, 40), seed=st.integers(0, 2**16))
def test_packed_maps_in_a_file_read_take_and_pickle_as_in_memory(n, seed):
    rng = np.random.default_rng(seed)
    masks = rng.random((n, 5, 7)) < 0.3
    states = rng.integers(0, 3, size=(n, 5, 7)).astype(np.int8)
    packed = PackedMasks.pack(masks)
    in_file = PackedMasks(_written(packed.bits, [n // 2]), (5, 7))
    cell_states = PackedCellStates.pack(states)
    states_in_file = PackedCellStates(
        PackedMasks(_written(cell_states.occupied.bits, []), (5, 7)),
        PackedMasks(_written(cell_states.unknown.bits, []), (5, 7)),
    )
    index = rng.integers(0, n, size=rng.integers(0, 2 * n))
    keep = rng.random(n) < 0.5
    for rows in (slice(None), slice(1, None, 2), index, keep):
        np.testing.assert_array_equal(in_file[rows], masks[rows])
        np.testing.assert_array_equal(states_in_file[rows], states[rows])
        np.testing.assert_array_equal(np.asarray(in_file.take(rows)), masks[rows])
        np.testing.assert_array_equal(in_file.take(rows)[::-1], masks[rows][::-1])
        np.testing.assert_array_equal(np.asarray(states_in_file.take(rows)), states[rows])
    loaded = in_file.take(index).loaded()  # read once into memory: the same maps
    assert isinstance(loaded.bits, np.ndarray)
    np.testing.assert_array_equal(loaded[:], masks[index])
    np.testing.assert_array_equal(states_in_file.take(keep).loaded()[:], states[keep])
    assert packed.loaded() is packed  # already in memory
    taken = in_file.take(keep).take(slice(None, None, -1))
    np.testing.assert_array_equal(pickle.loads(pickle.dumps(taken))[:], masks[keep][::-1])
    with by_reference():
        blob = pickle.dumps((in_file, taken))
    first, second = pickle.loads(blob)
    assert isinstance(first.bits, RowFile) and isinstance(second.bits, RowFile)
    np.testing.assert_array_equal(first[:], masks)
    np.testing.assert_array_equal(second[:], masks[keep][::-1])


def test_shared_with_workers_maps_in_files_travel_as_paths(tmp_path):
    array = np.random.default_rng(2).random((2000, 6, 10)) < 0.5
    in_file = PackedMasks(_written(PackedMasks.pack(array).bits, [500]), (6, 10))
    ref = write_shared({"maps": in_file, "rows": in_file.take(slice(0, 2000, 3))}, tmp_path)
    assert os.path.getsize(ref.path) < 1_000  # not the 16 kB of packed maps
    shared = load_shared(ref)
    np.testing.assert_array_equal(shared["maps"][:], array)
    np.testing.assert_array_equal(shared["rows"][:], array[::3])


def test_remove_folders_removes_what_this_process_still_holds(tmp_path):
    """For an exit that runs no finalizer: every folder of rows still held goes, a writer's and a
    finished file's; a folder its owner already removed is no longer listed."""
    from pasmap import row_file, scratch

    gone = RowFileWriter(3, directory=tmp_path)
    gone_folder = os.path.dirname(gone._path)
    del gone  # its finalizer removes the folder and the listing
    assert not os.path.exists(gone_folder) and gone_folder not in scratch.held()
    writing = RowFileWriter(3, directory=tmp_path)
    writing.append(np.ones((2, 3), dtype=np.uint8))
    finished = RowFileWriter(3, directory=tmp_path)
    finished.append(np.zeros((1, 3), dtype=np.uint8))
    rows = finished.finish()
    folders = [os.path.dirname(writing._path), os.path.dirname(rows.path)]
    assert all(os.path.isdir(f) for f in folders)
    row_file.remove_folders()
    assert not any(os.path.exists(f) for f in folders)
    assert not set(folders) & set(scratch.held())
    assert list(tmp_path.iterdir()) == []
