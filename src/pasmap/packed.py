"""Stacks of grid maps stored one bit per cell, read back by blocks of rows.

A boolean map of a 20 x 30 grid is 600 bytes as a NumPy ``bool`` array and 75 bytes packed
(:func:`numpy.packbits`); a cell state (:class:`pasmap.lidar.CellState`: free, occupied or
unknown) is two bits. Studies that keep the maps of many trials (the training pool of
``reproduce occupancy``) keep them packed, and the estimators that count over them
(:meth:`pasmap.imputation.PeopleAsSensors.fit`) read them a block of rows at a time, so that
neither the pool nor a fit holds the maps unpacked.

Both classes behave as read-only arrays of shape ``(N, rows, cols)`` for what those readers
need: ``shape``, ``ndim``, ``dtype``, ``len``, indexing rows (a slice, an integer array or a
boolean mask; the result is an unpacked NumPy array, the same values as the array that was
packed), :meth:`take` (a packed subset) and ``np.asarray`` (the whole stack unpacked).

A subset taken by an index array or a mask copies no maps: it keeps the stack it was taken from
and the rows it selects, and reads them a block at a time like any stack. The folds of a
cross-validation are such subsets of one pool, so that a fit on most of a pool does not first
copy most of it. Pickled, a subset carries its own rows only (it is copied then).

The packed rows are a NumPy array, or a :class:`pasmap.row_file.RowFile`: rows kept in a file
and read a block at a time, so that a stack of many trials' maps is not held in memory at all.
Such a stack reads, takes and pickles as the other; inside :func:`pasmap.row_file.by_reference`
it pickles as the file's path and its rows (for processes on this machine).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, TypeGuard

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pasmap.row_file import RowFile, shares_by_reference

__all__ = ["PackedCellStates", "PackedMasks", "concatenate", "count_true", "is_packed"]

Rows = slice | NDArray[np.integer[Any]] | NDArray[np.bool_]


class PackedMasks:
    """N boolean maps of shape ``map_shape``, one bit per cell (row-major, :func:`numpy.packbits`).

    Parameters
    ----------
    bits : ndarray of shape (M, ceil(cells / 8)), uint8, or RowFile
        The packed rows (as :meth:`pack` makes them), in memory or in a file
        (:class:`pasmap.row_file.RowFile`).
    map_shape : tuple of int
        Shape of one map: ``(rows, cols)``, or ``(cells,)`` for flattened maps.
    rows : ndarray of int, optional
        The rows of ``bits`` this stack holds, in order (N of them; :meth:`take` sets it);
        default: all M.
    """

    dtype = np.dtype(np.bool_)

    def __init__(
        self,
        bits: NDArray[np.uint8] | RowFile,
        map_shape: tuple[int, ...],
        rows: NDArray[np.integer[Any]] | None = None,
    ) -> None:
        cells = int(np.prod(map_shape))
        if bits.dtype != np.uint8 or bits.ndim != 2 or bits.shape[1] != (cells + 7) // 8:
            raise ValueError(f"bits must be uint8 of shape (N, {(cells + 7) // 8}), got {bits.dtype} {bits.shape}")
        self.bits = bits
        self.map_shape = tuple(int(v) for v in map_shape)
        self._cells = cells
        self._rows = None if rows is None else np.asarray(rows, dtype=np.intp)
        if self._rows is not None and self._rows.ndim != 1:
            raise ValueError(f"rows must be a 1-D index array, got shape {self._rows.shape}")

    def _bits_of(self, rows: Rows) -> NDArray[np.uint8]:
        """The packed bits of ``rows`` of this stack (a copy where this stack is a selection or
        in a file)."""
        return np.asarray(self.bits[rows] if self._rows is None else self.bits[self._rows[rows]])

    def packed_bits(self) -> NDArray[np.uint8]:
        """This stack's packed rows, shape (N, ceil(cells / 8)) (copied where it is a selection)."""
        return self._bits_of(slice(None))

    def loaded(self) -> PackedMasks:
        """This stack with its packed rows in memory: itself where they are there already (an
        array, no selection), else a new stack of its own rows, read once (a file's rows are then
        read by one call rather than one per reader)."""
        if self._rows is None and not isinstance(self.bits, RowFile):
            return self
        return PackedMasks(self.packed_bits(), self.map_shape)

    def __reduce__(self) -> tuple[Any, ...]:
        if isinstance(self.bits, RowFile) and shares_by_reference():
            return (PackedMasks, (self.bits, self.map_shape, self._rows))
        return (PackedMasks, (self.packed_bits(), self.map_shape))

    @classmethod
    def pack(cls, maps: ArrayLike) -> PackedMasks:
        """Pack boolean maps of shape (N, rows, cols) (or (N, cells))."""
        x = np.asarray(maps)
        if x.dtype != np.bool_ or x.ndim < 2:
            raise ValueError(f"maps must be a boolean array of shape (N, ...), got {x.dtype} {x.shape}")
        cells = int(np.prod(x.shape[1:]))
        return cls(np.packbits(x.reshape(x.shape[0], cells), axis=1), x.shape[1:])

    @property
    def shape(self) -> tuple[int, ...]:
        return (len(self), *self.map_shape)

    @property
    def ndim(self) -> int:
        return 1 + len(self.map_shape)

    @property
    def nbytes(self) -> int:
        """Bytes of this stack's maps, packed (a selection's own rows)."""
        return len(self) * int(self.bits.shape[1])

    def __len__(self) -> int:
        return int(self.bits.shape[0] if self._rows is None else self._rows.shape[0])

    def __getitem__(self, rows: Rows) -> NDArray[np.bool_]:
        """The maps of ``rows``, unpacked: shape (n, *map_shape), bool."""
        part = self._bits_of(rows)
        flat = np.unpackbits(part, axis=1, count=self._cells)
        return flat.view(np.bool_).reshape(part.shape[0], *self.map_shape)

    def take(self, rows: Rows) -> PackedMasks:
        """The maps of ``rows``, still packed: a view for a slice (of the same file, for rows in a
        file); for an index array or a mask, a selection of this stack's rows (no map is copied)."""
        if isinstance(rows, slice):
            if self._rows is None:
                return PackedMasks(self.bits[rows], self.map_shape)
            return PackedMasks(self.bits, self.map_shape, self._rows[rows])
        index = np.asarray(rows)
        if index.dtype == np.bool_:
            if index.shape != (len(self),):
                raise IndexError(f"a mask of shape {index.shape} for {len(self)} maps")
            index = np.flatnonzero(index)
        index = np.arange(len(self))[index]  # bounds and negative indices checked as NumPy does
        return PackedMasks(self.bits, self.map_shape, index if self._rows is None else self._rows[index])

    def reshape(self, n: int, *shape: int) -> PackedMasks:
        """The same maps with another map shape (``reshape(N, -1)`` flattens each map)."""
        if n != len(self):
            raise ValueError(f"cannot reshape {len(self)} maps into {n}")
        new = (self._cells,) if tuple(shape) == (-1,) else tuple(int(v) for v in shape)
        if int(np.prod(new)) != self._cells:
            raise ValueError(f"maps of {self._cells} cells cannot take shape {new}")
        return PackedMasks(self.bits, new, self._rows)

    def __array__(self, dtype: Any = None, copy: bool | None = None) -> NDArray[Any]:
        out = self[slice(None)]
        return out if dtype is None else out.astype(dtype)

    @staticmethod
    def concatenate(parts: list[PackedMasks]) -> PackedMasks:
        """The maps of ``parts`` one after the other (they must share their map shape)."""
        if not parts:
            raise ValueError("nothing to concatenate")
        shapes = {p.map_shape for p in parts}
        if len(shapes) != 1:
            raise ValueError(f"maps of different shapes: {sorted(shapes)}")
        return PackedMasks(np.concatenate([p.packed_bits() for p in parts]), parts[0].map_shape)


class PackedCellStates:
    """N maps of :class:`pasmap.lidar.CellState` codes (0 free, 1 occupied, 2 unknown), two bits a cell.

    Indexing rows gives the ``int8`` codes back, the same values as the array that was packed.
    """

    dtype = np.dtype(np.int8)

    def __init__(self, occupied: PackedMasks, unknown: PackedMasks) -> None:
        if occupied.shape != unknown.shape:
            raise ValueError(f"planes of different shapes: {occupied.shape}, {unknown.shape}")
        self.occupied = occupied
        self.unknown = unknown

    @classmethod
    def pack(cls, states: ArrayLike) -> PackedCellStates:
        """Pack ``int8`` cell-state codes of shape (N, rows, cols)."""
        x = np.asarray(states)
        if x.dtype != np.int8 or x.ndim < 2:
            raise ValueError(f"states must be an int8 array of shape (N, ...), got {x.dtype} {x.shape}")
        if x.size and (int(x.min()) < 0 or int(x.max()) > 2):
            raise ValueError(f"cell states must be codes 0, 1 or 2, got range [{x.min()}, {x.max()}]")
        return cls(PackedMasks.pack(x == 1), PackedMasks.pack(x == 2))

    @property
    def shape(self) -> tuple[int, ...]:
        return self.occupied.shape

    @property
    def ndim(self) -> int:
        return self.occupied.ndim

    @property
    def nbytes(self) -> int:
        return self.occupied.nbytes + self.unknown.nbytes

    def __len__(self) -> int:
        return len(self.occupied)

    def __getitem__(self, rows: Rows) -> NDArray[np.int8]:
        """The codes of ``rows``, unpacked: shape (n, *map_shape), int8."""
        codes = self.occupied[rows].view(np.int8).copy()
        codes += 2 * self.unknown[rows].view(np.int8)
        return codes

    def take(self, rows: Rows) -> PackedCellStates:
        """The maps of ``rows``, still packed."""
        return PackedCellStates(self.occupied.take(rows), self.unknown.take(rows))

    def loaded(self) -> PackedCellStates:
        """This stack with its packed rows in memory (:meth:`PackedMasks.loaded`)."""
        return PackedCellStates(self.occupied.loaded(), self.unknown.loaded())

    def reshape(self, n: int, *shape: int) -> PackedCellStates:
        """The same maps with another map shape."""
        return PackedCellStates(self.occupied.reshape(n, *shape), self.unknown.reshape(n, *shape))

    def __array__(self, dtype: Any = None, copy: bool | None = None) -> NDArray[Any]:
        out = self[slice(None)]
        return out if dtype is None else out.astype(dtype)

    @staticmethod
    def concatenate(parts: list[PackedCellStates]) -> PackedCellStates:
        """The maps of ``parts`` one after the other."""
        return PackedCellStates(
            PackedMasks.concatenate([p.occupied for p in parts]), PackedMasks.concatenate([p.unknown for p in parts])
        )


def is_packed(maps: object) -> TypeGuard[PackedMasks | PackedCellStates]:
    """Whether ``maps`` is a packed stack (:class:`PackedMasks` or :class:`PackedCellStates`)."""
    return isinstance(maps, (PackedMasks, PackedCellStates))


def concatenate(parts: Sequence[Any]) -> Any:
    """The maps of ``parts`` one after the other: packed stacks stay packed (their class's
    ``concatenate``), anything else is concatenated as NumPy arrays."""
    if parts and all(is_packed(p) for p in parts):
        return type(parts[0]).concatenate(list(parts))
    return np.concatenate([np.asarray(p) for p in parts])


#: Rows summed per 16-bit reduction in :func:`count_true` (each count fits in 16 bits).
_COUNT_ROWS = 65535


def count_true(maps: NDArray[np.bool_]) -> NDArray[np.int64]:
    """Number of True values down the first axis of a boolean array, shape ``maps.shape[1:]``.

    The same integers as ``maps.sum(axis=0)``, a few times faster: rows are added as bytes into
    16-bit counts, up to 65,535 rows at a time (so no count can overflow), instead of each value
    being widened to 64 bits first.
    """
    if maps.dtype != np.bool_:
        raise ValueError(f"count_true needs a boolean array, got {maps.dtype}")
    out = np.zeros(maps.shape[1:], dtype=np.int64)
    for start in range(0, maps.shape[0], _COUNT_ROWS):
        out += np.add.reduce(maps[start : start + _COUNT_ROWS].view(np.uint8), axis=0, dtype=np.uint16)
    return out
