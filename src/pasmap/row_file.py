"""Rows of a 2-D ``uint8`` array kept in a file and read a block of rows at a time.

A stack of packed maps (:mod:`pasmap.packed`) of many trials need not be held in memory: its
rows can be appended to a file as they are made (:class:`RowFileWriter`) and read back with
``pread`` when a reader asks for them (:class:`RowFile`). Only the rows asked for are copied
into memory, and only for as long as the reader keeps them. The file's pages are the operating
system's page cache, which it may write out and drop when memory is short, and which no process
counts as its own (with ``TMPDIR`` on a ``tmpfs`` they are memory again).

A :class:`RowFile` behaves as a read-only ``(N, row_bytes)`` array for what
:class:`pasmap.packed.PackedMasks` needs: ``shape``, ``dtype``, ``ndim``, ``len``, indexing rows
(a slice gives another :class:`RowFile` over the same file, copying nothing; an integer array
or a boolean mask gives the rows as a NumPy array) and ``np.asarray`` (every row).

Pickled, a :class:`RowFile` carries its rows, so that it can go anywhere. Inside
:func:`by_reference` (a process handing objects to worker processes on the same machine, as
:mod:`pasmap.experiments.transport` does) it carries the file's path instead, and the worker
reads the same file. The writer's folder goes when the :class:`RowFile` it made, and every view
of it in this process, is let go; the caller keeps one alive while other processes read it.
"""

from __future__ import annotations

import contextlib
import os
import threading
import weakref
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pasmap import scratch

__all__ = ["RowFile", "RowFileWriter", "by_reference", "remove_folders", "shares_by_reference"]

#: Unwanted rows between two wanted ones that are read anyway (one call rather than two).
MAX_GAP_ROWS = 64

_LOCAL = threading.local()

#: Prefix of the folders of rows (:mod:`pasmap.scratch` lists them until their owner removes them).
FOLDER_PREFIX = "pasmap-rows-"


def remove_folders() -> None:
    """Remove every folder of rows this process made and still has: for an exit that runs no
    finalizer (an interrupted command ends with :func:`os._exit`), after which nothing reads them."""
    scratch.remove_all(FOLDER_PREFIX)


@contextlib.contextmanager
def by_reference() -> Iterator[None]:
    """Within this block (in this thread), a pickled :class:`RowFile` carries its file's path,
    not its rows: for processes on this machine, which can read the file."""
    depth = getattr(_LOCAL, "depth", 0)
    _LOCAL.depth = depth + 1
    try:
        yield
    finally:
        _LOCAL.depth = depth


def shares_by_reference() -> bool:
    """Whether pickling happens inside :func:`by_reference` (in this thread)."""
    return getattr(_LOCAL, "depth", 0) > 0


class _Source:
    """One file of rows, opened at the first read (once per process). The writer's source owns
    its folder: the folder goes with the source."""

    def __init__(self, path: str, row_bytes: int, n_rows: int, folder: str | None = None) -> None:
        self.path = path
        self.row_bytes = row_bytes
        self.n_rows = n_rows
        self._open: dict[str, int] = {}  # the descriptor, once opened (apart: the finalizer keeps it)
        self._lock = threading.Lock()
        self._finalizer = weakref.finalize(self, _release, self._open, folder)

    def descriptor(self) -> int:
        with self._lock:
            if "fd" not in self._open:
                try:
                    self._open["fd"] = os.open(self.path, os.O_RDONLY)
                except OSError as error:
                    raise OSError(f"{self.path}: cannot read the rows kept there: {error.strerror}") from error
            return self._open["fd"]

    def read_into(self, out: NDArray[np.uint8], first_row: int) -> None:
        """Fill ``out`` (C-contiguous, whole rows) with the rows from ``first_row`` on."""
        view = out.data.cast("B")
        offset = first_row * self.row_bytes
        done = 0
        while done < view.nbytes:
            n = os.preadv(self.descriptor(), [view[done:]], offset + done)
            if n <= 0:
                raise OSError(f"{self.path}: {view.nbytes - done} bytes missing at byte {offset + done}")
            done += n

    def __reduce__(self) -> tuple[Any, ...]:
        return (_Source, (self.path, self.row_bytes, self.n_rows))


def _release(opened: dict[str, int], folder: str | None) -> None:
    if "fd" in opened:
        with contextlib.suppress(OSError):
            os.close(opened.pop("fd"))
    if folder is not None:
        scratch.remove(folder)


class RowFile:
    """Rows ``rows`` (a :class:`range`) of a file of ``(n_rows, row_bytes)`` ``uint8`` rows."""

    dtype = np.dtype(np.uint8)
    ndim = 2

    def __init__(self, source: _Source, rows: range | None = None) -> None:
        self._source = source
        self._rows = range(source.n_rows) if rows is None else rows

    @property
    def path(self) -> str:
        """The file the rows are read from."""
        return self._source.path

    @property
    def shape(self) -> tuple[int, int]:
        return (len(self._rows), self._source.row_bytes)

    @property
    def nbytes(self) -> int:
        return len(self._rows) * self._source.row_bytes

    def __len__(self) -> int:
        return len(self._rows)

    def __getitem__(self, rows: Any) -> Any:
        """A slice: the same file's rows, unread (a :class:`RowFile`). An integer array or a
        boolean mask: those rows, read (an ``(n, row_bytes)`` array)."""
        if isinstance(rows, slice):
            return RowFile(self._source, self._rows[rows])
        index = np.asarray(rows)
        if index.dtype == np.bool_:
            if index.shape != (len(self),):
                raise IndexError(f"a mask of shape {index.shape} for {len(self)} rows")
            index = np.flatnonzero(index)
        if index.ndim != 1 or not (index.size == 0 or np.issubdtype(index.dtype, np.integer)):
            raise IndexError(f"rows must be a slice, a 1-D integer array or a mask, got {index.dtype} {index.shape}")
        n = len(self)
        if index.size and (int(index.min()) < -n or int(index.max()) >= n):
            raise IndexError(f"row index out of range for {n} rows")
        index = np.where(index < 0, index + n, index)
        return self._read(self._rows.start + self._rows.step * index.astype(np.int64))

    def __array__(self, dtype: Any = None, copy: bool | None = None) -> NDArray[Any]:
        r = self._rows
        if r.step == 1:
            out = np.empty(self.shape, dtype=np.uint8)
            if len(r):
                self._source.read_into(out, r.start)
        else:
            out = self._read(np.arange(r.start, r.stop, r.step, dtype=np.int64))
        return out if dtype is None else out.astype(dtype)

    def _read(self, wanted: NDArray[np.int64]) -> NDArray[np.uint8]:
        """Rows ``wanted`` (file rows, any order): runs of nearby rows, one read each."""
        out = np.empty((wanted.size, self._source.row_bytes), dtype=np.uint8)
        if wanted.size == 0:
            return out
        ordered = bool(np.all(wanted[1:] > wanted[:-1]))
        rows, back = (wanted, None) if ordered else np.unique(wanted, return_inverse=True)
        got = out if ordered else np.empty((rows.size, self._source.row_bytes), dtype=np.uint8)
        cuts = np.flatnonzero(np.diff(rows) > MAX_GAP_ROWS + 1) + 1
        for start, stop in zip(np.r_[0, cuts], np.r_[cuts, rows.size], strict=True):
            first, last = int(rows[start]), int(rows[stop - 1])
            if last - first + 1 == stop - start:  # consecutive rows: straight into place
                self._source.read_into(got[start:stop], first)
            else:
                span = np.empty((last - first + 1, self._source.row_bytes), dtype=np.uint8)
                self._source.read_into(span, first)
                got[start:stop] = span[rows[start:stop] - first]
        return out if back is None else got[back.ravel()]

    def __reduce__(self) -> tuple[Any, ...]:
        if shares_by_reference():
            return (RowFile, (self._source, self._rows))
        return (np.asarray, (np.asarray(self),))


class RowFileWriter:
    """Appends ``(n, row_bytes)`` ``uint8`` rows to a new file in a new folder under ``directory``
    (default: the temporary folder, ``TMPDIR``); :meth:`finish` gives them back as a
    :class:`RowFile`, which owns the folder from then on."""

    def __init__(self, row_bytes: int, directory: str | Path | None = None, name: str = "rows") -> None:
        if row_bytes < 1:
            raise ValueError(f"row_bytes must be positive, got {row_bytes}")
        self.row_bytes = int(row_bytes)
        self._folder = scratch.make_folder(FOLDER_PREFIX, directory)
        self._path = os.path.join(self._folder, f"{name}.u8")
        self._file: Any = open(self._path, "wb")  # noqa: SIM115 - closed by finish() or the finalizer
        self._rows = 0
        self._finalizer = weakref.finalize(self, _abandon, self._file, self._folder)

    def append(self, rows: NDArray[np.uint8]) -> None:
        """Write ``rows`` (shape ``(n, row_bytes)``, ``uint8``) after those written before."""
        x = np.ascontiguousarray(rows)
        if x.dtype != np.uint8 or x.ndim != 2 or x.shape[1] != self.row_bytes:
            raise ValueError(f"rows must be uint8 of shape (n, {self.row_bytes}), got {x.dtype} {x.shape}")
        if self._file is None:
            raise ValueError("this writer has finished")
        if x.size:
            self._file.write(x.data.cast("B"))
        self._rows += x.shape[0]

    def finish(self) -> RowFile:
        """The rows written, as a :class:`RowFile` that owns the file and its folder."""
        if self._file is None:
            raise ValueError("this writer has finished")
        self._file.close()
        self._file = None
        self._finalizer.detach()
        return RowFile(_Source(self._path, self.row_bytes, self._rows, folder=self._folder))


def _abandon(file: Any, folder: str) -> None:
    """A writer let go before it finished: its file and folder go."""
    with contextlib.suppress(OSError):
        file.close()
    scratch.remove(folder)
