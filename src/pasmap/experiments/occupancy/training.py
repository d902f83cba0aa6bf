"""The training and validation maps of every trial, stacked once (the pool the fits read)."""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from pasmap.allocator import release_freed_memory
from pasmap.evaluation.warning_rules import rule_frame_scores
from pasmap.packed import PackedCellStates, PackedMasks
from pasmap.pipeline import EpisodeFrames
from pasmap.row_file import RowFileWriter

__all__ = ["TrainingPool", "TrialExtra", "stack_pool"]


class TrialExtra(NamedTuple):
    """Per-trial, per-scored-step records the driver-evidence scores need (small)."""

    episode_id: str
    time_s: NDArray[np.float64]
    hidden_each: NDArray[np.bool_]
    seen_each: NDArray[np.bool_]
    rules: dict[str, NDArray[np.float64]]


class TrainingPool(NamedTuple):
    """Maps of every trial's scored steps, stacked once, one bit per cell (:mod:`pasmap.packed`).

    Rows ``offsets[i]:offsets[i + 1]`` are trial ``i``'s steps with a full feature window, in
    order; ``groups[i]`` is its subject. Indexing rows of a map stack gives them unpacked (a
    trial's rows are a slice); the fits read whole stacks a block of rows at a time, so neither
    the pool nor a fit holds the maps unpacked: the pool is a fifth of the size of ``bool`` and
    ``int8`` arrays. ``covered`` (static obstacles and vehicles) and ``extras`` let a trial be
    scored for driver evidence.
    """

    features: NDArray[np.float64]
    truth: PackedMasks
    states: PackedCellStates
    pedestrian_truth: PackedMasks
    offsets: NDArray[np.int64]
    groups: tuple[str, ...]
    covered: PackedMasks
    extras: tuple[TrialExtra, ...]

    def trial_rows(self, index: int, stride: int = 1) -> slice:
        """Rows of trial ``index`` (every ``stride``-th scored step): a slice, so indexing gives views."""
        return slice(int(self.offsets[index]), int(self.offsets[index + 1]), stride)

    def subset(self, keep: NDArray[np.bool_], stride: int = 1) -> TrainingPool:
        """The trials where ``keep`` is True, every ``stride``-th of their rows.

        A run of consecutive trials at stride 1 (the training trials, stacked first) comes back as
        views of these arrays; any other subset selects the rows of these packed maps without
        copying them (:meth:`pasmap.packed.PackedMasks.take`); its features are a copy.
        """
        kept = np.flatnonzero(keep)
        parts = [np.arange(self.offsets[i], self.offsets[i + 1])[::stride] for i in kept]
        sizes = [p.size for p in parts]
        rows: NDArray[np.int64] | slice
        if stride == 1 and kept.size and np.array_equal(kept, np.arange(kept[0], kept[-1] + 1)):
            rows = slice(int(self.offsets[kept[0]]), int(self.offsets[kept[-1] + 1]))
        else:
            rows = np.concatenate(parts) if parts else np.zeros(0, dtype=np.int64)
        return TrainingPool(
            self.features[rows], self.truth.take(rows), self.states.take(rows), self.pedestrian_truth.take(rows),
            np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64),
            tuple(g for g, k in zip(self.groups, keep, strict=True) if k), self.covered.take(rows),
            tuple(e for e, k in zip(self.extras, keep, strict=True) if k) if stride == 1 else (),
        )  # fmt: skip

    def everything(self) -> NDArray[np.bool_]:
        """A mask keeping every trial."""
        return np.ones(len(self.groups), dtype=bool)


def stack_pool(frames: Iterable[EpisodeFrames], stride: int = 1, maps_in_files: bool = False) -> TrainingPool:
    """Stack the scored steps (every ``stride``-th step with a full feature window) of ``frames``.

    Besides the maps, each trial keeps what scoring it for driver evidence needs (its times,
    hidden and seen pedestrians, the warning rules' frame scores). ``frames`` is read once, in
    order: an iterator of trials as they are mapped keeps only their scored steps. With
    ``maps_in_files``, each trial's packed maps are appended to files (one per kind of map,
    :class:`pasmap.row_file.RowFileWriter`, under ``TMPDIR``) as it comes and read from there
    a block of rows at a time, so that no process holds the pool's maps; the files go when the
    pool, and every pool taken from it, is let go.
    """
    planes = ("truth", "occupied", "unknown", "pedestrian_truth", "covered")
    kept: dict[str, list[Any]] = {name: [] for name in planes}
    writers: dict[str, RowFileWriter] = {}
    feats, extras, groups = [], [], []
    map_shape: tuple[int, ...] = ()
    for f in frames:
        groups.append(f.group)
        steps = np.flatnonzero(f.valid_step)[::stride]
        feats.append(f.features[steps])
        states = PackedCellStates.pack(f.cell_states[steps])
        packed = {
            "truth": PackedMasks.pack(f.truth[steps]),
            "occupied": states.occupied,
            "unknown": states.unknown,
            "pedestrian_truth": PackedMasks.pack(f.truth[steps] & ~f.vehicle_cells[steps]),
            "covered": PackedMasks.pack(f.vehicle_cells[steps]),
        }
        map_shape = packed["truth"].map_shape
        for name, masks in packed.items():
            if maps_in_files:
                if name not in writers:
                    writers[name] = RowFileWriter(masks.bits.shape[1], name=name)
                writers[name].append(masks.packed_bits())
            else:
                kept[name].append(masks)
        rules = rule_frame_scores(f.time_s, f.speed_mps, f.accel_mps2, f.valid_step)
        extras.append(
            TrialExtra(
                f.episode_id,
                f.time_s[steps],
                f.pedestrian_hidden_each[steps],
                f.pedestrian_seen_each[steps],
                {n: r[steps] for n, r in rules.items()},
            )
        )
    offsets = np.concatenate([[0], np.cumsum([len(x) for x in feats])]).astype(np.int64)
    if maps_in_files and writers:
        maps = {name: PackedMasks(writer.finish(), map_shape) for name, writer in writers.items()}
    else:
        maps = {name: _stack_and_release(kept[name], PackedMasks.concatenate) for name in planes}
    return TrainingPool(
        _stack_and_release(feats, np.concatenate),
        maps["truth"],
        PackedCellStates(maps["occupied"], maps["unknown"]),
        maps["pedestrian_truth"],
        offsets,
        tuple(groups),
        maps["covered"],
        tuple(extras),
    )


def _stack_and_release(parts: list[Any], concatenate: Callable[[list[Any]], Any]) -> Any:
    """``concatenate(parts)``, emptying ``parts``: the per-trial pieces of one array are let go,
    and their memory given back (:func:`~pasmap.allocator.release_freed_memory`: small pieces
    freed inside the heap stay resident otherwise), before the next array is stacked, so that
    stacking needs one array's worth of memory, not the pool's."""
    out = concatenate(parts)
    parts.clear()
    release_freed_memory()
    return out
