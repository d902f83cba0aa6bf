"""Handing a large object to local worker processes through one memory-mapped file.

What every task of an engine call reads (``shared``: stacked training maps, fitted models) is
pickled once with protocol 5, its array buffers kept out of band and written beside the pickle
into one temporary file. A worker maps the file and unpickles over the mapped buffers, so the
arrays are not copied through a pipe nor held once per worker: the pages are the operating
system's page cache, shared by every process that reads them. The mapping is copy-on-write
(``mmap.ACCESS_COPY``): a worker that writes into an array changes its own pages only.

Maps already kept in a file (:class:`pasmap.row_file.RowFile`) are pickled by reference
(:func:`pasmap.row_file.by_reference`): the worker reads that file, and they are neither copied
into this one nor read by the process that writes it.
"""

from __future__ import annotations

import mmap
import os
import pickle
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pasmap.row_file import by_reference

__all__ = ["SharedFile", "load_shared", "write_shared"]

#: Byte alignment of every buffer in the file (numpy's SIMD loops prefer aligned data).
_ALIGN_BYTES = 64


@dataclass(frozen=True)
class SharedFile:
    """Where an object written by :func:`write_shared` lies: its file and the byte ranges
    ``(offset, length)`` of the pickle and of each out-of-band buffer."""

    path: str
    pickle_range: tuple[int, int]
    buffer_ranges: tuple[tuple[int, int], ...]


def write_shared(obj: Any, directory: Path) -> SharedFile:
    """Pickle ``obj`` into a new file in ``directory``, its buffers out of band and aligned.

    Parameters
    ----------
    obj : object
        Anything picklable; contiguous numpy arrays inside it travel as raw buffers.
    directory : Path
        An existing directory (a temporary one: the caller removes it when the tasks are done).

    Returns
    -------
    SharedFile
        A small, picklable reference for :func:`load_shared`.
    """
    buffers: list[pickle.PickleBuffer] = []
    with by_reference():  # maps in files travel as their paths: the workers are on this machine
        blob = pickle.dumps(obj, protocol=5, buffer_callback=buffers.append)
    fd, path = tempfile.mkstemp(prefix="shared-", suffix=".bin", dir=directory)
    ranges = []
    with os.fdopen(fd, "wb") as f:
        f.write(blob)
        for buffer in buffers:
            raw = buffer.raw()
            offset = f.tell()
            padding = -offset % _ALIGN_BYTES
            f.write(b"\0" * padding)
            ranges.append((offset + padding, raw.nbytes))
            f.write(raw)
    return SharedFile(path, (0, len(blob)), tuple(ranges))


def load_shared(ref: SharedFile) -> Any:
    """The object :func:`write_shared` wrote, its arrays over a copy-on-write map of the file."""
    with open(ref.path, "rb") as f:
        view = memoryview(mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_COPY))
    start, length = ref.pickle_range
    buffers = [view[offset : offset + n] for offset, n in ref.buffer_ranges]
    return pickle.loads(view[start : start + length], buffers=buffers)
