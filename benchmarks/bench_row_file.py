"""Fitting on packed maps kept in files against the same maps in memory, measured in one run.

Usage::

    python benchmarks/bench_row_file.py [--maps 73104] [--repeat 3]

A pool the size of the full occupancy study's (73,104 maps of 20 x 30 cells, truth and cell
states packed, random features of 21 columns) is fitted by :class:`pasmap.imputation.PeopleAsSensors`
(k = 10, a given k-means encoder, so that the counting is what is timed) twice per round:

- **in memory**: :class:`pasmap.packed.PackedMasks` over NumPy arrays, the baseline;
- **in files**: the same rows in :class:`pasmap.row_file.RowFile` files (written under ``TMPDIR``
  once), read with ``pread`` a block at a time; and a fold of four fifths of the trials selected
  by an index array, as the out-of-fold refits read it.

Rounds are interleaved, so a busy machine slows both alike. Printed: the median time of each
and its ratio to the in-memory median, and whether the fitted tables are equal bit for bit.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from pasmap.actionlets import ActionletEncoder
from pasmap.imputation import ImputationConfig, PeopleAsSensors
from pasmap.packed import PackedCellStates, PackedMasks
from pasmap.row_file import RowFileWriter

SHAPE = (20, 30)


def _in_files(masks: PackedMasks) -> PackedMasks:
    writer = RowFileWriter(masks.bits.shape[1])
    for start in range(0, len(masks), 50):  # appended a trial at a time, as the study does
        writer.append(masks.bits[start : start + 50])
    return PackedMasks(writer.finish(), masks.map_shape)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--maps", type=int, default=73_104)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    features = rng.normal(size=(args.maps, 21))
    truth = PackedMasks.pack(rng.random((args.maps, *SHAPE)) < 0.1)
    states = PackedCellStates.pack(rng.integers(0, 3, size=(args.maps, *SHAPE)).astype(np.int8))
    files = (_in_files(truth), PackedCellStates(_in_files(states.occupied), _in_files(states.unknown)))
    fold = np.flatnonzero(np.arange(args.maps) // 50 % 5 != 0)
    encoder = ActionletEncoder(10).fit(features[::20])
    config = ImputationConfig(n_actions=10)

    def fit(t, s, rows=None):
        x = features if rows is None else features[rows]
        if rows is not None:
            t, s = t.take(rows), s.take(rows)
        return PeopleAsSensors(config).fit(x, t, encoder=encoder, cell_states=s)

    candidates = {
        "in memory": lambda: fit(truth, states),
        "in files": lambda: fit(*files),
        "fold in memory": lambda: fit(truth, states, fold),
        "fold in files": lambda: fit(*files, fold),
    }
    times: dict[str, list[float]] = {name: [] for name in candidates}
    tables: dict[str, np.ndarray] = {}
    for _ in range(args.repeat):
        for name, run in candidates.items():
            start = time.perf_counter()
            model = run()
            times[name].append(time.perf_counter() - start)
            tables[name] = model.sensor_model_.counts_
    for base, other in (("in memory", "in files"), ("fold in memory", "fold in files")):
        b, o = statistics.median(times[base]), statistics.median(times[other])
        same = np.array_equal(tables[base], tables[other])
        print(f"{base:>15}: {b:.3f} s | {other:>14}: {o:.3f} s | ratio {o / b:.2f} | same tables: {same}")


if __name__ == "__main__":
    main()
