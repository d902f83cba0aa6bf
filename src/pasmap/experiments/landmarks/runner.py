"""Case 2 runner and command line: ``pasmap reproduce landmarks``.

``pasmap reproduce landmarks --jaad PATH [--test-jaad PATH] [--samples boxes|nearest] [--seed S]
[--out DIR]``: with one data path, repeated random splits by video; with a separate test path, train
on all of the first and test on all of the second. Writes ``table2.json``, ``table2.md``,
``config.json``, the figure data (``figure_data.json``, ``figure_data.npz``) and the two figures
drawn from it (:func:`pasmap.experiments.landmarks.plots.redraw`, as ``pasmap plot landmarks``).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from pasmap.datasets.jaad import JaadDataset, load_jaad
from pasmap.errors import PasmapError
from pasmap.experiments.io import ensure_out_dir, report_written, write_json
from pasmap.experiments.landmarks.config import (
    LandmarkConfig,
    LandmarkSamples,
    extract_samples,
)
from pasmap.experiments.landmarks.models import SplitResult, figure_data, run_split
from pasmap.experiments.landmarks.report import config_record, markdown, table2
from pasmap.experiments.landmarks.results import write_figure_data
from pasmap.splits import split_by_group

__all__ = ["run_from_args", "run_landmarks"]


def _video_split(
    samples: LandmarkSamples, n_videos: int, fraction: float, seed: int
) -> tuple[LandmarkSamples, LandmarkSamples, int, int]:
    """Split the samples by video (:func:`pasmap.splits.split_by_group`): ``fraction`` of the videos train."""
    train_videos, test_videos = split_by_group(n_videos, fraction, seed)
    is_train = np.isin(samples.video, train_videos)
    return samples.subset(is_train), samples.subset(~is_train), train_videos.size, test_videos.size


def run_landmarks(
    train_data: JaadDataset,
    config: LandmarkConfig,
    out_dir: Path,
    test_data: JaadDataset | None = None,
    *,
    progress: bool = True,
) -> dict:
    """Run Case 2 and write ``table2.json``, ``table2.md``, ``config.json`` and the figures.

    Returns
    -------
    dict
        The content of ``table2.json``.
    """
    from threadpoolctl import threadpool_limits

    # Small dense problems: one BLAS thread is ~10x faster than several contending ones.
    with threadpool_limits(limits=1):
        return _run_landmarks(train_data, config, out_dir, test_data, progress=progress)


def _run_landmarks(
    train_data: JaadDataset,
    config: LandmarkConfig,
    out_dir: Path,
    test_data: JaadDataset | None,
    *,
    progress: bool,
) -> dict:
    from tqdm import tqdm

    samples = extract_samples(train_data, config)
    results: list[SplitResult] = []
    counts: list[tuple[int, int, int, int]] = []
    if test_data is not None:
        shared = sorted(set(train_data.video_ids) & set(test_data.video_ids))
        if shared:
            raise PasmapError(
                f"{test_data.source}: {len(shared)} test videos are also training videos "
                f"({', '.join(shared[:3])}{' ...' if len(shared) > 3 else ''}); scores would be in-sample"
            )
        test = extract_samples(test_data, config)
        runs = [(samples, test, len(train_data), len(test_data), config.seed)]
    else:
        runs = []
        for k in range(config.n_splits):
            train, test, n_tr, n_te = _video_split(samples, len(train_data), config.train_fraction, config.seed + k)
            runs.append((train, test, n_tr, n_te, config.seed + k))
    for train, test, n_tr, n_te, seed in tqdm(
        runs, desc="landmark splits", unit="split", disable=not progress, file=sys.stderr
    ):
        if len(test) == 0:
            raise PasmapError("the test videos hold no sample")
        results.append(run_split(train, test, config, seed))
        counts.append((len(train), len(test), n_tr, n_te))

    table = table2(results, counts, config, separate_test=test_data is not None)
    out_dir = ensure_out_dir(out_dir)
    write_json(out_dir / "table2.json", table)
    table = json.loads((out_dir / "table2.json").read_text(encoding="utf-8"))  # NaN -> None
    (out_dir / "table2.md").write_text(markdown(table), encoding="utf-8")
    write_json(out_dir / "config.json", config_record(config, train_data, test_data))
    from pasmap.experiments.landmarks import plots

    n_train, n_test, n_train_videos, n_test_videos = counts[0]
    note = (
        f"JAAD, split seed {runs[0][4]}: fitted on {n_train_videos} videos ({n_train:,} samples), "
        f"test {n_test_videos} videos ({n_test:,} samples)"
        + (f"; first of {len(runs)} splits" if len(runs) > 1 else "")
    )
    write_figure_data(figure_data(results[0], config, note), out_dir)
    plots.redraw(out_dir, out_dir)
    return table


def run_from_args(args: argparse.Namespace) -> int:
    """Entry point of ``pasmap reproduce landmarks``."""
    config = LandmarkConfig(
        seed=args.seed,
        n_splits=args.n_splits,
        train_fraction=args.train_fraction,
        selection_criterion=args.selection,
        samples=args.samples,
    )
    load = {"cache": not args.no_cache, "cache_dir": args.cache_dir, "progress": not args.quiet}
    train = load_jaad(args.jaad, **load)
    test = load_jaad(args.test_jaad, **load) if args.test_jaad is not None else None
    table = run_landmarks(train, config, Path(args.out), test, progress=not args.quiet)
    print(markdown(table))
    report_written(args.out)
    return 0
