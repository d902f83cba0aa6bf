"""Scratch folders under ``TMPDIR``: made, listed and removed in one place.

A run keeps some of its work in files (the training maps' rows, each trial's records, the object
a process pool's tasks share). Each owner removes its folder when it is done with it, by a
``with`` block or a finalizer. An exit that runs neither (an interrupted command ends with
:func:`os._exit`) calls :func:`remove_all` first: every folder made here and not removed yet
goes, whoever made it.
"""

from __future__ import annotations

import contextlib
import shutil
import tempfile
import threading
from collections.abc import Iterator
from pathlib import Path

__all__ = ["held", "make_folder", "remove", "remove_all", "scratch_folder"]

#: Folders this process made and has not removed yet.
_HELD: set[str] = set()
_LOCK = threading.Lock()


def make_folder(prefix: str, directory: str | Path | None = None) -> str:
    """A new empty folder (``tempfile.mkdtemp``), listed until :func:`remove` removes it."""
    folder = tempfile.mkdtemp(prefix=prefix, dir=directory)
    with _LOCK:
        _HELD.add(folder)
    return folder


def remove(folder: str) -> None:
    """Remove ``folder`` and what it holds (nothing happens for one already gone)."""
    shutil.rmtree(folder, ignore_errors=True)
    with _LOCK:
        _HELD.discard(folder)


def held(prefix: str = "") -> list[str]:
    """The folders made here and not removed yet whose name starts with ``prefix``."""
    with _LOCK:
        return sorted(f for f in _HELD if Path(f).name.startswith(prefix))


def remove_all(prefix: str = "") -> None:
    """Remove every folder of :func:`held` (``prefix``): for an exit that runs no finalizer,
    after which nothing reads them."""
    for folder in held(prefix):
        remove(folder)


@contextlib.contextmanager
def scratch_folder(prefix: str, directory: str | Path | None = None) -> Iterator[Path]:
    """A folder for the body of a ``with`` block (as ``tempfile.TemporaryDirectory``), listed while it exists."""
    folder = make_folder(prefix, directory)
    try:
        yield Path(folder)
    finally:
        remove(folder)
