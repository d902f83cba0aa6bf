"""``pasmap.scratch``: the scratch folders a process made, listed until removed, removable at once."""

from __future__ import annotations

import os
from pathlib import Path

from pasmap import scratch


def test_folders_are_listed_until_removed(tmp_path: Path) -> None:
    a = scratch.make_folder("pasmap-a-", tmp_path)
    b = scratch.make_folder("pasmap-b-", tmp_path)
    (Path(a) / "x.bin").write_bytes(b"1")
    assert os.path.isdir(a) and {a, b} <= set(scratch.held())
    assert a in scratch.held("pasmap-a-") and b not in scratch.held("pasmap-a-")
    scratch.remove(a)
    assert not os.path.exists(a) and a not in scratch.held()
    scratch.remove(a)  # already gone: nothing happens
    scratch.remove(b)
    assert list(tmp_path.iterdir()) == []


def test_remove_all_takes_only_its_prefix_when_given_one(tmp_path: Path) -> None:
    rows = [scratch.make_folder("pasmap-rows-", tmp_path) for _ in range(2)]
    other = scratch.make_folder("pasmap-other-", tmp_path)
    scratch.remove_all("pasmap-rows-")
    assert not any(os.path.exists(f) for f in rows) and os.path.isdir(other)
    scratch.remove_all()
    assert not os.path.exists(other) and list(tmp_path.iterdir()) == []
    assert not set(rows + [other]) & set(scratch.held())


def test_a_scratch_folder_block_removes_its_folder_even_on_an_error(tmp_path: Path) -> None:
    try:
        with scratch.scratch_folder("pasmap-block-", tmp_path) as folder:
            (folder / "y").write_text("y")
            assert str(folder) in scratch.held()
            raise RuntimeError("stop")
    except RuntimeError:
        pass
    assert not folder.exists() and str(folder) not in scratch.held()
