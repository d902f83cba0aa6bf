"""Scored trials kept in files of a temporary folder and read back one array at a time.

A run's test trials each leave a record of some 90 KB (psi and frame scores per step and
method, sparse cell histograms: :class:`~pasmap.experiments.scoring.TrialResult`). Held in
memory, those records make a run's largest process grow with its number of test trials. A
:class:`TrialStore` appends each record's arrays to one file per array (``psi/standard_grid``,
``evidence/frame_score/oracle``, ...) as the record arrives and keeps only their offsets; the
report reads them back through views that load an array when it is asked for and keep nothing
(the operating system's page cache holds the files, not the process).

The views are the record's own types (:class:`TrialResult`, :class:`TrialEvidence`) whose
per-method mappings read from the files, so every reader of a list of records reads a store
the same way, and gets the same numbers: the arrays come back bit for bit. Cell histograms come
back dense ((2, bins) int64 counts, what :func:`~pasmap.evaluation.driver_evidence.dense_histogram`
returns of the compact ones).

Driver-evidence records of their own (the out-of-fold records the warning thresholds are fixed
on) go in the same way, under a part of their own (:meth:`TrialStore.add_evidence`).

The folder is made by :mod:`pasmap.scratch` (under ``TMPDIR``, or ``directory``) and removed by
:meth:`TrialStore.close`, or once the store and every view of it are let go. Its files are
private to the run: nothing a user loads. A full ``reproduce occupancy`` writes about 93 MB there
(1,005 test trials).
"""

from __future__ import annotations

import os
import weakref
from array import array
from collections.abc import Iterable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any, overload

import numpy as np
from numpy.typing import NDArray

from pasmap import scratch
from pasmap.evaluation.driver_evidence import LOGIT_BINS, TrialEvidence, dense_histogram
from pasmap.experiments.scoring import TrialResult

__all__ = ["TrialStore"]

#: Per-step arrays of a driver-evidence record, read with the record (``TrialEvidence`` fields).
_EVIDENCE_STEPS = ("time_s", "frame_positive", "pedestrian_hidden", "pedestrian_seen")


class _Column:
    """One array per trial, appended to one file: the dtype, and each trial's byte range."""

    __slots__ = ("dtype", "fd", "starts", "stops")

    def __init__(self, path: Path, dtype: np.dtype[Any]) -> None:
        self.dtype = dtype
        self.fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o600)
        self.starts = array("q")
        self.stops = array("q")

    def append(self, values: NDArray[Any]) -> None:
        data = np.ascontiguousarray(values, dtype=self.dtype)
        start = self.stops[-1] if self.stops else 0
        view = data.data.cast("B")
        written = 0
        while written < view.nbytes:
            written += os.pwrite(self.fd, view[written:], start + written)
        self.starts.append(start)
        self.stops.append(start + view.nbytes)

    def read(self, row: int) -> NDArray[Any]:
        start, stop = self.starts[row], self.stops[row]
        out = np.empty((stop - start) // self.dtype.itemsize, dtype=self.dtype)
        view = out.data.cast("B")
        done = 0
        while done < view.nbytes:
            got = os.preadv(self.fd, [view[done:]], start + done)
            if got <= 0:
                raise OSError(f"trial store file ended early (row {row})")
            done += got
        return out


class _StoredArrays(Mapping[str, NDArray[Any]]):
    """A record's per-method arrays, read from the store's files when asked for (nothing kept)."""

    __slots__ = ("_names", "_read", "_row")

    def __init__(self, names: tuple[str, ...], read: Any, row: int) -> None:
        self._names, self._read, self._row = names, read, row

    def __getitem__(self, name: str) -> NDArray[Any]:
        if name not in self._names:
            raise KeyError(name)
        return self._read(name, self._row)  # type: ignore[no-any-return]

    def __iter__(self) -> Iterator[str]:
        return iter(self._names)

    def __len__(self) -> int:
        return len(self._names)

    def __contains__(self, name: object) -> bool:
        return name in self._names

    def __reduce__(self) -> tuple[Any, ...]:
        return (dict, (dict(self.items()),))  # a pickled view carries its arrays


class _StoredResult(TrialResult):
    """A :class:`TrialResult` of a store whose ``tau`` and driver-evidence records are read when
    asked for: a reader that wants one method's psi of every trial reads that alone.

    Made without the dataclass's ``__init__`` (the fields read later are properties here);
    pickled, it is a plain :class:`TrialResult` with its arrays.
    """

    _store: TrialStore
    _row: int

    def __init__(
        self,
        store: TrialStore,
        row: int,
        episode_id: str,
        group: str,
        behaviour: str,
        psi: _StoredArrays,
        empty_penalty: _StoredArrays,
    ) -> None:
        for name, value in (
            ("_store", store), ("_row", row), ("episode_id", episode_id), ("group", group),
            ("behaviour", behaviour), ("psi", psi), ("empty_penalty", empty_penalty),
        ):  # fmt: skip
            object.__setattr__(self, name, value)

    @property
    def tau(self) -> NDArray[np.float64]:
        return self._store._read("tau", self._row)

    @property
    def evidence(self) -> TrialEvidence:
        return self._store._evidence("evidence", self._row, self._store._keys[self._row][2:5])

    @property
    def loso_evidence(self) -> TrialEvidence | None:
        return self._store._loso_record(self._row, self._store._keys[self._row])

    def __reduce__(self) -> tuple[Any, ...]:
        return (
            TrialResult,
            (self.episode_id, self.group, self.behaviour, self.tau, dict(self.psi), dict(self.empty_penalty),
             self.evidence, self.loso_evidence),
        )  # fmt: skip


class TrialStore(Sequence[TrialResult]):
    """Scored trials in files of a temporary folder; ``store[i]`` is trial ``i``'s record, read
    back when its arrays are asked for.

    Parameters
    ----------
    directory : path, optional
        Where the temporary folder is made (default: :func:`tempfile.gettempdir`).

    Examples
    --------
    >>> store = TrialStore()
    >>> store.extend(results)          # doctest: +SKIP
    >>> store[0].psi["standard_grid"]  # doctest: +SKIP
    >>> store.close()
    """

    def __init__(self, directory: str | Path | None = None) -> None:
        self._folder = scratch.make_folder("pasmap-trials-", directory)
        self._root = Path(self._folder)
        self._columns: dict[str, _Column] = {}
        self._names: dict[tuple[str, ...], tuple[str, ...]] = {}  # one tuple of method names per distinct set
        self._labels: list[tuple[str, str, str]] = []  # episode id, group, behaviour
        self._keys: list[tuple[tuple[str, ...], ...]] = []  # per trial: its mappings' method names
        self._loso: list[int | None] = []  # per trial: the row of its leave-one-subject-out record
        self._rows: dict[str, int] = {}  # records written per part of evidence records ("loso", ...)
        self._layout: dict[str, frozenset[str]] = {}  # per part ("trial", "loso", ...): the arrays every record has
        # The files close and go when the store is closed, or when it and every view of it are let go.
        self._finalizer = weakref.finalize(self, _close, self._columns, self._folder)

    # Writing -----------------------------------------------------------------------------

    def _check(self, part: str, items: list[tuple[str, NDArray[Any]]], row: int) -> frozenset[str]:
        """Refuse a record before any of it is written: one whose arrays (names, dtypes, 1-d)
        differ from the records' before it. Returns its array names."""
        keys = frozenset(key for key, _ in items)
        known = self._layout.get(part, keys)
        if keys != known:
            missing, extra = sorted(known - keys), sorted(keys - known)
            raise ValueError(f"trial store: record {row} ({part}) lacks {missing} / has new {extra}")
        for key, data in items:
            if data.ndim != 1:
                raise ValueError(f"trial store column {key!r}: expected a 1-d array, got shape {data.shape}")
            column = self._columns.get(key)
            if column is not None and column.dtype != data.dtype:
                raise TypeError(f"trial store column {key!r} holds {column.dtype}, got {data.dtype}")
        return keys

    def _write(self, items: list[tuple[str, NDArray[Any]]]) -> None:
        for key, data in items:
            column = self._columns.get(key)
            if column is None:
                column = self._columns[key] = _Column(self._root / f"c{len(self._columns):04d}.bin", data.dtype)
            column.append(data)

    def _shared_names(self, names: Iterable[str]) -> tuple[str, ...]:
        key = tuple(names)
        return self._names.setdefault(key, key)

    def _evidence_items(self, prefix: str, evidence: TrialEvidence) -> list[tuple[str, NDArray[Any]]]:
        items = [(f"{prefix}/{name}", np.asarray(getattr(evidence, name))) for name in _EVIDENCE_STEPS]
        items += [(f"{prefix}/frame_score/{m}", np.asarray(score)) for m, score in evidence.frame_score.items()]
        for method, histogram in evidence.cell_histograms.items():
            flat = dense_histogram(histogram).ravel()
            nonzero = np.flatnonzero(flat)
            items.append((f"{prefix}/cells/{method}/bins", nonzero.astype(np.int32)))
            items.append((f"{prefix}/cells/{method}/counts", flat[nonzero]))
        return items

    def _evidence_names(self, evidence: TrialEvidence) -> tuple[tuple[str, ...], ...]:
        """The record's episode id and group, and its (shared) method names."""
        return (
            (evidence.episode_id, evidence.group),
            self._shared_names(evidence.frame_score),
            self._shared_names(evidence.cell_histograms),
        )

    def append(self, result: TrialResult) -> None:
        """Write one trial's record. Every record must carry the same arrays (and every
        leave-one-subject-out record the same as the others); one that does not is refused
        whole (:class:`ValueError`, :class:`TypeError` for another dtype)."""
        row = len(self._labels)
        items = [("tau", np.asarray(result.tau))]
        items += [(f"psi/{m}", np.asarray(psi)) for m, psi in result.psi.items()]
        items += [(f"empty_penalty/{m}", np.asarray(empty)) for m, empty in result.empty_penalty.items()]
        items += self._evidence_items("evidence", result.evidence)
        loso_evidence = result.loso_evidence
        loso = None if loso_evidence is None else self._evidence_items("loso", loso_evidence)
        self._layout["trial"] = self._check("trial", items, row)
        if loso is not None:
            self._layout["loso"] = self._check("loso", loso, self._rows.get("loso", 0))
        self._write(items)
        keys: tuple[tuple[str, ...], ...] = (self._shared_names(result.psi), self._shared_names(result.empty_penalty))
        keys += self._evidence_names(result.evidence)
        if loso is None or loso_evidence is None:
            self._loso.append(None)
        else:
            self._write(loso)
            keys += self._evidence_names(loso_evidence)
            self._loso.append(self._next_row("loso"))
        self._labels.append((result.episode_id, result.group, result.behaviour))
        self._keys.append(keys)

    def _next_row(self, part: str) -> int:
        row = self._rows.get(part, 0)
        self._rows[part] = row + 1
        return row

    def add_evidence(self, records: Iterable[TrialEvidence], part: str = "records") -> list[TrialEvidence]:
        """Write driver-evidence records of their own (not of a trial's record: out-of-fold ones,
        for example) under ``part``, and return views of them, in order. The records of one part
        must carry the same arrays."""
        if part in ("trial", "evidence", "loso", "tau", "psi", "empty_penalty"):
            raise ValueError(f"part {part!r} is a trial record's own")
        views = []
        for record in records:
            items = self._evidence_items(part, record)
            self._layout[part] = self._check(part, items, self._rows.get(part, 0))
            self._write(items)
            views.append(self._evidence(part, self._next_row(part), self._evidence_names(record)))
        return views

    def extend(self, results: Iterable[TrialResult]) -> None:
        """:meth:`append` each of ``results``."""
        for result in results:
            self.append(result)

    # Reading -----------------------------------------------------------------------------

    def _read(self, key: str, row: int) -> NDArray[Any]:
        column = self._columns.get(key)
        if column is None or row >= len(column.starts):
            raise KeyError(f"trial {row} has no {key!r} in the trial store")
        return column.read(row)

    def _histogram(self, prefix: str, method: str, row: int) -> NDArray[np.int64]:
        flat = np.zeros(2 * LOGIT_BINS, dtype=np.int64)
        flat[self._read(f"{prefix}/cells/{method}/bins", row)] = self._read(f"{prefix}/cells/{method}/counts", row)
        return flat.reshape(2, LOGIT_BINS)

    def _evidence(self, prefix: str, row: int, keys: tuple[tuple[str, ...], ...]) -> TrialEvidence:
        (episode_id, group), scores, cells = keys
        return TrialEvidence(
            episode_id=episode_id,
            group=group,
            **{name: self._read(f"{prefix}/{name}", row) for name in _EVIDENCE_STEPS},
            frame_score=_StoredArrays(scores, lambda m, r: self._read(f"{prefix}/frame_score/{m}", r), row),
            cell_histograms=_StoredArrays(cells, lambda m, r: self._histogram(prefix, m, r), row),
        )

    def _loso_record(self, row: int, keys: tuple[tuple[str, ...], ...]) -> TrialEvidence | None:
        loso = self._loso[row]
        return None if loso is None else self._evidence("loso", loso, keys[5:8])

    def _record(self, row: int) -> TrialResult:
        episode_id, group, behaviour = self._labels[row]
        keys = self._keys[row]
        return _StoredResult(
            self,
            row,
            episode_id,
            group,
            behaviour,
            _StoredArrays(keys[0], lambda m, r: self._read(f"psi/{m}", r), row),
            _StoredArrays(keys[1], lambda m, r: self._read(f"empty_penalty/{m}", r), row),
        )

    def __len__(self) -> int:
        return len(self._labels)

    @overload
    def __getitem__(self, index: int) -> TrialResult: ...

    @overload
    def __getitem__(self, index: slice) -> list[TrialResult]: ...

    def __getitem__(self, index: int | slice) -> TrialResult | list[TrialResult]:
        if isinstance(index, slice):
            return [self._record(row) for row in range(*index.indices(len(self)))]
        row = range(len(self))[index]  # IndexError out of range; negative indices count from the end
        return self._record(row)

    def __iter__(self) -> Iterator[TrialResult]:
        return (self._record(row) for row in range(len(self)))

    def evidence(self) -> list[TrialEvidence]:
        """Every trial's driver-evidence record (views)."""
        return [self._evidence("evidence", row, self._keys[row][2:5]) for row in range(len(self))]

    def loso_evidence(self) -> list[TrialEvidence]:
        """The leave-one-subject-out records of the trials that have one (views)."""
        return [e for row in range(len(self)) if (e := self._loso_record(row, self._keys[row])) is not None]

    @property
    def nbytes(self) -> int:
        """Bytes in the store's files."""
        return sum(c.stops[-1] for c in self._columns.values() if c.stops)

    def close(self) -> None:
        """Close and remove the files (the views read nothing after)."""
        self._finalizer()

    def __enter__(self) -> TrialStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __reduce__(self) -> tuple[Any, ...]:
        return (list, (list(self),))  # pickled, a store is the list of its records (arrays included)


def _close(columns: dict[str, _Column], folder: str) -> None:
    for column in columns.values():
        os.close(column.fd)
    columns.clear()
    scratch.remove(folder)
